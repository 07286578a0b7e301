"""The kernel of the model's bins against a hard-binned lab curve (issue 14): how the width h moves
the magnitude offset fitted between two independent samples of the same events.

One large ensemble at the lab benchmark's hidden parameters (k = 300, gamma = 3.5, N = 50; 128
realizations x 48 cycles by default) stands for the model's event distribution. Each trial takes
two disjoint samples of 16 groups from it, makes a lab curve from one (`jaxslip.lab_curve`: shifted
by c = 2.3, cut at the detection limit L, hard bins of w = 0.25, normalized by the events it
holds) and fits the offset alone (`fit_offset`, the fit's own search) with the other as the model,
then swaps the roles. Nothing but the kernel differs between the rows, and both samples come from
one distribution, so a bias-free comparison gives c = 2.3 on average. Two kinds of samples:

- `events`: events drawn without replacement from the pooled ensemble (independent events);
- `realizations`: whole realizations, 16 and 16 others (each with its own potential).

Two detection limits, L = -2.5 and L = -2.375 (the bin edges half a bin apart), and kernels
h = w/2 (jaxslip's smoothed ln P), w/8 and w/32 (`binning="histogram"`, the default for a curve
counted in hard bins). Prints one row per (kind, L, h): the mean of c - 2.3 with its standard
error over the trials.

Usage: `python -m benchmarks.fits.fit_lab_kernel [--realizations 128] [--cycles 48] [--trials 4]
[--out benchmarks/results/fit_lab_kernel.json]`. With `--trials 2`: 26.5 minutes on 2
shared cores (docs/fits.md, "Lab curves").
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from benchmarks import _common
import jaxslip
from jaxslip._fit._curve_statistic import EventGroups
from jaxslip._fit._evaluation import fit_offset

ROOT = Path(__file__).resolve().parents[2]
TRUTH = {"k": 300.0, "gamma": 3.5}
OFFSET, WIDTH, SAMPLE = 2.3, 0.25, 16
LIMITS = (-2.5, -2.375)
KERNELS = (("w/2", WIDTH / 2), ("w/8", WIDTH / 8), ("w/32", WIDTH / 32))


def pooled_ensemble(realizations: int, cycles: float, seed: int):
    ensemble = jaxslip.Ensemble.prepare(
        jaxslip.Params(**TRUTH),
        jaxslip.Chain(n_blocks=50),
        realizations=realizations,
        burn_cycles=15.0,
        relax_cycles=1.0,
        cycles=cycles,
        seed=seed,
        horizon_cycles=15.0 + cycles + 20.0,
    )
    run = ensemble.run()
    groups = [run.mu_of(0, r) for r in range(run.realizations)]
    return groups, EventGroups.of_run(run, ensemble)


def samples(kind: str, groups, rng):
    """Two disjoint samples of SAMPLE groups each."""
    if kind == "realizations":
        order = rng.permutation(len(groups))
        return [groups[i] for i in order[:SAMPLE]], [groups[i] for i in order[SAMPLE : 2 * SAMPLE]]
    pool = np.concatenate(groups)
    sizes = rng.poisson(pool.size / len(groups), 2 * SAMPLE)
    chosen = rng.choice(pool, sizes.sum(), replace=False)
    parts = np.split(chosen, np.cumsum(sizes)[:-1])
    return parts[:SAMPLE], parts[SAMPLE:]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--realizations", type=int, default=128)
    parser.add_argument("--cycles", type=float, default=48.0)
    parser.add_argument("--trials", type=int, default=4, help="trials per kind (each both ways)")
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument(
        "--out", default=str(ROOT / "benchmarks" / "results" / "fit_lab_kernel.json")
    )
    args = parser.parse_args(argv)
    machine = _common.machine()
    start = time.time()
    groups, model = pooled_ensemble(args.realizations, args.cycles, args.seed)
    print(
        f"pooled ensemble: {sum(map(len, groups))} events in {len(groups)} realizations x "
        f"{args.cycles:g} cycles ({time.time() - start:.0f} s)",
        flush=True,
    )
    rng = np.random.default_rng(args.seed)
    offsets: dict[tuple, list[float]] = {}
    for kind in ("events", "realizations"):
        for trial in range(args.trials):
            first, second = samples(kind, groups, rng)
            for lab, other in ((first, second), (second, first)):
                events = EventGroups.of_groups(other, model.cycles, model.floor)
                for limit in LIMITS:
                    curve = jaxslip.lab_curve(
                        lab,
                        shift=OFFSET,
                        detection_limit=limit,
                        min_count=10,
                        magnitude_offset=jaxslip.FreeOffset(),
                    )
                    for label, h in KERNELS:
                        target = dataclasses.replace(curve, bandwidth=h)
                        c = fit_offset([target], [events], None, OFFSET)
                        offsets.setdefault((kind, limit, label), []).append(c)
            print(
                f"{kind} trial {trial + 1}/{args.trials} ({time.time() - start:.0f} s)", flush=True
            )
    rows = []
    print(f"\n{'samples':13s} {'L':>7s} {'h':>5s}  mean c - {OFFSET} (s.e.)   sd    n")
    for (kind, limit, label), values in offsets.items():
        bias = np.asarray(values) - OFFSET
        se = bias.std(ddof=1) / np.sqrt(bias.size)
        rows.append(
            {
                "samples": kind,
                "detection_limit": limit,
                "kernel": label,
                "bias": float(bias.mean()),
                "stderr": float(se),
                "sd": float(bias.std(ddof=1)),
                "n": int(bias.size),
            }
        )
        print(
            f"{kind:13s} {limit:7.3f} {label:>5s}  {bias.mean():+.4f} ({se:.4f})"
            f"      {bias.std(ddof=1):.4f} {bias.size}"
        )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(
        json.dumps(
            {
                "machine": machine,
                "load_end": _common.load_average(),
                "settings": vars(args),
                "wall_s": time.time() - start,
                "rows": rows,
            },
            indent=1,
        )
    )
    print(f"\nwrote {out} ({time.time() - start:.0f} s)")


if __name__ == "__main__":
    main()
