r"""Ensembles restarted from steady-state snapshots: the runs every gradient estimator compares.

A derivative of an event statistic compares runs at nearby parameters, and the comparison is only
sharp if the runs share everything else (common random numbers). An `Ensemble` holds R potential
realizations, drawn once, and one burnt-in state of each at the base parameters (a `Snapshot`).
`Ensemble.run(params)` restarts *every* parameter set of a batched `Params` from that same snapshot,
discards `relax` steps in which each set settles into its own steady state, and collects the events
of the `steps` that follow. Burn-in is paid once per realization, not once per parameter set.

The snapshot is stored in co-moving coordinates (`u = x - i - v t`, `w = x' - v`, see
`_model/_random_potential/_vector_field.py`), which are valid for any (s1, s2, k, gamma, d) at the
same pulling speed v, so all parameter sets of one run must share the ensemble's v.

Members are ordered like `jaxslip.simulate`'s: member = param_index * realizations + realization.
"""

from __future__ import annotations

import dataclasses
import math
import time
from concurrent.futures import ThreadPoolExecutor

import jax
import jax.numpy as jnp
import numpy as np

from .._events import EnsembleEventDetector, EventOptions, Events, by_member, split_by_member
from .._integration import (
    Carry,
    Integrator,
    Stepping,
    advance,
    predict_stable_dt,
    uses_constant_step,
)
from .._model import Chain, ChainField, Params, Potential, flung_below, wells_per_side
from .._simulation import (
    Plan,
    Progress,
    SimulationError,
    frame_at,
    make_plan,
    padded_depths,
    padded_members,
    site_range,
)
from ._ensemble_run import EnsembleRun, Snapshot

_CHUNK_BYTES = 32 * 2**20
_MAX_MEMBERS = 256  # members integrated together; more are run in groups of this size


def _chunk_lengths(total: int, chunk: int) -> list[int]:
    return [min(chunk, total - s) for s in range(0, total, chunk)]


