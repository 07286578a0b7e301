"""The random-potential chain (the paper's model) as the chunk loop drives it: `RandomPotentialRun`.

Its plan's `ChunkLayout` (`_layout.py`) fixes the members, the lanes and the chunks: a fixed list,
burn-in first, each chunk compiled at `chunk_samples` and running `count` of them. A lane builds
each chunk's `Frame` (`frame_at`) and calls `advance`; collected chunks come back as their slip
summary (or with every displacement and position when positions are saved). A chunk fails when a
member becomes numerically unstable, its solver fails or a block leaves the potential.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from .._events import Events
from .._integration import Carry, ChunkOutput, advance, classify_blow_up, solver_name
from .._model import flung_below
from ._layout import chunk_layout, frame_at, frame_constants, site_range
from ._model_run import AbstractModelRun
from ._plan import Plan
from ._run import Run


class RandomPotentialRun(AbstractModelRun):
    """One resolved run of the random-potential chain (see the module docstring)."""

    def __init__(self, plan: Plan, save_positions: bool):
        if save_positions and plan.batch != 1:
            raise ValueError(
                f"save_positions keeps every step of one chain, but this run has {plan.batch} "
                "members; run a single realization and parameter set to save positions"
            )
        self.plan = plan
        self.layout = layout = chunk_layout(plan)
        self.n_members, self.n_blocks = plan.batch, plan.chain.n_blocks
        self.periodic = plan.chain.boundary.periodic
        self.connectivity = plan.event_options.connectivity
        self.devices = layout.devices
        self.save_positions = save_positions
        self.m = plan.integrator.sample_every
        self.progress_total = (layout.burn_samples + layout.total_samples) * self.m
        self.progress_unit = "step"
        self.n_sites = plan.depths.shape[1]
        self.blocks = np.arange(1, plan.chain.n_blocks + 1)
        self.carry = layout.initial_carry()
        self.u_last = np.asarray(layout.offsets, float)
        self.u_end = np.asarray(layout.offsets, float)
        self.w_end = -layout.v[:, None] * np.ones_like(self.u_end)
        self.n_solver_steps = np.zeros(layout.n_padded, np.int64)
        self.positions = [] if save_positions else None
        self.steps_done = 0
        self._frame_constants = {}  # (lane, without threshold?) -> `frame_constants` on its device

    def chunks(self, start: int):
        return self.layout.chunks[start:]

    def lane_carries(self) -> list:
        return [
            jax.tree.map(
                lambda a, members=members, device=device: jax.device_put(
                    np.asarray(a)[members], device
                ),
                self.carry,
            )
            for members, device in zip(self.layout.lane_members, self.devices)
        ]

    def integrate(self, lane, chunk, carry):
        layout, plan = self.layout, self.plan
        collect, first, count = chunk
        # Collected chunks come back as their slip summary (`_integration.slip_summary`), or with
        # every displacement and position when positions are saved.
        record = (True if self.save_positions else "runs") if collect else False
        lane_params, lane_depths, lane_threshold = layout.lane_inputs[lane]
        threshold = lane_threshold if record == "runs" else None
        key = (lane, threshold is None)
        if key not in self._frame_constants:  # put on the lane's device once per run
            self._frame_constants[key] = frame_constants(
                lane_params, lane_depths, layout.dtype, threshold, self.devices[lane]
            )
        frame = frame_at(
            plan,
            lane_params,
            lane_depths,
            first * self.m,
            layout.dtype,
            threshold,
            self.devices[lane],
            self._frame_constants[key],
        )
        # Every chunk is compiled at `chunk_samples` and runs `count` of them (a runtime value),
        # so that no run length compiles a chunk of its own.
        out = advance(
            layout.field, layout.stepping, carry, frame, layout.chunk_samples, record, 1, count
        )
        return _host_output(out, count), out.carry

    def merge(self, outputs):
        return _merge_outputs(outputs)

    def _describe(self, member: int) -> str:
        return f"member {member}" if self.plan.batch > 1 else "the run"

    def failure(self, out, chunk):
        _collect, first, count = chunk
        self.u_end = np.asarray(out.carry.u, float)
        self.w_end = np.asarray(out.carry.w, float)
        self.n_solver_steps += np.asarray(out.n_steps, np.int64)
        return _chunk_failure(
            self.plan,
            self.layout.params,
            out,
            self.n_sites,
            first * self.m,
            (first + count) * self.m,
            self._describe,
        )

    def push(self, detector, out, chunk):
        collect, first, _count = chunk
        if not collect:
            return None
        burn = self.layout.burn_samples
        if out.dx_samples is None:
            return detector.push_summary(
                out.slip_words[: self.plan.batch], out.run_sums, first - burn
            )
        # finiteness was checked above on the extremes, which every sample enters
        return detector.push(
            out.dx_samples[: self.plan.batch],
            self.layout.threshold[: self.plan.batch],
            first - burn,
            check_finite=False,
        )

    def observe(self, out, chunk):
        collect, first, count = chunk
        step0, step1 = first * self.m, (first + count) * self.m
        plan, v = self.plan, self.layout.v
        if collect and self.positions is not None:
            if not self.positions:
                self.positions.append(self.u_last[0] + self.blocks + v[0] * step0 * plan.dt)
            t = (step0 + self.m * np.arange(1, count + 1)) * plan.dt
            self.positions.append(
                np.asarray(out.u_samples[0], float) + self.blocks[None, :] + v[0] * t[:, None]
            )
        self.u_last = self.u_end  # the last sample of a collected chunk is its final state
        self.carry = out.carry
        self.steps_done = step1
        return step1 - step0

    def state(self, carries):
        return {
            "carry_u": self.carry.u,
            "carry_w": self.carry.w,
            "u_last": self.u_last,
            "u_end": self.u_end,
            "w_end": self.w_end,
            "n_solver_steps": self.n_solver_steps,
            "positions": self.positions,
            "steps_done": self.steps_done,
        }

    def restore(self, state):
        self.u_last, self.u_end, self.w_end = state["u_last"], state["u_end"], state["w_end"]
        self.carry = Carry(jnp.asarray(state["carry_u"]), jnp.asarray(state["carry_w"]))
        self.n_solver_steps, self.positions = state["n_solver_steps"], state["positions"]
        self.steps_done = state["steps_done"]

    def fingerprint(self):
        plan, layout = self.plan, self.layout
        return [
            repr(plan.params.as_dict()),
            repr(plan.chain),
            repr(plan.integrator),
            repr(plan.event_options),
            repr(
                (
                    plan.dt,
                    plan.steps,
                    plan.burn_steps,
                    plan.wells_per_side,
                    plan.seed,
                    plan.n_param_sets,
                )
            ),
            repr(
                sorted(
                    {
                        "devices": layout.n_devices,
                        "padded": layout.n_padded,
                        "chunk_samples": layout.chunk_samples,
                    }.items()
                )
            ),
            plan.depths,
            plan.initial_offsets,
        ]

    def make_run(self, events, member, status, message, wall_time):
        plan, layout = self.plan, self.layout
        events = _steps_to_integration_steps(events, self.m)
        t_end = (layout.burn_samples + layout.total_samples) * self.m * plan.dt
        v = layout.v
        final_x = self.u_end[: plan.batch] + self.blocks[None, :] + v[: plan.batch, None] * t_end
        final_w = self.w_end[: plan.batch]
        positions = self.positions
        return Run(
            events=events,
            member=member,
            plan=plan,
            final_positions=final_x,
            final_velocities=final_w + v[: plan.batch, None],
            positions=np.concatenate([np.atleast_2d(p) for p in positions]) if positions else None,
            status=status,
            message=message,
            n_solver_steps=self.n_solver_steps[: plan.batch],
            wall_time=wall_time,
        )


def _chunk_failure(
    plan: Plan, params, out: ChunkOutput, n_sites: int, step0: int, step1: int, describe
) -> tuple[str, str] | None:
    """`(status, message)` if the chunk from step `step0` to `step1` went wrong for a member:
    numerically unstable, a solver failure, or a block outside the potential; else None."""
    integ = plan.integrator
    u_end, w_end = np.asarray(out.carry.u, float), np.asarray(out.carry.w, float)
    u_min, u_max = np.asarray(out.u_min, float), np.asarray(out.u_max, float)
    # A NaN or inf anywhere in the chunk reaches the sampled extremes (min and max propagate
    # NaN), so the samples themselves need no second pass.
    finite = np.asarray(  # (an array: the states are (members, blocks))
        np.isfinite(u_end).all(axis=1)
        & np.isfinite(w_end).all(axis=1)
        & np.isfinite(u_min).all(axis=1)
        & np.isfinite(u_max).all(axis=1)
    )
    lo, hi = site_range(plan, params, u_min, u_max, step0, step1 - step0)
    outside = flung_below(lo, plan.wells_per_side) | (hi > n_sites - 1)
    blown = [
        classify_blow_up(bool(f), bool(o), plan.dt, plan.stable_dt)
        for f, o in zip(finite[: plan.batch], outside[: plan.batch])
    ]
    if any(blown):
        bad = blown.index(True)
        advice = (
            f"the predicted stable step is {plan.stable_dt:.3g}; use dt <= "
            f"{0.5 * min(plan.stable_dt, plan.dt):.3g}"
            if math.isfinite(plan.stable_dt)
            else f"use a smaller dt than {plan.dt:.3g} or tighter tolerances"
        )
        how = "non-finite state" if not finite[bad] else "blocks flung out of the potential"
        return "unstable", (
            f"the integration became numerically unstable ({how}) for "
            f"{describe(bad)} between steps {step0} and {step1} (counted from "
            f"t = 0) with solver {solver_name(integ.solver)} at "
            f"dt={plan.dt:.4g}; {advice}"
        )
    ok = np.asarray(out.solver_ok).astype(bool)
    if not ok[: plan.batch].all():
        bad = int(np.flatnonzero(~ok)[0])
        return "solver_failed", (
            f"the solver {solver_name(integ.solver)} reported failure for "
            f"{describe(bad)} between steps {step0} and {step1} (for "
            f"adaptive controllers: max_steps={integ.max_steps} per chunk "
            "may be too few)"
        )
    if outside[: plan.batch].any():
        bad = int(np.flatnonzero(outside)[0])
        return "left_potential", (
            f"a block of {describe(bad)} reached site {int(hi[bad])} (or "
            f"{int(lo[bad])}) outside the potential's sites "
            f"0..{n_sites - 1} between steps {step0} and {step1}; use a "
            "longer potential (more sites)"
        )
    return None


def _host_output(out: ChunkOutput, count: int) -> ChunkOutput:
    """What the host loop reads of a chunk's output, as NumPy arrays (leading batch axis), cut
    to the `count` samples run; the window check, done by `advance`, is dropped, so that every
    lane's output has the same fields whichever kernel ran it."""
    host = dataclasses.replace(jax.tree.map(np.asarray, out), window_ok=None)
    return dataclasses.replace(
        host,
        **{
            name: getattr(host, name)[:, :count]
            for name in ("u_samples", "dx_samples", "slip_words", "run_sums")
            if getattr(host, name) is not None
        },
    )


def _merge_outputs(outputs: list[ChunkOutput]) -> ChunkOutput:
    """The lanes' host outputs of one chunk as one, members in order; the run sums, the largest
    part, stay a list of the lanes' arrays (`EnsembleEventDetector.push_summary` reads them in
    place)."""
    sums = None if outputs[0].run_sums is None else [out.run_sums for out in outputs]
    outputs = [dataclasses.replace(out, run_sums=None) for out in outputs]
    merged = (
        outputs[0]
        if len(outputs) == 1
        else jax.tree.map(lambda *parts: np.concatenate(parts), *outputs)
    )
    return dataclasses.replace(merged, run_sums=sums)


def _steps_to_integration_steps(events: Events, m: int) -> Events:
    if m == 1:
        return events
    return dataclasses.replace(
        events, step_start=events.step_start * m, duration=events.duration * m
    )
