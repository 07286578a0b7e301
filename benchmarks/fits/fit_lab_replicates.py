"""More replicates of `fit_lab.py`'s single-curve fit (issue 14), at a chosen detection limit:
does the joint fit of k, gamma and the magnitude offset land within its reported errors?

Replicate r is exactly `fit_lab.py`'s replicate r (the same settings, curve seed 500 + r, fit
ensemble seed 1 + r, fit seed r, the CLI's `jaxslip fit`), except for the detection limit, which
moves the lab's bin edges against the sharp peak of system-spanning events (`fit_lab_edges.py`):
L = -2.5 puts it a quarter of a bin above an edge, -2.565 in the middle of its bin, -2.625 at
three quarters.

Writes one JSON (`--out`) with every replicate's fit and z-scores, rewritten after each
replicate; a rerun with the same `--out` skips the replicates already there (an interrupted run
resumes). Prints, per parameter, the mean of the fits, the mean z with its standard error and
sum z^2 with its chi^2 probability, and the same over all z-scores.

Usage: `python -m benchmarks.fits.fit_lab_replicates --limit -2.565 [--replicates 0:7]
[--settings central] [--out benchmarks/results/fit_lab_replicates_L-2.565.json]`. The default
file is named after the detection limit, and after the estimator where `--settings central` runs
issue 30's candidate (central differences, 16 steps) instead of `fit_lab.FULL` (`Smoothed`, 6
pairs, 24 steps: `fit_lab_replicates_L-2.565.json`, about 5.5 minutes per replicate on 2 idle
cores on 2026-12-24). A file whose settings differ from the run's is not resumed. Wall times:
`wall_s` of each replicate in the file.
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.stats import chi2

from benchmarks import _common
from benchmarks.fits import fit_lab

ROOT = Path(__file__).resolve().parents[2]
# Issue 30's candidate: central differences (5 parameter sets per step for k, gamma, where
# fit_lab.FULL's Smoothed with 6 pairs runs 13) and 16 steps instead of 24
CENTRAL = {
    **{k: v for k, v in fit_lab.FULL.items() if k not in ("directions", "iterations")},
    "estimator": "central-differences",
    "iterations": 16,
}


def chi2_sf(x: float, dof: int) -> float:
    """P(chi^2_dof > x)."""
    return float(chi2.sf(x, dof))


def summarize(replicates: list[dict]) -> dict:
    out = {}
    names = list(replicates[0]["z"]) if replicates else []
    every = []
    for name in names:
        fitted = [r["z"][name]["fitted"] for r in replicates]
        z = [r["z"][name]["z_total"] for r in replicates if r["z"][name]["z_total"] is not None]
        every += z
        out[name] = {
            "mean": float(np.mean(fitted)),
            "mean_z": float(np.mean(z)),
            "mean_z_stderr": float(np.std(z, ddof=1) / math.sqrt(len(z))) if len(z) > 1 else None,
            "sum_z2": float(np.sum(np.square(z))),
            "n": len(z),
            "p": chi2_sf(float(np.sum(np.square(z))), len(z)),
        }
    if every:
        out["all"] = {
            "rms_z": float(np.sqrt(np.mean(np.square(every)))),
            "sum_z2": float(np.sum(np.square(every))),
            "n": len(every),
            "p": chi2_sf(float(np.sum(np.square(every))), len(every)),
        }
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--limit", type=float, default=fit_lab.LIMIT, help="the lab's detection limit, in its units"
    )
    parser.add_argument("--replicates", default="0:7", help="a range first:last+1")
    parser.add_argument("--out", default=None)
    parser.add_argument(
        "--settings",
        choices=("full", "central"),
        default="full",
        help="the fit: fit_lab.FULL's (Smoothed, 6 pairs, 24 steps) or central differences "
        "with 16 steps (issue 30)",
    )
    args = parser.parse_args(argv)
    first, last = (int(x) for x in args.replicates.split(":"))
    settings = fit_lab.FULL if args.settings == "full" else CENTRAL
    suffix = f"_{settings['estimator']}" if "estimator" in settings else ""
    out = Path(
        args.out
        or ROOT / "benchmarks" / "results" / f"fit_lab_replicates_L{args.limit:g}{suffix}.json"
    )
    saved = json.loads(out.read_text()) if out.exists() else {}
    if saved and saved["limit"] != args.limit:
        raise SystemExit(f"{out} holds replicates at L = {saved['limit']}, not {args.limit}")
    if saved and saved["settings"] != settings:
        raise SystemExit(
            f"{out} holds replicates with other settings ({saved['settings']}); give another --out"
        )
    done = {r["replicate"]: r for r in saved.get("replicates", [])}
    truth = {**fit_lab.TRUTH, "magnitude_offset": fit_lab.OFFSET}
    machine = _common.machine()
    with tempfile.TemporaryDirectory(dir=ROOT / "benchmarks" / "results") as scratch:
        for r in range(first, last):
            if r in done:
                continue
            start = time.perf_counter()
            curve, result = Path(scratch) / f"single_{r}.csv", Path(scratch) / f"single_{r}.json"
            info = fit_lab.make_curve(settings, fit_lab.TRUTH, 500 + r, curve, args.limit)
            fit_lab.run_cli(
                [
                    "fit",
                    "--target",
                    str(curve),
                    "--params",
                    "k,gamma",
                    "--init",
                    ",".join(f"{n}={v:g}" for n, v in fit_lab.INIT.items()),
                    "--out",
                    str(result),
                    *fit_lab.fit_flags(settings, 1 + r, r),
                ]
            )
            fit = json.loads(result.read_text())
            done[r] = {
                "replicate": r,
                "curve": info,
                "z": fit_lab.z_scores(fit, truth),
                "params": fit["params"],
                "total_stderr": fit["total_stderr"],
                "stderr": fit["stderr"],
                "warnings": fit.get("warnings", []),
                "steps": [
                    {k: h.get(k) for k in ("theta", "offset", "loss")}
                    for h in fit.get("history", [])
                ],
                "wall_s": time.perf_counter() - start,
            }
            fit_lab.log(
                f"replicate {r}: "
                + ", ".join(
                    f"{n} {z['fitted']:.4g} (z {z['z_total']:+.2f})"
                    if z["z_total"] is not None
                    else f"{n} undetermined"
                    for n, z in done[r]["z"].items()
                )
            )
            replicates = [done[k] for k in sorted(done)]
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(
                json.dumps(
                    {
                        "limit": args.limit,
                        "settings": settings,
                        "truth": truth,
                        "machine": machine,
                        "version": fit_lab.source_version(),
                        "replicates": replicates,
                        "summary": summarize(replicates),
                    },
                    indent=1,
                )
            )
    replicates = [done[k] for k in sorted(done)]
    summary = summarize(replicates)
    print(f"\nL = {args.limit:g}, {len(replicates)} replicates ({out})")
    for name, row in summary.items():
        if name == "all":
            print(
                f"all {row['n']} z-scores: rms z {row['rms_z']:.2f}, sum z^2 "
                f"{row['sum_z2']:.1f} (p = {row['p']:.2f})"
            )
        else:
            se = "" if row["mean_z_stderr"] is None else f" +/- {row['mean_z_stderr']:.2f}"
            print(
                f"{name}: mean {row['mean']:.4g} (truth {truth[name]:g}), mean z "
                f"{row['mean_z']:+.2f}{se}, sum z^2 {row['sum_z2']:.1f} for {row['n']} "
                f"(p = {row['p']:.2f})"
            )


if __name__ == "__main__":
    main()
