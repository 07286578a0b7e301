"""`execute_plan`: the chunk loop of a run.

The plan's `ChunkLayout` (`_layout.py`) fixes the members, the lanes and the chunks; one lane per
device (`_integration/_lanes.py`) integrates its slice of the members chunk after chunk with the
compiled `advance`, ahead of this host loop, which takes the chunks of all lanes in order, checks
them (`_chunk_failure`), detects their events (`_events/`) and saves a checkpoint now and then
(`_checkpoint.py`): event detection overlaps integration and memory does not grow with the number
of steps.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

from .._events import EnsembleEventDetector, Events, by_member
from .._integration import Carry, ChunkOutput, Lanes, advance, classify_blow_up, solver_name
from .._model import flung_below
from ._checkpoint import Checkpoint, LoopState
from ._layout import chunk_layout, frame_at, site_range
from ._plan import Plan
from ._progress import Progress
from ._run import Run, SimulationError


def execute_plan(plan: Plan, *, save_positions: bool = False, progress: bool = False,
                 throw: bool = True, checkpoint: str | os.PathLike | None = None,
                 checkpoint_every: float = 600.0) -> Run:
    """Run a resolved `Plan` (see `simulate`; `checkpoint`: `_checkpoint.py`)."""
    start_time = time.perf_counter()
    if save_positions and plan.batch != 1:
        raise ValueError(
            f"save_positions keeps every step of one chain, but this run has {plan.batch} "
            "members; run a single realization and parameter set to save positions"
        )
    layout = chunk_layout(plan)
    params, offsets, v, threshold = layout.params, layout.offsets, layout.v, layout.threshold
    burn_samples, total_samples, chunks = layout.burn_samples, layout.total_samples, layout.chunks
    n_sites = plan.depths.shape[1]
    carry = layout.initial_carry()
    m = plan.integrator.sample_every
    opts = plan.event_options
    detector = EnsembleEventDetector(plan.batch, plan.chain.n_blocks,
                                     connectivity=opts.connectivity,
                                     periodic=plan.chain.boundary.periodic)
    found: list[tuple[Events, np.ndarray]] = []  # (events, member) per chunk
    n_found = 0
    blocks = np.arange(1, plan.chain.n_blocks + 1)
    positions = [] if save_positions else None
    u_last = np.asarray(offsets, float)
    n_solver_steps = np.zeros(layout.n_padded, np.int64)
    status, message = "ok", ""
    bar = Progress(total=(burn_samples + total_samples) * m, enabled=progress)

    # One lane per device (`_integration/_lanes.py`): a contiguous slice of members, integrated
    # on its own thread and device; XLA releases the GIL, so the host loop below detects the
    # events of earlier chunks meanwhile (the CPU client executes synchronously, so a plain
    # asynchronous dispatch would not overlap them).
    devices = layout.devices

    def integrate(lane, chunk, carry):
        collect, first, count = chunk
        # Collected chunks come back as their slip summary (`_integration.slip_summary`), or with
        # every displacement and position when positions are saved.
        record = (True if save_positions else "runs") if collect else False
        lane_params, lane_depths, lane_threshold = layout.lane_inputs[lane]
        frame = frame_at(plan, lane_params, lane_depths, first * m, layout.dtype,
                         lane_threshold if record == "runs" else None, devices[lane])
        # Every chunk is compiled at `chunk_samples` and runs `count` of them (a runtime value),
        # so that no run length compiles a chunk of its own.
        out = advance(layout.field, layout.stepping, carry, frame, layout.chunk_samples, record,
                      1, count)
        return _host_output(out, count), out.carry

    def describe(member: int) -> str:
        return f"member {member}" if plan.batch > 1 else "the run"

    u_end = np.asarray(offsets, float)
    w_end = -v[:, None] * np.ones_like(u_end)
    saver, start = None, 0
    if checkpoint is not None:  # resume from the loop state saved by an earlier, killed call
        saver = Checkpoint(checkpoint, plan, {"devices": layout.n_devices,
                                              "padded": layout.n_padded,
                                              "chunk_samples": layout.chunk_samples},
                           checkpoint_every)
        state = saver.load()
        if state is not None:
            start, u_last, u_end, w_end = state.next_chunk, state.u_last, state.u_end, state.w_end
            carry = Carry(jnp.asarray(state.carry_u), jnp.asarray(state.carry_w))
            n_solver_steps, detector, found = state.n_solver_steps, state.detector, state.found
            n_found = sum(len(e) for e, _ in found)
            positions = state.positions
            bar.update(state.steps_done)
    carries = [jax.tree.map(lambda a, members=members, device=device:
                            jax.device_put(np.asarray(a)[members], device), carry)
               for members, device in zip(layout.lane_members, devices)]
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
    lo, hi = site_range(plan, params, u_min, u_max, step0, step1 - step0)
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


def _host_output(out: ChunkOutput, count: int) -> ChunkOutput:
    """What the host loop reads of a chunk's output, as NumPy arrays (leading batch axis), cut
    to the `count` samples run; the window check, done by `advance`, is dropped, so that every
    lane's output has the same fields whichever kernel ran it."""
    host = dataclasses.replace(jax.tree.map(np.asarray, out), window_ok=None)
    return dataclasses.replace(host, **{
        name: getattr(host, name)[:, :count]
        for name in ("u_samples", "dx_samples", "slip_words", "run_sums")
        if getattr(host, name) is not None})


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
