"""`Plan`: a run resolved into plain arrays and static options (everything a results file must
hold to repeat it), and `make_plan`, which resolves and validates the arguments of `simulate`."""

from __future__ import annotations

import dataclasses
import math
import os

import equinox as eqx
import jax
import numpy as np

from .._events import EventOptions
from .._integration import (
    Integrator,
    apply_policy,
    check_float32,
    co_moving_scale,
    predict_stable_dt,
    solver_name,
    uses_constant_step,
)
from .._model import (
    CarlsonLangerParams,
    Chain,
    Given,
    Params,
    Potential,
    Uniform,
    check_sites,
    sites_needed,
    wells_per_side,
)
from ._carlson_langer_plan import CarlsonLangerPlan, make_carlson_langer_plan


@dataclasses.dataclass(frozen=True)
class Plan:
    """A fully resolved run: arrays and static options (what a results file must hold)."""

    params: Params  # batched over parameter sets (n_param_sets,) or scalar
    chain: Chain
    integrator: Integrator
    event_options: EventOptions
    dt: float
    steps: int
    burn_steps: int
    depths: np.ndarray  # (realizations, L)
    initial_offsets: np.ndarray  # (realizations, N): x_i(0) - i
    wells_per_side: int
    seed: int | None
    n_param_sets: int
    stable_dt: float

    @property
    def realizations(self) -> int:
        return self.depths.shape[0]

    @property
    def batch(self) -> int:
        return self.n_param_sets * self.realizations


def _steps_from(steps, cycles, cycle_steps: float, name: str, default_cycles: float) -> int:
    # Messages name the arguments of `simulate`: steps/cycles, burn_steps/burn_cycles.
    prefix = "" if name == "collect" else f"{name}_"
    if steps is not None and cycles is not None:
        raise ValueError(f"give either {prefix}steps=... or {prefix}cycles=..., not both")
    if steps is None:
        cycles = default_cycles if cycles is None else cycles
        if not (np.isfinite(cycles) and cycles >= 0):
            raise ValueError(f"{prefix}cycles={cycles} must be a non-negative number of cycles")
        steps = cycles * cycle_steps
        if not np.isfinite(steps):
            raise ValueError(
                f"{prefix}cycles={cycles} is {steps} integration steps at this dt; give a "
                "run length that is a finite number of steps"
            )
        return int(round(steps))
    if isinstance(steps, bool) or int(steps) != steps or steps < 0:
        raise ValueError(f"{prefix}steps={steps!r} must be a non-negative integer")
    return int(steps)


@eqx.filter_jit
def _draws(seed, n_flat: int, n_keys: int, initial, n_blocks: int):
    """The random numbers of a plan in one compiled program (the potential's flat draw of
    `Potential.draw`, the initial offsets of `n_keys` realizations): drawn by separate JAX
    calls, each was traced and lowered on every `make_plan` of a new process to look it up in
    the compilation cache, 0.6-0.8 s of CPU time in all (issue 31); the values are the same."""
    key_potential, key_initial = jax.random.split(jax.random.key(seed))
    flat = Potential.draw_flat(key_potential, n_flat) if n_flat else None
    keys = jax.random.split(key_initial, n_keys)
    return flat, jax.vmap(lambda k: initial.offsets(n_blocks, k))(keys)


