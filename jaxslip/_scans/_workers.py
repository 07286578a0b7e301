"""`CpuWorkers`: one worker process per CPU core, each pinned to its core with one JAX device.

**Why.** Two JAX devices in one process keep each other waiting at the end of every chunk, and
XLA:CPU's threads compete for the cores; processes pinned to their own core share nothing.
Measured (`benchmarks/scans/scan_scaling.py`, 2026-12-13, loops compiled whole): two devices in one
process 1.65x one pinned core, two pinned workers 1.85x. `CpuWorkers` is that layout as a
`concurrent.futures.Executor`, so `jaxslip.scan(..., executor=CpuWorkers())` runs one task per
core at a time.

Each worker is started with the `spawn` method (a fresh interpreter: JAX does not survive a fork),
pins itself to one CPU of the parent's affinity set (`os.sched_setaffinity`, Linux) and asks for
one CPU device before JAX starts. It compiles each task shape once and keeps it for the pool's
lifetime, so reuse one pool for several scans (`with CpuWorkers() as pool: ...`).

**Failures.** Workers never outlive the process that started them: each watches its parent and
exits within `_WATCH_SECONDS` once the parent is gone (SIGKILL included), and ignores SIGINT (a
Ctrl-C in a terminal reaches the whole process group; the parent decides what stops). A worker
that dies while running a call (killed from outside, such as by the out-of-memory killer, or
crashed) breaks a plain `ProcessPoolExecutor` for good; here the pool is started afresh, every call
that was waiting or running on the other workers is sent again, and the call whose worker died is
retried `retries` times (default once) before its future fails with `WorkerLostError`, which says
how the worker ended. `terminate()` kills the workers at once (the scan does so when it is
interrupted); the pool starts new ones when next given work.
"""

from __future__ import annotations

import collections
import concurrent.futures
import ctypes
import dataclasses
import itertools
import multiprocessing
import multiprocessing.connection
import operator
import os
import signal
import threading
import time
from concurrent.futures.process import BrokenProcessPool

# Chains per task on a worker: the blocks-major kernel's throughput per core grows up to about
# 64 chains (benchmarks/HISTORY.md, "Parameter scans").
MEMBERS_PER_WORKER = 64
_WATCH_SECONDS = 0.2  # how often a worker checks that its parent is alive

_slot = -1  # in a worker: its index in the shared arrays below
# In a worker: the shared array of the id of the call each worker runs (-1: none).
_running: ctypes.Array | None = None


class WorkerLostError(RuntimeError):
    """The worker process running a call died more often than the pool retries it."""


def _cpus() -> list[int]:
    if hasattr(os, "sched_getaffinity"):
        return sorted(os.sched_getaffinity(0))
    return list(range(os.cpu_count() or 1))


def _watch_parent(parent: int) -> None:
    while True:
        time.sleep(_WATCH_SECONDS)
        if os.getppid() != parent:  # re-parented: the process that started us is gone
            os._exit(1)


def _start_worker(slots, running, pids, parent: int) -> None:
    """Initializer of a worker process: take a slot (and its CPU), pin to it, watch the parent,
    ignore SIGINT, then one JAX CPU device."""
    global _slot, _running
    _slot, cpu = slots.get()
    _running = running
    pids[_slot] = os.getpid()
    threading.Thread(
        target=_watch_parent, args=(parent,), daemon=True, name="jaxslip-parent-watch"
    ).start()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # tqdm's default lock is a multiprocessing lock, registered with multiprocessing's resource
    # tracker; a worker killed (by us or from outside) would leave it "leaked" in a warning.
    from tqdm import tqdm

    tqdm.set_lock(threading.RLock())
    if cpu is not None and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {cpu})
    os.environ["JAXSLIP_CPU_DEVICES"] = "1"
    import jax

    jax.config.update("jax_num_cpu_devices", 1)  # JAX's backend has not started in this worker


def _run_call(call_id: int, fn, args, kwargs):
    """What a worker runs: the call, with its id posted where the parent can see it."""
    running = _running
    assert running is not None  # set by _start_worker, the initializer of every worker
    running[_slot] = call_id
    try:
        return fn(*args, **kwargs)
    finally:
        running[_slot] = -1


