"""Fitting demonstration through the command line: recover (k, gamma) from a synthetic ln P(mu)
curve, then ask which parameters give the paper's b = 1.0 and b = 0.65.

1. **Recovery.** A target curve (smoothed ln P at 17 magnitudes, with bootstrap sigma) is generated
   from an ensemble at k = 272, gamma = 3.24 (8.8 % and 8 % above the standard set) on its own
   potentials. `jaxslip fit --target curve.csv --params k,gamma --init k=250,gamma=3` is not told
   those values and fits on other potentials.
2. **b = 0.65 and b = 1.0.** `jaxslip fit --target-b B --params s1,s2,k,gamma` from the standard
   set (one b cannot fix four parameters: the fit finds *a* point of the level set, if it is
   reachable).

Writes the curve, the fits' JSON and plots into `--out-dir` (default docs/fits) and FITS.md.
Usage: `python benchmarks/fit_demo.py [--quick] [--out-dir DIR] [--report FITS.md]`
Full run: about 10-12 minutes of CPU; --quick: N = 16, a few steps (a smoke test).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import time
from pathlib import Path

import numpy as np

import jaxslip
from jaxslip._cli import main as cli
from jaxslip._ensemble import Ensemble
from jaxslip._ensemble_statistics import SmoothedLogDensity
from jaxslip._estimator import estimate_value
from jaxslip._fit_target import write_target_curve

ROOT = Path(__file__).resolve().parent.parent
TRUTH = {"k": 272.0, "gamma": 3.24}
POINTS = np.arange(-6.25, 1.76, 0.5)
FULL = {"N": 50, "target_realizations": 24, "target_cycles": 6.0, "realizations": 8,
        "cycles": 2.0, "burn": 15.0, "recovery_iterations": 20, "b_iterations": 12}
QUICK = {"N": 16, "target_realizations": 6, "target_cycles": 1.0, "realizations": 4,
         "cycles": 0.5, "burn": 2.0, "recovery_iterations": 3, "b_iterations": 2}


def log(message):
    print(f"[{time.strftime('%H:%M:%S')}] {message}", flush=True)


def make_target(settings, out_dir: Path) -> Path:
    ensemble = Ensemble.prepare(jaxslip.Params(**TRUTH), jaxslip.Chain(n_blocks=settings["N"]),
                                realizations=settings["target_realizations"],
                                burn_cycles=settings["burn"], relax_cycles=1.0,
                                cycles=settings["target_cycles"], seed=500, horizon_cycles=50.0)
    statistic = SmoothedLogDensity(points=POINTS)
    value, stderr, run = estimate_value(statistic, ensemble, ("k", "gamma"), None)
    keep = np.isfinite(value) & np.isfinite(stderr) & (stderr > 0)
    log(f"target: {len(run.events)} events, {keep.sum()} of {POINTS.size} points usable")
    return write_target_curve(out_dir / "target_curve.csv", POINTS[keep], value[keep],
                              np.maximum(stderr[keep], 0.02))


def run_cli(arguments):
    log("jaxslip " + " ".join(arguments))
    status = cli(arguments)
    if status != 0:
        raise SystemExit(f"jaxslip fit exited with status {status}")


def common_flags(settings, iterations):
    return ["--N", str(settings["N"]), "--realizations", str(settings["realizations"]),
            "--cycles", str(settings["cycles"]), "--burn-cycles", str(settings["burn"]),
            "--relax-cycles", "1", "--iterations", str(iterations), "--quiet"]


def describe(fit: dict) -> str:
    params = ", ".join(f"{n} = {v:.4g}" + ("" if fit["stderr"].get(n) is None
                                           else f" +/- {fit['stderr'][n]:.2g}")
                       for n, v in fit["params"].items())
    return params


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--out-dir", default=str(ROOT / "docs" / "fits"))
    parser.add_argument("--report", default=str(ROOT / "FITS.md"))
    args = parser.parse_args(argv)
    settings = QUICK if args.quick else FULL
    out_dir = Path(args.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    load = os.getloadavg()[0]
    curve = make_target(settings, out_dir)
    run_cli(["fit", "--target", str(curve), "--params", "k,gamma", "--init", "k=250,gamma=3",
             "--directions", "4", "--scale", "0.1", "--seed", "1",
             "--out", str(out_dir / "recovery.json"),
             *common_flags(settings, settings["recovery_iterations"])])
    b_fits = {}
    for b in (0.65, 1.0):
        name = f"b{int(round(100 * b)):03d}"
        run_cli(["fit", "--target-b", str(b), "--params", "s1,s2,k,gamma", "--directions", "5",
                 "--scale", "0.1", "--seed", "2", "--out", str(out_dir / f"{name}.json"),
                 *common_flags(settings, settings["b_iterations"])])
        b_fits[b] = json.loads((out_dir / f"{name}.json").read_text())
    recovery = json.loads((out_dir / "recovery.json").read_text())
    usage = resource.getrusage(resource.RUSAGE_SELF)
    cpu = (usage.ru_utime + usage.ru_stime) / 60
    wall = (time.perf_counter() - start) / 60
    report = render(settings, recovery, b_fits, out_dir, wall, cpu, load, args.quick)
    Path(args.report).write_text(report)
    log(f"wrote {args.report} ({wall:.1f} min wall, {cpu:.1f} min CPU)")


def render(settings, recovery, b_fits, out_dir, wall, cpu, load, quick) -> str:
    rel = os.path.relpath(out_dir, ROOT)
    lines = ["# Fits: recovering parameters, and the paper's b values", "",
             "Written by `benchmarks/fit_demo.py`"
             + (" **--quick** (a smoke test, no conclusions)" if quick else "") + f"; files in "
             f"`{rel}/`. Wall time {wall:.1f} min, CPU time {cpu:.1f} min (load average "
             f"{load:.1f} on 2 shared cores).", "",
             f"Every fit: N = {settings['N']}, {settings['realizations']} realizations (potentials "
             f"other than the target's), burn-in {settings['burn']:g} cycles at the initial "
             f"parameters, then per step 1 relaxation cycle and {settings['cycles']:g} collected "
             "cycles from the previous step's state; `Smoothed` gradients (relative scale 0.1, "
             "4-5 antithetic pairs), Adam (learning rate 0.05) on ln theta, the last half of "
             "the iterates averaged.", "",
             "## Recovery from a synthetic curve", "",
             f"Target: smoothed ln P at mu = {POINTS[0]:g} .. {POINTS[-1]:g} from an ensemble of "
             f"{settings['target_realizations']} realizations x {settings['target_cycles']:g} "
             f"cycles at k = {TRUTH['k']:g}, gamma = {TRUTH['gamma']:g}; the fit starts at "
             "k = 250, gamma = 3.", "",
             "| | k | gamma |", "|---|---|---|",
             f"| truth (not told) | {TRUTH['k']:g} | {TRUTH['gamma']:g} |",
             "| start | 250 | 3 |"]
    p, s, sd = recovery["params"], recovery["stderr"], recovery["iterate_sd"]
    lines.append(f"| fitted | {p['k']:.4g} +/- {fmt(s['k'])} | {p['gamma']:.4g} +/- "
                 f"{fmt(s['gamma'])} |")
    lines.append(f"| iterate spread (sd of the mean) | {fmt(sd['k'])} | {fmt(sd['gamma'])} |")
    err = {n: (p[n] - TRUTH[n]) / TRUTH[n] for n in TRUTH}
    losses = recovery["loss_history"]
    lines += ["", f"Relative error of the fit: k {100 * err['k']:+.1f} %, gamma "
              f"{100 * err['gamma']:+.1f} %. Loss {fmt(losses[0])} at the start, "
              f"{fmt(np.mean([x for x in losses[-5:] if x is not None]))} over the last 5 steps "
              f"(mean square residual in units of the target's sigma). Plot: `{rel}/recovery.png`"
              "."]
    if recovery["notes"]:
        lines.append(f"Notes: {recovery['notes']}.")
    lines += ["", "## Which parameters give b = 1.0 and b = 0.65?", "",
              "b is the maximum-likelihood slope on mu in [-5.5, -1] (natural-log magnitude), as "
              "in GRADIENTS.md, where b = 0.24 at the standard set and 0.39 at k = 320, "
              "gamma = 5.", "",
              "| target b | fitted s1, s2, k, gamma | b at the fit | highest b seen | notes |",
              "|---|---|---|---|---|"]
    for b, fit in b_fits.items():
        values = [h["value"] for h in fit["history"] if h["value"] is not None]
        best = max(values) if values else float("nan")
        lines.append(f"| {b:g} | {describe(fit)} | {fmt(fit['fitted_value'])} +/- "
                     f"{fmt(fit['fitted_value_stderr'])} | {fmt(best)} | {fit['notes']} |")
    return "\n".join(lines) + "\n"


def fmt(x, digits=3):
    if x is None:
        return "n/a"
    return f"{float(x):.{digits}g}"


if __name__ == "__main__":
    main()
