"""A 64-point (k, gamma) phase-diagram scan at 200 loading cycles per point: wall time,
throughput and peak memory.

8 x 8 points, k = 200 .. 480 and gamma = 2 .. 9 (across the paper's Fig. 5 and Fig. 8 regimes:
small events vanish at large k or gamma), N = 50, one realization per point (errors by bootstrap
over time blocks), 200 cycles collected after 20 burn-in cycles, the paper's dt (5000 steps per
cycle), RK4, float64, statistics with 200 bootstrap resamples. The scan runs here on every local
device (sharded), 64 chains per task, writing its resumable store and the netCDF file. Reported:
wall time, block-steps per second (N x steps x chains / wall), points per minute, events per
second, the peak resident memory of the process (`ru_maxrss`), and the time spent in tasks.

`--cycles` shortens the run (the README says when a figure was measured that way).

Usage: `python -m benchmarks.scans.scan_64 [--cycles 200] [--burn-cycles 20] [--out DIR]`
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import tempfile
import time
from pathlib import Path

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cycles", type=float, default=200.0)
    parser.add_argument("--burn-cycles", type=float, default=20.0)
    parser.add_argument("--out", default=None, help="folder for scan_64.nc and the phase plot")
    args = parser.parse_args()

    import jaxslip
    from jaxslip._plotting import save_figure
    from jaxslip._scans._plot import plot_scan
    from jaxslip._scans._scan import scan

    out_dir = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="scan64-"))
    out_dir.mkdir(parents=True, exist_ok=True)
    grid = {"k": np.linspace(200.0, 480.0, 8).tolist(), "gamma": np.linspace(2.0, 9.0, 8).tolist()}
    load_before = os.getloadavg()
    start = time.perf_counter()
    ds = scan(
        grid,
        chain=jaxslip.Chain(n_blocks=50),
        cycles=args.cycles,
        burn_cycles=args.burn_cycles,
        realizations=1,
        seed=0,
        out=out_dir / "scan_64.nc",
        progress=True,
    )
    wall = time.perf_counter() - start
    load_after = os.getloadavg()
    info = json.loads(ds.attrs["run_info"])
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    figure = save_figure(plot_scan(ds, "k", "gamma"), out_dir / "scan_64_phase.png")
    report = {
        "machine": f"{platform.machine()} {platform.processor()}, {os.cpu_count()} cores",
        "devices": info["devices"],
        "points": int(ds.n_events.size),
        "cycles": args.cycles,
        "burn_cycles": args.burn_cycles,
        "tasks": info["tasks"],
        "wall_s": wall,
        "task_s": info["task_seconds"],
        "block_steps": info["block_steps_run"],
        "block_steps_per_s": info["block_steps_run"] / wall,
        "points_per_min": 60 * int(ds.n_events.size) / wall,
        "events": int(ds.n_events.sum()),
        "events_per_s": int(ds.n_events.sum()) / wall,
        "peak_rss_MiB": peak / 2**20,
        "small_events_vanish": int(ds.small_events_vanish.sum()),
        "instability_lost": int(ds.instability_lost.sum()),
        "failed": int((ds.status != "ok").sum()),
        "load_average_before_after": [load_before[0], load_after[0]],
        "files": [str(out_dir / "scan_64.nc"), str(figure)],
    }
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
