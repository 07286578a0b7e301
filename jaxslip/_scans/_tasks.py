"""Tasks of a parameter scan: how points are grouped into `simulate` calls, and running one.

A *task* is a batch of points that share the shape-defining settings (N, v and so dt, the threshold
factor, the wells kept per side): one `jaxslip.simulate` call with batched `Params`, compiled once,
vmapped over points x realizations and sharded over the local devices. Every point of every task
uses the potentials and initial offsets that `simulate(..., seed=seed, realizations=R)` draws for
it alone, so point i of a scan is the run

    simulate(Params(**point_i), Chain(n_blocks=N_i, ...), seed=seed, realizations=R,
             events=EventOptions(threshold_factor=c_i, ...), <the scan's run length and integrator>)

and points with the same N and run length share their potentials (common random numbers).

`run_task` is what an executor runs: a top-level function of a picklable `ScanTask` that returns
plain NumPy arrays (`TaskResult`), so it runs unchanged in this process, in a process pool or on a
Dask worker.
"""

from __future__ import annotations

import dataclasses
import os
import time

import jax
import numpy as np

from .._events import EventOptions
from .._integration import Integrator
from .._model import (
    CARLSON_LANGER_NAMES,
    PARAMETER_NAMES,
    AbstractFrictionLaw,
    CarlsonLangerParams,
    Chain,
    Params,
    sites_needed,
    wells_per_side,
)
from .._simulation import CHUNK_BYTES, CarlsonLangerPlan, Plan, make_plan, simulate
from ._options import ScanBatching, ScanStatistics
from ._point_statistics import (
    N_MODES,
    PAPER_MU_0,
    STATISTICS,
    STDERR_FLAGS,
    WARNING_FLAGS,
    point_statistics,
    unavailable_statistics,
)
from ._points import ScanPoints

COUNTS = ("n_events", "n_small", "n_large", "n_groups")
EVENT_FIELDS = (
    "moment",
    "step_start",
    "duration",
    "first_block",
    "last_block",
    "n_blocks",
    "n_points",
)
__all__ = [
    "COUNTS",
    "EVENT_FIELDS",
    "N_MODES",
    "PAPER_MU_0",
    "STATISTICS",
    "STDERR_FLAGS",
    "WARNING_FLAGS",
]


