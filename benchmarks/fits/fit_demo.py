"""Fitting demonstration through the command line: recover (k, gamma) from a synthetic ln P(mu)
curve, then ask which parameters give the paper's b = 1.0 and b = 0.65.

1. **Recovery.** A target curve (smoothed ln P at 17 magnitudes, with bootstrap sigma) is generated
   from an ensemble at k = 272, gamma = 3.24 (8.8 % and 8 % above the standard set) on its own
   potentials. `jaxslip fit --target curve.csv --params k,gamma --init k=250,gamma=3` is not told
   those values and fits on other potentials.
2. **b = 0.65 and b = 1.0.** `jaxslip fit --target-b B --params s1,s2,k,gamma` from the standard
   set (one b cannot fix four parameters: the fit finds *a* point of the level set, if it is
   reachable).

Writes the curve, the fits' JSON and plots into `--out-dir` (default docs/fits) and docs/fits.md.
Usage: `python -m benchmarks.fits.fit_demo [--quick] [--out-dir DIR] [--report docs/fits.md]`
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
from jaxslip._gradients._ensemble import Ensemble
from jaxslip._gradients._ensemble_statistics import SmoothedLogDensity
from jaxslip._gradients._estimators._base import estimate_value
from jaxslip._fit._targets import write_target_curve

ROOT = Path(__file__).resolve().parents[2]
TRUTH = {"k": 272.0, "gamma": 3.24}
POINTS = np.arange(-6.25, 1.76, 0.5)
FULL = {
    "N": 50,
    "target_realizations": 24,
    "target_cycles": 6.0,
    "realizations": 8,
    "cycles": 2.0,
    "burn": 15.0,
    "recovery_iterations": 40,
    "b_iterations": 20,
    "scan_realizations": 8,
    "scan_cycles": 3.0,
}
QUICK = {
    "N": 16,
    "target_realizations": 6,
    "target_cycles": 1.0,
    "realizations": 4,
    "cycles": 0.5,
    "burn": 2.0,
    "recovery_iterations": 3,
    "b_iterations": 2,
    "scan_realizations": 2,
    "scan_cycles": 0.5,
}
# Candidate parameter sets (s1, s2, k, gamma) for the b level sets: along k and gamma from the
# standard set, and combinations in the directions in which b rises (docs/gradients.md).
CANDIDATES = [
    (60, 20, 250, 3),
    (60, 20, 400, 3),
    (60, 20, 600, 3),
    (60, 20, 900, 3),
    (60, 20, 1300, 3),
    (60, 20, 250, 2),
    (60, 20, 250, 1.5),
    (60, 20, 250, 1),
    (60, 20, 250, 0.7),
    (60, 20, 320, 5),
    (60, 20, 400, 1.5),
    (30, 20, 400, 1),
    (30, 10, 400, 1.5),
    (30, 20, 400, 3),
    (60, 10, 400, 3),
    (20, 20, 400, 1.5),
    (60, 40, 400, 3),
    (30, 40, 400, 1.5),
    (45, 30, 350, 2),
]


def source_version() -> str:
    """The commit the figures come from (and whether the tree had local changes)."""
    import subprocess

    def git(*args):
        return subprocess.run(
            ["git", *args], cwd=ROOT, capture_output=True, text=True, check=False
        ).stdout

    commit = git("rev-parse", "--short", "HEAD").strip() or "unknown"
    dirty = bool(git("status", "--porcelain", "--untracked-files=no", "jaxslip").strip())
    return f"jaxslip {jaxslip.__version__} at commit {commit}" + (
        " with local changes to jaxslip/" if dirty else ""
    )


def log(message):
    print(f"[{time.strftime('%H:%M:%S')}] {message}", flush=True)


def make_target(settings, out_dir: Path) -> Path:
    ensemble = Ensemble.prepare(
        jaxslip.Params(**TRUTH),
        jaxslip.Chain(n_blocks=settings["N"]),
        realizations=settings["target_realizations"],
        burn_cycles=settings["burn"],
        relax_cycles=1.0,
        cycles=settings["target_cycles"],
        seed=500,
        horizon_cycles=50.0,
    )
    statistic = SmoothedLogDensity(points=POINTS)
    value, stderr, run = estimate_value(statistic, ensemble, ("k", "gamma"), None)
    keep = np.isfinite(value) & np.isfinite(stderr) & (stderr > 0)
    log(f"target: {len(run.events)} events, {keep.sum()} of {POINTS.size} points usable")
    return write_target_curve(
        out_dir / "target_curve.csv", POINTS[keep], value[keep], np.maximum(stderr[keep], 0.02)
    )


def scan_candidates(settings):
    """b at every candidate, one batched run with common random numbers."""
    import jax.numpy as jnp

    from jaxslip._gradients._ensemble_statistics import MaximumLikelihoodB
    from jaxslip._gradients._estimators._base import set_summaries

    ensemble = Ensemble.prepare(
        jaxslip.Params(),
        jaxslip.Chain(n_blocks=settings["N"]),
        realizations=settings["scan_realizations"],
        burn_cycles=settings["burn"],
        relax_cycles=2.0,
        cycles=settings["scan_cycles"],
        seed=600,
        horizon_cycles=50.0,
    )
    columns = np.asarray(CANDIDATES, float).T
    params = jaxslip.Params(
        s1=jnp.asarray(columns[0]),
        s2=jnp.asarray(columns[1]),
        k=jnp.asarray(columns[2]),
        gamma=jnp.asarray(columns[3]),
    )
    run = ensemble.run(params)
    statistic = MaximumLikelihoodB()
    summaries = set_summaries(statistic, run, ensemble.cycle_steps)
    values = statistic.finalize_many(summaries.sum(axis=1))
    rng = np.random.default_rng(0)
    picks = rng.integers(0, ensemble.realizations, (200, ensemble.realizations))
    counts = np.stack([np.bincount(p, minlength=ensemble.realizations) for p in picks])
    boot = statistic.finalize_many(np.einsum("br,srk->bsk", counts.astype(float), summaries))
    log(f"scanned {len(CANDIDATES)} candidates: highest b {np.nanmax(values):.3f}")
    return values, np.nanstd(boot, axis=0, ddof=1), summaries.sum(axis=1)[:, 0]


def run_cli(arguments):
    log("jaxslip " + " ".join(arguments))
    status = cli(arguments)
    if status != 0:
        raise SystemExit(f"jaxslip fit exited with status {status}")


def common_flags(settings, iterations):
    return [
        "--N",
        str(settings["N"]),
        "--realizations",
        str(settings["realizations"]),
        "--cycles",
        str(settings["cycles"]),
        "--burn-cycles",
        str(settings["burn"]),
        "--relax-cycles",
        "1",
        "--iterations",
        str(iterations),
        "--quiet",
    ]


def describe(fit: dict) -> str:
    params = ", ".join(
        f"{n} = {v:.4g}" + ("" if fit["stderr"].get(n) is None else f" +/- {fit['stderr'][n]:.2g}")
        for n, v in fit["params"].items()
    )
    return params


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--out-dir", default=str(ROOT / "docs" / "fits"))
    parser.add_argument("--report", default=str(ROOT / "docs/fits.md"))
    parser.add_argument(
        "--render-only",
        action="store_true",
        help="rewrite the report from the files of the last run in --out-dir",
    )
    args = parser.parse_args(argv)
    if args.render_only:
        return rerender(Path(args.out_dir), Path(args.report))
    settings = QUICK if args.quick else FULL
    out_dir = Path(args.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    load = os.getloadavg()[0]
    version = source_version()
    curve = make_target(settings, out_dir)
    run_cli(
        [
            "fit",
            "--target",
            str(curve),
            "--curve-binning",
            "smoothed",
            "--params",
            "k,gamma",
            "--init",
            "k=250,gamma=3",
            "--directions",
            "4",
            "--scale",
            "0.1",
            "--seed",
            "1",
            "--optimizer",
            "adam",
            "--out",
            str(out_dir / "recovery.json"),
            *common_flags(settings, settings["recovery_iterations"]),
        ]
    )
    b_fits = {}
    for b in (0.65, 1.0):
        name = f"b{round(100 * b):03d}"
        run_cli(
            [
                "fit",
                "--target-b",
                str(b),
                "--params",
                "s1,s2,k,gamma",
                "--directions",
                "5",
                "--scale",
                "0.1",
                "--seed",
                "2",
                "--optimizer",
                "adam",
                "--learning-rate",
                "0.1",
                "--out",
                str(out_dir / f"{name}.json"),
                *common_flags(settings, settings["b_iterations"]),
            ]
        )
        b_fits[b] = json.loads((out_dir / f"{name}.json").read_text())
    recovery = json.loads((out_dir / "recovery.json").read_text())
    scan = scan_candidates(settings)
    usage = resource.getrusage(resource.RUSAGE_SELF)
    cpu = (usage.ru_utime + usage.ru_stime) / 60
    wall = (time.perf_counter() - start) / 60
    (out_dir / "candidates.json").write_text(
        json.dumps(
            {
                "candidates": CANDIDATES,
                "b": np.asarray(scan[0]).tolist(),
                "stderr": np.asarray(scan[1]).tolist(),
                "events": np.asarray(scan[2]).tolist(),
                "quick": args.quick,
                "wall_min": wall,
                "cpu_min": cpu,
                "load": load,
                "version": version,
            },
            indent=1,
        )
    )
    report = render(settings, recovery, b_fits, scan, out_dir, wall, cpu, load, args.quick, version)
    write_report(Path(args.report), report)
    log(f"wrote {args.report} ({wall:.1f} min wall, {cpu:.1f} min CPU)")


def rerender(out_dir: Path, report: Path) -> None:
    """The report from the saved files of the last run (after a change of wording)."""
    saved = json.loads((out_dir / "candidates.json").read_text())
    recovery = json.loads((out_dir / "recovery.json").read_text())
    b_fits = {
        b: json.loads((out_dir / f"b{round(100 * b):03d}.json").read_text()) for b in (0.65, 1.0)
    }
    scan = (np.asarray(saved["b"]), np.asarray(saved["stderr"]), np.asarray(saved["events"]))
    settings = QUICK if saved["quick"] else FULL
    write_report(
        report,
        render(
            settings,
            recovery,
            b_fits,
            scan,
            out_dir,
            saved["wall_min"],
            saved["cpu_min"],
            saved["load"],
            saved["quick"],
            saved.get("version", "unrecorded"),
        ),
    )
    log(f"rewrote {report}")


def write_report(path: Path, report: str) -> None:
    """Write docs/fits.md: this script's part, then everything of the old file from the section
    `fit_lab.py` writes (between its markers) on, which other scripts and hands keep."""
    begin = "<!-- fit_lab.py: begin -->"
    old = path.read_text() if path.exists() else ""
    if begin in old:
        report = report.rstrip("\n") + "\n\n" + begin + old.split(begin, 1)[1]
    path.write_text(report)


def render(settings, recovery, b_fits, scan, out_dir, wall, cpu, load, quick, version) -> str:
    rel = os.path.relpath(out_dir, ROOT)
    lines = [
        "# Fits: recovering parameters, and the paper's b values",
        "",
        "Written by `benchmarks/fits/fit_demo.py`"
        + (" **--quick** (a smoke test, no conclusions)" if quick else "")
        + f"; files in "
        f"`{rel}/`. Wall time {wall:.1f} min, CPU time {cpu:.1f} min (load average "
        f"{load:.1f} on 2 shared cores); {version}.",
        "",
        (
            f"Every fit: N = {settings['N']}, {settings['realizations']} realizations "
            f"(potentials other than the target's), burn-in {settings['burn']:g} cycles at the "
            f"initial parameters, then per step 1 relaxation cycle and {settings['cycles']:g} "
            "collected cycles from the previous step's state; gradients: "
            f"{recovery['estimator']}; the curve: {recovery['optimizer']} on ln theta, "
            f"{recovery['steps']} steps; b: {next(iter(b_fits.values()))['optimizer']} "
            f"(learning rate 0.1), {next(iter(b_fits.values()))['steps']} steps; the last half "
            "of the iterates averaged."
        ),
        "",
        "## Recovery from a synthetic curve",
        "",
        (
            f"Target: smoothed ln P at mu = {POINTS[0]:g} .. {POINTS[-1]:g} from an ensemble of "
            f"{settings['target_realizations']} realizations x {settings['target_cycles']:g} "
            f"cycles at k = {TRUTH['k']:g}, gamma = {TRUTH['gamma']:g}; the fit starts at "
            "k = 250, gamma = 3."
        ),
        "",
        "| | k | gamma |",
        "|---|---|---|",
        f"| truth (not told) | {TRUTH['k']:g} | {TRUTH['gamma']:g} |",
        "| start | 250 | 3 |",
    ]
    p, s, sd = recovery["params"], recovery["stderr"], recovery["iterate_sd"]
    lines.append(
        f"| fitted | {p['k']:.4g} +/- {fmt(s['k'])} | {p['gamma']:.4g} +/- {fmt(s['gamma'])} |"
    )
    lines.append(f"| iterate spread (sd of the mean) | {fmt(sd['k'])} | {fmt(sd['gamma'])} |")
    err = {n: (p[n] - TRUTH[n]) / TRUTH[n] for n in TRUTH}
    losses = recovery["loss_history"]
    lines += [
        "",
        (
            f"Relative error of the fit: k {100 * err['k']:+.1f} %, gamma "
            f"{100 * err['gamma']:+.1f} %. Loss {fmt(losses[0])} at the start, "
            f"{fmt(np.mean([x for x in losses[-5:] if x is not None]))} over the last 5 steps "
            "(chi^2: squared residuals over sigma^2 plus the model's sampling variance, summed"
            + (
                "; the start is already near the noise floor of one step's ensemble, so the "
                "loss history is flat and the gradient carries the fit"
                if np.mean([x for x in losses[-5:] if x is not None]) > 0.7 * losses[0]
                else ""
            )
            + f"). Plot: `{rel}/recovery.png`."
        ),
    ]
    if recovery["notes"]:
        lines.append(f"Notes: {recovery['notes']}.")
    lines += [
        "",
        "## Which parameters give b = 1.0 and b = 0.65?",
        "",
        (
            "b is the maximum-likelihood slope on mu in [-5.5, -1] (natural-log magnitude), as "
            "in docs/gradients.md, where b is about 0.24 at the standard set and 0.39 at k = 320, "
            "gamma = 5."
        ),
        "",
        "| target b | fitted s1, s2, k, gamma | b at the fit | highest b seen | notes |",
        "|---|---|---|---|---|",
    ]
    for b, fit in b_fits.items():
        values = [h["value"] for h in fit["history"] if h["value"] is not None]
        best = max(values) if values else float("nan")
        lines.append(
            f"| {b:g} | {describe(fit)} | {fmt(fit['fitted_value'])} +/- "
            f"{fmt(fit['fitted_value_stderr'])} | {fmt(best)} | {fit['notes']} |"
        )
    values, errors, counts = scan
    best_fit = max(
        (
            (h["value"], h["value_stderr"], h["theta"], b)
            for b, fit in b_fits.items()
            for h in fit["history"]
            if h["value"] is not None
        ),
        key=lambda t: t[0],
    )
    best = int(np.nanargmax(values))
    ceiling = max(best_fit[0] + 2 * best_fit[1], values[best] + 2 * errors[best])
    lines += [
        "",
        (
            f"Highest b along the fits: {best_fit[0]:.3f} +/- {best_fit[1]:.3f} at (s1, s2, "
            f"k, gamma) = ({', '.join(f'{x:.4g}' for x in best_fit[2])}); highest b at the "
            f"candidates below: {values[best]:.3f} +/- {errors[best]:.3f} at "
            f"{CANDIDATES[best]}."
        ),
    ]
    if ceiling < 0.65:
        later = [
            h["value"]
            for fit in b_fits.values()
            for h in fit["history"][3:]
            if h["value"] is not None
        ]
        first = b_fits[min(b_fits)]
        names = list(first["params"])
        start = np.asarray(first["history"][0]["theta"])
        end = np.asarray([first["params"][n] for n in names])
        moved = int(np.argmax(np.abs(np.log(end / start))))
        lines += [
            "",
            (
                f"**Answer: neither b = 0.65 nor b = 1.0 is reached.** Over the region the "
                f"fits and the candidates explored, b stays below about {ceiling:.2f} (the "
                "highest estimate plus two standard errors). After their first three steps "
                f"the fits' b wanders between {min(later):.2f} and {max(later):.2f} "
                "without approaching the target: near b's maximum the loss "
                "(b - target)^2 has no zero, its gradient is small against the "
                "estimator's noise, and the parameters drift along the plateau (the "
                f"largest move: {names[moved]} {start[moved]:.4g} -> {end[moved]:.4g}). "
                "With b defined as here, no parameters giving the paper's values were "
                "found; the fits and the candidates cover "
                + ", ".join(f"{n} {lo:.4g}-{hi:.4g}" for n, lo, hi in _explored(b_fits))
                + ", not the whole box of physical parameters, so this is evidence, not "
                "proof, that none exist. The gap to the paper is then a property of the "
                "simulated event statistics (or of the definition of b), not of the fit."
            ),
        ]
    lines += [
        "",
        (
            f"b at candidate parameter sets (one batched run: "
            f"{settings['scan_realizations']} realizations x {settings['scan_cycles']:g} cycles "
            "after 2 relaxation cycles, common random numbers, bootstrap errors over "
            "realizations):"
        ),
        "",
        "| s1 | s2 | k | gamma | b | events in the window |",
        "|---|---|---|---|---|---|",
    ]
    for (s1, s2, k, gamma), b, e, n in zip(CANDIDATES, values, errors, counts):
        lines.append(f"| {s1:g} | {s2:g} | {k:g} | {gamma:g} | {b:.3f} +/- {e:.3f} | {int(n)} |")
    return "\n".join(lines) + "\n"


def _explored(b_fits):
    """Range of each parameter over the candidates and the fits' paths."""
    points = [list(c) for c in CANDIDATES]
    points += [h["theta"] for fit in b_fits.values() for h in fit["history"]]
    points = np.asarray(points, float)
    return [
        (n, points[:, i].min(), points[:, i].max())
        for i, n in enumerate(("s1", "s2", "k", "gamma"))
    ]


def fmt(x, digits=3):
    if x is None:
        return "n/a"
    return f"{float(x):.{digits}g}"


if __name__ == "__main__":
    main()
