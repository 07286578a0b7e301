"""A scan on two worker processes of one CPU device each (`concurrent.futures`, spawn).

The alternative to sharding one process's chains over two devices (`scan_scaling.py`): each
worker integrates its task on one device and detects its events on its own. Same grid as
`scan_scaling.py`'s default (8 x 8 (k, gamma) points, 2 realizations, N = 50), 64 chains per task
(two tasks), medians of 3 after a warm-up scan that compiles in both workers. Compare the figure
with `scan_scaling.py`'s "1 core" and "2 devices" rows, measured on the same machine.

Usage: `python -m benchmarks.scans.scan_processes [--cycles 3] [--repeats 3]`
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import statistics
import time
from concurrent.futures import ProcessPoolExecutor

os.environ["JAXSLIP_CPU_DEVICES"] = "1"  # inherited by the spawned workers

import numpy as np  # noqa: E402

import jaxslip  # noqa: E402
from jaxslip._scans._options import ScanBatching, ScanStatistics  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cycles", type=float, default=3.0)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    grid = {"k": list(np.linspace(220.0, 340.0, 8)), "gamma": list(np.linspace(2.5, 4.0, 8))}
    kwargs = dict(
        chain=jaxslip.Chain(n_blocks=50),
        cycles=args.cycles,
        burn_cycles=0.25 * args.cycles,
        realizations=2,
        seed=0,
        statistics=ScanStatistics(n_bootstrap=0),
        batching=ScanBatching(members_per_task=64),
    )
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(2, mp_context=context) as pool:
        jaxslip.scan(grid, executor=pool, **kwargs)  # compile in both workers
        times = []
        for _ in range(args.repeats):
            start = time.perf_counter()
            ds = jaxslip.scan(grid, executor=pool, **kwargs)
            times.append(time.perf_counter() - start)
    info = json.loads(ds.attrs["run_info"])
    wall = statistics.median(times)
    print(
        f"2 worker processes x 1 device: median {wall:.2f} s "
        f"(runs {', '.join(f'{t:.2f}' for t in times)}), "
        f"{info['block_steps_run'] / wall / 1e6:.1f} M block-steps/s, "
        f"{int(ds.n_events.sum())} events, load average {os.getloadavg()[0]:.2f}"
    )


if __name__ == "__main__":
    main()