@dataclasses.dataclass(frozen=True, eq=False)
class Ensemble:
    """R potential realizations with one burnt-in state each: the common random numbers of every
    gradient estimate.

    Build one with `Ensemble.prepare`. Immutable: `with_snapshot` / `rebased` return new ensembles.

    **Fields:**

    - `plan`: the resolved base run (parameters, chain, integrator, event options, dt, potential
      depths of each realization, wells per side).
    - `snapshot`: the state every run starts from.
    - `relax_steps`, `steps`: default lengths of the discarded and the collected part of a run.
    """

    plan: Plan
    snapshot: Snapshot
    relax_steps: int
    steps: int

    @classmethod
    def prepare(
        cls,
        params: Params | None = None,
        chain: Chain | None = None,
        *,
        realizations: int = 16,
        burn_cycles: float = 20.0,
        relax_cycles: float = 2.0,
        cycles: float = 4.0,
        seed: int = 0,
        potential: Potential | None = None,
        integrator: Integrator | None = None,
        events: EventOptions | None = None,
        horizon_cycles: float = 5000.0,
        progress: bool = False,
    ) -> Ensemble:
        """Draw the potentials and burn every realization in at `params`.

        **Arguments:**

        - `params`: the base parameters (one set; default: the paper's standard set).
        - `chain`: `jaxslip.Chain` (default N = 50, free ends, uniform start).
        - `realizations`: number of independent potentials R.
        - `burn_cycles`: loading cycles (1/v) integrated at `params` before the snapshot.
        - `relax_cycles`, `cycles`: default discarded and collected cycles of each `run`.
        - `seed`: draws the potentials and the initial offsets (as `jaxslip.simulate`).
        - `potential`, `integrator`, `events`: as for `jaxslip.simulate`.
        - `horizon_cycles`: how far beyond burn-in the ensemble may ever be run (sets the length of
          the drawn potentials: one site per cycle).
        - `progress`: show a progress bar during burn-in.

        **Returns:** an `Ensemble` whose snapshot is the state after burn-in.

        **Example:**

        ```python
        import jax.numpy as jnp
        import jaxslip
        ensemble = jaxslip.Ensemble.prepare(chain=jaxslip.Chain(n_blocks=16), realizations=4,
                                            burn_cycles=2, relax_cycles=0.5, cycles=1)
        run = ensemble.run(jaxslip.Params(gamma=jnp.array([2.9, 3.1])))  # same potentials
        ```
        """
        params = Params.standard() if params is None else params
        if params.batch_size not in (None, 1):
            raise ValueError(
                f"the base parameters of an ensemble must be one set, got a batch of "
                f"{params.batch_size}; pass jaxslip.Params(...) with scalar fields"
            )
        for value, name in (
            (burn_cycles, "burn_cycles"),
            (relax_cycles, "relax_cycles"),
            (cycles, "cycles"),
            (horizon_cycles, "horizon_cycles"),
        ):
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name}={value} must be a non-negative number of cycles")
        if cycles <= 0:
            raise ValueError(f"cycles={cycles} must be positive: the collected part of each run")
        plan = make_plan(
            params,
            chain,
            cycles=max(horizon_cycles, cycles),
            burn_cycles=burn_cycles,
            seed=seed,
            realizations=realizations,
            potential=potential,
            integrator=integrator,
            events=events,
        )
        assert isinstance(plan, Plan)  # the plan of a jaxslip.Params
        cycle = 1.0 / (float(np.asarray(params.v)) * plan.dt)
        v = float(np.asarray(params.v))
        start = Snapshot(
            np.asarray(plan.initial_offsets, float), np.full(plan.initial_offsets.shape, -v), 0
        )
        m = plan.integrator.sample_every  # run lengths are whole sampling intervals
        ensemble = cls(
            plan, start, m * round(relax_cycles * cycle / m), max(m, m * round(cycles * cycle / m))
        )
        burn = m * round(plan.burn_steps / m)
        if burn:
            burnt = ensemble.run(params, relax_steps=burn, steps=0, progress=progress)
            ensemble = ensemble.with_snapshot(burnt.snapshot_of(0))
        return ensemble

    @property
    def realizations(self) -> int:
        return self.plan.realizations

    @property
    def params(self) -> Params:
        """The base parameters (those of the burn-in)."""
        return self.plan.params

    @property
    def cycle_steps(self) -> float:
        """Integration steps per loading cycle, 1 / (v dt)."""
        return 1.0 / (float(np.asarray(self.plan.params.v)) * self.plan.dt)

    def with_snapshot(self, snapshot: Snapshot) -> Ensemble:
        """The same ensemble, starting its runs from `snapshot` instead."""
        if snapshot.u.shape != self.snapshot.u.shape:
            raise ValueError(
                f"snapshot of shape {snapshot.u.shape}, expected "
                f"{self.snapshot.u.shape} (realizations, N)"
            )
        return dataclasses.replace(self, snapshot=snapshot)

    def with_lengths(
        self, *, relax_cycles: float | None = None, cycles: float | None = None
    ) -> Ensemble:
        """The same ensemble with other default run lengths (in loading cycles)."""
        m = self.plan.integrator.sample_every
        relax = (
            self.relax_steps
            if relax_cycles is None
            else m * round(relax_cycles * self.cycle_steps / m)
        )
        steps = self.steps if cycles is None else m * round(cycles * self.cycle_steps / m)
        if steps < 1:
            raise ValueError("the collected part of a run must hold at least one step")
        return dataclasses.replace(self, relax_steps=relax, steps=steps)

    def rebased(self, params: Params, cycles: float, *, progress: bool = False) -> Ensemble:
        """Integrate `cycles` further loading cycles at `params` (one set) and start from there:
        a burn-in at new base parameters that reuses the current state as its start."""
        m = self.plan.integrator.sample_every
        steps = m * round(cycles * self.cycle_steps / m)
        run = self.run(params, relax_steps=steps, steps=0, progress=progress)
        plan = dataclasses.replace(self.plan, params=params)
        return dataclasses.replace(self, plan=plan, snapshot=run.snapshot_of(0))

    def run(
        self,
        params: Params | None = None,
        *,
        relax_steps: int | None = None,
        steps: int | None = None,
        window_steps: int | None = None,
        progress: bool = False,
    ) -> EnsembleRun:
        """Restart every parameter set from the snapshot, relax, then collect events.

        **Arguments:**

        - `params`: one set or a batch (default: the base parameters); every set runs with every
          realization, from the same snapshot (common random numbers). Must share the ensemble's v.
        - `relax_steps`, `steps`: discarded and collected steps (default: the ensemble's).
        - `window_steps`: also record the state at the start of every window of this many steps of
          the collected part (`steps` must be a multiple of it); pathwise gradients start there.
        - `progress`: show a progress bar.

        **Returns:** an `EnsembleRun`.
        """
        start_time = time.perf_counter()
        plan = self.plan
        params = plan.params if params is None else params
        relax = self.relax_steps if relax_steps is None else int(relax_steps)
        collect = self.steps if steps is None else int(steps)
        if relax < 0 or collect < 0:
            raise ValueError(f"relax_steps={relax} and steps={collect} must be non-negative")
        m = plan.integrator.sample_every
        if relax % m or collect % m:
            raise ValueError(
                f"relax_steps={relax} and steps={collect} must be multiples of the "
                f"sampling interval sample_every={m}"
            )
        if window_steps is not None and (
            window_steps < m or window_steps % m or collect % window_steps
        ):
            raise ValueError(
                f"window_steps={window_steps} must be a positive multiple of "
                f"sample_every={m} that divides steps={collect}"
            )
        n_sets = params.batch_size or 1
        batch_params = self._check_params(params, n_sets)
        realizations = self.realizations
        n_members = n_sets * realizations
        n_windows = 0 if window_steps is None else collect // window_steps
        final_u = np.empty((n_members, plan.chain.n_blocks))
        final_w = np.empty_like(final_u)
        starts = (
            np.empty((n_members, n_windows, 2, plan.chain.n_blocks))
            if window_steps is not None
            else None
        )
        found: list[Events] = []
        members: list[np.ndarray] = []
        bar = Progress(total=n_members * (relax + collect), enabled=progress)
        for first in range(0, n_members, _MAX_MEMBERS):
            group = np.arange(first, min(first + _MAX_MEMBERS, n_members))
            out = self._run_group(batch_params, group, relax, collect, window_steps, bar)
            final_u[group], final_w[group] = out[0], out[1]
            if starts is not None:
                starts[group] = out[2]
            for index, events in zip(group, out[3]):
                found.append(events)
                members.append(np.full(len(events), index, np.int64))
        bar.close()
        shape = (n_sets, realizations, plan.chain.n_blocks)
        return EnsembleRun(
            params=batch_params,
            events=Events.concatenate(found),
            member=np.concatenate(members) if members else np.zeros(0, np.int64),
            realizations=realizations,
            start_step=self.snapshot.step,
            relax_steps=relax,
            steps=collect,
            final_u=final_u.reshape(shape),
            final_w=final_w.reshape(shape),
            window_starts=None
            if starts is None
            else starts.reshape(n_sets, realizations, n_windows, 2, plan.chain.n_blocks),
            window_steps=window_steps,
            wall_time=time.perf_counter() - start_time,
        )

    # -----------------------------------------------------------------------------------------

    def _check_params(self, params: Params, n_sets: int) -> Params:
        plan = self.plan
        if not isinstance(params, Params):
            raise TypeError(f"params must be a jaxslip.Params, got {type(params).__name__}")
        batch = params.broadcast(n_sets)
        v = np.asarray(batch.v, float)
        v0 = float(np.asarray(plan.params.v))
        if not np.allclose(v, v0, rtol=1e-12, atol=0):
            raise ValueError(
                f"every parameter set must share the ensemble's pulling speed v={v0:g} (the "
                f"snapshot is stored relative to the driver); got v={np.unique(v).tolist()}"
            )
        k_max = float(np.max(np.asarray(batch.k)))
        d_min = float(np.min(np.asarray(batch.d)))
        max_depth = float(np.max(np.abs(plan.depths)))
        if (
            wells_per_side(k_max, d_min, max_depth, plan.integrator.potential_tolerance)
            > plan.wells_per_side
        ):
            raise ValueError(
                f"k={k_max:g}, d={d_min:g} need more wells per side than the ensemble's "
                f"{plan.wells_per_side}; prepare the ensemble at these parameters"
            )
        if plan.integrator.check_stability and uses_constant_step(
            plan.integrator.stepsize_controller
        ):
            omega = batch.highest_frequency(max_depth)
            gamma_min = float(np.min(np.asarray(batch.gamma)))
            limit = predict_stable_dt(plan.integrator.solver, omega, gamma_min)
            if plan.dt > limit:
                raise ValueError(
                    f"dt={plan.dt:.4g} is above the stability limit {limit:.4g} for these "
                    f"parameters (highest frequency {omega:.3g}, gamma={gamma_min:g}); keep the "
                    "parameters physical (bounds) or prepare the ensemble with a smaller dt"
                )
        return batch

    def _run_group(
        self,
        params: Params,
        group: np.ndarray,
        relax: int,
        collect: int,
        window_steps: int | None,
        bar: Progress,
    ):
        """Integrate one group of members; returns (u_end, w_end, window starts, events)."""
        plan = self.plan
        integ = plan.integrator
        dtype = jnp.dtype(integ.dtype)
        n_blocks = plan.chain.n_blocks
        n_devices = min(jax.local_device_count(), group.size)
        # Padded to a bucket of members and of sites, as in `simulate`: the compiled chunk does
        # not depend on the group's size or the run's length.
        n_padded = padded_members(group.size, n_devices)
        padded = group[np.minimum(np.arange(n_padded), group.size - 1)]
        p_index, r_index = padded // plan.realizations, padded % plan.realizations
        member_params = jax.tree.map(lambda a: np.asarray(a)[p_index], params)
        depths = padded_depths(plan.depths, r_index)
        field = ChainField(plan.chain.boundary, plan.wells_per_side)
        stepping = Stepping(
            integ.solver, integ.stepsize_controller, plan.dt, integ.sample_every, integ.max_steps
        )
        v = np.asarray(member_params.v, float)
        m = integ.sample_every
        u0 = self.snapshot.u[r_index]
        carry = Carry(jnp.asarray(u0, dtype), jnp.asarray(self.snapshot.w[r_index], dtype))
        per_chunk = int(np.clip(_CHUNK_BYTES // (n_padded * n_blocks * 8), 64, 20_000))
        if window_steps is not None:
            per_chunk = window_steps // m  # one chunk per window: its start is a chunk's carry
        chunks = [(False, n) for n in _chunk_lengths(relax // m, per_chunk)]
        chunks += [(True, n) for n in _chunk_lengths(collect // m, per_chunk)]
        threshold = plan.event_options.threshold_factor * v * plan.dt * m
        detector = EnsembleEventDetector(
            group.size,
            n_blocks,
            connectivity=plan.event_options.connectivity,
            periodic=plan.chain.boundary.periodic,
        )
        found: list[tuple[Events, np.ndarray]] = []  # (events, member) per chunk
        n_windows = 0 if window_steps is None else collect // window_steps
        starts = np.empty((group.size, n_windows, 2, n_blocks))
        first_sample = [self.snapshot.step // m]
        for _, count in chunks:
            first_sample.append(first_sample[-1] + count)
        n_sites = plan.depths.shape[1]

        def integrate(index, carry):
            collect_chunk, count = chunks[index]
            frame = frame_at(plan, member_params, depths, first_sample[index] * m, dtype)
            # Compiled at `per_chunk` samples, `count` of them run (a runtime value).
            out = advance(field, stepping, carry, frame, per_chunk, collect_chunk, n_devices, count)
            host = jax.tree.map(np.asarray, out)
            if host.u_samples is not None:
                host = dataclasses.replace(host, u_samples=host.u_samples[:, :count])
            return host, out.carry

        worker = ThreadPoolExecutor(max_workers=1)
        pending = worker.submit(integrate, 0, carry) if chunks else None
        u_last = np.asarray(u0, float)
        u_end, w_end = np.asarray(u0, float), np.asarray(self.snapshot.w[r_index], float)
        collected = 0  # samples collected so far
        try:
            for index, (collect_chunk, count) in enumerate(chunks):
                assert pending is not None  # submitted for every chunk, the first before the loop
                out, device_carry = pending.result()
                pending = (
                    worker.submit(integrate, index + 1, device_carry)
                    if index + 1 < len(chunks)
                    else None
                )
                step0 = first_sample[index] * m
                if collect_chunk and window_steps is not None:
                    starts[:, collected // count, 0] = u_end[: group.size]
                    starts[:, collected // count, 1] = w_end[: group.size]
                u_end = np.asarray(out.carry.u, float)
                w_end = np.asarray(out.carry.w, float)
                self._check_chunk(
                    out, u_end, w_end, member_params, step0, count * m, n_sites, group.size
                )
                if collect_chunk:
                    us = np.asarray(out.u_samples, float)
                    dx = np.diff(np.concatenate([u_last[:, None, :], us], axis=1), axis=1)
                    dx += (v * plan.dt * m)[:, None, None]
                    found.append(
                        detector.push(dx[: group.size], threshold[: group.size], collected)
                    )
                    u_last = us[:, -1, :]
                    collected += count
                else:
                    u_last = u_end
                bar.update(count * m * group.size)
        finally:
            if pending is not None:
                pending.cancel()
            worker.shutdown(wait=True)
        found.append(detector.finish())
        events = split_by_member(*by_member(found), group.size)
        if m > 1:
            events = [
                dataclasses.replace(e, step_start=e.step_start * m, duration=e.duration * m)
                for e in events
            ]
        return u_end[: group.size], w_end[: group.size], starts, events

    def _check_chunk(self, out, u_end, w_end, member_params, step0, n_steps, n_sites, n):
        plan = self.plan
        finite = np.isfinite(u_end).all(axis=1) & np.isfinite(w_end).all(axis=1)
        if not finite[:n].all():
            raise SimulationError(
                f"the integration became numerically unstable between steps {step0} and "
                f"{step0 + n_steps} at dt={plan.dt:.4g}; use a smaller dt or keep the "
                "parameters physical"
            )
        if not np.asarray(out.solver_ok).astype(bool)[:n].all():
            raise SimulationError(
                f"the solver reported failure between steps {step0} and {step0 + n_steps}"
            )
        lo, hi = site_range(
            plan,
            member_params,
            np.asarray(out.u_min, float),
            np.asarray(out.u_max, float),
            step0,
            n_steps,
        )
        if (flung_below(lo, plan.wells_per_side) | (hi > n_sites - 1))[:n].any():
            raise SimulationError(
                f"a block reached site {int(hi.max())} outside the potential's sites "
                f"0..{n_sites - 1}; prepare the ensemble with a larger horizon_cycles"
            )
