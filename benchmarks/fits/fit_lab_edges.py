"""The place of the lab's bin edges against the model's sharp peak (issue 14): how it moves the
magnitude offset fitted at the truth.

A 50-block chain makes a sharp peak of system-spanning events (mu_model ~ 2.76, about 0.05 wide,
a fifth of a bin of w = 0.25). With the lab benchmark's detection limit L = -2.5 the edges lie at
L + k w, and the peak (mu_lab ~ 5.06 after the shift c = 2.3) sits a quarter of a bin above the
edge 5.0. This benchmark makes `--curves` lab curves exactly as `fit_lab.py` does (16
realizations x 8 cycles, seeds 500, 501, ...; `jaxslip.lab_curve`) at several detection limits,
the same events for each limit, and fits the offset alone at the true k and gamma against a
model ensemble of 16 realizations x `--cycles` cycles on other potentials (seeds 1, 2, ...; the
fit's own search, `fit_offset`). Nothing differs between the columns but the edges' place.

Prints, per detection limit, the mean of c - 2.3 with its standard error over the curves, and the
peak's place inside its bin (0: on the lower edge, 0.5: in the middle).

Usage: `python -m benchmarks.fits.fit_lab_edges [--curves 48] [--cycles 12]
[--limits -2.5,-2.565,-2.625] [--out benchmarks/results/fit_lab_edges.json]`.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from benchmarks import _common
import jaxslip
from jaxslip._fit._curve_statistic import EventGroups
from jaxslip._fit._evaluation import fit_offset

ROOT = Path(__file__).resolve().parents[2]
TRUTH = {"k": 300.0, "gamma": 3.5}
OFFSET, WIDTH, N_BLOCKS, BURN = 2.3, 0.25, 50, 15.0
PEAK = (2.5, 3.0)  # model units: the system-spanning events of a 50-block chain


def ensemble_events(seed: int, cycles: float, params: dict = TRUTH):
    """16 realizations at `params`: their mu per realization, and their `EventGroups`."""
    ensemble = jaxslip.Ensemble.prepare(
        jaxslip.Params(**params),
        jaxslip.Chain(n_blocks=N_BLOCKS),
        realizations=16,
        burn_cycles=BURN,
        relax_cycles=1.0,
        cycles=cycles,
        seed=seed,
        horizon_cycles=BURN + cycles + 20.0,
    )
    run = ensemble.run()
    return [run.mu_of(0, r) for r in range(run.realizations)], EventGroups.of_run(run, ensemble)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--curves", type=int, default=48)
    parser.add_argument("--cycles", type=float, default=12.0, help="the model's cycles per fit")
    parser.add_argument("--limits", default="-2.5,-2.565,-2.625")
    parser.add_argument(
        "--out", default=str(ROOT / "benchmarks" / "results" / "fit_lab_edges.json")
    )
    args = parser.parse_args(argv)
    limits = [float(x) for x in args.limits.split(",")]
    machine = _common.machine()
    start = time.time()
    offsets = {limit: [] for limit in limits}
    peaks = []
    for r in range(args.curves):
        lab, _ = ensemble_events(500 + r, 8.0)
        _, model = ensemble_events(1 + r, args.cycles)
        pooled = np.concatenate(lab)
        peaks.append(float(np.median(pooled[(pooled > PEAK[0]) & (pooled < PEAK[1])])))
        for limit in limits:
            curve = jaxslip.lab_curve(
                lab,
                shift=OFFSET,
                detection_limit=limit,
                min_count=10,
                magnitude_offset=jaxslip.FreeOffset(),
            )
            offsets[limit].append(fit_offset([curve], [model], None, None))
        print(
            f"curve {r + 1}/{args.curves}: "
            + ", ".join(f"L {limit:g}: c {offsets[limit][-1]:.3f}" for limit in limits)
            + f" ({time.time() - start:.0f} s)",
            flush=True,
        )
    peak = float(np.median(peaks)) + OFFSET
    rows = []
    print(
        f"\nthe peak of system-spanning events: mu_lab {peak:.3f} (median over the curves; "
        f"per curve {min(peaks) + OFFSET:.3f} .. {max(peaks) + OFFSET:.3f})"
    )
    print(f"{'L':>7s}  peak's place in its bin  mean c - {OFFSET} (s.e.)   sd     n")
    for limit in limits:
        bias = np.asarray(offsets[limit]) - OFFSET
        place = (peak - limit) / WIDTH - math.floor((peak - limit) / WIDTH)
        se = bias.std(ddof=1) / np.sqrt(bias.size)
        rows.append(
            {
                "detection_limit": limit,
                "peak_place": place,
                "bias": float(bias.mean()),
                "stderr": float(se),
                "sd": float(bias.std(ddof=1)),
                "n": int(bias.size),
                "offsets": offsets[limit],
            }
        )
        print(
            f"{limit:7.3f}  {place:22.2f}  {bias.mean():+.4f} ({se:.4f})"
            f"      {bias.std(ddof=1):.4f} {bias.size}"
        )
    differences = {
        f"{a:g} - {b:g}": float(np.mean(np.subtract(offsets[a], offsets[b])))
        for a, b in zip(limits, limits[1:])
    }
    print("paired differences: " + ", ".join(f"{k}: {v:+.4f}" for k, v in differences.items()))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(
        json.dumps(
            {
                "machine": machine,
                "load_end": _common.load_average(),
                "settings": vars(args),
                "wall_s": time.time() - start,
                "peak_lab": peak,
                "peaks_model": peaks,
                "rows": rows,
                "paired_differences": differences,
            },
            indent=1,
        )
    )
    print(f"\nwrote {out} ({time.time() - start:.0f} s)")


if __name__ == "__main__":
    main()
