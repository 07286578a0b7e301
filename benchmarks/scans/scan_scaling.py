"""Scan throughput on 1 and 2 CPU devices: does sharding the points over both cores pay?

The same (k, gamma) scan (default 8 x 8 points, N = 50, 2 realizations per point, the scan's default
chains per task, the paper's dt) runs in two fresh subprocesses, one with `JAXSLIP_CPU_DEVICES=1`
and one with `=2` (the device count is fixed when JAX starts, so it cannot change inside one
process). Each subprocess compiles first (a warm-up scan of the same shapes), then times the scan
`--repeats` times and reports the median in block-steps per second, end to end (integration,
streaming event detection, per-point statistics without bootstrap). A third subprocess runs one
device with the process pinned to one CPU (`os.sched_setaffinity`): the honest "one core". The ratio
two cores / one core is the figure: 2.0 would be perfect scaling. A fourth subprocess runs the scan
on `jaxslip.CpuWorkers()`: one worker process per core, each pinned to its core with one device (its
ratio to the pinned "one core" is the other figure). (Unpinned, the 1-device run already uses part
of the second core for event detection, so 2 devices / 1 device is capped below 2.) Beside it the
script reports the process's CPU time: the cores it kept busy (CPU time / wall time) and the CPU
time per block-step, which shows whether sharding adds work when the machine's other load keeps the
second core from being used.

The machine is shared with other work: the script prints the load average before and after each
measurement; read the ratio with it.

Usage: `python -m benchmarks.scans.scan_scaling [--cycles 2.0] [--repeats 3] [--side 8]
[--members-per-task 0] [--json FILE]`
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys

CHILD = r"""
import json, os, resource, statistics, sys, time
if os.environ.get("SCAN_SCALING_PIN"):
    os.sched_setaffinity(0, {int(os.environ["SCAN_SCALING_PIN"])})  # before JAX starts threads
import numpy as np
import jaxslip
from jaxslip._scans._scan import scan
from jaxslip._scans._options import ScanBatching, ScanStatistics

cycles, repeats = float(sys.argv[1]), int(sys.argv[2])
side, per_task = int(sys.argv[3]), int(sys.argv[4])
grid = {"k": list(np.linspace(220.0, 340.0, side)), "gamma": list(np.linspace(2.5, 4.0, side))}
kwargs = dict(chain=jaxslip.Chain(n_blocks=50), cycles=cycles, burn_cycles=0.25 * cycles,
              realizations=2, seed=0, statistics=ScanStatistics(n_bootstrap=0),
              batching=ScanBatching(members_per_task=per_task or None))
def busy():
    own = resource.getrusage(resource.RUSAGE_SELF)
    workers = resource.getrusage(resource.RUSAGE_CHILDREN)  # CpuWorkers, once they have exited
    return sum(u.ru_utime + u.ru_stime for u in (own, workers))

if __name__ == "__main__":
    n_workers = int(os.environ.get("SCAN_SCALING_WORKERS", "0"))
    pool = jaxslip.CpuWorkers(n_workers) if n_workers else None
    if pool is not None:
        kwargs["executor"] = pool
    scan(grid, **kwargs)  # compile (in every worker: one task each)
    times, cpu, loads = [], [], [os.getloadavg()[0]]
    for _ in range(repeats):
        usage = busy()
        start = time.perf_counter()
        ds = scan(grid, **kwargs)
        times.append(time.perf_counter() - start)
        cpu.append(busy() - usage)
    loads.append(os.getloadavg()[0])
    if pool is not None:
        pool.shutdown()
    info = json.loads(ds.attrs["run_info"])
    wall = statistics.median(times)
    block_steps = info["block_steps_run"]
    where = info["executor"] if pool is not None else info["devices"]
    print(json.dumps({"devices": where, "median_s": wall, "times_s": times,
                      "block_steps": block_steps, "block_steps_per_s": block_steps / wall,
                      "cpu_s": statistics.median(cpu) if pool is None else float("nan"),
                      "events": int(ds.n_events.sum()), "load_before_after": loads}))
