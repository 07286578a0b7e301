"""Integration: solvers and their stability, the `Integrator` options, and the compiled chunk that
advances a batch of chains over a stretch of a run (`advance`), on the vmapped one-chain path
(`_chunk.py`, `_constant_steps.py`, `_adaptive_steps.py`) or on the blocks-major kernel
(`_blocks_major.py`), split over the devices (`_devices.py`) and driven by one thread per device
(`_lanes.py`); stick-slip chains (the Carlson-Langer model) are stepped by `_stick_slip/`, RK4
with every transition located inside the step.

Solver names (for the CLI and results files) live in `_registry.py`.
"""

from ._chunk import WINDOW_RERUNS as WINDOW_RERUNS
from ._chunk import advance as advance
from ._devices import device_mesh as device_mesh
from ._devices import over_devices as over_devices
from ._integrator import Integrator as Integrator
from ._lanes import Lanes as Lanes
from ._recording import slip_summary as slip_summary
from ._registry import SOLVERS as SOLVERS
from ._registry import controller_from_dict as controller_from_dict
from ._registry import controller_to_dict as controller_to_dict
from ._registry import solver_from_name as solver_from_name
from ._registry import solver_name as solver_name
from ._solvers import RK4 as RK4
from ._solvers import has_tableau_fast_path as has_tableau_fast_path
from ._solvers import predict_stable_dt as predict_stable_dt
from ._solvers import tableau_step as tableau_step
from ._solvers import uses_constant_step as uses_constant_step
from ._stability import OnUnstableDt as OnUnstableDt
from ._stability import UnstableStepWarning as UnstableStepWarning
from ._stability import apply_policy as apply_policy
from ._stability import classify_blow_up as classify_blow_up
from ._stick_slip import ACTIVE_MIN_BLOCKS as ACTIVE_MIN_BLOCKS
from ._stick_slip import COUNT_NAMES as COUNT_NAMES
from ._stick_slip import DONE as DONE
from ._stick_slip import FIRST_CAPACITY as FIRST_CAPACITY
from ._stick_slip import LEFT_SLIPS as LEFT_SLIPS
from ._stick_slip import ONSET as ONSET
from ._stick_slip import RIGHT_SLIPS as RIGHT_SLIPS
from ._stick_slip import STOP as STOP
from ._stick_slip import StickSlipCarry as StickSlipCarry
from ._stick_slip import StickSlipChunk as StickSlipChunk
from ._stick_slip import StickSlipState as StickSlipState
from ._stick_slip import Targets as Targets
from ._stick_slip import Transitions as Transitions
from ._stick_slip import advance_active_growing as advance_active_growing
from ._stick_slip import advance_stick_slip as advance_stick_slip
from ._types import Carry as Carry
from ._types import ChunkOutput as ChunkOutput
from ._types import Stepping as Stepping
from ._verlet import SymplecticEuler as SymplecticEuler
from ._verlet import VelocityVerlet as VelocityVerlet
