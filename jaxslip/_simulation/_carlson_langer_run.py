"""The Carlson-Langer chain as the chunk loop drives it: `CarlsonLangerRun`.

Members (parameter sets x realizations) are padded to a bucket per device and split into lanes as
for the random potential (`_layout.py`). Every chunk is `rows` rows of the event lattice of every
member, integrated by the stick-slip stepping (`_integration/_stick_slip/`), whose phases
(burn-in, collection, done) are per member; rows of a member not collecting are empty. Chunks go
on until every member is done, so their number is not known in advance.

**The lattice and `step_start`.** A row is one step `dt` of the event dynamics, or one quiet row:
with `nu = 0` the row in which the plate is moved to the next onset between two episodes (it
takes no time), with `nu > 0` the stretch of whole steps skipped while every block is stuck.
`Events.step_start` and `duration` count rows, `step_start` from the member's first collected row.
To put events on a time axis, `Run.diagnostics["event_plate"]` is the plate position `P` at the
start of each event's first row (its time is `P / nu` when `nu > 0`): the host keeps, per member,
the rows at which the plate moved other than by `nu dt` per row.

**The reading of events.** By default the events are the lattice reading's (connected clusters of
slipping cells, `EnsembleEventDetector` on the chunks' slip summary). With
`EventOptions(reading="carlson-langer")` every chunk also records the onsets and stops of its
collecting members (a buffer of `transitions` entries per member; a chunk that overflows it is
run again, on its lane, with a buffer large enough, which that lane keeps), and the
events are the Carlson-Langer reading of them (`CarlsonLangerDetector`), on the same rows; the
lattice reading of the same trajectory is kept beside them in `Run.diagnostics["lattice_*"]`
(`_carlson_langer_readings.py`).
"""

from __future__ import annotations

import itertools
from typing import Any

import jax
import numpy as np

from .._events import Events, SlotSums, split_by_member
from .._integration import (
    ACTIVE_MIN_BLOCKS,
    COUNT_NAMES,
    DONE,
    FIRST_CAPACITY,
    StickSlipCarry,
    StickSlipState,
    Targets,
    advance_active_growing,
    advance_stick_slip,
)
from .._model import CarlsonLangerField, chain_energy
from ._carlson_langer_plan import CarlsonLangerPlan
from ._carlson_langer_readings import (
    TRANSITION_FIELDS,
    TwoReadings,
    lattice_diagnostics,
    merge_transitions,
    transition_capacity,
)
from ._layout import CHUNK_BYTES, padded_members
from ._model_run import AbstractModelRun
from ._run import Run

_ROWS_MIN, _ROWS_MAX = 64, 4096


class _Unbounded:
    """Chunk numbers `start, start + 1, ...` (re-iterable: every lane iterates it)."""

    def __init__(self, start: int):
        self.start = start

    def __iter__(self):
        return itertools.count(self.start)


def chunk_rows(plan: CarlsonLangerPlan, per_device: int) -> int:
    """Rows per chunk: the integrator's `chunk_samples`, or sized to keep a chunk's run sums
    near `CHUNK_BYTES` (between 64 and 4096 rows)."""
    if plan.integrator.chunk_samples is not None:
        return plan.integrator.chunk_samples
    rows = CHUNK_BYTES // (per_device * plan.chain.n_blocks * 8)
    return int(np.clip(rows, _ROWS_MIN, _ROWS_MAX))


def _host(tree):
    return jax.tree.map(np.asarray, tree)


