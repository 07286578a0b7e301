"""Validate jaxslip's gradient estimators of b against the finite-difference reference.

For db/ds1, db/ds2, db/dk and db/dgamma (b: maximum likelihood on the small-event window) at the
paper's standard set and at k = 320, gamma = 5, every estimator is compared with the reference --
regression finite differences over 5 points per parameter, common random numbers, paired bootstrap
over realizations -- run on an *independent* ensemble. An estimator passes where |z| < 3, the sign
agrees and the magnitude ratio lies in [0.5, 2] (`jaxslip._gradients._gradient_check`).

The estimators that run several parameter sets (smoothed, central differences) are run on
`seeds` independent ensembles (other potentials, other directions): their z-scores pooled over the
seeds, the points and the parameters are checked two-sided (`calibration`: a chi^2 test and the
fractions inside +/-1 and +/-2), and the spread of their estimates between the seeds is held
against their reported errors (a check that does not lean on the reference). Their cost is
counted in member-steps and in wall time against a forward run of the same ensemble.

The report also holds the diagnostics: the pathwise gradient and the state tangent against the
window length, heavy tails of the per-window pathwise terms, and the correlation of paired runs.

Writes docs/gradients.md (and, with --json, the numbers).

Usage: `python -m benchmarks.fits.validate_gradients [--quick] [--seeds 5] [--no-pathwise]
[--smoothing-directions 20] [--central-spans 0.05,0.1,0.2] [--forward-repeats 2]
[--out docs/gradients.md] [--json FILE] [--raw FILE | --from-raw FILE]` from the repository
root. The full run takes one to several hours on 2 shared CPU cores (most of it `Smoothed()`'s
41 sets on every seed; `--smoothing-directions 0 --central-spans 0.2` keeps the two estimators
of 9 sets, about a third of it); --quick (N = 16, small ensembles, 2 seeds) a few minutes and
only checks that the pipeline works.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import pickle
import platform
import resource
import sys
import time
from pathlib import Path

import numpy as np

import jaxslip
from benchmarks import _common
from jaxslip._gradients._ensemble import Ensemble
from jaxslip._gradients._ensemble_statistics import MaximumLikelihoodB
from jaxslip._gradients._estimators._base import parameter_sets
from jaxslip._gradients._estimators._finite_differences import (
    CentralDifferences,
    FiniteDifferences,
)
from jaxslip._gradients._estimators._pathwise import PathwiseForward, PathwiseReverse
from jaxslip._gradients._estimators._smoothed import Smoothed
from jaxslip._gradients._gradient_check import (
    RATIO_RANGE,
    SIGNIFICANT,
    Z_LIMIT,
    calibration,
    compare_to_reference,
)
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
    "smoothing_directions_small": 4,
    "central_spans": (0.05, 0.1, 0.2),
    "seeds": 5,
    "forward_repeats": 2,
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
    "smoothing_directions_small": 2,
    "central_spans": (0.1, 0.2),
    "seeds": 2,
    "forward_repeats": 1,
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


PATHWISE = "pathwise (forward)"
SMOOTHED = "smoothed"


def seeded_estimators(settings) -> dict:
    """The estimators run on every seed's ensemble, by the name the report gives them."""
    out = {}
    if settings["smoothing_directions"]:  # 0: Smoothed() at its full size is left out
        out[SMOOTHED] = Smoothed(
            scale=settings["smoothing_scale"], n_directions=settings["smoothing_directions"]
        )
    if settings["smoothing_directions_small"]:  # 0: left out
        out[f"smoothed ({settings['smoothing_directions_small']} pairs)"] = Smoothed(
            scale=settings["smoothing_scale"], n_directions=settings["smoothing_directions_small"]
        )
    for span in settings["central_spans"]:
        out[central_name(span)] = CentralDifferences(span=span)
    return out


def former(name: str) -> str:
    return f"{name}, former bootstrap"


