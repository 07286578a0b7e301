"""`simulate`: one entry point from parameters to events, streaming chunk by chunk.

The run is resolved first into a `Plan` (plain arrays and static options: everything a results
file must hold to repeat the run), then executed by `execute_plan`: one lane per device
(`_lanes.py`) integrates its slice of the members chunk after chunk with the compiled `advance`,
ahead of a host loop that checks each chunk and detects its events, so event detection overlaps
integration and memory does not grow with the number of steps.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

from ._checkpoint import Checkpoint, LoopState
from ._events import EnsembleEventDetector, EventOptions, Events, by_member
from ._integration import (
    Carry,
    ChunkOutput,
    Integrator,
    Lanes,
    Stepping,
    advance,
    apply_policy,
    classify_blow_up,
    predict_stable_dt,
    solver_name,
    uses_constant_step,
)
from ._integration import _blocks_major as _batched_kernel
from ._model import (
    Chain,
    ChainField,
    Frame,
    Given,
    Params,
    Potential,
    Uniform,
    check_sites,
    flung_below,
    sites_needed,
    wells_per_side,
)
from ._progress import Progress

_CHUNK_BYTES = 32 * 2**20


class SimulationError(RuntimeError):
    """A run that could not be completed (numerical instability, potential too short, ...)."""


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


@dataclasses.dataclass(frozen=True)
class Run:
    """The outcome of `simulate`.

    **Fields:**

    - `events`: `jaxslip.Events` of every member, ordered by member then time; `step_start` and
      `duration` in integration steps counted from the end of burn-in.
    - `member`, `realization`, `param_index`: per event, which batch member (member =
      param_index * realizations + realization) produced it.
    - `plan`: the resolved run (parameters, options, potential depths, initial offsets, seed).
    - `final_positions`, `final_velocities`: absolute `x_i`, `x_i'` at the end, shape (batch, N).
    - `positions`: with `save_positions=True`, shape (collected samples + 1, N), starting at the
      end of burn-in.
    - `status`: "ok", or why the run stopped ("unstable", "left_potential", "solver_failed");
      `message` says more.
    - `n_solver_steps`: solver steps per member (adaptive controllers vary), `wall_time` seconds.
    """

    events: Events
    member: np.ndarray
    plan: Plan
    final_positions: np.ndarray
    final_velocities: np.ndarray
    positions: np.ndarray | None
    status: str
    message: str
    n_solver_steps: np.ndarray
    wall_time: float

    @property
    def realization(self) -> np.ndarray:
        return self.member % self.plan.realizations

    @property
    def param_index(self) -> np.ndarray:
        return self.member // self.plan.realizations

    @property
    def mu(self) -> np.ndarray:
        return self.events.mu

    def events_of(self, member: int) -> Events:
        return self.events.select(self.member == member)

    def summary(self, **kwargs):
        """`jaxslip.summarize` of all events, bootstrapped over realizations (or time blocks)."""
        from ._statistics import summarize_run

        return summarize_run(self, **kwargs)


def _steps_from(steps, cycles, cycle_steps: float, name: str, default_cycles: float) -> int:
    # Messages name the arguments of `simulate`: steps/cycles, burn_steps/burn_cycles.
    prefix = "" if name == "collect" else f"{name}_"
    if steps is not None and cycles is not None:
        raise ValueError(f"give either {prefix}steps=... or {prefix}cycles=..., not both")
    if steps is None:
        cycles = default_cycles if cycles is None else cycles
        if not (np.isfinite(cycles) and cycles >= 0):
            raise ValueError(f"{prefix}cycles={cycles} must be a non-negative number of cycles")
        return int(round(cycles * cycle_steps))
    if isinstance(steps, bool) or int(steps) != steps or steps < 0:
        raise ValueError(f"{prefix}steps={steps!r} must be a non-negative integer")
    return int(steps)


def make_plan(params: Params | None = None, chain: Chain | None = None, *,
              steps: int | None = None, cycles: float | None = None,
              burn_steps: int | None = None, burn_cycles: float | None = None,
              seed: int | None = 0, realizations: int | None = None,
              potential: Potential | None = None,
              integrator: Integrator | None = None,
              events: EventOptions | None = None) -> Plan:
    """Resolve the arguments of `simulate` into a `Plan` (validating everything up front)."""
    params = Params.standard() if params is None else params
    chain = Chain() if chain is None else chain
    integrator = Integrator() if integrator is None else integrator
    events = EventOptions() if events is None else events
    for obj, kind, name in ((params, Params, "params"), (chain, Chain, "chain"),
                            (integrator, Integrator, "integrator"),
                            (events, EventOptions, "events")):
        if not isinstance(obj, kind):
            raise ValueError(f"{name} must be a jaxslip.{kind.__name__}, got {type(obj).__name__}")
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

    key = jax.random.key(0 if seed is None else seed)
    key_potential, key_initial = jax.random.split(key)
    if potential is None:
        n_sites = sites_needed(chain.n_blocks, total_drive, wells)
        depths = np.asarray(Potential.draw(key_potential, n_sites, realizations).depths)
    else:
        check_sites(potential.depths, chain.n_blocks, total_drive, wells)
        depths = np.asarray(potential.depths, float).reshape(-1, potential.n_sites)
        depths = np.broadcast_to(depths, (realizations, potential.n_sites)).copy()
    keys = jax.random.split(key_initial, realizations)
    offsets = np.stack([np.asarray(chain.initial.offsets(chain.n_blocks, k)) for k in keys])

    stable_dt = math.inf
    if uses_constant_step(integrator.stepsize_controller):
        omega_max = params.highest_frequency(max_depth)
        gamma_min = float(np.min(np.asarray(params.gamma)))
        stable_dt = predict_stable_dt(integrator.solver, omega_max, gamma_min)
        if integrator.check_stability:
            apply_policy(integrator.on_unstable_dt, dt, stable_dt,
                         solver_name(integrator.solver), omega_max, gamma_min)
    return Plan(params=params, chain=chain, integrator=integrator, event_options=events, dt=dt,
                steps=collect, burn_steps=burn, depths=depths, initial_offsets=offsets,
                wells_per_side=wells, seed=seed, n_param_sets=n_param_sets, stable_dt=stable_dt)




def simulate(params: Params | None = None, chain: Chain | None = None, *,
             steps: int | None = None, cycles: float | None = None,
             burn_steps: int | None = None, burn_cycles: float | None = None,
             seed: int | None = 0, realizations: int | None = None,
             potential: Potential | None = None, integrator: Integrator | None = None,
             events: EventOptions | None = None, save_positions: bool = False,
             progress: bool = False, throw: bool = True,
             checkpoint: str | os.PathLike | None = None,
             checkpoint_every: float = 600.0) -> Run:
    """Integrate a chain (or a batch of chains) and detect its slip events, streaming.

    **Arguments:**

    - `params`: `jaxslip.Params` (default: the paper's standard set); batched fields run every
      parameter set, each with the same `realizations` potentials (common random numbers).
    - `chain`: `jaxslip.Chain` (N, boundary, initial configuration); default N=50, free, uniform.
    - `steps` or `cycles`: length of the collected part (a cycle is 1/v, 5000 steps at the
      default dt); `burn_steps` or `burn_cycles`: discarded before it (default 100 cycles).
    - `seed`: draws the potential(s) R_l ~ U(0, 1) and random initial offsets.
    - `realizations`: number of independent potentials (default 1, or the potential's rows).
    - `potential`: an explicit `jaxslip.Potential` instead of drawing one.
    - `integrator`: `jaxslip.Integrator` (solver, controller, dt, precision, ...).
    - `events`: `jaxslip.EventOptions` (threshold factor c, connectivity).
    - `save_positions`: keep x_i at every sample (one member only; memory grows with steps).
    - `progress`: show a progress bar. `throw`: raise `SimulationError` on failure (else the
      returned `Run` has a non-"ok" `status` and the events found before the failure).
    - `checkpoint`: a file for the state of a long run, saved every `checkpoint_every` seconds
      (0: after every chunk); the same call after a kill resumes from it and gives the same
      result. It is deleted when the run ends; one of another run is refused.

    **Returns:** a `jaxslip.Run`.

    **Example:**

    ```python
    import jaxslip
    run = jaxslip.simulate(steps=20_000, burn_steps=5_000, realizations=4, seed=1)
    print(len(run.events), run.summary())
    ```
    """
    plan = make_plan(params, chain, steps=steps, cycles=cycles, burn_steps=burn_steps,
                     burn_cycles=burn_cycles, seed=seed, realizations=realizations,
                     potential=potential, integrator=integrator, events=events)
    return execute_plan(plan, save_positions=save_positions, progress=progress, throw=throw,
                        checkpoint=checkpoint, checkpoint_every=checkpoint_every)


# ---------------------------------------------------------------------------------------------
# Execution


def _member_arrays(plan: Plan, n_padded: int):
    """Per-member parameters, depths and initial offsets (padded by repeating the last member)."""
    members = np.minimum(np.arange(n_padded), plan.batch - 1)
    p_index, r_index = members // plan.realizations, members % plan.realizations
    params = plan.params.broadcast(plan.n_param_sets)
    params = jax.tree.map(lambda a: np.asarray(a)[p_index], params)
    return params, plan.depths[r_index], plan.initial_offsets[r_index]


def _chunk_samples(plan: Plan, n_padded: int) -> int:
    if plan.integrator.chunk_samples is not None:
        return plan.integrator.chunk_samples
    per_sample = n_padded * plan.chain.n_blocks * 8
    # Wide batches get at least 512 samples per chunk (up to 8x the nominal memory): the event
    # detector has a fixed cost per call, so short chunks of many members spend much of their
    # time in it. Measured end to end at batch 256 (2000 and 8000 steps, best of 4): 256 samples
    # per chunk 55.6 and 51.6 M block-steps/s, 512 samples 56.8 and 57.3 M, 1024 samples 51.7
    # and 55.2 M (with the detector of `_events.py` and the lanes of `_lanes.py`; the old
    # detector, one call per member, had needed 1024).
    floor = min(512, 8 * _CHUNK_BYTES // per_sample)
    samples = int(np.clip(_CHUNK_BYTES // per_sample, max(floor, 16), 50_000))
    integ = plan.integrator
    stepping = Stepping(integ.solver, integ.stepsize_controller, plan.dt, integ.sample_every,
                        integ.max_steps)
    n_devices = min(jax.local_device_count(), plan.batch)
    if (n_padded // n_devices == 1
            and _batched_kernel.applies(stepping, n_padded, n_devices, plan.chain.n_blocks)):
        # Short enough for a small depth window (50,000 samples would span 10 sites of drive);
        # independent of dt, so that a run at a new dt reuses the compiled chunk.
        samples = min(samples, _batched_kernel.SINGLE_CHAIN_CHUNK)
    return samples


def _frame(plan, params, depths, step0: int, dtype, threshold=None) -> Frame:
    v = np.asarray(params.v, float)
    drive = v * (step0 * plan.dt)
    shift = np.floor(drive)
    base = np.arange(1, plan.chain.n_blocks + 1)[None, :] + shift[:, None].astype(np.int64)
    cast = lambda a: jnp.asarray(a, dtype)  # noqa: E731
    return Frame(params=jax.tree.map(cast, params), depths=cast(depths),
                 base=jnp.asarray(base, jnp.int32), frac=cast(drive - shift),
                 threshold=None if threshold is None else jnp.asarray(threshold, jnp.float64))


def _site_range(plan, params, u_lo, u_hi, step0, n_steps):
    v = np.asarray(params.v, float)[:, None]
    i = np.arange(1, plan.chain.n_blocks + 1)[None, :]
    lo = i + np.floor(u_lo + v * step0 * plan.dt) - (plan.wells_per_side - 1)
    hi = i + np.floor(u_hi + v * (step0 + n_steps) * plan.dt) + plan.wells_per_side
    return lo.min(axis=1), hi.max(axis=1)


def execute_plan(plan: Plan, *, save_positions: bool = False, progress: bool = False,
                 throw: bool = True, checkpoint: str | os.PathLike | None = None,
                 checkpoint_every: float = 600.0) -> Run:
    """Run a resolved `Plan` (see `simulate`; `checkpoint`: `_checkpoint.py`)."""
    start_time = time.perf_counter()
    integ = plan.integrator
    dtype = jnp.dtype(integ.dtype)
    if save_positions and plan.batch != 1:
        raise ValueError(
            f"save_positions keeps every step of one chain, but this run has {plan.batch} "
            "members; run a single realization and parameter set to save positions"
        )
    n_devices = min(jax.local_device_count(), plan.batch)
    n_padded = -(-plan.batch // n_devices) * n_devices
    params, depths, offsets = _member_arrays(plan, n_padded)
    n_sites = depths.shape[1]
    field = ChainField(plan.chain.boundary, plan.wells_per_side)
    stepping = Stepping(integ.solver, integ.stepsize_controller, jnp.asarray(plan.dt),
                        integ.sample_every, integ.max_steps)
    v = np.asarray(params.v, float)
    carry = Carry(jnp.asarray(offsets, dtype), jnp.asarray(-v[:, None] * np.ones_like(offsets),
                                                              dtype))
    m = integ.sample_every
    per_chunk = _chunk_samples(plan, n_padded)
    total_samples = -(-plan.steps // m)
    burn_samples = -(-plan.burn_steps // m)
    chunks = []  # (collect?, first sample index from t = 0, n_samples)
    for collect, first, count in ((False, 0, burn_samples),
                                  (True, burn_samples, total_samples)):
        for s in range(0, count, per_chunk):
            chunks.append((collect, first + s, min(per_chunk, count - s)))

    opts = plan.event_options
    threshold = opts.threshold_factor * v * plan.dt * m
    detector = EnsembleEventDetector(plan.batch, plan.chain.n_blocks,
                                     connectivity=opts.connectivity,
                                     periodic=plan.chain.boundary.periodic)
    found: list[tuple[Events, np.ndarray]] = []  # (events, member) per chunk
    n_found = 0
    blocks = np.arange(1, plan.chain.n_blocks + 1)
    positions = [] if save_positions else None
    u_last = np.asarray(offsets, float)
    n_solver_steps = np.zeros(n_padded, np.int64)
    status, message = "ok", ""
    bar = Progress(total=(burn_samples + total_samples) * m, enabled=progress)

    # One lane per device (`_lanes.py`): a contiguous slice of members, integrated on its own
    # thread and device; XLA releases the GIL, so the host loop below detects the events of
    # earlier chunks meanwhile (the CPU client executes synchronously, so a plain asynchronous
    # dispatch would not overlap them).
    width = n_padded // n_devices
    devices = jax.local_devices()[:n_devices] if n_devices > 1 else [None]
    lane_members = [slice(i * width, (i + 1) * width) for i in range(n_devices)]
    # Each lane's parameters, depths and thresholds, sliced once for all its chunks.
    lane_inputs = [(jax.tree.map(lambda a, members=members: a[members], params), depths[members],
                    threshold[members]) for members in lane_members]

    def integrate(lane, chunk, carry):
        collect, first, count = chunk
        # Collected chunks come back as their slip summary (`_integrate.slip_summary`), or with
        # every displacement and position when positions are saved.
        record = (True if save_positions else "runs") if collect else False
        lane_params, lane_depths, lane_threshold = lane_inputs[lane]
        frame = _frame(plan, lane_params, lane_depths, first * m, dtype,
                       lane_threshold if record == "runs" else None)
        if devices[lane] is not None:
            frame = jax.device_put(frame, devices[lane])
        out = advance(field, stepping, carry, frame, count, record, 1)
        return _host_output(out), out.carry

    def describe(member: int) -> str:
        return f"member {member}" if plan.batch > 1 else "the run"

    u_end = np.asarray(offsets, float)
    w_end = -v[:, None] * np.ones_like(u_end)
    saver, start = None, 0
    if checkpoint is not None:  # resume from the loop state saved by an earlier, killed call
        saver = Checkpoint(checkpoint, plan, {"devices": n_devices, "padded": n_padded,
                                              "chunk_samples": per_chunk}, checkpoint_every)
        state = saver.load()
        if state is not None:
            start, u_last, u_end, w_end = state.next_chunk, state.u_last, state.u_end, state.w_end
            carry = Carry(jnp.asarray(state.carry_u), jnp.asarray(state.carry_w))
            n_solver_steps, detector, found = state.n_solver_steps, state.detector, state.found
            n_found = sum(len(e) for e, _ in found)
            positions = state.positions
            bar.update(state.steps_done)
    carries = [jax.tree.map(lambda a, members=members, device=device:
                            jax.device_put(a[members], device), carry)
               for members, device in zip(lane_members, devices)]
    with Lanes(integrate, carries, chunks[start:]) as lanes:
        for index, chunk in enumerate(chunks[start:], start):
            out = _merge_outputs(lanes.next())
            collect, first, count = chunk
            step0, step1 = first * m, (first + count) * m
            u_end = np.asarray(out.carry.u, float)
            w_end = np.asarray(out.carry.w, float)
            n_solver_steps += np.asarray(out.n_steps, np.int64)
            failure = _chunk_failure(plan, params, out, n_sites, step0, step1, describe)
            if failure is not None:
                status, message = failure
                break
            if collect:
                if out.dx_samples is None:
                    new = detector.push_summary(out.slip_words[: plan.batch], out.run_sums,
                                                first - burn_samples)
                else:  # finiteness was checked above on the extremes, which every sample enters
                    new = detector.push(out.dx_samples[: plan.batch], threshold[: plan.batch],
                                        first - burn_samples, check_finite=False)
                if len(new[0]):
                    found.append(new)
                    n_found += len(new[0])
                if positions is not None:
                    if not positions:
                        positions.append(u_last[0] + blocks + v[0] * step0 * plan.dt)
                    t = (step0 + m * np.arange(1, count + 1)) * plan.dt
                    positions.append(np.asarray(out.u_samples[0], float) + blocks[None, :]
                                     + v[0] * t[:, None])
            u_last = u_end  # the last sample of a collected chunk is its final state
            bar.update(step1 - step0, events=n_found)
            if saver is not None and saver.due():
                saver.save(LoopState(index + 1, out.carry.u, out.carry.w, u_last, u_end, w_end,
                                     n_solver_steps, detector, found, positions, step1))
    bar.close()
    if saver is not None:  # the run ended (ok or failed): its checkpoint is spent
        saver.remove()

    if status == "ok":
        found.append(detector.finish())
    events, member = by_member(found)
    events = _steps_to_integration_steps(events, m)
    t_end = (burn_samples + total_samples) * m * plan.dt
    final_x = u_end[: plan.batch] + blocks[None, :] + v[: plan.batch, None] * t_end
    final_w = w_end[: plan.batch]
    run = Run(events=events, member=member, plan=plan, final_positions=final_x,
              final_velocities=final_w + v[: plan.batch, None],
              positions=np.concatenate([np.atleast_2d(p) for p in positions]) if positions
              else None,
              status=status, message=message, n_solver_steps=n_solver_steps[: plan.batch],
              wall_time=time.perf_counter() - start_time)
    if status != "ok" and throw:
        raise SimulationError(message)
    return run


def _chunk_failure(plan: Plan, params, out: ChunkOutput, n_sites: int, step0: int, step1: int,
                   describe) -> tuple[str, str] | None:
    """`(status, message)` if the chunk from step `step0` to `step1` went wrong for a member:
    numerically unstable, a solver failure, or a block outside the potential; else None."""
    integ = plan.integrator
    u_end, w_end = np.asarray(out.carry.u, float), np.asarray(out.carry.w, float)
    u_min, u_max = np.asarray(out.u_min, float), np.asarray(out.u_max, float)
    # A NaN or inf anywhere in the chunk reaches the sampled extremes (min and max propagate
    # NaN), so the samples themselves need no second pass.
    finite = (np.isfinite(u_end).all(axis=1) & np.isfinite(w_end).all(axis=1)
              & np.isfinite(u_min).all(axis=1) & np.isfinite(u_max).all(axis=1))
    lo, hi = _site_range(plan, params, u_min, u_max, step0, step1 - step0)
    outside = flung_below(lo, plan.wells_per_side) | (hi > n_sites - 1)
    blown = [classify_blow_up(bool(f), bool(o), plan.dt, plan.stable_dt)
             for f, o in zip(finite[: plan.batch], outside[: plan.batch])]
    if any(blown):
        bad = blown.index(True)
        advice = (f"the predicted stable step is {plan.stable_dt:.3g}; use dt <= "
                  f"{0.5 * min(plan.stable_dt, plan.dt):.3g}"
                  if math.isfinite(plan.stable_dt)
                  else f"use a smaller dt than {plan.dt:.3g} or tighter tolerances")
        how = "non-finite state" if not finite[bad] else "blocks flung out of the potential"
        return "unstable", (f"the integration became numerically unstable ({how}) for "
                            f"{describe(bad)} between steps {step0} and {step1} (counted from "
                            f"t = 0) with solver {solver_name(integ.solver)} at "
                            f"dt={plan.dt:.4g}; {advice}")
    ok = np.asarray(out.solver_ok).astype(bool)
    if not ok[: plan.batch].all():
        bad = int(np.flatnonzero(~ok)[0])
        return "solver_failed", (f"the solver {solver_name(integ.solver)} reported failure for "
                                 f"{describe(bad)} between steps {step0} and {step1} (for "
                                 f"adaptive controllers: max_steps={integ.max_steps} per chunk "
                                 "may be too few)")
    if outside[: plan.batch].any():
        bad = int(np.flatnonzero(outside)[0])
        return "left_potential", (f"a block of {describe(bad)} reached site {int(hi[bad])} (or "
                                  f"{int(lo[bad])}) outside the potential's sites "
                                  f"0..{n_sites - 1} between steps {step0} and {step1}; use a "
                                  "longer potential (more sites)")
    return None


def _host_output(out: ChunkOutput) -> ChunkOutput:
    """What the host loop reads of a chunk's output, as NumPy arrays (leading batch axis); the
    window check, done by `advance`, is dropped, so that every lane's output has the same
    fields whichever kernel ran it."""
    return dataclasses.replace(jax.tree.map(np.asarray, out), window_ok=None)


def _merge_outputs(outputs: list[ChunkOutput]) -> ChunkOutput:
    """The lanes' host outputs of one chunk as one, members in order; the run sums, the largest
    part, stay a list of the lanes' arrays (`EnsembleEventDetector.push_summary` reads them in
    place)."""
    sums = None if outputs[0].run_sums is None else [out.run_sums for out in outputs]
    outputs = [dataclasses.replace(out, run_sums=None) for out in outputs]
    merged = outputs[0] if len(outputs) == 1 else jax.tree.map(
        lambda *parts: np.concatenate(parts), *outputs)
    return dataclasses.replace(merged, run_sums=sums)


def _steps_to_integration_steps(events: Events, m: int) -> Events:
    if m == 1:
        return events
    return dataclasses.replace(events, step_start=events.step_start * m,
                               duration=events.duration * m)
