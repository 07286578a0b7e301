"""Where the joint fit's magnitude offset parts from the offset fitted at the truth (issue 14).

`fit_lab_replicates.py` fits k, gamma and the offset c jointly; `fit_lab_edges.py` fits c alone
at the true k and gamma, on a model ensemble of the same potentials (seed 1 + r) but its own
burn-in and 12 cycles. The joint fit's c lies above the latter by about 0.04. Three things
differ between the two, and this benchmark takes them one at a time, on the same lab curves
(seed 500 + r, `fit_lab.py`'s) and with the same search (`fit_offset`):

1. the model's length: 12 cycles (a) against 24 (b), the joint fit's final run;
2. the parameters: the truth (b) against the joint fit's k and gamma (c), 24 cycles each;
3. the state the final run starts from: a fresh burn-in of 15 cycles at the fitted parameters
   (c) against the fit's own ensemble after its 24 steps (the joint fit's c, read from the
   replicates' JSON).

Prints per replicate a, b, c and the joint c, and the mean of each difference with its standard
error over the replicates.

Usage: `python -m benchmarks.fits.fit_lab_offset_path
[--replicates benchmarks/results/fit_lab_replicates_L-2.565.json]
[--out benchmarks/results/fit_lab_offset_path.json]`. About 30-40 s per replicate on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from benchmarks import _common
import jaxslip
from benchmarks.fits.fit_lab_edges import OFFSET, TRUTH, ensemble_events
from jaxslip._fit._evaluation import fit_offset

ROOT = Path(__file__).resolve().parents[2]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--replicates",
        default=str(ROOT / "benchmarks" / "results" / "fit_lab_replicates_L-2.565.json"),
    )
    parser.add_argument(
        "--out", default=str(ROOT / "benchmarks" / "results" / "fit_lab_offset_path.json")
    )
    args = parser.parse_args(argv)
    saved = json.loads(Path(args.replicates).read_text())
    limit = saved["limit"]
    machine = _common.machine()
    start = time.time()
    rows = []
    for replicate in saved["replicates"]:
        r = replicate["replicate"]
        fitted = {n: replicate["params"][n] for n in TRUTH}
        lab, _ = ensemble_events(500 + r, 8.0)
        curve = jaxslip.lab_curve(
            lab,
            shift=OFFSET,
            detection_limit=limit,
            min_count=10,
            magnitude_offset=jaxslip.FreeOffset(),
        )
        row = {"replicate": r, "fitted": fitted, "joint": replicate["params"]["magnitude_offset"]}
        for key, params, cycles in (("a", TRUTH, 12.0), ("b", TRUTH, 24.0), ("c", fitted, 24.0)):
            row[key] = fit_offset([curve], [ensemble_events(1 + r, cycles, params)[1]], None, None)
        rows.append(row)
        print(
            f"replicate {r}: a {row['a']:.3f} (truth, 12 cycles), b {row['b']:.3f} (truth, "
            f"24), c {row['c']:.3f} (k {fitted['k']:.4g}, gamma {fitted['gamma']:.4g}, 24), "
            f"joint {row['joint']:.3f} ({time.time() - start:.0f} s)",
            flush=True,
        )
    steps = {
        "b - a (length)": ("b", "a"),
        "c - b (parameters)": ("c", "b"),
        "joint - c (the fit's state)": ("joint", "c"),
        "joint - a (all)": ("joint", "a"),
    }
    summary = {}
    print(f"\nL = {limit:g}, {len(rows)} replicates: mean (standard error)")
    for name, (x, y) in steps.items():
        d = np.array([row[x] - row[y] for row in rows])
        se = float(d.std(ddof=1) / np.sqrt(d.size)) if d.size > 1 else float("nan")
        summary[name] = {"mean": float(d.mean()), "stderr": se}
        print(f"  {name:28s} {d.mean():+.4f} ({se:.4f})")
    out = Path(args.out)
    out.write_text(
        json.dumps(
            {
                "machine": machine,
                "limit": limit,
                "source": args.replicates,
                "rows": rows,
                "summary": summary,
                "wall_s": time.time() - start,
            },
            indent=1,
        )
    )
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