def make_plan(
    params: Params | CarlsonLangerParams | None = None,
    chain: Chain | None = None,
    *,
    steps: int | None = None,
    cycles: float | None = None,
    burn_steps: int | None = None,
    burn_cycles: float | None = None,
    seed: int | None = 0,
    realizations: int | None = None,
    potential: Potential | None = None,
    integrator: Integrator | None = None,
    events: EventOptions | None = None,
) -> Plan | CarlsonLangerPlan:
    """Resolve the arguments of `simulate` into a `Plan` (validating everything up front); for
    `jaxslip.CarlsonLangerParams`, into a `CarlsonLangerPlan` (`make_carlson_langer_plan`)."""
    if isinstance(params, CarlsonLangerParams):
        return make_carlson_langer_plan(
            params,
            chain,
            steps=steps,
            cycles=cycles,
            burn_steps=burn_steps,
            burn_cycles=burn_cycles,
            seed=seed,
            realizations=realizations,
            potential=potential,
            integrator=integrator,
            events=events,
        )
    params = Params.standard() if params is None else params
    chain = Chain() if chain is None else chain
    integrator = Integrator() if integrator is None else integrator
    events = EventOptions() if events is None else events
    for obj, kind, name in (
        (params, Params, "params"),
        (chain, Chain, "chain"),
        (integrator, Integrator, "integrator"),
        (events, EventOptions, "events"),
    ):
        if not isinstance(obj, kind):
            raise ValueError(
                f"{name} must be a jaxslip.{kind.__name__} (or the parameters a "
                f"jaxslip.CarlsonLangerParams), got {type(obj).__name__}"
                if name == "params"
                else f"{name} must be a jaxslip.{kind.__name__}, got {type(obj).__name__}"
            )
    if events.reading != "lattice":
        raise ValueError(
            f"EventOptions(reading={events.reading!r}) applies to the Carlson-Langer "
            "chain only (--model carlson-langer): the random-potential model has no "
            "stuck and slipping modes; use reading='lattice'"
        )
    dt = integrator.dt if integrator.dt is not None else params.default_dt()
    v_all = np.atleast_1d(np.asarray(params.v, float))
    cycle_steps = 1.0 / (float(np.max(v_all)) * dt)
    collect = _steps_from(steps, cycles, cycle_steps, "collect", 0.0)
    if steps is None and cycles is None:
        raise ValueError("give the run length: steps=... or cycles=... (a cycle is 1/v)")
    if collect < 1:
        raise ValueError("the run collects no steps; pass steps >= 1 (or cycles > 0)")
    burn = _steps_from(burn_steps, burn_cycles, cycle_steps, "burn", 100.0)
    n_param_sets = params.batch_size or 1

    if potential is not None and not isinstance(potential, Potential):
        raise ValueError("potential must be a jaxslip.Potential (e.g. jaxslip.Potential(R))")
    if potential is not None and potential.batch_size is not None:
        if realizations is not None and realizations != potential.batch_size:
            raise ValueError(
                f"realizations={realizations} but the potential holds {potential.batch_size} "
                "realizations; drop one of the two"
            )
        realizations = potential.batch_size
    realizations = 1 if realizations is None else realizations
    if isinstance(realizations, bool) or int(realizations) != realizations or realizations < 1:
        raise ValueError(f"realizations={realizations!r} must be a positive integer")
    realizations = int(realizations)
    if seed is None and (potential is None or not isinstance(chain.initial, (Given, Uniform))):
        raise ValueError("seed=None needs an explicit potential and a deterministic initial state")

    max_depth = 1.0 if potential is None else potential.max_depth()
    k_max = float(np.max(np.asarray(params.k)))
    d_min = float(np.min(np.asarray(params.d)))
    wells = wells_per_side(k_max, d_min, max_depth, integrator.potential_tolerance)
    total_drive = float(np.max(v_all)) * (burn + collect) * dt

    # A power-of-two number of keys (the first keys of a split do not depend on its length) and
    # one vmapped draw, cut on the host: one compiled draw serves every realization count.
    n_keys = 1 << (realizations - 1).bit_length()
    n_sites = sites_needed(chain.n_blocks, total_drive, wells)
    if potential is None:
        check_potential_fits(n_sites, realizations, total_drive)  # before it is drawn
    flat, offsets = _draws(
        np.asarray(0 if seed is None else seed),
        Potential.flat_size(n_sites, realizations) if potential is None else 0,
        n_keys,
        chain.initial,
        chain.n_blocks,
    )
    if potential is None:
        depths = Potential.from_flat(np.asarray(flat), n_sites, realizations).depths
        depths = np.asarray(depths)
    else:
        check_sites(potential.depths, chain.n_blocks, total_drive, wells)
        depths = np.asarray(potential.depths, float).reshape(-1, potential.n_sites)
        depths = np.broadcast_to(depths, (realizations, potential.n_sites)).copy()
    offsets = np.broadcast_to(np.asarray(offsets), (n_keys, chain.n_blocks))[:realizations].copy()

    if np.dtype(integrator.dtype) == np.float32:
        s2_min = float(np.min(np.asarray(params.s2)))
        scale = co_moving_scale(float(np.abs(offsets).max()), k_max, d_min, s2_min, max_depth)
        v_min = float(np.min(v_all))
        check_float32(scale, events.threshold_factor * v_min * dt * integrator.sample_every)

    stable_dt = math.inf
    if uses_constant_step(integrator.stepsize_controller):
        omega_max = params.highest_frequency(max_depth)
        gamma_min = float(np.min(np.asarray(params.gamma)))
        stable_dt = predict_stable_dt(integrator.solver, omega_max, gamma_min)
        if integrator.check_stability:
            apply_policy(
                integrator.on_unstable_dt,
                dt,
                stable_dt,
                solver_name(integrator.solver),
                omega_max,
                gamma_min,
                ", ".join(
                    f"{n}={float(np.max(np.asarray(getattr(params, n)))):.4g}"
                    for n in ("s1", "s2", "k")
                ),
            )
    return Plan(
        params=params,
        chain=chain,
        integrator=integrator,
        event_options=events,
        dt=dt,
        steps=collect,
        burn_steps=burn,
        depths=depths,
        initial_offsets=offsets,
        wells_per_side=wells,
        seed=seed,
        n_param_sets=n_param_sets,
        stable_dt=stable_dt,
    )