class CarlsonLangerRun(AbstractModelRun):
    """One resolved run of the Carlson-Langer chain (see the module docstring)."""

    def __init__(self, plan: CarlsonLangerPlan, save_positions: bool):
        if save_positions:
            raise ValueError(
                "save_positions is not available for the Carlson-Langer chain; its "
                "rows are not equally spaced in time (use the events and "
                "Run.diagnostics)"
            )
        self.plan = plan
        self.n_members, self.n_blocks = plan.batch, plan.chain.n_blocks
        self.periodic = plan.chain.boundary.periodic
        self.connectivity = plan.event_options.connectivity
        self.n_devices = min(jax.local_device_count(), plan.batch)
        self.n_padded = padded_members(plan.batch, self.n_devices)
        width = self.n_padded // self.n_devices
        self.devices = jax.local_devices()[: self.n_devices] if self.n_devices > 1 else [None]
        self.lane_members = [slice(i * width, (i + 1) * width) for i in range(self.n_devices)]
        self.rows = chunk_rows(plan, width)
        self.reading = plan.event_options.reading
        # The transitions' buffer per member, per lane: `lane_capacity` as the lanes integrate
        # ahead, `capacity` as of the chunks observed (what a checkpoint resumes with), so that
        # a lane's sequence of buffers, hence of compiled chunks, is its own and repeatable.
        self.capacity = [
            transition_capacity(self.rows, self.n_blocks) if self.reading == "carlson-langer" else 0
        ] * self.n_devices
        self.lane_capacity = list(self.capacity)
        # The active set's capacity per lane (0: the dense stepping), likewise: a lane whose
        # chunk overflowed its set keeps the larger capacity it was run again with.
        active = (
            plan.frozen_plate and self.reading == "lattice" and self.n_blocks >= ACTIVE_MIN_BLOCKS
        )
        self.active_capacity = [FIRST_CAPACITY if active else 0] * self.n_devices
        self.lane_active = list(self.active_capacity)
        self.lattice = None  # the lattice reading beside the Carlson-Langer one, at the end
        self.field = CarlsonLangerField(periodic=self.periodic, law=plan.params.law)
        members = np.minimum(np.arange(self.n_padded), plan.batch - 1)
        p_index, r_index = members // plan.realizations, members % plan.realizations
        params = plan.params.broadcast(plan.n_param_sets)
        self.params = jax.tree.map(lambda a: np.asarray(a)[p_index], params)
        targets = Targets.of(
            plan.burn_travel, plan.burn_rows, plan.collect_travel, plan.collect_rows, self.n_padded
        )
        self.lane_inputs = [
            jax.device_put(
                (
                    jax.tree.map(lambda a, m=m: a[m], self.params),
                    jax.tree.map(lambda a, m=m: a[m], targets),
                ),
                device,
            )
            for m, device in zip(self.lane_members, self.devices)
        ]
        self.carry = _host(
            jax.vmap(StickSlipCarry.start)(StickSlipState.at_rest(plan.initial_offsets[r_index]))
        )
        travel = plan.burn_travel + plan.collect_travel
        self.progress_total = travel if travel > 0 else plan.burn_rows + plan.collect_rows
        self.progress_unit = "plate" if travel > 0 else "row"
        self._progress = 0.0
        self.chunks_done = 0
        self.collect_row = np.full(plan.batch, -1, np.int64)
        self.phase = np.zeros(plan.batch, np.int64)
        self.iterations = 0
        # per member: rows (global) where the plate moved other than by nu dt, and its value
        self.plate_rows: list[list[np.ndarray]] = [[] for _ in range(plan.batch)]
        self.plate_values: list[list[np.ndarray]] = [[] for _ in range(plan.batch)]
        self.last_plate = np.zeros(plan.batch)

    def chunks(self, start):
        return _Unbounded(start)

    def lane_carries(self):
        return [
            jax.device_put(jax.tree.map(lambda a, m=m: a[m], self.carry), device)
            for m, device in zip(self.lane_members, self.devices)
        ]

    def _advance(self, lane, carry, capacity):
        params, targets = self.lane_inputs[lane]
        # dt as an array: a Python float would be static under eqx.filter_jit (one
        # compilation per step size)
        dt = np.asarray(self.plan.dt, np.float64)
        if self.lane_active[lane] and not capacity:
            out, self.lane_active[lane] = advance_active_growing(
                self.field, dt, carry, params, targets, self.rows, self.lane_active[lane]
            )
            if self.lane_active[lane] >= self.n_blocks:
                self.lane_active[lane] = 0  # the dense stepping from now on
            return out
        return advance_stick_slip(
            self.field,
            self.plan.frozen_plate,
            dt,
            carry,
            params,
            targets,
            self.rows,
            transitions=capacity,
        )

    def integrate(self, lane, chunk, carry):
        capacity = self.lane_capacity[lane]
        out = self._advance(lane, carry, capacity)
        host: dict[str, Any] = {"capacity": capacity}
        if capacity:
            assert out.transitions is not None  # (kept: a capacity for them)
            needed = int(np.max(out.transitions.count))
            while needed > capacity:  # overflowed: the same chunk again with room for all
                capacity = transition_capacity(self.rows, self.n_blocks, needed)
                out = self._advance(lane, carry, capacity)
                assert out.transitions is not None
                needed = int(np.max(out.transitions.count))
            self.lane_capacity[lane] = host["capacity"] = capacity
            host["transitions"] = {
                name: np.asarray(getattr(out.transitions, name)) for name in TRANSITION_FIELDS
            }
        host["active_capacity"] = self.lane_active[lane]
        host.update(
            {
                "carry": _host(out.carry),
                "slip_words": np.asarray(out.slip_words),
                "run_sums": (
                    np.asarray(out.run_sums)
                    if out.sum_blocks is None
                    else SlotSums(
                        np.asarray(out.sum_blocks), np.asarray(out.run_sums), self.n_blocks
                    )
                ),
                "plate": np.asarray(out.plate),
                "iterations": int(out.iterations),
                "stalled": np.asarray(out.stalled),
            }
        )
        return host, out.carry

    def merge(self, outputs):
        merged = {
            "run_sums": [out["run_sums"] for out in outputs],
            "iterations": max(out["iterations"] for out in outputs),
            "capacity": [out["capacity"] for out in outputs],
            "active_capacity": [out["active_capacity"] for out in outputs],
        }
        for name in ("carry", "slip_words", "plate", "stalled"):
            merged[name] = jax.tree.map(
                lambda *parts: np.concatenate(parts), *[out[name] for out in outputs]
            )
        if self.reading == "carlson-langer":
            merged["transitions"] = merge_transitions([out["transitions"] for out in outputs])
        return merged

    def make_detector(self):
        if self.reading == "carlson-langer":
            return TwoReadings(self.n_members, self.n_blocks, self.periodic)
        return super().make_detector()

    def finish(self, detector):
        if self.reading == "carlson-langer":
            events = detector.finish()
            self.lattice = detector.lattice_events()
            return events
        return detector.finish()

    def failure(self, out, chunk):
        n, state = self.n_members, out["carry"].state
        finite = np.isfinite(state.u[:n]).all(axis=1) & np.isfinite(state.v[:n]).all(axis=1)
        rows = f"rows {chunk * self.rows} to {(chunk + 1) * self.rows}"
        if not finite.all():
            bad = int(np.flatnonzero(~finite)[0])
            return "unstable", (
                f"the integration became numerically unstable (non-finite "
                f"state) for member {bad} in {rows} at dt={self.plan.dt:.4g}; "
                f"use a smaller dt (RK4's limit here is "
                f"{self.plan.stable_dt:.3g})"
            )
        stalled = out["stalled"][:n].astype(bool)
        if stalled.any():
            bad = int(np.flatnonzero(stalled)[0])
            return "stalled", (
                f"member {bad} needed more than 64 trials per row in {rows} (an "
                "accumulation of transitions); use a smaller dt"
            )
        return None

    def push(self, detector, out, chunk):
        if self.reading == "carlson-langer":
            return detector.push(out, self.n_members, chunk * self.rows)
        return detector.push_summary(
            out["slip_words"][: self.n_members], out["run_sums"], chunk * self.rows
        )

    def observe(self, out, chunk):
        n, carry = self.n_members, out["carry"]
        phase = np.asarray(carry.phase[:n], np.int64)
        started = (self.phase == 0) & (phase >= 1)
        # the chunk-local row at which collection started (the row after its quiet row)
        self.collect_row[started] = chunk * self.rows + carry.collect_row[:n][started]
        self.phase = phase
        base = chunk * self.rows
        plates = out["plate"][:n]
        per_row = 0.0 if self.plan.frozen_plate else np.asarray(self.params.nu[:n]) * self.plan.dt
        previous = np.concatenate([self.last_plate[:, None], plates[:, :-1]], axis=1)
        expected = previous + np.reshape(per_row, (-1, 1))
        moved = np.abs(plates - expected) > 1e-9 * np.maximum(1.0, np.abs(plates))
        for b in range(n):
            rows = np.flatnonzero(moved[b])
            self.plate_rows[b].append(base + rows)
            self.plate_values[b].append(plates[b, rows])
        self.last_plate = plates[:, -1].copy()
        self.carry = carry
        self.capacity = out["capacity"]
        self.active_capacity = out["active_capacity"]
        self.chunks_done = chunk + 1
        self.iterations += out["iterations"]
        progress = self._travel()
        done, self._progress = progress - self._progress, progress
        return done

    def _travel(self) -> float:
        carry, n = self.carry, self.n_members
        plan = self.plan
        if self.progress_unit == "plate":
            travel = np.where(
                carry.phase[:n] == 0,
                carry.state.plate[:n],
                plan.burn_travel + carry.state.plate[:n] - carry.collect_plate[:n],
            )
        else:
            travel = np.where(
                carry.phase[:n] == 0, carry.phase_rows[:n], plan.burn_rows + carry.phase_rows[:n]
            )
        travel = np.where(carry.phase[:n] == DONE, self.progress_total, travel)
        return float(np.clip(np.min(travel), 0.0, self.progress_total))

    @property
    def finished(self) -> bool:
        return bool(np.all(self.phase == DONE))

    def state(self, carries):
        return {
            name: getattr(self, name)
            for name in (
                "carry",
                "chunks_done",
                "collect_row",
                "phase",
                "iterations",
                "plate_rows",
                "plate_values",
                "last_plate",
                "_progress",
                "capacity",
                "active_capacity",
            )
        }

    def restore(self, state):
        for name, value in state.items():
            setattr(self, name, value)
        self.lane_capacity = list(self.capacity)
        self.lane_active = list(self.active_capacity)

    def fingerprint(self):
        plan = self.plan
        return [
            repr(plan.params.as_dict()),
            repr(plan.chain),
            repr(plan.integrator),
            repr(plan.event_options),
            repr(
                (
                    plan.dt,
                    plan.burn_travel,
                    plan.burn_rows,
                    plan.collect_travel,
                    plan.collect_rows,
                    plan.seed,
                    plan.n_param_sets,
                )
            ),
            repr((self.n_devices, self.n_padded, self.rows)),
            plan.initial_offsets,
        ]

    def _event_plate(self, events: Events, member: np.ndarray) -> np.ndarray:
        """The plate at the start of each event's first row (see the module docstring)."""
        out = np.zeros(len(events))
        for b, chosen in enumerate(split_by_member(events, member, self.n_members)):
            index = np.flatnonzero(member == b)
            rows = np.concatenate([[-1]] + self.plate_rows[b])
            values = np.concatenate([[0.0]] + self.plate_values[b])
            start = chosen.step_start - 1  # the plate at the end of the row before
            k = np.searchsorted(rows, start, side="right") - 1
            nu = 0.0 if self.plan.frozen_plate else float(np.asarray(self.params.nu[b]))
            out[index] = values[k] + nu * self.plan.dt * (start - rows[k])
        return out

    def _collected(self, events: Events, member: np.ndarray) -> Events:
        """Events with `step_start` counted from the member's first collected row."""
        return Events(
            **{
                **{
                    f: getattr(events, f)
                    for f in (
                        "moment",
                        "duration",
                        "first_block",
                        "last_block",
                        "n_blocks",
                        "n_points",
                    )
                },
                "step_start": events.step_start - self.collect_row[member],
            }
        )

    def make_run(self, events, member, status, message, wall_time):
        plan, n, carry = self.plan, self.n_members, self.carry
        plate = self._event_plate(events, member)
        events = self._collected(events, member)
        lattice = {}
        if self.lattice is not None:
            found, of = self.lattice
            lattice = lattice_diagnostics(
                self._collected(found, of), of, self._event_plate(found, of)
            )
        state = carry.state
        l = np.asarray(self.params.l[:n])
        counts = {name: np.asarray(carry.counts[:n, i]) for i, name in enumerate(COUNT_NAMES)}
        diagnostics = {
            "plate_work": np.asarray(carry.work[:n]),
            "dissipation": np.asarray(carry.dissipation[:n]),
            "energy_start": chain_energy(
                carry.collect_u[:n],
                np.zeros((n, self.n_blocks)),
                carry.collect_plate[:n],
                l,
                self.periodic,
            ),
            "energy_end": chain_energy(state.u[:n], state.v[:n], state.plate[:n], l, self.periodic),
            "plate_travel": np.asarray(state.plate[:n] - carry.collect_plate[:n]),
            "block_travel": np.asarray(state.u[:n] - carry.collect_u[:n]),
            "final_mode": np.asarray(state.mode[:n]),
            "event_plate": plate,
            "iterations": np.asarray(self.iterations),
            "chunk_rows": np.asarray(self.rows),
            "active_capacity": np.asarray(self.active_capacity),
            **counts,
            **lattice,
        }
        return Run(
            events=events,
            member=member,
            plan=plan,
            final_positions=np.asarray(state.u[:n]),
            final_velocities=np.asarray(state.v[:n]),
            positions=None,
            status=status,
            message=message,
            n_solver_steps=counts["trials"],
            wall_time=wall_time,
            diagnostics=diagnostics,
        )
