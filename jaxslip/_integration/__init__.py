"""Integration: solvers and their stability, the `Integrator` options, and the compiled chunk that
advances a batch of chains over a stretch of a run (`advance`), on the vmapped one-chain path
(`_chunk.py`, `_constant_steps.py`, `_adaptive_steps.py`) or on the blocks-major kernel
(`_blocks_major.py`), split over the devices (`_devices.py`) and driven by one thread per device
(`_lanes.py`); stick-slip chains (the Carlson-Langer model) are stepped by `_stick_slip/`, RK4
with every transition located inside the step.

Solver names (for the CLI and results files) live in `_registry.py`.
"""

from ._chunk import WINDOW_RERUNS as WINDOW_RERUNS, advance as advance
from ._devices import device_mesh as device_mesh, over_devices as over_devices
from ._integrator import Integrator as Integrator
from ._lanes import Lanes as Lanes
from ._precision import (
    FLOAT32_MAX_RESOLUTION as FLOAT32_MAX_RESOLUTION,
    check_float32 as check_float32,
    co_moving_scale as co_moving_scale,
    float32_resolution as float32_resolution,
)
from ._recording import slip_summary as slip_summary
from ._registry import (
    SOLVERS as SOLVERS,
    controller_from_dict as controller_from_dict,
    controller_to_dict as controller_to_dict,
    solver_from_name as solver_from_name,
    solver_name as solver_name,
)
from ._solvers import (
    RK4 as RK4,
    explicit_tableau as explicit_tableau,
    has_tableau_fast_path as has_tableau_fast_path,
    predict_stable_dt as predict_stable_dt,
    tableau_step as tableau_step,
    uses_constant_step as uses_constant_step,
)
from ._stability import (
    OnUnstableDt as OnUnstableDt,
    UnstableStepWarning as UnstableStepWarning,
    apply_policy as apply_policy,
    classify_blow_up as classify_blow_up,
)
from ._stick_slip import (
    ACTIVE_MIN_BLOCKS as ACTIVE_MIN_BLOCKS,
    COUNT_NAMES as COUNT_NAMES,
    DONE as DONE,
    FIRST_CAPACITY as FIRST_CAPACITY,
    LEFT_SLIPS as LEFT_SLIPS,
    ONSET as ONSET,
    RIGHT_SLIPS as RIGHT_SLIPS,
    STOP as STOP,
    StickSlipCarry as StickSlipCarry,
    StickSlipChunk as StickSlipChunk,
    StickSlipState as StickSlipState,
    Targets as Targets,
    Transitions as Transitions,
    advance_active_growing as advance_active_growing,
    advance_stick_slip as advance_stick_slip,
)
from ._types import Carry as Carry, ChunkOutput as ChunkOutput, Stepping as Stepping
from ._verlet import SymplecticEuler as SymplecticEuler, VelocityVerlet as VelocityVerlet
