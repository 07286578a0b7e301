"""Which b can the paper's model reach over the fit's box? The scan shipped with jaxslip as
`jaxslip/_catalogs/data/model_reach.npz` (read by `jaxslip.ModelReach.load()` and by `jaxslip fit`
before it spends a step).

For each chain end (free, free-literal, periodic): a (k, gamma) grid at the standard s1 = 60,
s2 = 20 (6 x 8 values for free ends, 3 x 4 for the others), and, for free ends, points drawn
log-uniform over the fit's default box of (s1, s2, k, gamma)
(`jaxslip/_fit/_fit.py`'s DEFAULT_BOUNDS, clipped where the runs fail), each on the same
`--realizations` potentials, N = 50, `--burn-cycles` then `--cycles` collected; every member's
magnitudes kept as a histogram of 0.05.

    nice -n 19 python -m benchmarks.fits.model_reach --out jaxslip/_catalogs/data/model_reach.npz

Each chain end's part is kept beside the output (`OUT.free.npz`, ...) as it finishes, and a rerun
of the same command reuses them (delete them to start afresh).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks._common import machine, save_json
from jaxslip._catalogs._reach_scan import SCANNED, box_design, histogram_edges, scan_histograms

K_GRID = (25.0, 100.0, 250.0, 500.0, 1000.0, 2000.0)
GAMMA_GRID = (0.2, 0.5, 1.0, 2.0, 3.0, 5.0, 10.0, 20.0)
# the fit's default box (DEFAULT_BOUNDS) for s1, s2, k, gamma
BOX = {"s1": (1.0, 400.0), "s2": (1.0, 200.0), "k": (10.0, 2000.0), "gamma": (0.2, 20.0)}
BOUNDARIES = ("free", "free-literal", "periodic")


# the coarser grid of the ends other than `--random-boundaries` (the shared machine's budget)
K_COARSE = (100.0, 500.0, 2000.0)
GAMMA_COARSE = (0.5, 1.0, 3.0, 10.0)


def design(n_random: int, seed: int, coarse: bool = False) -> tuple[dict, np.ndarray]:
    k, gamma = np.meshgrid(
        K_COARSE if coarse else K_GRID, GAMMA_COARSE if coarse else GAMMA_GRID, indexing="ij"
    )
    grid = {"s1": np.full(k.size, 60.0), "s2": np.full(k.size, 20.0), "k": k.ravel()}
    grid["gamma"] = gamma.ravel()
    random = box_design(n_random, seed, BOX)
    points = {n: np.concatenate([grid[n], random[n]]) for n in SCANNED}
    kind = np.array(["grid"] * k.size + ["box"] * n_random)
    return points, kind


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="jaxslip/_catalogs/data/model_reach.npz")
    parser.add_argument(
        "--random-points", type=int, default=32, help="points drawn over the box (free ends)"
    )
    parser.add_argument(
        "--random-boundaries",
        default="free",
        help="the ends that get the random points besides the grid (default: free)",
    )
    parser.add_argument("--realizations", type=int, default=4)
    parser.add_argument("--cycles", type=float, default=6.0)
    parser.add_argument("--burn-cycles", type=float, default=6.0)
    parser.add_argument("--N", type=int, default=50)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--boundaries", default=",".join(BOUNDARIES))
    args = parser.parse_args(argv)
    start_wall, start_cpu = time.time(), time.process_time()
    info = machine()
    boundaries = args.boundaries.split(",")
    every = {"counts": [], "totals": [], "status": [], "boundary": [], "kind": []}
    params = {n: [] for n in SCANNED}
    for boundary in boundaries:
        full = boundary in args.random_boundaries.split(",")
        points, kind = design(args.random_points if full else 0, args.seed, coarse=not full)
        part = Path(f"{args.out}.{boundary}.npz")
        if part.exists():  # a part kept by an earlier, interrupted run of the same command
            with np.load(part) as done:
                counts, totals, status = done["counts"], done["totals"], done["status"].tolist()
        else:
            counts, totals, status = scan_histograms(
                points,
                boundary,
                n_blocks=args.N,
                realizations=args.realizations,
                cycles=args.cycles,
                burn_cycles=args.burn_cycles,
                seed=args.seed,
                progress=lambda text: print(text, flush=True),
            )
            np.savez_compressed(part, counts=counts, totals=totals, status=np.array(status))
        every["counts"].append(counts)
        every["totals"].append(totals)
        every["status"] += list(status)
        every["boundary"] += [boundary] * len(status)
        every["kind"] += kind.tolist()
        for n in SCANNED:
            params[n].append(points[n])
    wall, cpu = time.time() - start_wall, time.process_time() - start_cpu
    meta = {
        "command": "python -m benchmarks.fits.model_reach "
        + " ".join(sys.argv[1:] if argv is None else argv),
        "machine": info,
        "N": args.N,
        "realizations": args.realizations,
        "cycles": args.cycles,
        "burn_cycles": args.burn_cycles,
        "seed": args.seed,
        "box": BOX,
        "random_points": args.random_points,
        "random_boundaries": args.random_boundaries,
        "wall_s": wall,
        "cpu_s": cpu,
        "definition": "per point and realization, the magnitudes mu = ln M of the events of "
        "`cycles` loading cycles after `burn_cycles`, counted in bins of 0.05",
    }
    np.savez_compressed(
        args.out,
        counts=np.concatenate(every["counts"]).astype(np.int32),
        totals=np.concatenate(every["totals"]),
        edges=histogram_edges(),
        status=np.array(every["status"]),
        boundary=np.array(every["boundary"]),
        kind=np.array(every["kind"]),
        **{n: np.concatenate(params[n]) for n in SCANNED},
        meta=np.array(json.dumps(meta, default=str)),
    )
    failed = sum(s != "ok" for s in every["status"])
    save_json("model_reach", {**meta, "points": len(every["status"]), "failed": failed})
    print(
        f"wrote {args.out}: {len(every['status'])} points, {failed} failed; {wall:.0f} s wall, {cpu:.0f} s CPU"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