def with_former_bootstrap(estimate, estimator, statistic, ensemble, seed):
    """The same estimate with the errors of the bootstrap `Smoothed` had until issue 30: the
    realizations *and* the directions resampled together (its code, kept here for the record)."""
    from jaxslip._gradients._estimators._base import (
        bootstrap_picks,
        nan_std,
        resampled_totals,
        set_summaries,
    )
    from jaxslip._gradients._estimators._smoothed import smoothed_gradient

    m = estimator.n_directions
    eps, sigma = estimate.diagnostics["directions"], estimate.diagnostics["sigma"]
    summaries = set_summaries(statistic, estimate.run, ensemble.cycle_steps)
    rng = np.random.default_rng(10_000 + seed)
    picks = bootstrap_picks(rng, estimator.n_bootstrap, ensemble.realizations)
    boot_values = statistic.finalize_many(resampled_totals(summaries, picks))  # (B, S)
    boot = []
    for b in range(estimator.n_bootstrap):
        d = rng.integers(0, m, size=m)
        values = boot_values[b, np.concatenate([[0], 1 + d, 1 + m + d])]
        with np.errstate(invalid="ignore"):
            half = 0.5 * (values[1 : 1 + m] - values[1 + m :])
        boot.append(smoothed_gradient(half[None], eps[d], estimator.control_variate)[0] / sigma)
    return dataclasses.replace(
        estimate,
        stderr=nan_std(np.asarray(boot)),
        estimator=estimate.estimator + " (former bootstrap: realizations and directions)",
    )


def central_name(span: float) -> str:
    return f"central (h = {span:g})"


_COMPILED: set = set()  # the ensemble shapes whose forward run has been compiled


