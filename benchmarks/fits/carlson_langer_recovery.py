"""Does `jaxslip.fit_carlson_langer` recover a known alpha within its reported errors (issue 28)?

The truth: the Carlson-Langer chain (N = 16, free ends, the 1991 set, alpha = 2.0) over 8
initial states x 40 plate units (seed 100), made into a lab's curve (`jaxslip.lab_curve`: the
lab's unit mu_lab = mu_model + 1, detection limit -5, bins of 0.5, observed normalization, the
offset free). The fit: alpha alone (sigma fixed), from `--start` (2.4), runs of 4 initial states
x 10 plate units after 5, h = 0.2, `--steps` steps, fit seed s. The fit is told nothing of the
truth's initial states.

Two variants, to show what stopped the first version of the fit short of the truth:

- `new`: the fit as it ships (new initial states at every step, the residuals of the last 4
  steps pooled, the median of their Jacobians, `_stages.path_errors`);
- `same-states`: the same fit, but every run on the initial states of the fit's seed (common
  random numbers across steps, as the first version had them): `simulate`'s seed is replaced by
  the fit's own for every step and the final run.

Writes one JSON (`--out`), rewritten after each fit; a rerun with the same `--out` skips the
(variant, seed) pairs already there. Prints per fit the path of alpha, the result, its errors and
z = (alpha - 2) / total error; and per variant the mean z, sum z^2 and its chi^2 probability.

Usage: `python -m benchmarks.fits.carlson_langer_recovery --variant new --seeds 0:4
[--steps 12] [--out benchmarks/results/carlson_langer_recovery.json]`. About 5-8 minutes of
wall time per fit on the shared 2-core VM (320 s of CPU at 12 steps).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
from scipy.stats import chi2

from benchmarks import _common

TRUTH_ALPHA = 2.0
CHAIN_N = 16


def truth_curve():
    import jaxslip

    chain = jaxslip.Chain(n_blocks=CHAIN_N, initial=jaxslip.RandomOffsets(0.002))
    run = jaxslip.simulate(
        jaxslip.CarlsonLangerParams(alpha=TRUTH_ALPHA),
        chain,
        cycles=40,
        burn_cycles=5,
        realizations=8,
        seed=100,
        progress=False,
    )
    target = jaxslip.lab_curve(
        [run.mu[run.member == r] for r in range(8)],
        shift=1.0,
        detection_limit=-5.0,
        bin_width=0.5,
        magnitude_offset=jaxslip.FreeOffset(),
    )
    return chain, target


def fit_once(variant: str, seed: int, steps: int, start: float, chain, target) -> dict:
    import jaxslip
    import jaxslip._fit._carlson_langer._fit as cl_fit

    original = cl_fit.simulate
    if variant == "same-states":  # every run on the fit seed's initial states

        def same_states(*args, **kwargs):
            kwargs["seed"] = seed
            return original(*args, **kwargs)

        cl_fit.simulate = same_states
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        result = jaxslip.fit_carlson_langer(
            target,
            names=("alpha",),
            init=jaxslip.CarlsonLangerParams(alpha=start),
            chain=chain,
            realizations=4,
            cycles=10,
            burn_cycles=5,
            steps=steps,
            relative_step=0.2,
            seed=seed,
            progress=False,
        )
    finally:
        cl_fit.simulate = original
    alpha, total = result.params["alpha"], result.total_stderr["alpha"]
    return {
        "variant": variant,
        "seed": seed,
        "steps": steps,
        "start": start,
        "alpha": alpha,
        "stderr": result.stderr,
        "iterate_sd": result.iterate_sd,
        "total_stderr": result.total_stderr,
        "z": (alpha - TRUTH_ALPHA) / total,
        "offset": result.params["magnitude_offset"],
        "z_offset": (result.params["magnitude_offset"] - 1.0)
        / result.total_stderr["magnitude_offset"],
        "chi2": result.chi2,
        "dof": result.dof,
        "noise_share": result.noise_share,
        "path_alpha": [h["theta"][0] for h in result.history],
        "path_offset": [h["offset"] for h in result.history],
        "path_loss": [h["loss"] for h in result.history],
        "warnings": list(result.warnings),
        "wall_s": time.perf_counter() - t0,
        "cpu_s": time.process_time() - c0,
    }


def summarize(fits: list[dict]) -> dict:
    out = {}
    for variant in sorted({f["variant"] for f in fits}):
        z = [f["z"] for f in fits if f["variant"] == variant]
        out[variant] = {
            "n": len(z),
            "mean_alpha": float(np.mean([f["alpha"] for f in fits if f["variant"] == variant])),
            "mean_z": float(np.mean(z)),
            "sum_z2": float(np.sum(np.square(z))),
            "p": float(chi2.sf(float(np.sum(np.square(z))), len(z))),
            "within_1": int(sum(abs(v) < 1 for v in z)),
            "within_2": int(sum(abs(v) < 2 for v in z)),
        }
    return out


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variant", choices=("new", "same-states"), default="new")
    parser.add_argument("--seeds", default="0:4", help="fit seeds, a:b (default 0:4)")
    parser.add_argument("--steps", type=int, default=12)
    parser.add_argument("--start", type=float, default=2.4)
    parser.add_argument("--out", default=str(_common.RESULTS / "carlson_langer_recovery.json"))
    args = parser.parse_args(argv)
    lo, hi = (int(x) for x in args.seeds.split(":"))
    path = Path(args.out)
    record = json.loads(path.read_text()) if path.exists() else {"fits": []}
    record["machine"] = _common.machine()
    record["command"] = "python -m benchmarks.fits.carlson_langer_recovery " + " ".join(
        argv if argv is not None else sys.argv[1:]
    )
    chain, target = truth_curve()
    for seed in range(lo, hi):
        done = [
            f
            for f in record["fits"]
            if (f["variant"], f["seed"], f["steps"], f["start"])
            == (args.variant, seed, args.steps, args.start)
        ]
        if done:
            continue
        fit = fit_once(args.variant, seed, args.steps, args.start, chain, target)
        fit["load"] = _common.load_average()
        record["fits"].append(fit)
        record["summary"] = summarize(record["fits"])
        path.write_text(json.dumps(record, indent=1))
        print(
            f"{args.variant} seed {seed}: alpha {fit['alpha']:.3f} +/- "
            f"{fit['total_stderr']['alpha']:.3f} (curvature {fit['stderr']['alpha']:.3f}, "
            f"iterates {fit['iterate_sd']['alpha']:.3f}), z = {fit['z']:+.2f}; path "
            + " ".join(f"{a:.3f}" for a in fit["path_alpha"])
            + f"; {fit['cpu_s']:.0f} s CPU",
            flush=True,
        )
    for variant, s in record.get("summary", {}).items():
        print(
            f"{variant}: {s['n']} fits, mean alpha {s['mean_alpha']:.3f}, mean z "
            f"{s['mean_z']:+.2f}, sum z^2 {s['sum_z2']:.2f} (p = {s['p']:.2g}), "
            f"|z| < 1: {s['within_1']}, |z| < 2: {s['within_2']}"
        )
    if not math.isfinite(record.get("summary", {}).get(args.variant, {}).get("mean_z", 0.0)):
        raise SystemExit("a z-score is not finite: see the JSON")


if __name__ == "__main__":
    main()
