"""`scan`: event statistics over a grid (or list) of parameter sets, resumable, on any executor.

The flow is one-directional: points (`_points.py`) -> a task layout of batched `simulate`
calls (`_tasks.py`) -> tasks run here or on an executor (`_executor.py`), each finished one
written to the store (`_store.py`) -> the dataset (`_dataset.py`), written as netCDF.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import platform
import shutil
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np

from .._atomic import DiskFullError
from .._events import EventOptions
from .._integration import Integrator, controller_to_dict, solver_name
from .._io import boundary_name, initial_to_dict
from .._model import CarlsonLangerParams, Chain, Params, RandomOffsets
from ._dataset import (
    FORMAT,
    FORMAT_VERSION,
    build_dataset,
    config_hash_of,
    read_dataset,
    versions,
    with_regimes,
    write_dataset,
)
from ._executor import ScanTaskError, describe, run_tasks
from ._options import ScanBatching, ScanRegimes, ScanStatistics
from ._points import ScanPoints
from ._progress import ScanProgress
from ._store import ScanStore, store_path
from ._tasks import RunLength, _describe_point, make_tasks, plan_layout
from ._workers import MEMBERS_PER_WORKER, CpuWorkers

if TYPE_CHECKING:  # xarray is imported where a dataset is made: `import jaxslip` skips it
    import xarray as xr


def _integrator_settings(integrator: Integrator) -> dict:
    return {
        "solver": solver_name(integrator.solver),
        "solver_repr": repr(integrator.solver),
        "controller": controller_to_dict(integrator.stepsize_controller),
        "dt": integrator.dt,
        "sample_every": integrator.sample_every,
        "precision": jnp.dtype(integrator.dtype).name,
        "potential_tolerance": integrator.potential_tolerance,
        "chunk_samples": integrator.chunk_samples,
        "check_stability": integrator.check_stability,
        "max_steps": integrator.max_steps,
    }


def scan_settings(
    points: ScanPoints,
    params: Params,
    chain: Chain,
    events: EventOptions,
    integrator: Integrator,
    length: RunLength,
    seed: int,
    realizations: int,
    statistics: ScanStatistics,
    keep_events: bool,
) -> dict:
    """Every setting that determines a scan's numbers, as plain JSON values."""
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "jaxslip": versions()["jaxslip"],
        **points.to_json(),
        "base": {
            **params.as_dict(),
            "N": chain.n_blocks,
            "threshold_factor": float(events.threshold_factor),
        },
        "chain": {
            "boundary": boundary_name(chain.boundary),
            "initial": initial_to_dict(chain.initial),
        },
        "integrator": _integrator_settings(integrator),
        "connectivity": events.connectivity,
        # only when not the default, so that the settings (and hash) of earlier scans stay
        **({"event_reading": events.reading} if events.reading != "lattice" else {}),
        "length": length.kwargs(),
        "seed": seed,
        "realizations": realizations,
        "statistics": dataclasses.asdict(statistics),
        "keep_events": keep_events,
    }