def forward_time(ensemble, names, repeats: int = 2) -> float:
    """Wall seconds of a forward run of the ensemble at its base parameters (one parameter set),
    the least of `repeats`, after a compile run the first time a shape is met."""
    theta = np.array([float(getattr(ensemble.params, n)) for n in names])
    params = parameter_sets(ensemble, names, theta[None])
    shape = (ensemble.realizations, ensemble.relax_steps, ensemble.steps)
    if shape not in _COMPILED:
        ensemble.run(params)
        _COMPILED.add(shape)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        ensemble.run(params)
        times.append(time.perf_counter() - start)
    return min(times)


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
    timings["burn-in (reference)"] = time.perf_counter() - start
    log(f"{label}: burnt in ({timings['burn-in (reference)']:.0f} s)")
    reference = FiniteDifferences(
        n_points=settings["fd_points"], span=settings["fd_span"]
    ).estimate(statistic, reference_ensemble, NAMES, seed=index)
    timings["reference"] = reference.wall_time
    log(f"{label}: reference done ({reference.wall_time:.0f} s), b = {float(reference.value):.3f}")
    seeds = []
    for s in range(settings["seeds"]):
        # seed 0 is the single estimator ensemble of the earlier validations (2000 + index)
        ensemble = Ensemble.prepare(
            params,
            chain,
            realizations=settings["realizations_estimators"],
            seed=2000 + index + 10 * s,
            **common,
        )
        estimators = seeded_estimators(settings)
        if s == 0 and settings["pathwise"]:
            estimators[PATHWISE] = PathwiseForward(window_cycles=settings["window_cycles"])
        forward = forward_time(ensemble, NAMES, repeats=settings["forward_repeats"])
        estimates = {}
        for name, estimator in estimators.items():
            estimates[name] = estimator.estimate(statistic, ensemble, NAMES, seed=index + 10 * s)
            if isinstance(estimator, Smoothed):
                estimates[former(name)] = with_former_bootstrap(
                    estimates[name], estimator, statistic, ensemble, seed=index + 10 * s
                )
        log(
            f"{label}: seed {s} done (forward run {forward:.1f} s; "
            + ", ".join(f"{n} {e.wall_time:.0f} s" for n, e in estimates.items())
            + ")"
        )
        seeds.append(
            {
                "estimates": estimates,
                "checks": {n: compare_to_reference(e, reference) for n, e in estimates.items()},
                "forward_time": forward,
                "forward_member_steps": ensemble.realizations
                * (ensemble.relax_steps + ensemble.steps),
                "ensemble": ensemble,
            }
        )
    return {
        "label": label,
        "values": values,
        "settings": settings,
        "reference": reference,
        "estimates": seeds[0]["estimates"],
        "checks": seeds[0]["checks"],
        "seeds": seeds,
        "timings": timings,
        "estimator_ensemble": seeds[0]["ensemble"],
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


def seeded_names(results) -> list[str]:
    """The estimators run on every seed (in the report's order)."""
    return [n for n in results[0]["seeds"][-1]["estimates"] if n != PATHWISE]


def seed_summary(results, name) -> dict:
    """One estimator over every seed and point: its cost against a forward run, its passes, the
    calibration of its z-scores against the reference, and the spread of its estimates between
    the seeds against its reported errors."""
    z, passes, decidable, se_ratio, members, walls, sets, spread, spread_dof = (
        [],
        [],
        [],
        [],
        [],
        [],
        [],
        [],
        0,
    )
    bias_z, error = [], []
    for res in results:
        g_all, se_all = [], []
        for seed in res["seeds"]:
            estimate, checks = seed["estimates"][name], seed["checks"][name]
            z += [c.z for c in checks]
            judged = [c for c in checks if abs(c.reference) >= SIGNIFICANT * c.reference_stderr]
            passes.append(sum(c.verdict == "pass" for c in judged))
            decidable.append(len(judged))
            se_ratio += [c.stderr / c.reference_stderr for c in checks]
            error += [c.estimate - c.reference for c in checks]
            members.append(estimate.member_steps / seed["forward_member_steps"])
            walls.append(estimate.wall_time / seed["forward_time"])
            sets.append(estimate.diagnostics["n_sets"])
            g, se = estimate.relative()
            g_all.append(g)
            se_all.append(se)
        g_all, se_all = np.asarray(g_all), np.asarray(se_all)  # (seeds, P)
        weight = 1.0 / se_all**2
        mean = np.sum(weight * g_all, axis=0) / np.sum(weight, axis=0)
        spread += ((g_all - mean) / se_all).reshape(-1).tolist()
        spread_dof += (len(g_all) - 1) * g_all.shape[1]
        # the seeds' mean against the reference: what is left of it is bias
        ref, ref_se = res["reference"].relative()
        bias_z += ((mean - ref) / np.sqrt(1.0 / np.sum(weight, axis=0) + ref_se**2)).tolist()
    return {
        "sets": int(np.median(sets)),
        "member_ratio": float(np.median(members)),
        "wall_ratio": float(np.median(walls)),
        "passes": passes,
        "decidable": decidable,
        "calibration": calibration(z),
        "spread": calibration(spread, dof=spread_dof),
        "bias": calibration(bias_z),
        "se_ratio": float(np.median(se_ratio)),
        "rms_error": float(np.sqrt(np.mean(np.square(error)))),
        "seeds": len(results[0]["seeds"]),
    }


def calibration_section(results, settings) -> list[str]:
    names = seeded_names(results)
    summaries = {n: seed_summary(results, n) for n in names}
    n_seeds = summaries[names[0]]["seeds"]
    lines = [
        f"## Calibration and cost over {n_seeds} seeds",
        "",
        (
            f"Every estimator below ran on {n_seeds} independent ensembles per point (other "
            f"potentials; seed 0 is the ensemble of the tables above; other directions), "
            f"{settings['realizations_estimators']} realizations each. *z against the reference*: "
            f"the {len(NAMES)} x {len(results)} x {n_seeds} z-scores pooled, two-sided chi^2 "
            "test (a small p says the errors are too small *or* too wide; rms z below 1: too "
            "wide), fractions inside +/-1 and +/-2 (0.683 and 0.954 for N(0, 1)); the one "
            "reference per point is shared by the seeds, so its error correlates their z. "
            "*Spread between seeds*: the estimates' scatter about their weighted mean, per "
            "derivative, in units of their own reported errors (chi^2 on "
            f"{len(NAMES) * len(results)} x ({n_seeds} - 1) degrees of freedom): the same "
            "question without the reference. *Bias*: the seeds' weighted mean against the "
            "reference, pooled over the derivatives (chi^2 on "
            f"{len(NAMES) * len(results)}). Cost: parameter sets per estimate, member-steps and "
            "wall time against a forward run of the same ensemble (one set, the same relax and "
            "collection; medians over seeds and points)."
        ),
        "",
        (
            "| estimator | sets | member-steps / forward | wall / forward | decidable passes | "
            "z vs reference: rms, p, inside +/-1, +/-2 | spread: rms, p | bias: chi^2 / n, p | "
            "median se / reference se | rms (estimate - reference) |"
        ),
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for n, sm in summaries.items():
        c, sp, b = sm["calibration"], sm["spread"], sm["bias"]
        lines.append(
            f"| {n} | {sm['sets']} | {sm['member_ratio']:.1f} | {sm['wall_ratio']:.1f} | "
            f"{sum(sm['passes'])} of {sum(sm['decidable'])} "
            f"({', '.join(f'{p}/{d}' for p, d in zip(sm['passes'], sm['decidable']))}) | "
            f"{c.rms:.2f}, {c.probability:.2g}, {c.inside_1:.2f}, {c.inside_2:.2f} | "
            f"{sp.rms:.2f}, {sp.probability:.2g} | {b.chi2 / max(b.n, 1):.2f}, "
            f"{b.probability:.2g} | {sm['se_ratio']:.2f} | {sm['rms_error']:.3f} |"
        )
    lines.append("")
    return lines


def fmt(x, digits=3):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{x:.{digits}g}"


def pathwise_findings(results, growth) -> list[str]:
    """Plain statements about the pathwise gradient read off the numbers."""
    out = []
    pathwise = [c for r in results for c in r["checks"][PATHWISE]]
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
    return out


# An estimator is called valid here when it passes every decidable derivative of seed 0 (the
# criterion of the first validation), at least this share of them over all seeds, and its
# z-scores pass the two-sided calibration test at this level.
_VALID_SHARE = 0.9
_CALIBRATION_LEVEL = 0.01


def valid(summary: dict, first: list) -> bool:
    judged = [c for c in first if abs(c.reference) >= SIGNIFICANT * c.reference_stderr]
    return (
        all(c.verdict == "pass" for c in judged)
        and sum(summary["passes"]) >= _VALID_SHARE * sum(summary["decidable"])
        and summary["calibration"].probability >= _CALIBRATION_LEVEL
    )


def findings(results, growth) -> list[str]:
    """Plain statements read off the numbers (no claim the numbers do not carry)."""
    out = pathwise_findings(results, growth) if growth is not None else []
    names = seeded_names(results)
    summaries = {n: seed_summary(results, n) for n in names}
    ok = {}
    for name in names:
        first = [c for r in results for c in r["checks"][name]]
        sm = summaries[name]
        bad = [c for c in first if c.verdict == "fail"]
        ok[name] = valid(sm, first)
        c = sm["calibration"]
        out.append(
            f"- **{name}: {sum(x.verdict == 'pass' for x in first)} pass, {len(bad)} fail at "
            f"seed 0; {sum(sm['passes'])} of {sum(sm['decidable'])} decidable over "
            f"{sm['seeds']} seeds.** {sm['sets']} parameter sets ({sm['member_ratio']:.1f}x a "
            f"forward run in member-steps, {sm['wall_ratio']:.1f}x in wall time); standard error "
            f"a median {sm['se_ratio']:.2f} times the reference's; rms z {c.rms:.2f} "
            f"(two-sided p = {c.probability:.2g}), spread between seeds rms "
            f"{sm['spread'].rms:.2f} (p = {sm['spread'].probability:.2g})"
            + (f"; failures: {'; '.join(f'{x.name}: {x.reason}' for x in bad)}" if bad else "")
            + (". Valid by the rule below." if ok[name] else ". Not valid by the rule below.")
        )
    inconclusive = sorted(
        {c.name for r in results for c in r["checks"][names[0]] if c.verdict == "inconclusive"}
    )
    if inconclusive:
        out.append(
            f"- **Inconclusive** ({', '.join(inconclusive)}): the reference itself is "
            "within 2 standard errors of 0 at this budget, so there is no sign or ratio "
            "to check."
        )
    out.append(
        f"- **Rule.** Valid: every decidable derivative passes at seed 0, at least "
        f"{100 * _VALID_SHARE:.0f}% of them over all seeds, and the pooled z pass the two-sided "
        f"calibration test at p >= {_CALIBRATION_LEVEL:g}."
    )
    default = jaxslip.default_estimator()
    chosen = [
        n
        for n, e in seeded_estimators(settings_of(results)).items()
        if e.description == default.description
    ]
    if chosen:
        out.append(
            f"- **Library default:** `{type(default).__name__}` ({chosen[0]}), "
            + ("valid by the rule above." if ok[chosen[0]] else "**not** valid by the rule above.")
        )
    return out


def settings_of(results) -> dict:
    return results[0]["settings"]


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
            "variate, common random numbers (unbiased for the gradient of the smoothed b), errors "
            "from a bootstrap over realizations with the directions held fixed; *smoothed "
            f"({settings['smoothing_directions_small']} pairs)*: the same at the cost of central "
            "differences;"
            if settings["smoothing_directions"]
            else f"- *smoothed ({settings['smoothing_directions_small']} pairs)*: antithetic "
            f"Gaussian smoothing, sigma = {settings['smoothing_scale']:g} theta, "
            f"{settings['smoothing_directions_small']} direction pairs with a leave-one-out "
            "control variate, common random numbers, errors from a bootstrap over realizations "
            "with the directions held fixed, at the cost of central differences (`Smoothed()`'s "
            "own 20 pairs were not run: --smoothing-directions 0);"
        ),
        (
            "- *central (h = ...)*: central differences with common random numbers, "
            "(b(theta_p (1 + h)) - b(theta_p (1 - h))) / (2 h theta_p) for each parameter, on "
            "2 P + 1 sets (the centre, which a fit runs anyway, and one pair per parameter), "
            f"at h = {', '.join(f'{h:g}' for h in settings['central_spans'])};"
        ),
        (
            f"- *pathwise (forward)*: jax.jacfwd through {settings['window_cycles']:g}-cycle windows "
            "started from the recorded steady-state states, cluster labels held fixed."
            if growth is not None
            else "- the pathwise estimators were not run (--no-pathwise)."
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
            f"ensembles: {settings['seeds']} of {settings['realizations_estimators']}; each burnt in for "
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
        smoothed = [n for n in res["estimates"] if n.startswith(SMOOTHED)]
        sm = res["estimates"][smoothed[0]].diagnostics
        central = [n for n in res["estimates"] if n.startswith("central")]
        lines += [
            "",
            "Reference diagnostics: curvature over the span, c (span theta)^2 = "
            + ", ".join(f"{n} {q[i]:+.3f} +/- {qse[i]:.3f}" for i, n in enumerate(NAMES))
            + "; paired correlation of per-realization b with the centre (median over points) = "
            + ", ".join(f"{n} {fmt(corr[i], 2)}" for i, n in enumerate(NAMES))
            + ".",
            "",
            f"Smoothed diagnostics ({smoothed[0]}): sigma = "
            + ", ".join(f"{n} {s:.3g}" for n, s in zip(NAMES, sm["sigma"]))
            + f"; paired correlation of the +/- runs (median over pairs) = "
            f"{fmt(sm['paired_correlation'], 2)}.",
            "",
            "Central-difference diagnostics: paired correlation of per-realization b at theta_p "
            "(1 +/- h) with the centre (median of the two) = "
            + "; ".join(
                f"{n}: "
                + ", ".join(
                    f"{p} {fmt(r, 2)}"
                    for p, r in zip(NAMES, res["estimates"][n].diagnostics["paired_correlation"])
                )
                for n in central
            )
            + ".",
            "",
        ]
        if PATHWISE not in res["estimates"]:
            continue
        pw = res["estimates"][PATHWISE].diagnostics
        lines += [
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
    lines += calibration_section(results, settings)
    lines += central_span_section(results)
    if growth is not None:
        lines += pathwise_sections(growth, reverse)
    lines += ["## What this shows", ""]
    lines += findings(results, growth)
    lines += ["", "## Conclusion", ""]
    for est_name, v in verdicts.items():
        lines.append(
            f"- {est_name} (seed 0): {v.count('pass')} pass, {v.count('fail')} fail, "
            f"{v.count('inconclusive')} inconclusive of {len(v)}."
        )
    return "\n".join(lines) + "\n"


def pathwise_sections(growth, reverse) -> list[str]:
    lines = [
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
    return lines


# Sections of the report written by other benchmarks or by hand (docs/gradients.md's Lyapunov
# section, from benchmarks/fits/lyapunov.py; the five-seed record of issue 30), kept between their
# markers when the report is written again.
KEPT_SECTIONS = (
    ("<!-- lyapunov:begin -->", "<!-- lyapunov:end -->"),
    ("<!-- seeds-issue30:begin -->", "<!-- seeds-issue30:end -->"),
)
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


def central_span_section(results) -> list[str]:
    """Central differences against their span h: noise against bias."""
    names = [n for n in seeded_names(results) if n.startswith("central")]
    if not names:
        return []
    lines = [
        "## Central differences: the span",
        "",
        (
            "Per span h, over every seed, point and parameter: the median standard error "
            "(relative units), the rms of estimate - reference (the reference's own noise "
            "included), the bias test (the seeds' weighted mean against the reference, chi^2 / n "
            "and its two-sided p) and the rms z. A small h is noisy (the statistic is "
            "discontinuous realization by realization: the noise grows as 1 / h); a large h "
            "is biased by the curvature of b (O(h^2))."
        ),
        "",
        "| span h | median se | rms (estimate - reference) | bias: chi^2 / n, p | rms z |",
        "|---|---|---|---|---|",
    ]
    for n in names:
        sm = seed_summary(results, n)
        se = np.median(
            [c.stderr for r in results for seed in r["seeds"] for c in seed["checks"][n]]
        )
        b = sm["bias"]
        lines.append(
            f"| {n.split('= ')[1].rstrip(')')} | {se:.3f} | {sm['rms_error']:.3f} | "
            f"{b.chi2 / max(b.n, 1):.2f}, {b.probability:.2g} | {sm['calibration'].rms:.2f} |"
        )
    lines.append("")
    return lines


def stripped(result: dict) -> dict:
    """A point's results without the runs, snapshots and ensembles (small enough to pickle)."""

    def light(estimate):
        return dataclasses.replace(estimate, run=None, snapshot=None)

    out = dict(result)
    out["reference"] = light(result["reference"])
    out["estimator_ensemble"] = None
    out["seeds"] = [
        {
            **{k: v for k, v in seed.items() if k != "ensemble"},
            "estimates": {n: light(e) for n, e in seed["estimates"].items()},
        }
        for seed in result["seeds"]
    ]
    out["estimates"] = out["seeds"][0]["estimates"]
    out["checks"] = out["seeds"][0]["checks"]
    return out


def pathwise_diagnostics(statistic, settings):
    """The pathwise gradient against the window length, and reverse mode against forward mode,
    on a small ensemble at the standard set."""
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
    return growth, reverse


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny ensembles (smoke test)")
    parser.add_argument("--out", default=str(ROOT / "docs/gradients.md"), help="report file")
    parser.add_argument("--json", default=None, help="also write the numbers here")
    parser.add_argument("--seeds", type=int, default=None, help="estimator ensembles per point")
    parser.add_argument(
        "--raw", default=None, help="pickle the measurements here before the report is written"
    )
    parser.add_argument(
        "--from-raw", default=None, help="write the report from such a pickle (no simulation)"
    )
    parser.add_argument(
        "--smoothing-directions",
        type=int,
        default=None,
        help="direction pairs of the full Smoothed (default 20; 0: leave it out, the small one stays)",
    )
    parser.add_argument(
        "--smoothing-directions-small",
        type=int,
        default=None,
        help="direction pairs of the small Smoothed (default 4, the cost of central differences; "
        "0: leave it out)",
    )
    parser.add_argument(
        "--central-spans",
        default=None,
        help="spans h of central differences, e.g. 0.1,0.2 ('' leaves them out)",
    )
    parser.add_argument(
        "--forward-repeats", type=int, default=None, help="timed forward runs per seed (default 2)"
    )
    parser.add_argument(
        "--no-pathwise",
        action="store_true",
        help="skip the pathwise estimators and their diagnostics (their sections are left out)",
    )
    args = parser.parse_args(argv)
    settings = dict(QUICK if args.quick else FULL)
    if args.seeds is not None:
        settings["seeds"] = args.seeds
    if args.smoothing_directions is not None:
        settings["smoothing_directions"] = args.smoothing_directions
    if args.smoothing_directions_small is not None:
        settings["smoothing_directions_small"] = args.smoothing_directions_small
    if args.central_spans is not None:
        settings["central_spans"] = tuple(
            float(h) for h in args.central_spans.split(",") if h.strip()
        )
    if args.forward_repeats is not None:
        settings["forward_repeats"] = args.forward_repeats
    settings["pathwise"] = not args.no_pathwise
    statistic = MaximumLikelihoodB(window=settings["window"])
    start = time.perf_counter()
    load_start = os.getloadavg()[0]
    version = source_version()
    if args.from_raw:
        with open(args.from_raw, "rb") as f:
            raw = pickle.load(f)
        results, growth, reverse, settings = (
            raw["results"],
            raw["growth"],
            raw["reverse"],
            raw["settings"],
        )
        wall, cpu, load_start, version = raw["wall"], raw["cpu"], raw["load_start"], raw["version"]
        load_end = raw["load_end"]
    else:
        results = [
            run_point(label, values, settings, statistic, i)
            for i, (label, values) in enumerate(POINTS.items())
        ]
        growth = reverse = None
        if settings["pathwise"]:
            growth, reverse = pathwise_diagnostics(statistic, settings)
        wall = time.perf_counter() - start
        usage = resource.getrusage(resource.RUSAGE_SELF)
        cpu = usage.ru_utime + usage.ru_stime
        load_end = os.getloadavg()[0]
        if args.raw:
            with open(args.raw, "wb") as f:
                pickle.dump(
                    {
                        "results": [stripped(r) for r in results],
                        "growth": growth,
                        "reverse": reverse,
                        "settings": settings,
                        "wall": wall,
                        "cpu": cpu,
                        "load_start": load_start,
                        "load_end": load_end,
                        "version": version,
                    },
                    f,
                )
    report = render(
        results,
        growth,
        reverse,
        settings,
        args.quick,
        wall,
        cpu,
        (load_start, load_end),
        version,
    )
    out = Path(args.out)
    out.write_text(keep_sections(report, out.read_text() if out.exists() else ""))
    log(f"wrote {args.out} ({wall / 60:.1f} min)")
    if args.json:
        payload = {
            "command": "python -m benchmarks.fits.validate_gradients "
            + " ".join(argv or sys.argv[1:]),
            "machine": _common.machine(),
            "version": version,
            "settings": {k: (list(v) if isinstance(v, tuple) else v) for k, v in settings.items()},
            "wall_time": wall,
            "cpu_time": cpu,
            "points": [
                {
                    "label": r["label"],
                    "values": r["values"],
                    "reference": r["reference"].as_dict(),
                    "seeds": [
                        {
                            "forward_time": seed["forward_time"],
                            "forward_member_steps": seed["forward_member_steps"],
                            "estimates": {n: e.as_dict() for n, e in seed["estimates"].items()},
                            "checks": {
                                n: [c.__dict__ for c in cs] for n, cs in seed["checks"].items()
                            },
                        }
                        for seed in r["seeds"]
                    ],
                    "timings": r["timings"],
                }
                for r in results
            ],
            "summary": {
                n: {
                    k: (v.__dict__ if hasattr(v, "__dict__") else v)
                    for k, v in seed_summary(results, n).items()
                }
                for n in seeded_names(results)
            },
            "growth": None
            if growth is None
            else {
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