def _how_it_ended(exitcode: int | None) -> str:
    if exitcode is None:
        return "ended for an unknown reason"
    if exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = f"signal {-exitcode}"
        if -exitcode == signal.SIGKILL:
            return f"was killed by {name} (from outside: the out-of-memory killer, or kill -9)"
        return f"was killed by {name}"
    return f"exited with status {exitcode}"


class _CallFuture(concurrent.futures.Future):
    """The future of a call. As with a `ProcessPoolExecutor`, it can be cancelled while it waits
    for a worker; a cancelled call tells its waiters (`as_completed`, `wait`) at once."""

    lock: threading.RLock | None = None
    notified: bool = False

    def cancel(self) -> bool:
        assert self.lock is not None  # set by CpuWorkers.submit before the future is handed out
        with self.lock:
            if self.notified:
                return True
            if not super().cancel():
                return False
            self.notified = True
            self.set_running_or_notify_cancel()
            return True


@dataclasses.dataclass
class _Call:
    id: int
    fn: object
    args: tuple
    kwargs: dict
    future: _CallFuture
    ends: list = dataclasses.field(default_factory=list)  # exit codes of the workers it lost


@dataclasses.dataclass
class _Generation:
    """One process pool; replaced by a new one when a worker dies."""

    pool: concurrent.futures.ProcessPoolExecutor
    running: ctypes.Array  # shared with the workers (`_start_worker`)
    pids: ctypes.Array
    terminated: bool = False
    completed: int = 0  # calls that returned
    lost: dict | None = None  # call id -> exit code of its dead worker, once the pool broke
    first_end: int | None = None  # exit code of a dead worker


