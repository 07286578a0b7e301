"""`CarlsonLangerPlan`: a run of the Carlson-Langer chain resolved into plain arrays and options
(what a results file holds to repeat it), and `make_carlson_langer_plan`, which `make_plan` calls
for `jaxslip.CarlsonLangerParams`.

Run length. A *cycle* of this model is one unit of plate travel (the distance over which a stuck
block's force grows by the threshold; with `nu > 0` it takes a time `1 / nu`), a *step* one row of
the event lattice (a step of dt of the event dynamics, or a quiet row between events; see
`CarlsonLangerRun`). Burn-in ends, and collection starts, at the first moment with every block
stuck once the plate has moved `burn_cycles` and `burn_steps` rows have passed; collection ends at
the first such moment once it has `cycles` of plate travel and `steps` rows. So every member ends
between events, its last event complete, and members of a batch collect different numbers of
rows (the run goes on until the last is done).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal, overload

import jax
import numpy as np

from .._events import EventOptions
from .._integration import RK4, Integrator, apply_policy, predict_stable_dt, uses_constant_step
from .._model import CarlsonLangerParams, Chain, Free, Periodic, RandomOffsets, Uniform

DEFAULT_BURN_CYCLES = 20.0  # plate travel: every block has slipped many times by then
DEFAULT_INITIAL = RandomOffsets(0.002)


@dataclasses.dataclass(frozen=True)
class CarlsonLangerPlan:
    """A fully resolved run of the Carlson-Langer chain (see the module docstring).

    **Fields:** `params` (batched over parameter sets or scalar), `chain`, `integrator`,
    `event_options`, `dt`; the targets `burn_travel`, `burn_rows`, `collect_travel`,
    `collect_rows`; `initial_offsets` (realizations, N): the displacements `U_j(0)`; `seed`,
    `n_param_sets`, `stable_dt` (RK4's limit for the chain's highest frequency).
    """

    params: CarlsonLangerParams
    chain: Chain
    integrator: Integrator
    event_options: EventOptions
    dt: float
    burn_travel: float
    burn_rows: int
    collect_travel: float
    collect_rows: int
    initial_offsets: np.ndarray
    seed: int | None
    n_param_sets: int
    stable_dt: float

    @property
    def realizations(self) -> int:
        return self.initial_offsets.shape[0]

    @property
    def batch(self) -> int:
        return self.n_param_sets * self.realizations

    @property
    def frozen_plate(self) -> bool:
        """Whether the run takes the limit nu -> 0 (static: it compiles its own chunk)."""
        return self.params.frozen_plate


@overload
def _length(value, name: str, integer: Literal[True]) -> int: ...
@overload
def _length(value, name: str, integer: Literal[False]) -> float: ...
def _length(value, name: str, integer: bool) -> int | float:
    if value is None:
        return 0 if integer else 0.0
    if integer:
        if isinstance(value, bool) or int(value) != value or value < 0:
            raise ValueError(f"{name}={value!r} must be a non-negative integer number of rows")
        return int(value)
    if not (np.isfinite(value) and value >= 0):
        raise ValueError(f"{name}={value!r} must be a finite, non-negative plate travel")
    return float(value)


def make_carlson_langer_plan(
    params: CarlsonLangerParams,
    chain: Chain | None = None,
    *,
    steps=None,
    cycles=None,
    burn_steps=None,
    burn_cycles=None,
    seed: int | None = 0,
    realizations: int | None = None,
    potential=None,
    integrator: Integrator | None = None,
    events: EventOptions | None = None,
) -> CarlsonLangerPlan:
    """Resolve the arguments of `simulate` for the Carlson-Langer chain (validating them)."""
    chain = Chain(initial=DEFAULT_INITIAL) if chain is None else chain
    integrator = Integrator() if integrator is None else integrator
    events = EventOptions() if events is None else events
    for obj, kind, name in (
        (chain, Chain, "chain"),
        (integrator, Integrator, "integrator"),
        (events, EventOptions, "events"),
    ):
        if not isinstance(obj, kind):
            raise ValueError(f"{name} must be a jaxslip.{kind.__name__}, got {type(obj).__name__}")
    if potential is not None:
        raise ValueError("the Carlson-Langer chain has no random potential; drop potential=...")
    if not isinstance(chain.boundary, (Free, Periodic)):
        raise ValueError(
            f"the Carlson-Langer chain supports free (U_0 = U_1, U_N+1 = U_N) or "
            f"periodic ends, not {type(chain.boundary).__name__}; use "
            "jaxslip.Free() or jaxslip.Periodic() (--boundary free or periodic)"
        )
    if isinstance(chain.initial, Uniform):
        raise ValueError(
            "a uniform initial state puts every block at the same force, and the "
            "chain then moves in step forever; start from small random "
            "displacements, e.g. jaxslip.Chain(initial=jaxslip.RandomOffsets(0.002))"
        )
    if not isinstance(integrator.solver, RK4) or not uses_constant_step(
        integrator.stepsize_controller
    ):
        raise ValueError(
            "the Carlson-Langer chain is stepped by the stick-slip RK4 with located "
            "transitions at a constant step; use the default jaxslip.RK4() and "
            "diffrax.ConstantStepSize() (set the step with Integrator(dt=...))"
        )
    if np.dtype(integrator.dtype) != np.float64:
        raise ValueError(
            "the Carlson-Langer chain runs in float64 only: its kernel keeps absolute "
            "positions, which grow with the plate's travel (near U = 1000 float32's spacing "
            "is 6e-5, a fifth of one block's slip 2 sigma / (2 l^2 + 1) = 2.7e-4 at the "
            "standard set); drop dtype=float32"
        )
    if integrator.sample_every != 1:
        raise ValueError(
            "the Carlson-Langer chain's lattice rows are its steps; drop "
            f"sample_every={integrator.sample_every}"
        )
    if steps is None and cycles is None:
        raise ValueError(
            "give the run length: cycles=... (plate travel collected) or steps=... (rows collected)"
        )
    if (
        steps is not None
        and cycles is not None
        or burn_steps is not None
        and burn_cycles is not None
    ):
        raise ValueError("give either steps or cycles (and burn_steps or burn_cycles), not both")
    collect_rows = _length(steps, "steps", True)
    collect_travel = _length(cycles, "cycles", False)
    if collect_rows == 0 and collect_travel == 0:
        raise ValueError("the run collects nothing; pass cycles > 0 or steps >= 1")
    burn_rows = _length(burn_steps, "burn_steps", True)
    burn_travel = _length(
        DEFAULT_BURN_CYCLES if burn_cycles is None and burn_steps is None else burn_cycles,
        "burn_cycles",
        False,
    )

    realizations = 1 if realizations is None else realizations
    if isinstance(realizations, bool) or int(realizations) != realizations or realizations < 1:
        raise ValueError(f"realizations={realizations!r} must be a positive integer")
    realizations = int(realizations)
    if seed is None and isinstance(chain.initial, RandomOffsets):
        raise ValueError("seed=None needs a deterministic initial state (jaxslip.Given)")
    key = jax.random.key(0 if seed is None else seed)
    _, key_initial = jax.random.split(key)  # the split of the random-potential model
    keys = jax.random.split(key_initial, 1 << (realizations - 1).bit_length())
    offsets = np.asarray(jax.vmap(lambda k: chain.initial.offsets(chain.n_blocks, k))(keys))
    offsets = np.broadcast_to(offsets, (keys.shape[0], chain.n_blocks))[:realizations].copy()

    dt = integrator.dt if integrator.dt is not None else params.default_dt()
    omega_max = params.highest_frequency()
    stable_dt = predict_stable_dt(integrator.solver, omega_max, 0.0)
    if integrator.check_stability:
        apply_policy(integrator.on_unstable_dt, dt, stable_dt, "RK4", omega_max, 0.0)
    params.frozen_plate  # noqa: B018 - refuses a batch mixing nu = 0 with nu > 0
    return CarlsonLangerPlan(
        params=params,
        chain=chain,
        integrator=integrator,
        event_options=events,
        dt=float(dt),
        burn_travel=burn_travel,
        burn_rows=burn_rows,
        collect_travel=collect_travel,
        collect_rows=collect_rows,
        initial_offsets=offsets,
        seed=seed,
        n_param_sets=params.batch_size or 1,
        stable_dt=float(stable_dt) if math.isfinite(stable_dt) else math.inf,
    )
