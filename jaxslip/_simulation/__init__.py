"""Simulation: `simulate` resolves its arguments into a `Plan` (`_plan.py`) and runs it with
`execute_plan`, the chunk loop (`_chunk_loop.py`), whose layout of members, lanes and chunks is
fixed up front (`_layout.py`); it returns a `Run` (`_run.py`). Long runs save checkpoints
(`_checkpoint.py`) and may show a progress bar (`_progress.py`).
"""

from ._checkpoint import CheckpointError as CheckpointError
from ._chunk_loop import execute_plan as execute_plan
from ._layout import (
    CHUNK_BYTES as CHUNK_BYTES,
    ChunkLayout as ChunkLayout,
    chunk_layout as chunk_layout,
    frame_at as frame_at,
    member_bucket as member_bucket,
    padded_depths as padded_depths,
    padded_members as padded_members,
    site_bucket as site_bucket,
    site_range as site_range,
)
from ._plan import Plan as Plan, make_plan as make_plan
from ._progress import Progress as Progress
from ._run import Run as Run, SimulationError as SimulationError
from ._simulate import simulate as simulate
