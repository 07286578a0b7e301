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
from collections.abc import Callable, Iterable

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


class ScanTaskError(RuntimeError):
    """A task of a scan raised, here or on a worker (the original error is its `__cause__`)."""


def _failure(task: ScanTask, error: BaseException, name: Callable[[ScanTask], str]
             ) -> ScanTaskError:
    text = " ".join(str(error).split()) or "(no message)"
    return ScanTaskError(f"{name(task)} failed: {type(error).__name__}: {text}")


def run_tasks(tasks: Iterable[ScanTask], executor, keep: Callable[[dict], None],
              name: Callable[[ScanTask], str] = lambda task: f"task {task.index}") -> None:
    """Run the tasks and give each result to `keep` as it finishes (in the order they finish).

    A task that raises stops the scan: the tasks not yet started are cancelled, those already
    running are awaited and their results kept, then `ScanTaskError` says which task failed
    (`name(task)`) and how. Leaving early (an exception of `keep`, Ctrl-C) cancels the tasks not
    yet started and, on `CpuWorkers`, kills the workers still running tasks; on Ctrl-C the results
    that had already come back are kept first (also one that `keep` was given when it came), so
    that no finished computation is lost to the interruption."""
    tasks = list(tasks)
    pool = as_executor(executor)
    if pool is None:
        for task in tasks:
            try:
                result = run_task(task)
            except Exception as error:  # noqa: BLE001 - named and re-raised with its cause
                raise _failure(task, error, name) from error
            try:
                keep(result)
            except KeyboardInterrupt:  # while it was being kept: keep it, then stop
                keep(result)
                raise
        return
    futures = {pool.submit(run_task, task): task for task in tasks}
    pending = set(futures)
    kept: set = set()
    failure = None
    complete = False
    try:
        while pending:
            # Not `as_completed`: a future cancelled here is never reported to it by executors
            # that do not take it from a queue afterwards (Dask's), so cancelled ones are dropped.
            done, pending = concurrent.futures.wait(
                pending, return_when=concurrent.futures.FIRST_COMPLETED)
            for future in done:
                if future.cancelled():
                    continue
                error = future.exception()
                if error is None:
                    keep(future.result())
                    kept.add(future)
                elif failure is None:  # the first failure is reported; the others cancelled
                    failure = (futures[future], error)
                    for other in pending:
                        other.cancel()
            if failure is not None:
                pending = {future for future in pending if not future.cancelled()}
        complete = True
    except KeyboardInterrupt:
        for future in futures:  # what came back before the interrupt (a second one stops this)
            if (future not in kept and future.done() and not future.cancelled()
                    and future.exception() is None):
                keep(future.result())
        raise
    finally:
        for future in futures:
            future.cancel()
        if not complete and hasattr(pool, "terminate"):
            pool.terminate()
    if failure is not None:
        raise _failure(*failure, name) from failure[1]