def available_memory() -> int | None:
    """Bytes of memory the system can still give (Linux: `MemAvailable` of /proc/meminfo, else
    free physical pages); None when the system does not say."""
    try:
        with open("/proc/meminfo") as file:
            for line in file:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def check_positions_fit(plan: Plan, available: int | None = None) -> None:
    """Refuse, before any work, a run whose saved positions would not fit in memory.

    The positions of every collected sample, `ceil(steps / sample_every) + 1` rows of N float64,
    are kept chunk by chunk and joined once at the end (a second copy): about
    `2 x 8 x rows x N` bytes. A ValueError gives the estimate, the memory available
    (`available`, default `available_memory()`) and what to do instead.
    """
    available = available_memory() if available is None else available
    rows = -(-plan.steps // plan.integrator.sample_every) + 1
    n_blocks = plan.chain.n_blocks
    needed = 2 * 8 * rows * n_blocks
    if available is None or needed <= available:
        return
    raise ValueError(
        f"save_positions would keep {rows:,} samples x {n_blocks} blocks, about "
        f"{needed / 1e9:.3g} GB with the copy made at the end, more than the "
        f"{available / 1e9:.3g} GB of memory available; collect fewer steps (steps, --steps), "
        "sample less often (sample_every, --sample-every), or drop save_positions (--save-positions): the "
        "events are detected chunk by chunk without them"
    )


def check_potential_fits(
    n_sites: int, realizations: int, total_drive: float, available: int | None = None
) -> None:
    """Refuse, before it is drawn, a potential that would not fit in memory.

    A run draws one well depth per site the chain passes (`sites_needed`: the driver's travel
    `v t` plus the chain and a margin) for each realization, as float64, at a bucketed size
    (`site_bucket`, at most twice the sites) and holds about three copies while it draws, cuts
    and lays it out: about `3 x 8 x 2 x sites x realizations` bytes. A ValueError gives the
    estimate, the memory available (`available`, default `available_memory()`) and what to do
    instead.
    """
    available = available_memory() if available is None else available
    needed = 3 * 8 * 2 * n_sites * realizations
    if available is None or needed <= available:
        return
    raise ValueError(
        f"the random potential of this run needs {n_sites:,} sites per realization (the driver "
        f"travels {total_drive:.3g} sites), about {needed / 1e9:.3g} GB for {realizations} "
        f"realization(s), more than the {available / 1e9:.3g} GB of memory available; collect "
        "fewer cycles or steps per run (cycles, --cycles; steps, --steps; burn_cycles, "
        "--burn-cycles; burn_steps, --burn-steps) and repeat it with other seeds, use fewer "
        "realizations per run, or a shorter chain (n_blocks, --N: each block is a site)"
    )
