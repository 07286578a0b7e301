"""`CpuWorkers`: one worker process per CPU core, each pinned to its core with one JAX device.

**Why.** In one process, XLA:CPU runs the programs of all CPU devices on one shared intra-op
thread pool. With two devices on two cores the pool's threads and the devices' threads compete
for the cores, and a scan's integration reaches ~1.6x one core (`benchmarks/scan_scaling.py`:
~45 M block-steps/s for the integration alone against ~28 M in a process pinned to one core,
measured 2026-12-12). Two processes each pinned to its own core do not share anything and reach
~1.95x (53 M). `CpuWorkers` is that layout as a `concurrent.futures.Executor`, so
`jaxslip.scan(..., executor=CpuWorkers())` runs one task per core at a time.

Each worker is started with the `spawn` method (a fresh interpreter: JAX does not survive a fork),
pins itself to one CPU of the parent's affinity set (`os.sched_setaffinity`, Linux) and asks for
one CPU device before JAX starts. It compiles each task shape once and keeps it for the pool's
lifetime, so reuse one pool for several scans (`with CpuWorkers() as pool: ...`).
"""

from __future__ import annotations

import multiprocessing
import operator
import os
from concurrent.futures import ProcessPoolExecutor

# Chains per task on a worker: the blocks-major kernel's throughput per core grows up to about
# 64 chains (benchmarks/README.md, "Parameter scans").
MEMBERS_PER_WORKER = 64


def _cpus() -> list[int]:
    if hasattr(os, "sched_getaffinity"):
        return sorted(os.sched_getaffinity(0))
    return list(range(os.cpu_count() or 1))


def _start_worker(cpus) -> None:
    """Initializer of a worker process: pin to the next free CPU, then one JAX CPU device."""
    cpu = cpus.get()
    if cpu is not None and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {cpu})
    os.environ["JAXSLIP_CPU_DEVICES"] = "1"
    import jax

    jax.config.update("jax_num_cpu_devices", 1)  # JAX's backend has not started in this worker


class CpuWorkers(ProcessPoolExecutor):
    """A process pool with one worker per CPU core, each pinned to its core (see the module
    docstring).

    **Arguments:** `n_workers`: number of workers (default: the CPUs this process may run on);
    `pin`: pin each worker to its own CPU (default True; False leaves placement to the OS).
    """

    def __init__(self, n_workers: int | None = None, *, pin: bool = True):
        cpus = _cpus()
        n = len(cpus) if n_workers is None else operator.index(n_workers)
        if n < 1:
            raise ValueError(f"n_workers must be at least 1, got {n}")
        context = multiprocessing.get_context("spawn")
        queue = context.SimpleQueue()
        for k in range(n):  # more workers than CPUs: they share, round robin
            queue.put(cpus[k % len(cpus)] if pin else None)
        super().__init__(n, mp_context=context, initializer=_start_worker, initargs=(queue,))
        self.n_workers = n
        self._cpu_queue = queue  # kept alive for workers that start later