"""


def measure(
    devices: int,
    cycles: float,
    repeats: int,
    pin: int | None = None,
    side: int = 4,
    per_task: int = 32,
    workers: int = 0,
) -> dict:
    env = dict(os.environ, JAXSLIP_CPU_DEVICES=str(devices), SCAN_SCALING_WORKERS=str(workers))
    env.pop("SCAN_SCALING_PIN", None)
    if pin is not None:
        env["SCAN_SCALING_PIN"] = str(pin)
    out = subprocess.run(
        [sys.executable, "-c", CHILD, str(cycles), str(repeats), str(side), str(per_task)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cycles", type=float, default=2.0, help="cycles collected per point")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", default=None, help="also write the figures to this file")
    parser.add_argument(
        "--side",
        type=int,
        default=8,
        help="grid points per axis ((k, gamma) grid of side x side points)",
    )
    parser.add_argument(
        "--members-per-task",
        type=int,
        default=0,
        help="chains per task (0: the scan's default, 64 per CPU device)",
    )
    args = parser.parse_args()
    print(
        f"machine: {platform.machine()} {platform.processor()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}"
    )
    results = {}
    cores = os.cpu_count() or 1
    configurations = {
        "1 core": (1, 0, 0),
        "1 device": (1, None, 0),
        "2 devices": (2, None, 0),
        f"{cores} workers": (1, None, cores),
    }
    if not hasattr(os, "sched_setaffinity") or os.cpu_count() < 2:
        configurations.pop("1 core")
    for name, (devices, pin, workers) in configurations.items():
        r = measure(
            devices, args.cycles, args.repeats, pin, args.side, args.members_per_task, workers
        )
        results[name] = r
        where = f"pinned to CPU {pin}" if pin is not None else f"{os.cpu_count()} cores"
        print(
            f"{name:9s} [{r['devices']}, {where}]: median {r['median_s']:.2f} s "
            f"(runs {', '.join(f'{t:.2f}' for t in r['times_s'])}), "
            f"{r['block_steps_per_s'] / 1e6:.1f} M block-steps/s, "
            f"{r['cpu_s'] / r['median_s']:.2f} cores busy, "
            f"{1e9 * r['cpu_s'] / r['block_steps']:.0f} CPU-ns per block-step, "
            f"{r['events']} events, "
            f"load average {r['load_before_after'][0]:.2f} -> {r['load_before_after'][1]:.2f}"
        )
    two = results["2 devices"]["block_steps_per_s"]
    ratio = two / results["1 device"]["block_steps_per_s"]
    if "1 core" in results:
        core_ratio = two / results["1 core"]["block_steps_per_s"]
        print(
            f"two cores (2 devices) / one core (process pinned to one CPU): {core_ratio:.2f}x "
            "(2.0 = perfect scaling)"
        )
        workers = results[f"{cores} workers"]["block_steps_per_s"]
        print(
            f"{cores} cores ({cores} pinned worker processes, jaxslip.CpuWorkers) / one core: "
            f"{workers / results['1 core']['block_steps_per_s']:.2f}x"
        )
    print(
        f"2 devices / 1 device, both unpinned: {ratio:.2f}x (the 1-device run already "
        "detects events on the second core, so its ceiling is 2 / its cores busy)"
    )
    cost = (results["2 devices"]["cpu_s"] / results["2 devices"]["block_steps"]) / (
        results["1 device"]["cpu_s"] / results["1 device"]["block_steps"]
    )
    print(
        f"CPU time per block-step, 2 devices / 1 device: {cost:.2f} (1.0: sharding adds no "
        "work, so the speed-up is the ratio of cores kept busy)"
    )
    if "1 core" in results:
        ratio = {"two_cores_over_one_core": core_ratio, "two_devices_over_one_device": ratio}
    if args.json:
        with open(args.json, "w") as file:
            json.dump({"results": results, "ratio": ratio}, file, indent=1)


if __name__ == "__main__":
    main()