@dataclasses.dataclass(frozen=True)
class RunLength:
    """The run length of every point, as given to `simulate` (steps or cycles)."""

    steps: int | None = None
    cycles: float | None = None
    burn_steps: int | None = None
    burn_cycles: float | None = None

    def kwargs(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class ScanTask:
    """One `simulate` call of a scan (picklable; see the module docstring).

    **Fields:** `index` (task number), `points` (global point indices), `params` (the model's
    parameters, one value per point), `n_blocks`, `threshold_factor`, `chain` (boundary and
    initial state, N from `n_blocks`), `integrator`, `connectivity`, `length`, `seed`,
    `realizations`, `statistics`, `keep_events`, `law` (the Carlson-Langer chain's friction
    law; None for the random potential), `reading` (of events: `EventOptions.reading`).
    """

    index: int
    points: tuple[int, ...]
    params: dict[str, np.ndarray]
    n_blocks: int
    threshold_factor: float
    chain: Chain
    integrator: Integrator
    connectivity: int
    length: RunLength
    seed: int
    realizations: int
    statistics: ScanStatistics
    keep_events: bool
    law: AbstractFrictionLaw | None = None  # the Carlson-Langer chain's; None: random potential
    reading: str = "lattice"  # of events (`EventOptions.reading`)

    def batched_params(self, which=None) -> Params | CarlsonLangerParams:
        which = slice(None) if which is None else which
        values = {n: np.asarray(self.params[n], float)[which] for n in self.params}
        if self.law is None:
            return Params(**values)
        return CarlsonLangerParams(**values, law=self.law)

    def make_chain(self) -> Chain:
        return Chain(
            n_blocks=self.n_blocks, boundary=self.chain.boundary, initial=self.chain.initial
        )

    def event_options(self) -> EventOptions:
        return EventOptions(
            threshold_factor=self.threshold_factor,
            connectivity=self.connectivity,
            reading=self.reading,
        )


# ---------------------------------------------------------------------------------------------
# Layout


def model_names(base) -> tuple[str, ...]:
    """The scannable parameters of the base parameters' model."""
    return CARLSON_LANGER_NAMES if isinstance(base, CarlsonLangerParams) else PARAMETER_NAMES


def _point_settings(
    points: ScanPoints, index: int, base, chain: Chain, events: EventOptions
) -> dict:
    names = model_names(base)
    other = [n for n in points.point(index) if n not in (*names, "N", "threshold_factor")]
    if other:
        model = (
            "the Carlson-Langer chain"
            if isinstance(base, CarlsonLangerParams)
            else "the random potential"
        )
        raise ValueError(
            f"cannot scan {', '.join(other)} for {model}; its parameters are "
            f"{', '.join(names)} (the base params choose the model)"
        )
    settings = {n: float(np.asarray(getattr(base, n))) for n in names}
    settings.update(N=chain.n_blocks, threshold_factor=float(events.threshold_factor))
    settings.update(points.point(index))
    return settings


def _group_key(settings: dict, integrator: Integrator) -> tuple:
    if "l" in settings:  # the Carlson-Langer chain: N, dt and a frozen plate are compiled
        dt = (
            integrator.dt
            if integrator.dt is not None
            else CarlsonLangerParams(l=settings["l"]).default_dt()
        )
        return (settings["N"], 0.0, dt, settings["threshold_factor"], settings["nu"] == 0)
    dt = integrator.dt if integrator.dt is not None else 0.0002 / settings["v"]
    wells = wells_per_side(settings["k"], settings["d"], 1.0, integrator.potential_tolerance)
    return (settings["N"], settings["v"], dt, settings["threshold_factor"], wells)


# Chains per task per local CPU device by default (ScanBatching's docstring says why), and on GPUs.
MEMBERS_PER_DEVICE, MEMBERS_PER_GPU_TASK = 64, 8192


def _default_members() -> int:
    if jax.default_backend() != "cpu":
        return MEMBERS_PER_GPU_TASK
    return MEMBERS_PER_DEVICE * jax.local_device_count()


def _default_memory() -> int:
    if jax.default_backend() != "cpu":
        stats = jax.local_devices()[0].memory_stats() or {}
        if "bytes_limit" in stats:
            return int(stats["bytes_limit"]) // 2
    try:
        physical = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        physical = 8 * 2**30
    return int(min(physical // 4, 8 * 2**30))


def task_memory(
    members: int,
    n_blocks: int,
    n_sites: int,
    chunk_samples: int | None,
    collected_cycles: float,
    keep_events: bool,
) -> int:
    """Estimated bytes one task needs: its chunk buffers (the device output, its host copy, the
    displacements and the concatenation: 4 copies of samples x members x N float64), the potentials
    and the events found (about 64 per member and loading cycle, 72 bytes each when kept)."""
    if chunk_samples is None:  # `simulate` aims at CHUNK_BYTES per chunk, at least 256 samples
        chunk = max(CHUNK_BYTES, members * 256 * n_blocks * 8)
    else:
        chunk = members * chunk_samples * n_blocks * 8
    events = members * 64 * max(collected_cycles, 1.0) * (72 if keep_events else 8)
    return int(4 * chunk + 2 * members * n_sites * 8 + events)


def plan_layout(
    points: ScanPoints,
    base: Params,
    chain: Chain,
    events: EventOptions,
    integrator: Integrator,
    length: RunLength,
    realizations: int,
    batching: ScanBatching,
    keep_events: bool,
) -> list[list[int]]:
    """Point indices of each task: groups in order of first appearance, each cut into tasks."""
    groups: dict[tuple, list[int]] = {}
    for index in range(points.size):
        settings = _point_settings(points, index, base, chain, events)
        groups.setdefault(_group_key(settings, integrator), []).append(index)
    members = batching.members_per_task or _default_members()
    budget = batching.memory_bytes or _default_memory()
    layout = []
    for (n_blocks, v, dt, _, wells), indices in groups.items():
        if v == 0.0:  # the Carlson-Langer chain: no potential; cycles are plate travel
            per_task = max(1, members // realizations)
            while (
                per_task > 1
                and task_memory(
                    per_task * realizations,
                    n_blocks,
                    0,
                    integrator.chunk_samples,
                    length.cycles or 1.0,
                    keep_events,
                )
                > budget
            ):
                per_task //= 2
            layout += [indices[i : i + per_task] for i in range(0, len(indices), per_task)]
            continue
        cycle_steps = 1.0 / (v * dt)
        collect = length.steps if length.steps is not None else (length.cycles or 0) * cycle_steps
        burn = (
            length.burn_steps
            if length.burn_steps is not None
            else (100.0 if length.burn_cycles is None else length.burn_cycles) * cycle_steps
        )
        n_sites = sites_needed(n_blocks, v * (collect + burn) * dt, wells)
        per_task = max(1, members // realizations)
        while (
            per_task > 1
            and task_memory(
                per_task * realizations,
                n_blocks,
                n_sites,
                integrator.chunk_samples,
                collect / cycle_steps,
                keep_events,
            )
            > budget
        ):
            per_task //= 2
        layout += [indices[i : i + per_task] for i in range(0, len(indices), per_task)]
    return layout


def make_tasks(
    layout: list[list[int]],
    points: ScanPoints,
    base: Params,
    chain: Chain,
    events: EventOptions,
    integrator: Integrator,
    length: RunLength,
    seed: int,
    realizations: int,
    statistics: ScanStatistics,
    keep_events: bool,
) -> list[ScanTask]:
    """The `ScanTask`s of a layout, each validated by `make_plan` (so a bad point is refused
    before anything runs, with a message naming it)."""
    tasks = []
    for number, indices in enumerate(layout):
        rows = [_point_settings(points, i, base, chain, events) for i in indices]
        task = ScanTask(
            index=number,
            points=tuple(indices),
            params={n: np.array([row[n] for row in rows], float) for n in model_names(base)},
            n_blocks=rows[0]["N"],
            threshold_factor=rows[0]["threshold_factor"],
            chain=chain,
            integrator=integrator,
            connectivity=events.connectivity,
            length=length,
            seed=seed,
            realizations=realizations,
            statistics=statistics,
            keep_events=keep_events,
            law=base.law if isinstance(base, CarlsonLangerParams) else None,
            reading=events.reading,
        )
        _validate(task, points)
        tasks.append(task)
    return tasks


def _describe_point(points: ScanPoints, index: int) -> str:
    settings = points.point(index)
    return ", ".join(f"{n}={v:g}" for n, v in settings.items()) or "the base point"


def _validate(task: ScanTask, points: ScanPoints) -> None:
    def plan(which):
        make_plan(
            task.batched_params(which),
            task.make_chain(),
            **task.length.kwargs(),
            seed=task.seed,
            realizations=task.realizations,
            integrator=task.integrator,
            events=task.event_options(),
        )

    try:
        plan(None)
    except ValueError:
        for j, index in enumerate(task.points):  # name the first point that is refused
            try:
                plan([j])
            except ValueError as error:
                raise ValueError(
                    f"scan point {index} ({_describe_point(points, index)}): {error}"
                ) from None
        raise


# ---------------------------------------------------------------------------------------------
# Running a task


def _simulate(task: ScanTask, which):
    return simulate(
        task.batched_params(which),
        task.make_chain(),
        **task.length.kwargs(),
        seed=task.seed,
        realizations=task.realizations,
        integrator=task.integrator,
        events=task.event_options(),
        throw=False,
    )


def _point_result(run, j: int, task: ScanTask) -> dict:
    """Statistics (and events) of parameter set j of `run`."""
    select = run.param_index == j
    mu = run.events.mu[select]
    realization = run.realization[select]
    out = {
        "status": run.status,
        "message": run.message,
        "n_events_realization": np.bincount(realization, minlength=task.realizations),
    }
    try:
        summary = run.summary(param_index=j, **task.statistics.summarize_kwargs())
    except ValueError as error:  # a statistics edge case must not cost the other points
        out.update(
            n_events=int(mu.size),
            n_small=-1,
            n_large=int(np.sum(mu > 0)),
            **unavailable_statistics(),
        )
        out["message"] = f"statistics failed: {error}"
        if task.keep_events:
            out["events"] = _events_of(run, select, realization)
        return out
    out.update(n_events=int(mu.size), n_large=int(np.sum(mu > 0)), **point_statistics(summary, mu))
    if run.status != "ok":  # partial events: no statistics
        out.update({k: v for k, v in unavailable_statistics().items() if k != "n_groups"})
    if task.keep_events:
        out["events"] = _events_of(run, select, realization)
    return out


def _events_of(run, select, realization) -> dict:
    found = run.events.select(select)
    events = {name: getattr(found, name) for name in EVENT_FIELDS}
    events["realization"] = realization
    return events


def run_task(task: ScanTask) -> dict:
    """Run one task and return its results as plain NumPy arrays and Python scalars.

    If the batched run fails (one member became unstable, ...), each point is run alone, so only
    the failing points are marked (`status` != "ok", nan statistics).

    **Returns:** a dict with `index`, `points`, per-point arrays for `COUNTS`, `STATISTICS`,
    `STDERR_FLAGS`, `WARNING_FLAGS`, `mu_0_modes` and `mu_0_mode_shares` (points, 2), `warnings`,
    `status`, `message`, `n_events_realization` (points, realizations), the events of each point
    when kept (`events`: a list of dicts of arrays), `block_steps` (work done) and `wall_time`.
    """
    start = time.perf_counter()
    run = _simulate(task, None)
    runs = [(run, j) for j in range(len(task.points))]
    if run.status != "ok" and len(task.points) > 1:
        runs = [(_simulate(task, [j]), 0) for j in range(len(task.points))]
    results = [_point_result(r, j, task) for r, j in runs]
    plan = run.plan
    if task.law is None:
        assert isinstance(plan, Plan)  # the random-potential model's
        steps, burn_steps = plan.steps, plan.burn_steps
        block_steps = (
            len(task.points) * task.realizations * task.n_blocks * (plan.steps + plan.burn_steps)
        )
    else:  # rows of the Carlson-Langer chain's lattice: the collected ones are counted
        assert isinstance(plan, CarlsonLangerPlan) and run.diagnostics is not None
        steps, burn_steps = plan.collect_rows, plan.burn_rows
        block_steps = task.n_blocks * int(np.sum(run.diagnostics["rows"]))
    out = {
        "index": task.index,
        "points": np.asarray(task.points, np.int64),
        "block_steps": int(block_steps),
        "dt": float(plan.dt),
        "steps": int(steps),
        "burn_steps": int(burn_steps),
    }
    for name in COUNTS:
        out[name] = np.array([r[name] for r in results], np.int64)
    for name in STATISTICS:
        out[name] = np.array([r[name] for r in results], float)
    for name in STDERR_FLAGS:
        out[name] = np.array([r[name] for r in results], np.int8)
    for name in WARNING_FLAGS:
        out[name] = np.array([r[name] for r in results], bool)
    for name in ("mu_0_modes", "mu_0_mode_shares"):
        out[name] = np.stack([r[name] for r in results]).reshape(len(results), N_MODES)
    out["warnings"] = np.array([r["warnings"] for r in results], dtype=str)
    out["status"] = np.array([r["status"] for r in results], dtype=str)
    out["message"] = np.array([r["message"] for r in results], dtype=str)
    out["n_events_realization"] = np.stack([r["n_events_realization"] for r in results])
    if task.keep_events:
        out["events"] = [r["events"] for r in results]
    out["wall_time"] = time.perf_counter() - start
    return out
