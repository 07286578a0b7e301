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
import contextlib
import signal
import threading
from collections.abc import Callable, Iterable, Iterator

from ._tasks import ScanTask, run_task


def as_executor(executor) -> concurrent.futures.Executor | None:
    """`None` (run here), a `concurrent.futures.Executor`, or a `distributed.Client` (adapted)."""
    if executor is None or isinstance(executor, concurrent.futures.Executor):
        return executor
    get_executor: Callable[..., concurrent.futures.Executor] | None = getattr(
        executor, "get_executor", None
    )  # distributed.Client, duck-typed
    if callable(get_executor):
        return get_executor(pure=False)
    raise ValueError(
        f"executor={executor!r} is neither a concurrent.futures.Executor nor a "
        "distributed.Client; pass None to run here, e.g. "
        "concurrent.futures.ProcessPoolExecutor(mp_context=multiprocessing.get_context('spawn')) "
        "or distributed.Client(cluster)"
    )


def describe(executor) -> str:
    if executor is None:
        return "local"
    name = type(executor).__module__.split(".")[0] + "." + type(executor).__name__
    workers = getattr(executor, "n_workers", None)
    return name if workers is None else f"{name}({workers} workers x 1 CPU device)"


class ScanTaskError(RuntimeError):
    """A task of a scan raised, here or on a worker (the original error is its `__cause__`)."""


def _failure(
    task: ScanTask, error: BaseException, name: Callable[[ScanTask], str]
) -> ScanTaskError:
    text = " ".join(str(error).split()) or "(no message)"
    return ScanTaskError(f"{name(task)} failed: {type(error).__name__}: {text}")


_POLL_SECONDS = 0.2


@contextlib.contextmanager
def _deferred_interrupt() -> Iterator[threading.Event]:
    """While the tasks run elsewhere, the first Ctrl-C (SIGINT) sets the yielded event instead of
    raising `KeyboardInterrupt` wherever the main thread happens to be: inside the locks of
    `concurrent.futures` (an exception between a lock's acquire and its release would leave it
    held, and the pool's thread that delivers results would wait on it for ever, and the
    shutdown with it), or halfway through storing a result. The loop stops at
    its next check, after keeping what has come back. A second Ctrl-C raises at once. Installed
    only in the main thread, over Python's own handler (any other handler is left alone)."""
    flag = threading.Event()
    if (
        threading.current_thread() is not threading.main_thread()
        or signal.getsignal(signal.SIGINT) is not signal.default_int_handler
    ):
        yield flag
        return

    def handler(signum, frame):
        if flag.is_set():
            raise KeyboardInterrupt
        flag.set()

    signal.signal(signal.SIGINT, handler)
    try:
        yield flag
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def run_tasks(
    tasks: Iterable[ScanTask],
    executor,
    keep: Callable[[dict], None],
    name: Callable[[ScanTask], str] = lambda task: f"task {task.index}",
) -> None:
    """Run the tasks and give each result to `keep` as it finishes (in the order they finish).

    A task that raises stops the scan: the tasks not yet started are cancelled, those already
    running are awaited and their results kept, then `ScanTaskError` says which task failed
    (`name(task)`) and how. Leaving early (an exception of `keep`, Ctrl-C) cancels the tasks not
    yet started and, on `CpuWorkers`, kills the workers still running tasks. On Ctrl-C the results
    that had already come back are kept first, so that no finished computation is lost to the
    interruption: with an executor the interrupt waits for the loop's next check
    (`_deferred_interrupt`); in this process it stops the running task at once, and a result it
    cut short while being kept is kept again."""
    tasks = list(tasks)
    pool = as_executor(executor)
    if pool is None:
        for task in tasks:
            try:
                result = run_task(task)
            except Exception as error:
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

    def keep_arrived():  # what came back and is not kept yet
        for future in futures:
            if (
                future not in kept
                and future.done()
                and not future.cancelled()
                and future.exception() is None
            ):
                keep(future.result())
                kept.add(future)

    try:
        with _deferred_interrupt() as interrupted:
            while pending:
                # Not `as_completed`: a future cancelled here is never reported to it by
                # executors that do not take it from a queue afterwards (Dask's), so cancelled
                # ones are dropped. The timeout lets a deferred Ctrl-C be seen.
                done, pending = concurrent.futures.wait(
                    pending, timeout=_POLL_SECONDS, return_when=concurrent.futures.FIRST_COMPLETED
                )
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
                if interrupted.is_set():
                    raise KeyboardInterrupt  # kept below, like an immediate one
        complete = True
    except KeyboardInterrupt:
        keep_arrived()  # (a second Ctrl-C raises here at once and stops this too)
        raise
    finally:
        for future in futures:
            future.cancel()
        terminate = getattr(pool, "terminate", None)  # CpuWorkers: kill the running calls
        if not complete and terminate is not None:
            terminate()
    if failure is not None:
        raise _failure(*failure, name) from failure[1]
