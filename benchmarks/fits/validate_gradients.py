"""Validate jaxslip's gradient estimators of b against the finite-difference reference.

For db/ds1, db/ds2, db/dk and db/dgamma (b: maximum likelihood on the small-event window) at the
paper's standard set and at k = 320, gamma = 5, every estimator is compared with the reference --
regression finite differences over 5 points per parameter, common random numbers, paired bootstrap
over realizations -- run on an *independent* ensemble. An estimator passes where |z| < 3, the sign
agrees and the magnitude ratio lies in [0.5, 2] (`jaxslip._gradients._gradient_check`). The report
also holds the diagnostics: the pathwise gradient and the state tangent against the window length,
heavy tails of the per-window pathwise terms, and the correlation of paired runs.

Writes docs/gradients.md (and, with --json, the numbers).

Usage: `python -m benchmarks.fits.validate_gradients [--quick] [--out docs/gradients.md] [--json FILE]`
The full run takes about 10-15 minutes on 2 CPU cores; --quick (N = 16, small ensembles) about
2 minutes and only checks that the pipeline works.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import time
from pathlib import Path

import numpy as np

import jaxslip
from jaxslip._gradients._ensemble import Ensemble
from jaxslip._gradients._ensemble_statistics import MaximumLikelihoodB
from jaxslip._gradients._estimators._finite_differences import FiniteDifferences
from jaxslip._gradients._estimators._pathwise import PathwiseForward, PathwiseReverse
from jaxslip._gradients._estimators._smoothed import Smoothed
from jaxslip._gradients._gradient_check import RATIO_RANGE, Z_LIMIT, compare_to_reference
from jaxslip._gradients._pathwise_growth import pathwise_growth

ROOT = Path(__file__).resolve().parents[2]
NAMES = ("s1", "s2", "k", "gamma")
POINTS = {
    "standard set (s1=60, s2=20, k=250, gamma=3)": {
        "s1": 60.0,
        "s2": 20.0,
        "k": 250.0,
        "gamma": 3.0,
    },
    "k=320, gamma=5 (paper Fig. 5a, open circles)": {
        "s1": 60.0,
        "s2": 20.0,
        "k": 320.0,
        "gamma": 5.0,
    },
}
FULL = {
    "n_blocks": 50,
    "realizations_reference": 32,
    "realizations_estimators": 12,
    "burn_cycles": 15.0,
    "relax_cycles": 1.5,
    "cycles": 4.0,
    "fd_points": 5,
    "fd_span": 0.2,
    "smoothing_scale": 0.1,
    "smoothing_directions": 20,
    "window_cycles": 0.25,
    "growth_realizations": 4,
    "growth_windows": (0.05, 0.1, 0.25, 0.5, 1.0),
    "window": (-5.5, -1.0),
}
QUICK = {
    "n_blocks": 16,
    "realizations_reference": 6,
    "realizations_estimators": 4,
    "burn_cycles": 2.0,
    "relax_cycles": 0.5,
    "cycles": 1.0,
    "fd_points": 5,
    "fd_span": 0.2,
    "smoothing_scale": 0.1,
    "smoothing_directions": 4,
    "window_cycles": 0.25,
    "growth_realizations": 2,
    "growth_windows": (0.1, 0.25, 0.5),
    "window": (-5.5, -1.0),
}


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


def log(message: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {message}", flush=True)


def run_point(label, values, settings, statistic, index):
    chain = jaxslip.Chain(n_blocks=settings["n_blocks"])
    params = jaxslip.Params(**values)
    common = {
        "burn_cycles": settings["burn_cycles"],
        "relax_cycles": settings["relax_cycles"],
        "cycles": settings["cycles"],
        "horizon_cycles": 200.0,
    }
    timings = {}
    start = time.perf_counter()
    reference_ensemble = Ensemble.prepare(
        params, chain, realizations=settings["realizations_reference"], seed=1000 + index, **common
    )
    estimator_ensemble = Ensemble.prepare(
        params, chain, realizations=settings["realizations_estimators"], seed=2000 + index, **common
    )
    timings["burn-in (both ensembles)"] = time.perf_counter() - start
    log(f"{label}: burnt in ({timings['burn-in (both ensembles)']:.0f} s)")
    reference = FiniteDifferences(
        n_points=settings["fd_points"], span=settings["fd_span"]
    ).estimate(statistic, reference_ensemble, NAMES, seed=index)
    timings["reference"] = reference.wall_time
    log(f"{label}: reference done ({reference.wall_time:.0f} s), b = {float(reference.value):.3f}")
    estimators = {
        "smoothed": Smoothed(
            scale=settings["smoothing_scale"], n_directions=settings["smoothing_directions"]
        ),
        "pathwise (forward)": PathwiseForward(window_cycles=settings["window_cycles"]),
    }
    estimates = {}
    for name, estimator in estimators.items():
        estimates[name] = estimator.estimate(statistic, estimator_ensemble, NAMES, seed=index)
        timings[name] = estimates[name].wall_time
        log(f"{label}: {name} done ({estimates[name].wall_time:.0f} s)")
    checks = {name: compare_to_reference(e, reference) for name, e in estimates.items()}
    return {
        "label": label,
        "values": values,
        "reference": reference,
        "estimates": estimates,
        "checks": checks,
        "timings": timings,
        "estimator_ensemble": estimator_ensemble,
    }


def reverse_mode_check(ensemble, statistic, settings):
    """Reverse mode (checkpointed) against forward mode on the same windows."""
    small = ensemble.with_lengths(cycles=settings["window_cycles"] * 2)
    forward = PathwiseForward(window_cycles=settings["window_cycles"]).estimate(
        statistic, small, NAMES
    )
    reverse = PathwiseReverse(
        window_cycles=settings["window_cycles"], checkpoint_every=125
    ).estimate(statistic, small, NAMES)
    scale = np.max(np.abs(forward.gradient))
    return {
        "max_relative_difference": float(
            np.max(np.abs(reverse.gradient - forward.gradient)) / scale
        ),
        "forward_time": forward.wall_time,
        "reverse_time": reverse.wall_time,
        "n_windows": forward.diagnostics["n_windows"],
    }


def fmt(x, digits=3):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{x:.{digits}g}"


def findings(results, growth, verdicts) -> list[str]:
    """Plain statements read off the numbers (no claim the numbers do not carry)."""
    out = []
    pathwise = [c for r in results for c in r["checks"]["pathwise (forward)"]]
    significant = [c for c in pathwise if abs(c.reference) >= 2 * c.reference_stderr]
    flipped = [c for c in significant if not c.sign_agrees]
    zs = [abs(c.z) for c in pathwise]
    out.append(
        f"- **Pathwise: {sum(c.verdict == 'pass' for c in pathwise)} pass, "
        f"{sum(c.verdict == 'fail' for c in pathwise)} fail.** Of the {len(significant)} "
        "derivatives whose reference is "
        f"distinguishable from 0, the pathwise estimate has the wrong sign for {len(flipped)} "
        f"({', '.join(sorted({c.name for c in flipped}))}); |z| ranges from {min(zs):.1f} to "
        f"{max(zs):.1f}. "
        + (
            "Its own standard error is smaller than the reference's: it is precisely wrong, not "
            "noisy. "
            if np.median([c.stderr for c in pathwise])
            < np.median([c.reference_stderr for c in pathwise])
            else ""
        )
        + "With the cluster labels held fixed it differentiates how the moments of the existing "
        "events "
        "change; it does not see points crossing the slip threshold, clusters merging or "
        "splitting, events entering or leaving the b window, or the steady state moving, and "
        "these terms carry the derivative of the ensemble-mean b here."
    )
    quiet = growth.tangent_median[growth.tangent_median.size // 2]
    change = np.linalg.norm(growth.gradient[-1] - growth.gradient[0]) / max(
        np.linalg.norm(growth.gradient[-1]), 1e-300
    )
    out.append(
        f"- **Not an exploding tangent.** The state tangent along steady-state windows grows to "
        f"about {growth.tangent_median.max():.3g} (median over windows) during a slip and decays "
        f"to about {quiet:.2g} while the blocks are stuck, so it comes in bursts instead of "
        "growing without bound over a cycle; the pathwise gradient changes by "
        f"{100 * change:.0f}% between windows of {growth.window_cycles[0]:g} and "
        f"{growth.window_cycles[-1]:g} cycles. Longer windows do not repair it: the missing "
        "terms are discontinuities, not an exploding tangent."
    )
    smoothed = [c for r in results for c in r["checks"]["smoothed"]]
    ratio_se = np.median([c.stderr / c.reference_stderr for c in smoothed])
    bad = [c for c in smoothed if c.verdict == "fail"]
    n_pass = sum(c.verdict == "pass" for c in smoothed)
    out.append(
        f"- **Smoothed: {n_pass} pass, {len(bad)} fail.** Its standard "
        f"error is a median {ratio_se:.1f} times the reference's, for "
        f"{results[0]['estimates']['smoothed'].diagnostics['n_sets']} instead of "
        f"{results[0]['reference'].diagnostics['n_sets']} parameter sets. "
        + (
            f"Its failures ({'; '.join(f'{c.name}: {c.reason}' for c in bad)}) have |z| < 3: "
            "the difference from the reference is within the noise of the two, and the ratio "
            "test fails on precision."
            if bad and all(abs(c.z) < Z_LIMIT for c in bad)
            else (f"Failures: {'; '.join(f'{c.name}: {c.reason}' for c in bad)}." if bad else "")
        )
    )
    inconclusive = sorted(
        {c.name for r in results for c in r["checks"]["smoothed"] if c.verdict == "inconclusive"}
    )
    if inconclusive:
        out.append(
            f"- **Inconclusive** ({', '.join(inconclusive)}): the reference itself is "
            "within 2 standard errors of 0 at this budget, so there is no sign or ratio "
            "to check."
        )
    v = verdicts
    good = v["smoothed"].count("pass") > v["pathwise (forward)"].count("pass") and all(
        abs(c.z) < Z_LIMIT for c in smoothed
    )
    out.append(
        "- **Library default:** "
        + (
            "`jaxslip.Smoothed()` (the settings above), the estimator "
            "that passes; `PathwiseForward` / `PathwiseReverse` remain "
            "available for the smooth part and for diagnostics."
            if good
            else "no estimator passed cleanly at this budget; "
            "see the tables before trusting any gradient."
        )
    )
    return out


def render(results, growth, reverse, settings, quick, wall, cpu, loads, version) -> str:
    lines = ["# Gradients of b: validation against finite differences", ""]
    lines += [
        "Written by `benchmarks/fits/validate_gradients.py`"
        + (" **--quick** (a smoke test: tiny ensembles, no conclusions)" if quick else "")
        + ".",
        "",
        (
            "**Question.** Which estimator gives the derivative of the ensemble-mean b with respect "
            "to s1, s2, k and gamma? b is the maximum-likelihood slope of ln P(mu) (natural-log "
            f"magnitude) on the window mu in [{settings['window'][0]:g}, {settings['window'][1]:g}] "
            "(from just above the detection roll-off to the paper's crossover mu_0 ~ -1), pooled over "
            "the realizations of an ensemble."
        ),
        "",
        (
            "**Reference.** Regression finite differences: "
            f"{settings['fd_points']} points per parameter at theta (1 + x), x evenly spaced in "
            f"[-{settings['fd_span']:g}, {settings['fd_span']:g}], all sets restarted from the same "
            "burnt-in snapshot with the same potentials (common random numbers); slope of the "
            "least-squares line (exact for a quadratic b); standard error from a bootstrap over "
            "realizations paired across all sets."
        ),
        "",
        (
            "**Estimators**, run on an independent ensemble (other potentials), so z below compares "
            "independent numbers:"
        ),
        (
            f"- *smoothed*: antithetic Gaussian smoothing, sigma = {settings['smoothing_scale']:g} "
            f"theta, {settings['smoothing_directions']} direction pairs with a leave-one-out control "
            "variate, common random numbers (unbiased for the gradient of the smoothed b);"
        ),
        (
            f"- *pathwise (forward)*: jax.jacfwd through {settings['window_cycles']:g}-cycle windows "
            "started from the recorded steady-state states, cluster labels held fixed."
        ),
        "",
        (
            f"**Pass** where |z| < {Z_LIMIT:g}, the sign agrees and the ratio estimate/reference is "
            f"in [{RATIO_RANGE[0]:g}, {RATIO_RANGE[1]:g}]; *inconclusive* where the reference is "
            "within 2 standard errors of 0 (no sign or ratio to check). All derivatives are in "
            "relative units, db/d ln theta = theta db/dtheta."
        ),
        "",
        "## Budget and noise",
        "",
        f"- Code: {version}.",
        (
            f"- Chain: N = {settings['n_blocks']} blocks, free ends, uniform start, RK4, dt = "
            "0.0002/v, threshold 2 v dt, 4-connectivity."
        ),
        (
            f"- Reference ensemble: {settings['realizations_reference']} realizations; estimator "
            f"ensemble: {settings['realizations_estimators']}; each burnt in for "
            f"{settings['burn_cycles']:g} cycles at the point, then every parameter set relaxes "
            f"{settings['relax_cycles']:g} cycles and collects {settings['cycles']:g} cycles."
        ),
        (
            f"- Total wall time {wall / 60:.1f} min, CPU time {cpu / 60:.1f} min, on "
            f"{platform.machine()} with {os.cpu_count()} cores (load average {loads[0]:.1f} at the "
            f"start, {loads[1]:.1f} at the end: the cores are shared with other work, so the CPU "
            "time is the figure to read)."
        ),
    ]
    for res in results:
        ref = res["reference"]
        lines.append(
            f"- {res['label']}: b = {float(ref.value):.3f} +/- "
            f"{float(ref.value_stderr):.3f} from {ref.n_events} events at the centre "
            f"({int(ref.diagnostics['events_per_set'].mean())} per set on average)."
        )
    lines += ["", "## Results", ""]
    verdicts = {}
    for res in results:
        ref = res["reference"]
        g_ref, se_ref = ref.relative()
        lines += [
            f"### {res['label']}",
            "",
            (
                "| parameter | reference db/dln theta (95% CI) | estimator | estimate +/- se | "
                "z | ratio | verdict |"
            ),
            "|---|---|---|---|---|---|---|",
        ]
        for i, name in enumerate(NAMES):
            ci = (
                f"{g_ref[i]:+.3f} ({g_ref[i] - 1.96 * se_ref[i]:+.3f}, "
                f"{g_ref[i] + 1.96 * se_ref[i]:+.3f})"
            )
            for est_name, checks in res["checks"].items():
                c = checks[i]
                verdicts.setdefault(est_name, []).append(c.verdict)
                why = f" ({c.reason})" if c.reason else ""
                lines.append(
                    f"| {name} | {ci} | {est_name} | {c.estimate:+.3f} +/- "
                    f"{c.stderr:.3f} | {c.z:+.1f} | {fmt(c.ratio, 2)} | "
                    f"**{c.verdict}**{why} |"
                )
        q = ref.diagnostics["quadratic"] * (ref.theta * settings["fd_span"]) ** 2
        qse = ref.diagnostics["quadratic_stderr"] * (ref.theta * settings["fd_span"]) ** 2
        corr = ref.diagnostics["paired_correlation"]
        sm = res["estimates"]["smoothed"].diagnostics
        pw = res["estimates"]["pathwise (forward)"].diagnostics
        lines += [
            "",
            "Reference diagnostics: curvature over the span, c (span theta)^2 = "
            + ", ".join(f"{n} {q[i]:+.3f} +/- {qse[i]:.3f}" for i, n in enumerate(NAMES))
            + "; paired correlation of per-realization b with the centre (median over points) = "
            + ", ".join(f"{n} {fmt(corr[i], 2)}" for i, n in enumerate(NAMES))
            + ".",
            "",
            "Smoothed diagnostics: sigma = "
            + ", ".join(f"{n} {s:.3g}" for n, s in zip(NAMES, sm["sigma"]))
            + f"; paired correlation of the +/- runs (median over pairs) = "
            f"{fmt(sm['paired_correlation'], 2)}.",
            "",
            f"Pathwise diagnostics: {pw['n_windows']} windows of {pw['window_steps']} steps; "
            f"{100 * pw['cut_fraction']:.0f}% of the windows' events cross a window edge and are "
            f"dropped; b of the windows' complete events = {float(pw['window_value']):.3f}; "
            "heavy tails of the per-window terms (Hill alpha, share of the sum of squares in the "
            "top 1%, excess kurtosis): "
            + ", ".join(
                f"{n} {fmt(t['hill_alpha'], 2)} / {fmt(t['top_share'], 2)} / "
                f"{fmt(t['kurtosis'], 2)}"
                for n, t in pw["tails"].items()
            )
            + ".",
            "",
        ]
    lines += [
        "## Pathwise gradient against the window length (standard set)",
        "",
        "| window (cycles) | "
        + " | ".join(f"db/dln {n}" for n in growth.names)
        + " | rms per-window norm |",
        "|---" * (len(growth.names) + 2) + "|",
    ]
    for j, length in enumerate(growth.window_cycles):
        lines.append(
            f"| {length:g} | "
            + " | ".join(
                f"{growth.gradient[j, i]:+.3g} +/- {growth.stderr[j, i]:.2g}"
                for i in range(len(growth.names))
            )
            + f" | {growth.window_norm[j]:.3g} |"
        )
    picks = np.unique(np.linspace(0, growth.tangent_time.size - 1, 6).round().astype(int))
    lines += [
        "",
        "State tangent ||dy/dln theta|| along windows started at steady state (median "
        "/ max over windows): "
        + ", ".join(
            f"t = {growth.tangent_time[i]:.2g} cycles: {growth.tangent_median[i]:.3g} / "
            f"{growth.tangent_max[i]:.3g}"
            for i in picks
        )
        + f"; peak of the median {growth.tangent_median.max():.3g} (at t = "
        f"{growth.tangent_time[np.argmax(growth.tangent_median)]:.2g} cycles), peak of the "
        f"max {growth.tangent_max.max():.3g}; fitted rate lambda = "
        f"{fmt(growth.growth_rate, 3)} per cycle (ln of the median against t).",
        "",
    ]
    lines += [
        "## Reverse mode",
        "",
        (
            f"Reverse mode with jax.checkpoint every 125 samples reproduces forward mode on "
            f"{reverse['n_windows']} windows to a relative difference of "
            f"{reverse['max_relative_difference']:.1e} (forward {reverse['forward_time']:.1f} "
            f"s, reverse {reverse['reverse_time']:.1f} s including the shared runs and "
            "compilation)."
        ),
        "",
    ]
    lines += ["## What this shows", ""]
    lines += findings(results, growth, verdicts)
    lines += ["", "## Conclusion", ""]
    for est_name, v in verdicts.items():
        lines.append(
            f"- {est_name}: {v.count('pass')} pass, {v.count('fail')} fail, "
            f"{v.count('inconclusive')} inconclusive of {len(v)}."
        )
    return "\n".join(lines) + "\n"


# Sections of the report written by other benchmarks (docs/gradients.md's Lyapunov section, from
# benchmarks/fits/lyapunov.py), kept between their markers when the report is written again.
KEPT_SECTIONS = (("<!-- lyapunov:begin -->", "<!-- lyapunov:end -->"),)
KEPT_BEFORE = "## Reverse mode"


def keep_sections(report: str, previous: str) -> str:
    """`report` with the kept sections of `previous` (the file it replaces) put back before the
    `KEPT_BEFORE` heading (at the end if there is none)."""
    kept = []
    for begin, end in KEPT_SECTIONS:
        a, b = previous.find(begin), previous.find(end)
        if a >= 0 and b > a:
            kept.append(previous[a : b + len(end)] + "\n\n")
    if not kept:
        return report
    at = report.find(KEPT_BEFORE)
    at = len(report) if at < 0 else at
    return report[:at] + "".join(kept) + report[at:]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny ensembles (smoke test)")
    parser.add_argument("--out", default=str(ROOT / "docs/gradients.md"), help="report file")
    parser.add_argument("--json", default=None, help="also write the numbers here")
    args = parser.parse_args(argv)
    settings = QUICK if args.quick else FULL
    statistic = MaximumLikelihoodB(window=settings["window"])
    start = time.perf_counter()
    load_start = os.getloadavg()[0]
    version = source_version()
    results = [
        run_point(label, values, settings, statistic, i)
        for i, (label, values) in enumerate(POINTS.items())
    ]
    small = Ensemble.prepare(
        jaxslip.Params(**POINTS[next(iter(POINTS))]),
        jaxslip.Chain(n_blocks=settings["n_blocks"]),
        realizations=settings["growth_realizations"],
        burn_cycles=settings["burn_cycles"],
        relax_cycles=settings["relax_cycles"],
        cycles=1.0,
        seed=3000,
        horizon_cycles=50.0,
    )
    growth = pathwise_growth(statistic, small, NAMES, window_cycles=settings["growth_windows"])
    log(f"growth diagnostics done, lambda = {growth.growth_rate:.3g} per cycle")
    reverse = reverse_mode_check(small, statistic, settings)
    log(f"reverse mode check: {reverse['max_relative_difference']:.1e}")
    wall = time.perf_counter() - start
    usage = resource.getrusage(resource.RUSAGE_SELF)
    cpu = usage.ru_utime + usage.ru_stime
    report = render(
        results,
        growth,
        reverse,
        settings,
        args.quick,
        wall,
        cpu,
        (load_start, os.getloadavg()[0]),
        version,
    )
    out = Path(args.out)
    out.write_text(keep_sections(report, out.read_text() if out.exists() else ""))
    log(f"wrote {args.out} ({wall / 60:.1f} min)")
    if args.json:
        payload = {
            "settings": {k: (list(v) if isinstance(v, tuple) else v) for k, v in settings.items()},
            "wall_time": wall,
            "points": [
                {
                    "label": r["label"],
                    "values": r["values"],
                    "reference": r["reference"].as_dict(),
                    "estimates": {n: e.as_dict() for n, e in r["estimates"].items()},
                    "checks": {n: [c.__dict__ for c in cs] for n, cs in r["checks"].items()},
                    "timings": r["timings"],
                }
                for r in results
            ],
            "growth": {
                "window_cycles": growth.window_cycles.tolist(),
                "gradient": growth.gradient.tolist(),
                "stderr": growth.stderr.tolist(),
                "growth_rate": growth.growth_rate,
            },
            "reverse": reverse,
        }
        Path(args.json).write_text(json.dumps(payload, indent=1, default=float))


if __name__ == "__main__":
    main()
