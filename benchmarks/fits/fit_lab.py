"""Fitting lab curves (issue 14): recover k, gamma and an unknown magnitude unit from a curve made
at hidden parameters, shifted by a known offset, cut below a detection limit and renormalized over
what is left; then the same with two curves at two damping levels.

1. **One curve, replicated.** A target ensemble at the hidden k = 300, gamma = 3.5 (its own
   potentials) makes the events; `jaxslip.lab_curve` shifts them by c = 2.3 (the lab's unit),
   drops everything below the detection limit L = -2.5 (lab units; -4.8 in the model's), bins the
   rest and normalizes by it, with errors from the scatter between the target's realizations.
   `jaxslip fit --target lab.csv --params k,gamma --magnitude-offset free --normalized-over
   observed` starts at k = 250, gamma = 3 on other potentials. Repeated with independent target
   curves and fit ensembles: the z-scores (fit - truth) / error over the replicates test whether
   the reported errors mean what they say (|z| < 2 in 95 % of the cases, rms z ~ 1).
2. **Two curves, two damping levels.** Curves at gamma = 3 and gamma = 5 (the same hidden k and c),
   fitted together: `--target low.csv@gamma=3 --target high.csv@gamma=5 --params k`, the offset
   shared and free.

The first fit of each part also writes its loss profile (`--profile`). Writes the curves, the
fits' JSON and plots into `--out-dir` (default docs/fits/lab) and the section "Lab curves" of
docs/fits.md (between its markers; the rest of docs/fits.md is fit_demo.py's).
Usage: `python -m benchmarks.fits.fit_lab [--quick] [--out-dir DIR] [--report docs/fits.md]`
Full run: about 20-30 minutes of CPU on 2 cores; --quick: N = 16, a few steps (a smoke test).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import time
from pathlib import Path

import numpy as np

import jaxslip
from jaxslip._cli import main as cli

ROOT = Path(__file__).resolve().parents[2]
TRUTH = {"k": 300.0, "gamma": 3.5}
OFFSET = 2.3  # mu_lab = mu_model + OFFSET
LIMIT = -2.5  # the lab's detection limit, in its units
INIT = {"k": 250.0, "gamma": 3.0}
DAMPING = (3.0, 5.0)  # the two curves of part 2
BEGIN, END = "<!-- fit_lab.py: begin -->", "<!-- fit_lab.py: end -->"
FULL = {
    "N": 50,
    "target_realizations": 16,
    "target_cycles": 8.0,
    "burn": 15.0,
    "realizations": 16,
    "cycles": 2.0,
    "relax": 1.0,
    "directions": 6,
    "iterations": 24,
    "replicates": 5,
    "profile_cycles": 4.0,
    "profile_points": 5,
    "min_count": 10,
}
QUICK = {
    "N": 16,
    "target_realizations": 4,
    "target_cycles": 2.0,
    "burn": 2.0,
    "realizations": 4,
    "cycles": 2.0,
    "relax": 0.5,
    "directions": 3,
    "iterations": 2,
    "replicates": 1,
    "profile_cycles": 0.5,
    "profile_points": 3,
    "min_count": 3,
}


def log(message):
    print(f"[{time.strftime('%H:%M:%S')}] {message}", flush=True)


def source_version() -> str:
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


def make_curve(settings, params: dict, seed: int, path: Path, limit: float = LIMIT) -> dict:
    """A lab curve from an ensemble at `params` (its own potentials), detection limit `limit`
    (lab units), written to `path`."""
    ensemble = jaxslip.Ensemble.prepare(
        jaxslip.Params(**params),
        jaxslip.Chain(n_blocks=settings["N"]),
        realizations=settings["target_realizations"],
        burn_cycles=settings["burn"],
        relax_cycles=1.0,
        cycles=settings["target_cycles"],
        seed=seed,
        horizon_cycles=settings["burn"] + settings["target_cycles"] + 20.0,
    )
    run = ensemble.run()
    groups = [run.mu_of(0, r) for r in range(run.realizations)]
    curve = jaxslip.lab_curve(
        groups, shift=OFFSET, detection_limit=limit, min_count=settings["min_count"]
    )
    jaxslip.write_target_curve(path, curve.mu, curve.log_density, curve.sigma)
    below = sum(int(np.sum(g + OFFSET < limit)) for g in groups)
    log(
        f"{path.name}: {len(curve.mu)} points from {len(run.events)} events ({below} below the "
        f"detection limit), mu {curve.mu[0]:g} .. {curve.mu[-1]:g}"
    )
    return {"points": len(curve.mu), "events": len(run.events), "below_limit": below}


def run_cli(arguments):
    log("jaxslip " + " ".join(arguments))
    status = cli(arguments)
    if status != 0:
        raise SystemExit(f"jaxslip fit exited with status {status}")


def fit_flags(settings, seed: int, fit_seed: int) -> list[str]:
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
        str(settings["relax"]),
        # the estimator of the settings (none named: the default, smoothed) and its flag
        *(["--estimator", settings["estimator"]] if "estimator" in settings else []),
        *(["--directions", str(settings["directions"])] if "directions" in settings else []),
        "--iterations",
        str(settings["iterations"]),
        "--seed",
        str(seed),
        "--fit-seed",
        str(fit_seed),
        "--magnitude-offset",
        "free",
        "--normalized-over",
        "observed",
        "--quiet",
    ]


def profile_flags(settings) -> list[str]:
    return [
        "--profile",
        "--profile-points",
        str(settings["profile_points"]),
        "--profile-cycles",
        str(settings["profile_cycles"]),
    ]


def z_scores(fit: dict, truth: dict) -> dict:
    out = {}
    for name, value in truth.items():
        total = fit["total_stderr"].get(name)
        curvature = fit["stderr"].get(name)
        out[name] = {
            "fitted": fit["params"][name],
            "truth": value,
            "z_total": None if not total else (fit["params"][name] - value) / total,
            "z_curvature": None if not curvature else (fit["params"][name] - value) / curvature,
        }
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--out-dir", default=str(ROOT / "docs" / "fits" / "lab"))
    parser.add_argument("--report", default=str(ROOT / "docs/fits.md"))
    args = parser.parse_args(argv)
    settings = QUICK if args.quick else FULL
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    load = os.getloadavg()[0]
    version = source_version()
    truth_single = {**TRUTH, "magnitude_offset": OFFSET}

    single = []
    for r in range(settings["replicates"]):
        curve = out / f"single_{r}.csv"
        info = make_curve(settings, TRUTH, 500 + r, curve)
        result = out / f"single_{r}.json"
        run_cli(
            [
                "fit",
                "--target",
                str(curve),
                "--params",
                "k,gamma",
                "--init",
                ",".join(f"{n}={v:g}" for n, v in INIT.items()),
                "--out",
                str(result),
                *fit_flags(settings, 1 + r, r),
                *(profile_flags(settings) if r == 0 else []),
            ]
        )
        fit = json.loads(result.read_text())
        single.append({"curve": info, "fit": fit, "z": z_scores(fit, truth_single)})
        log(
            f"replicate {r}: "
            + ", ".join(
                f"{n} {z['fitted']:.4g} (z {z['z_total']:+.2f})"
                if z["z_total"] is not None
                else f"{n} undetermined"
                for n, z in single[-1]["z"].items()
            )
        )

    paths = []
    for gamma in DAMPING:
        path = out / f"gamma{gamma:g}.csv"
        make_curve(settings, {"k": TRUTH["k"], "gamma": gamma}, 600 + int(gamma), path)
        paths.append(f"{path}@gamma={gamma:g}")
    result = out / "two_curves.json"
    run_cli(
        [
            "fit",
            *sum((["--target", p] for p in paths), []),
            "--params",
            "k",
            "--init",
            f"k={INIT['k']:g}",
            "--out",
            str(result),
            *fit_flags(settings, 7, 0),
            *profile_flags(settings),
        ]
    )
    two = json.loads(result.read_text())
    two_z = z_scores(two, {"k": TRUTH["k"], "magnitude_offset": OFFSET})

    wall = (time.perf_counter() - start) / 60
    usage = resource.getrusage(resource.RUSAGE_SELF)
    cpu = (usage.ru_utime + usage.ru_stime) / 60
    saved = {
        "settings": settings,
        "truth": truth_single,
        "single": single,
        "two_curves": {"fit": two, "z": two_z},
        "wall_min": wall,
        "cpu_min": cpu,
        "load": load,
        "version": version,
        "quick": args.quick,
    }
    (out / "results.json").write_text(json.dumps(saved, indent=1))
    write_section(Path(args.report), render(saved, out))
    log(f"wrote {args.report} ({wall:.1f} min wall, {cpu:.1f} min CPU)")


def fmt(x, digits=3):
    return (
        "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{digits}g}"
    )


def render(saved: dict, out: Path) -> str:
    s = saved["settings"]
    rel = os.path.relpath(out, ROOT)
    lines = [
        BEGIN,
        "## Lab curves: an unknown magnitude unit, a detection limit, two settings",
        "",
        "Written by `benchmarks/fits/fit_lab.py`"
        + (" **--quick** (a smoke test, no conclusions)" if saved["quick"] else "")
        + f"; files in `{rel}/`. Wall time {saved['wall_min']:.1f} min, CPU time "
        f"{saved['cpu_min']:.1f} min (load average {saved['load']:.1f} at the start, 2 "
        f"shared cores); {saved['version']}.",
        "",
        (
            f"**The lab curves.** A target ensemble ({s['target_realizations']} realizations x "
            f"{s['target_cycles']:g} cycles, N = {s['N']}, its own potentials) at the hidden "
            f"k = {TRUTH['k']:g}, gamma = {TRUTH['gamma']:g}; `jaxslip.lab_curve` shifts its "
            f"magnitudes by c = {OFFSET:g} (mu_lab = mu_model + c), drops the events below the "
            f"detection limit {LIMIT:g} (lab units), bins the rest (width 0.25, the end bins "
            f"with >= {s['min_count']} events) and normalizes by them; sigma from the scatter "
            "between the target's realizations (a/n + tau^2)."
        ),
        "",
        (
            f"**The fits** (`jaxslip fit ... --magnitude-offset free --normalized-over "
            f"observed`): N = {s['N']}, {s['realizations']} realizations on other potentials, "
            f"burn-in {s['burn']:g} cycles at k = {INIT['k']:g}, gamma = {INIT['gamma']:g}, "
            f"then per step {s['relax']:g} relaxation and {s['cycles']:g} collected cycles; "
            f"gradients: {saved['single'][0]['fit'].get('estimator', s.get('estimator'))}; "
            f"`{saved['single'][0]['fit']['optimizer']}` on ln theta (damped Gauss-Newton "
            "steps, `jaxslip.GaussNewton`: the residuals of the last 6 steps' events pooled, "
            "the median of their Jacobians), "
            f"{s['iterations']} steps, the last half averaged; the offset "
            "re-fitted exactly on every step's events; a final run as long as the averaged "
            "steps together. Errors: the curvature of the loss (Gauss-Newton on the median "
            "Jacobian, the estimator's noise subtracted; a sandwich with the covariance "
            "between a curve's points of the model's values and of the curve's own, assumed "
            "correlated as the model's, `--target-correlation as-model`), beside the "
            "iterates' error (their spread, one independent iterate per 6 steps); `total` "
            "combines the two. "
            "z = (fit - truth) / total."
        ),
        "",
        "### One curve: k, gamma and the offset",
        "",
        "| replicate | points | k (truth 300) | gamma (3.5) | offset c (2.3) | z: k, gamma, "
        "c | chi2 / dof | warnings |",
        "|---|---|---|---|---|---|---|---|",
    ]
    zs = []
    for r, rep in enumerate(saved["single"]):
        fit, z = rep["fit"], rep["z"]
        cells = []
        for n in ("k", "gamma", "magnitude_offset"):
            cells.append(
                f"{fit['params'][n]:.4g} +/- {fmt(fit['total_stderr'].get(n), 2)} "
                f"(curv. {fmt(fit['stderr'].get(n), 2)}, iter. "
                f"{fmt(fit['iterate_sd'].get(n), 2)})"
            )
        zz = [z[n]["z_total"] for n in ("k", "gamma", "magnitude_offset")]
        zs += [x for x in zz if x is not None]
        lines.append(
            f"| {r} | {rep['curve']['points']} | "
            + " | ".join(cells)
            + " | "
            + ", ".join(fmt(x, 2) for x in zz)
            + f" | {fmt(fit['chi2'], 3)} / "
            f"{fit['dof']} | {'; '.join(fit['warnings']) or 'none'} |"
        )
    lines.append("")
    if zs:
        rms = math.sqrt(np.mean(np.square(zs)))
        inside = sum(abs(x) < 1 for x in zs)
        within2 = sum(abs(x) < 2 for x in zs)
        from scipy.stats import chi2

        p = float(chi2.sf(np.sum(np.square(zs)), len(zs)))
        lines.append(
            f"Over the {len(zs)} z-scores with a finite error: rms z = {rms:.2f} "
            f"(1 if the errors are right), {inside} within 1 error, {within2} within 2; "
            f"sum of z^2 = {np.sum(np.square(zs)):.1f} for {len(zs)} (probability "
            f"{p:.2g} if the errors are right)."
        )
    first = saved["single"][0]["fit"]
    rho = np.asarray(first["correlations"]["matrix"], float)
    names = first["correlations"]["names"]
    lines += [
        "",
        "Correlations of replicate 0: "
        + ", ".join(
            f"{names[i]}/{names[j]} {rho[i][j]:+.2f}"
            for i in range(len(names))
            for j in range(i + 1, len(names))
            if rho[i][j] is not None and math.isfinite(rho[i][j])
        )
        + ".",
    ]
    lines += [
        "",
        _profile_text(first, "replicate 0"),
        "",
        f"Plots: `{rel}/single_0.png` (the curve and the model at the fit), "
        f"`{rel}/single_0_profile.png` (the loss profiles).",
        "",
        "### Two curves: gamma = 3 and gamma = 5 (fixed), k and the offset shared",
        "",
    ]
    two, z = saved["two_curves"]["fit"], saved["two_curves"]["z"]
    lines += [
        "| | k (truth 300) | offset c (2.3) | chi2 / dof |",
        "|---|---|---|---|",
        "| fit | "
        + " | ".join(
            f"{two['params'][n]:.4g} +/- {fmt(two['total_stderr'].get(n), 2)} (z "
            f"{fmt(z[n]['z_total'], 2)})"
            for n in ("k", "magnitude_offset")
        )
        + f" | {fmt(two['chi2'], 3)} / {two['dof']} |",
        "",
    ]
    for t in two["targets"]:
        lines.append(f"- {t['label']}: chi2 {fmt(t['chi2'], 3)} for {t['n_points']} points.")
    lines += [
        "",
        f"Warnings: {'; '.join(two['warnings']) or 'none'}.",
        "",
        _profile_text(two, "the two-curve fit"),
        "",
        f"Plots: `{rel}/two_curves.png`, `{rel}/two_curves_profile.png`.",
        "",
        END,
    ]
    return "\n".join(lines) + "\n"


def _profile_text(fit: dict, which: str) -> str:
    profile = fit.get("profile")
    if not profile:
        return ""
    parts = []
    for p in profile["parameters"]:
        parts.append(
            f"{p['name']}: "
            + ("flat" if p["flat"] else f"profile +/- {fmt(p['profile_stderr'], 2)}")
            + f" against the curvature's +/- {fmt(p['stderr'], 2)}"
        )
    warn = "; ".join(profile["warnings"]) or "none"
    return (
        f"Loss profile of {which} ({fit['ensemble']['realizations']} realizations, "
        f"error bars from the model's own noise): "
        + "; ".join(parts)
        + f". Profile warnings: {warn}."
    )


def write_section(path: Path, section: str) -> None:
    """Replace (or append) the marked section of docs/fits.md."""
    text = path.read_text() if path.exists() else ""
    if BEGIN in text and END in text:
        head, rest = text.split(BEGIN, 1)
        text = head + section + rest.split(END, 1)[1].lstrip("\n")
    else:
        text = text.rstrip("\n") + "\n\n" + section
    path.write_text(text)


if __name__ == "__main__":
    main()