def settings_hash(settings: dict) -> str:
    text = json.dumps(settings, sort_keys=True, allow_nan=False, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def _check_inputs(
    params, chain, integrator, events, statistics, regimes, batching, seed, realizations
):
    for obj, kind, name in (
        (params, (Params, CarlsonLangerParams), "params"),
        (chain, Chain, "chain"),
        (integrator, Integrator, "integrator"),
        (events, EventOptions, "events"),
        (statistics, ScanStatistics, "statistics"),
        (regimes, ScanRegimes, "regimes"),
        (batching, ScanBatching, "batching"),
    ):
        if not isinstance(obj, kind):
            names = " or jaxslip.".join(
                k.__name__ for k in (kind if isinstance(kind, tuple) else (kind,))
            )
            raise ValueError(f"{name} must be a jaxslip.{names}, got {type(obj).__name__}")
    if events.reading != "lattice" and not isinstance(params, CarlsonLangerParams):
        raise ValueError(
            f"EventOptions(reading={events.reading!r}) applies to the Carlson-Langer "
            "chain only (--model carlson-langer): the random-potential model has no "
            "stuck and slipping modes; use reading='lattice'"
        )
    if params.batch_size is not None:
        raise ValueError(
            "params must hold one parameter set (the values not scanned); put the "
            "scanned values into grid= (a product) or points= (a list)"
        )
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2**63:
        raise ValueError(
            f"seed={seed!r} must be an integer in 0 .. 2**63 - 1 (a scan needs a "
            "seed: its points are repeated from it)"
        )
    if isinstance(realizations, bool) or int(realizations) != realizations or realizations < 1:
        raise ValueError(f"realizations={realizations!r} must be a positive integer")


def scan(
    grid: Mapping[str, Sequence] | None = None,
    *,
    points: Sequence[Mapping[str, float]] | None = None,
    params: Params | None = None,
    chain: Chain | None = None,
    steps: int | None = None,
    cycles: float | None = None,
    burn_steps: int | None = None,
    burn_cycles: float | None = None,
    seed: int = 0,
    realizations: int = 1,
    integrator: Integrator | None = None,
    events: EventOptions | None = None,
    statistics: ScanStatistics | None = None,
    regimes: ScanRegimes | None = None,
    batching: ScanBatching | None = None,
    keep_events: bool = False,
    out: str | os.PathLike | None = None,
    executor=None,
    progress: bool = False,
) -> xr.Dataset:
    """Event statistics over a grid or list of parameter sets, each with `realizations` runs.

    Every point is the run `simulate(Params(...point), Chain(n_blocks=N, ...), seed=seed,
    realizations=realizations, ...)`: its events are summarized by `jaxslip.summarize` (b by
    least squares and maximum likelihood with bootstrap errors, mu_0, b', mu_max, the fraction
    with mu > 0). Points that share N, v (and dt), the threshold factor and the wells kept per
    side run together as batched `simulate` calls (tasks): one compilation, vmapped over points x
    realizations, sharded over all local devices, sized by `batching` to fit memory.

    **Arguments:**

    - `grid`: scanned setting -> values; the points are the product (last axis fastest), e.g.
      `{"k": [250, 300], "gamma": [3, 4]}`. Scannable: `s1`, `s2`, `k`, `d`, `v`, `gamma`
      (paper Eq. 5), `N` (blocks) and `threshold_factor` (c in dx_min = c v dt).
    - `points`: instead of `grid`, a list of parameter sets, e.g. `[{"k": 250, "s2": 100}, ...]`.
    - `params`, `chain`, `events`: the settings not scanned (default: standard set, N = 50, free
      ends, uniform start, c = 2, 4-connectivity). `jaxslip.CarlsonLangerParams` scans the
      Carlson-Langer chain instead (its `l`, `alpha`, `sigma`, `nu` in the grid; cycles are plate
      travel; default start `RandomOffsets(0.002)`).
    - `steps`/`cycles`, `burn_steps`/`burn_cycles`, `seed`, `realizations`, `integrator`: as
      for `jaxslip.simulate`, the same for every point.
    - `statistics`: `jaxslip.ScanStatistics` (bin width, b window, bootstrap).
    - `regimes`: `jaxslip.ScanRegimes`, the criteria of the regime flags (paper Sec. IV C).
    - `batching`: `jaxslip.ScanBatching` (chains per task, memory per task).
    - `keep_events`: also store every event (dimension `event`).
    - `out`: a netCDF file to write. Finished tasks are stored as they complete in
      `<out>.partial/`; the same call after a kill resumes from there and gives the same dataset.
      If `out` already holds this scan (same settings), it is read and returned.
    - `executor`: `None` (the default: run here, sharded over the local devices), a
      `concurrent.futures.Executor` such as `jaxslip.CpuWorkers()` (one pinned worker process
      per CPU core: the fastest on idle cores for a long scan, 1.85x one core on two against
      1.65x for two devices in one process, `benchmarks/scans/scan_scaling.py`; not the default, since
      starting the workers costs seconds and a pinned worker waits for a busy core, see
      `docs/scans.md`), or a `distributed.Client`. A task that raises stops the scan with
      `ScanTaskError` naming its points, the finished tasks kept for the resume.
    - `progress`: show a progress bar (points done, events per second, time remaining).

    **Returns:** an `xarray.Dataset` (layout: `jaxslip._scans._dataset`; readable without jaxslip).

    **Example:**

    ```python
    import jaxslip
    ds = jaxslip.scan({"k": [250, 300], "gamma": [3, 4]}, chain=jaxslip.Chain(n_blocks=16),
                      cycles=20, burn_cycles=5, realizations=2, out="scan.nc")
    print(ds.b_maximum_likelihood.sel(k=300, gamma=4).item())
    ```
    """
    params = Params.standard() if params is None else params
    if chain is None:  # the Carlson-Langer chain cannot start uniform (`make_plan` says why)
        chain = (
            Chain(initial=RandomOffsets(0.002))
            if isinstance(params, CarlsonLangerParams)
            else Chain()
        )
    integrator = Integrator() if integrator is None else integrator
    events = EventOptions() if events is None else events
    statistics = ScanStatistics() if statistics is None else statistics
    regimes = ScanRegimes() if regimes is None else regimes
    batching = ScanBatching() if batching is None else batching
    _check_inputs(
        params, chain, integrator, events, statistics, regimes, batching, seed, realizations
    )
    if grid is not None and points is not None:
        raise ValueError("give either grid= (a product of axes) or points= (a list), not both")
    if steps is None and cycles is None:
        raise ValueError(
            "give the run length of every point: steps=... or cycles=... (a cycle is 1/v)"
        )
    scan_points = (
        ScanPoints.from_list(points) if points is not None else ScanPoints.from_grid(grid or {})
    )
    realizations = int(realizations)
    seed = int(seed)
    length = RunLength(steps, cycles, burn_steps, burn_cycles)
    settings = scan_settings(
        scan_points,
        params,
        chain,
        events,
        integrator,
        length,
        seed,
        realizations,
        statistics,
        bool(keep_events),
    )
    config_hash = settings_hash(settings)

    store = None
    out = None if out is None else Path(out)
    if out is not None:
        if out.is_dir():
            raise ValueError(f"out={out} is a folder; name a file such as {out / 'scan.nc'}")
        if not out.parent.is_dir():
            raise ValueError(f"the folder {out.parent} of out={out} does not exist; create it")
        if out.is_file() and config_hash_of(out) == config_hash:
            # Finished before (perhaps killed while removing its store): nothing to run.
            shutil.rmtree(store_path(out), ignore_errors=True)
            return with_regimes(read_dataset(out), regimes)

    if isinstance(executor, CpuWorkers) and batching.members_per_task is None:
        # One device per worker: a task of the in-process default (64 chains per local device)
        # would keep one worker busy and leave the others idle.
        batching = dataclasses.replace(batching, members_per_task=MEMBERS_PER_WORKER)
    layout = plan_layout(
        scan_points,
        params,
        chain,
        events,
        integrator,
        length,
        realizations,
        batching,
        bool(keep_events),
    )
    if out is not None:
        store = ScanStore(store_path(out), config_hash, settings, layout)
        layout = store.layout
    tasks = make_tasks(
        layout,
        scan_points,
        params,
        chain,
        events,
        integrator,
        length,
        seed,
        realizations,
        statistics,
        bool(keep_events),
    )
    results = store.finished() if store is not None else {}
    resumed = len(results)
    start = time.perf_counter()
    bar = ScanProgress(scan_points.size, sum(len(layout[i]) for i in results), progress)
    compute = 0.0
    block_steps = 0

    def name(task) -> str:
        shown = "; ".join(f"{i} ({_describe_point(scan_points, i)})" for i in task.points[:4])
        more = f"; and {len(task.points) - 4} more" if len(task.points) > 4 else ""
        return f"task {task.index} of {len(tasks)} (scan point(s) {shown}{more})"

    def kept() -> str:
        if store is None:
            return "nothing is kept (no out= given)"
        return (
            f"the {len(results)} finished task(s) of {len(tasks)} are kept in {store.folder}:"
            " run the same command again to resume"
        )

    def keep(result: dict) -> None:
        nonlocal compute, block_steps
        if store is not None:
            try:
                store.write(result)
            except DiskFullError as error:
                raise DiskFullError(
                    error.errno, f"{error.strerror}; {kept()} once there is space"
                ) from error
        index = int(result["index"])
        if index in results:
            return
        results[index] = result
        compute += float(result["wall_time"])
        block_steps += int(result["block_steps"])
        bar.update(len(result["points"]), int(np.sum(result["n_events"])))

    try:
        run_tasks([t for t in tasks if t.index not in results], executor, keep, name)
    except ScanTaskError as error:
        raise ScanTaskError(f"{error}; {kept()} (the failed task runs again)") from error.__cause__
    finally:
        bar.close()
    wall = time.perf_counter() - start
    run_info = {
        "wall_time": wall,
        "task_seconds": compute,
        "block_steps_run": block_steps,
        "block_steps_per_second": block_steps / wall if wall > 0 else None,
        "events_run": bar.events,
        "tasks": len(tasks),
        "tasks_resumed": resumed,
        # Which points ran together: the chunk length follows a task's width, so the layout is
        # part of what reproduces the trajectories (not the statistics' distribution).
        "task_layout": [list(map(int, task)) for task in layout],
        "executor": describe(executor),
        "host": platform.node(),
        "machine": f"{platform.machine()} {platform.processor()}".strip(),
        "devices": f"{jax.local_device_count()} x {jax.devices()[0].device_kind}",
        "cpu_count": os.cpu_count(),
    }
    ds = build_dataset(
        scan_points,
        results,
        settings,
        config_hash,
        realizations,
        bool(keep_events),
        regimes,
        run_info,
    )
    if out is not None:
        try:
            write_dataset(ds, out)
        except DiskFullError as error:
            raise DiskFullError(
                error.errno,
                f"{error.strerror}; {kept()} once there is space (only the file is left to write)",
            ) from error
        assert store is not None  # made with out, above
        store.remove()
    return ds
