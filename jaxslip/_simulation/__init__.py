"""Simulation: `simulate` resolves its arguments into a plan (`Plan`, `_plan.py`, for the random
potential; `CarlsonLangerPlan`, `_carlson_langer_plan.py`, for the Carlson-Langer chain: `make_plan`
picks by the parameters' type) and runs it with `execute_plan`, the chunk loop shared by every
model (`_chunk_loop.py`), which talks to the model through `AbstractModelRun` (`_model_run.py`;
`RandomPotentialRun`, whose layout of members, lanes and chunks is fixed up front in
`_layout.py`, and `CarlsonLangerRun`); it returns a `Run` (`_run.py`). Long runs save checkpoints
(`_checkpoint.py`) and may show a progress bar (`_progress.py`).
"""

from ._carlson_langer_plan import (
    DEFAULT_BURN_CYCLES as CARLSON_LANGER_BURN_CYCLES,  # noqa: F401 (re-exported)
    CarlsonLangerPlan as CarlsonLangerPlan,
)
from ._carlson_langer_run import CarlsonLangerRun as CarlsonLangerRun
from ._checkpoint import CheckpointError as CheckpointError
from ._chunk_loop import execute_plan as execute_plan, model_run as model_run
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
from ._model_run import AbstractModelRun as AbstractModelRun
from ._plan import Plan as Plan, make_plan as make_plan
from ._progress import Progress as Progress
from ._random_potential_run import RandomPotentialRun as RandomPotentialRun
from ._run import Run as Run, SimulationError as SimulationError
from ._simulate import simulate as simulate
