"""Simulation: `simulate` resolves its arguments into a plan (`Plan`, `_plan.py`, for the random
potential; `CarlsonLangerPlan`, `_carlson_langer_plan.py`, for the Carlson-Langer chain: `make_plan`
picks by the parameters' type) and runs it with `execute_plan`, the chunk loop shared by every
model (`_chunk_loop.py`), which talks to the model through `AbstractModelRun` (`_model_run.py`;
`RandomPotentialRun`, whose layout of members, lanes and chunks is fixed up front in
`_layout.py`, and `CarlsonLangerRun`); it returns a `Run` (`_run.py`). Long runs save checkpoints
(`_checkpoint.py`) and may show a progress bar (`_progress.py`).
"""

from ._carlson_langer_plan import CarlsonLangerPlan as CarlsonLangerPlan
from ._carlson_langer_run import CarlsonLangerRun as CarlsonLangerRun
from ._checkpoint import CheckpointError as CheckpointError
from ._chunk_loop import execute_plan as execute_plan
from ._chunk_loop import model_run as model_run
from ._layout import CHUNK_BYTES as CHUNK_BYTES
from ._layout import ChunkLayout as ChunkLayout
from ._layout import chunk_layout as chunk_layout
from ._layout import frame_at as frame_at
from ._layout import member_bucket as member_bucket
from ._layout import padded_depths as padded_depths
from ._layout import padded_members as padded_members
from ._layout import site_bucket as site_bucket
from ._layout import site_range as site_range
from ._model_run import AbstractModelRun as AbstractModelRun
from ._plan import Plan as Plan
from ._plan import make_plan as make_plan
from ._progress import Progress as Progress
from ._random_potential_run import RandomPotentialRun as RandomPotentialRun
from ._run import Run as Run
from ._run import SimulationError as SimulationError
from ._simulate import simulate as simulate