class CpuWorkers(concurrent.futures.Executor):
    """A process pool with one worker per CPU core, each pinned to its core (see the module
    docstring).

    **Arguments:** `n_workers`: number of workers (default: the CPUs this process may run on);
    `pin`: pin each worker to its own CPU (default True; False leaves placement to the OS);
    `retries`: how often a call is sent again after its worker died (default 1).

    **Example:**

    ```python
    import jaxslip
    with jaxslip.CpuWorkers() as pool:
        ds = jaxslip.scan({"k": [250, 300]}, cycles=20, burn_cycles=5, executor=pool)
    ```
    """

    def __init__(self, n_workers: int | None = None, *, pin: bool = True, retries: int = 1):
        cpus = _cpus()
        n = len(cpus) if n_workers is None else operator.index(n_workers)
        if n < 1:
            raise ValueError(f"n_workers must be at least 1, got {n}")
        retries = operator.index(retries)
        if retries < 0:
            raise ValueError(f"retries={retries} must be >= 0 (0: a lost worker fails its call)")
        self.n_workers = n
        self.retries = retries
        self._cpus = [cpus[k % len(cpus)] if pin else None for k in range(n)]  # round robin
        self._context = multiprocessing.get_context("spawn")
        self._lock = threading.RLock()
        self._ids = itertools.count()
        self._waiting: collections.deque[_Call] = collections.deque()  # not yet handed over
        self._handed: dict[int, _Call] = {}  # handed to the pool of the moment
        self._generation: _Generation | None = None
        self._closed = False

    # -- the pool of the moment

    def _pool(self) -> _Generation:
        if self._generation is None:
            context, n = self._context, self.n_workers
            slots = context.SimpleQueue()
            for k, cpu in enumerate(self._cpus):
                slots.put((k, cpu))
            running = context.RawArray("q", [-1] * n)
            pids = context.RawArray("q", [0] * n)
            pool = concurrent.futures.ProcessPoolExecutor(
                n,
                mp_context=context,
                initializer=_start_worker,
                initargs=(slots, running, pids, os.getpid()),
            )
            self._generation = _Generation(pool, running, pids)
            self._slots = slots  # kept alive for workers that start later
        return self._generation

    def submit(self, fn, /, *args, **kwargs) -> concurrent.futures.Future:
        with self._lock:
            if self._closed:
                raise RuntimeError("cannot schedule new futures after shutdown")
            future = _CallFuture()
            future.lock = self._lock
            call = _Call(next(self._ids), fn, args, kwargs, future)
            self._waiting.append(call)
            self._hand_over()
        return future

    def _hand_over(self) -> None:
        """Give waiting calls to the pool, one per worker (the rest wait here, cancellable)."""
        while self._waiting and len(self._handed) < self.n_workers:
            call = self._waiting.popleft()
            if call.future.cancelled():
                continue
            if not call.future.running() and not call.future.set_running_or_notify_cancel():
                continue
            generation = self._pool()
            try:
                inner = generation.pool.submit(_run_call, call.id, call.fn, call.args, call.kwargs)
            except BrokenProcessPool:  # broke a moment ago; its callbacks wait for our lock
                if self._generation is generation:
                    self._generation = None
                generation = self._pool()
                inner = generation.pool.submit(_run_call, call.id, call.fn, call.args, call.kwargs)
            self._handed[call.id] = call
            inner.add_done_callback(
                lambda done, call=call, generation=generation: self._finished(
                    call, generation, done
                )
            )

    def _finished(self, call: _Call, generation: _Generation, inner) -> None:
        outer = call.future
        with self._lock:
            self._handed.pop(call.id, None)
            error = None if inner.cancelled() else inner.exception()
            if generation.terminated:
                error = concurrent.futures.CancelledError("the workers were terminated")
            elif isinstance(error, BrokenProcessPool):
                lost = self._lost(generation)
                if self._generation is generation:
                    self._generation = None  # the next call starts a fresh pool
                if call.id in lost:
                    call.ends.append(lost[call.id])
                elif not lost and generation.completed == 0:
                    # A pool that broke before any call returned (a worker failed to start):
                    # charge every call, or they would be sent again forever.
                    call.ends.append(generation.first_end)
                if len(call.ends) <= self.retries and not self._closed:
                    self._waiting.appendleft(call)  # lost with its worker, or beside it
                    self._hand_over()
                    return
                if call.ends:
                    error = WorkerLostError(
                        f"the worker process running this call {_how_it_ended(call.ends[-1])}, "
                        f"{len(call.ends)} time(s) (retried {self.retries} time(s)); if memory "
                        "is short, give it less work (smaller tasks, fewer workers)"
                    )
            elif error is None:
                generation.completed += 1
        # The result first, then the next call: whoever sees a worker start its next call can
        # count on the result of its last one having been delivered.
        if error is not None:
            outer.set_exception(error)
        else:
            outer.set_result(inner.result())
        with self._lock:
            self._hand_over()

    def _lost(self, generation: _Generation) -> dict:
        """Call id -> exit code, for the calls whose worker died: read once per broken pool,
        before the pool terminates its other workers (their futures fail first)."""
        if generation.lost is None:
            processes = dict(getattr(generation.pool, "_processes", None) or {})
            # The pool saw a pipe close; the process may need a moment to be reaped.
            ended = multiprocessing.connection.wait(
                [p.sentinel for p in processes.values()], timeout=2.0
            )
            dead = {}
            for pid, process in processes.items():
                if process.sentinel in ended:
                    process.join(timeout=2.0)
                    dead[pid] = process.exitcode
            generation.lost = {}
            generation.first_end = next(iter(dead.values()), None)
            for slot in range(self.n_workers):
                call_id = generation.running[slot]
                if call_id >= 0 and (generation.pids[slot] in dead or not processes):
                    generation.lost[call_id] = dead.get(generation.pids[slot])
        return generation.lost

    # -- stopping

    def worker_pids(self) -> list[int]:
        """Process ids of the workers running now (empty before the first call)."""
        generation = self._generation
        if generation is None:
            return []
        return [pid for pid in generation.pids if pid > 0]

    def terminate(self) -> None:
        """Kill every worker now: calls running fail with `CancelledError`, calls waiting are
        cancelled. The pool starts new workers when it is given work again."""
        with self._lock:
            generation, self._generation = self._generation, None
            waiting, self._waiting = list(self._waiting), collections.deque()
            if generation is not None:
                generation.terminated = True
        for call in waiting:
            call.future.cancel()
        if generation is None:
            return
        processes = getattr(generation.pool, "_processes", None) or {}
        for process in list(processes.values()):
            process.kill()
        generation.pool.shutdown(wait=True, cancel_futures=True)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        with self._lock:
            self._closed = True
            if cancel_futures:
                waiting, self._waiting = list(self._waiting), collections.deque()
                for call in waiting:
                    call.future.cancel()
        if wait:
            while True:  # the calls waiting here are handed over as workers free up
                with self._lock:
                    pending = [c.future for c in (*self._waiting, *self._handed.values())]
                if not pending:
                    break
                concurrent.futures.wait(pending)
        with self._lock:
            generation = self._generation
        if generation is not None:
            generation.pool.shutdown(wait=wait)
