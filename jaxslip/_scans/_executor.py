"""Where the tasks of a scan run: in this process, or on any `concurrent.futures.Executor`, or on
a Dask cluster through its `distributed.Client`.

**Why Dask.** The people who run parameter scans of this kind (physicists with a workstation, a
group server or a university cluster) mostly have Dask already: it ships with the scientific
Python stack (xarray, the format of the scan's results, uses it), runs on a laptop
(`distributed.LocalCluster`), on any set of machines (`dask scheduler` / `dask worker`), and on
the batch schedulers of HPC centres through `dask-jobqueue` (SLURM, PBS, SGE, LSF, HTCondor), with
no service to install. Ray would work as well through `ray.util.multiprocessing` or its
`concurrent.futures` adapter, but is rarer on HPC systems and heavier to deploy there. The scan
only needs "submit a function, get its result": a `distributed.Client` is adapted through its
standard `concurrent.futures` interface (`Client.get_executor`), so the science code (`run_task`,
`simulate`) is the same everywhere and this module does not import Dask.

Each task is a picklable `ScanTask` and returns plain NumPy arrays; workers need jaxslip installed
(the same version) and choose their own JAX devices (`JAXSLIP_CPU_DEVICES` per worker process).
"""

from __future__ import annotations

import concurrent.futures
from collections.abc import Iterable, Iterator

from ._tasks import ScanTask, run_task


def as_executor(executor) -> concurrent.futures.Executor | None:
    """`None` (run here), a `concurrent.futures.Executor`, or a `distributed.Client` (adapted)."""
    if executor is None or isinstance(executor, concurrent.futures.Executor):
        return executor
    get_executor = getattr(executor, "get_executor", None)  # distributed.Client, duck-typed
    if callable(get_executor):
        return get_executor(pure=False)
    raise ValueError(
        f"executor={executor!r} is neither a concurrent.futures.Executor nor a "
        "distributed.Client; pass None to run here, e.g. "
        "concurrent.futures.ProcessPoolExecutor(mp_context=multiprocessing.get_context('spawn')) "
        "or distributed.Client(cluster)")


def describe(executor) -> str:
    if executor is None:
        return "local"
    name = type(executor).__module__.split(".")[0] + "." + type(executor).__name__
    workers = getattr(executor, "n_workers", None)
    return name if workers is None else f"{name}({workers} workers x 1 CPU device)"


def run_tasks(tasks: Iterable[ScanTask], executor) -> Iterator[dict]:
    """Results of the tasks in the order they finish. Leaving the loop early (an exception,
    Ctrl-C) cancels the tasks not yet started."""
    tasks = list(tasks)
    pool = as_executor(executor)
    if pool is None:
        for task in tasks:
            yield run_task(task)
        return
    futures = [pool.submit(run_task, task) for task in tasks]
    try:
        for future in concurrent.futures.as_completed(futures):
            yield future.result()
    finally:
        for future in futures:
            future.cancel()
