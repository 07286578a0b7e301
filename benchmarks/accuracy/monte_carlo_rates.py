"""How often the suite's Monte Carlo checks fail on a correct code (issue 29, item 4).

A check on a random sample (a spread against a reported error, a sample against its truth)
fails now and then on a correct code, the more often the closer its bounds sit to the noise.
This script runs the statistic of each such check over many seeds, as the test computes it (the
tests' own helper functions, loaded from `tests/`), and reports per check: the distribution of the
statistic, how many seeds fail the test's bounds, and where bounds would fail one seed in a
thousand. Where a run of the statistic is too slow for thousands of seeds (the offset fits: 120
or 150 fits per seed), the sample sd's own distribution is known (chi^2 with n - 1 degrees of
freedom for Gaussian fits): the centre is measured over the seeds run, and the rate at the test's
bounds follows from that distribution.

    python -m benchmarks.accuracy.monte_carlo_rates [--seeds 1000] [--fit-seeds 8] [--only NAME]

Writes benchmarks/results/monte_carlo_rates.json (the command, the machine, every value).
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import sys
import time
from pathlib import Path

import numpy as np
from scipy import stats

from benchmarks._common import load_average, machine, save_json

TESTS = Path(__file__).resolve().parents[2] / "tests"


def _test_module(name: str):
    """A module of tests/ (its helpers), loaded from its path; tests/ on the path for its own
    imports (conftest, reference_statistics)."""
    if str(TESTS) not in sys.path:
        sys.path.insert(0, str(TESTS))
    spec = importlib.util.spec_from_file_location(name, TESTS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _summary(values, lo=None, hi=None) -> dict:
    values = np.asarray(values, float)
    out = {
        "n": int(values.size),
        "mean": float(values.mean()),
        "sd": float(values.std(ddof=1)),
        "min": float(values.min()),
        "max": float(values.max()),
        "quantiles_0.05%_99.95%": [float(q) for q in np.quantile(values, [0.0005, 0.9995])],
    }
    if lo is not None or hi is not None:
        fails = np.zeros(values.size, bool)
        if lo is not None:
            fails |= values <= lo
        if hi is not None:
            fails |= values >= hi
        out["bounds"] = [lo, hi]
        out["failures"] = int(fails.sum())
        # a normal fit's rate beyond the bounds (the empirical count of a few thousand seeds
        # resolves 1e-3 only roughly)
        mean, sd = out["mean"], out["sd"]
        rate = 0.0
        if lo is not None:
            rate += stats.norm.cdf((lo - mean) / sd)
        if hi is not None:
            rate += stats.norm.sf((hi - mean) / sd)
        out["normal_rate"] = float(rate)
    return out


def lab_curve(seeds: int) -> dict:
    """test_lab_curve_bins_and_normalizes_like_a_lab: sd of z and median sigma^2 n per seed."""
    import jaxslip

    b, shift, limit = 0.6, 2.0, -1.0
    sd_z, median_sn = [], []
    for seed in range(seeds):
        rng = np.random.default_rng(seed)
        groups = [rng.exponential(1 / b, rng.poisson(2000)) - 4.5 for _ in range(20)]
        target = jaxslip.lab_curve(
            groups, shift=shift, detection_limit=limit, bin_width=0.25, min_count=30
        )
        mu = np.asarray(target.mu)
        lo, hi = mu[0] - 0.125, mu[-1] + 0.125
        expected = (
            math.log(b / (1 - math.exp(-b * (hi - lo))))
            - b * (mu - lo)
            + math.log(math.sinh(b * 0.125) / (b * 0.125))
        )
        z = (np.asarray(target.log_density) - expected) / np.asarray(target.sigma)
        sd_z.append(float(np.std(z)))
        counts = (
            np.exp(target.log_density)
            * 0.25
            * sum(np.sum((g + shift >= lo) & (g + shift < hi)) for g in groups)
        )
        median_sn.append(float(np.median(np.asarray(target.sigma) ** 2 * counts)))
    return {
        "sd_z": _summary(sd_z, 0.5, 1.6),
        "median_sigma2_n": _summary(median_sn, 0.72, 1.3),
    }


def synthetic_b(seeds: int) -> dict:
    """test_reproduce's synthetic curve (b = 1): b, its interval's width, and (b - 1) over the
    standard error the interval implies, per seed."""
    reproduce = _test_module("test_reproduce")
    b, width, z = [], [], []
    for seed in range(seeds):
        value = reproduce.b_value(reproduce._synthetic_curve(np.random.default_rng(seed), b=1.0))
        b.append(value.value)
        width.append(value.hi - value.lo)
        z.append((value.value - 1.0) / ((value.hi - value.lo) / (2 * stats.norm.ppf(0.975))))
    z = np.abs(z)
    return {
        "b": _summary(b, 1.0 - reproduce.B_TOLERANCE, 1.0 + reproduce.B_TOLERANCE),
        "interval_width": _summary(width, None, reproduce.WIDTH_BOUND),
        "abs_z": _summary(z),
        "share_of_intervals_missing_1": float(np.mean(z > stats.norm.ppf(0.975))),
    }


def lab_curve_repeats(sets: int) -> dict:
    """test_lab_curve_...: the mean over bins of (sd of ln P over 100 curves) / median sigma."""
    import jaxslip

    b, shift, limit = 0.6, 2.0, -1.0
    means = []
    for s in range(sets):
        rng = np.random.default_rng(10_000 + s)
        values = {}
        for _ in range(100):
            groups = [rng.exponential(1 / b, rng.poisson(2000)) - 4.5 for _ in range(20)]
            target = jaxslip.lab_curve(
                groups, shift=shift, detection_limit=limit, bin_width=0.25, min_count=30
            )
            for m, value, sigma in zip(target.mu, target.log_density, target.sigma):
                values.setdefault(round(m, 9), []).append((value, sigma))
        ratios = [
            np.std(np.asarray(v)[:, 0], ddof=1) / np.median(np.asarray(v)[:, 1])
            for v in values.values()
            if len(v) == 100
        ]
        means.append(float(np.mean(ratios)))
    return {"mean_ratio": _summary(means, 0.95, 1.07)}


def delta_method(seeds: int, fit_lab) -> dict:
    """test_delta_method_variance_matches_the_bootstrap: the smallest and largest ratio."""
    low, high = [], []
    for seed in range(seeds):
        ratio = fit_lab.delta_method_to_bootstrap_ratio(np.random.default_rng(seed))
        low.append(float(ratio.min()))
        high.append(float(ratio.max()))
    lo, hi = fit_lab.RATES["delta_method"]
    return {"min_ratio": _summary(low, lo, None), "max_ratio": _summary(high, None, hi)}


def _chi2_rate(centre: float, n_fits: int, lo: float, hi: float) -> float:
    """P(s / error outside (lo, hi)) when s is the sample sd of n Gaussian fits whose true sd is
    `centre` times the error."""
    dof = n_fits - 1
    return float(
        stats.chi2.cdf((lo / centre) ** 2 * dof, dof) + stats.chi2.sf((hi / centre) ** 2 * dof, dof)
    )


def _chi2_bounds(centre: float, n_fits: int, rate: float = 1e-3) -> list[float]:
    dof = n_fits - 1
    return [
        centre * math.sqrt(stats.chi2.ppf(rate / 2, dof) / dof),
        centre * math.sqrt(stats.chi2.ppf(1 - rate / 2, dof) / dof),
    ]


def offset_spreads(seeds: int, fit_lab) -> dict:
    """The two offset-error checks: spread of the fitted offsets over the median error."""
    plain, correlated, understated = [], [], []
    for seed in range(seeds):
        fitted, error = fit_lab.offset_fits_to_noisy_curves(np.random.default_rng(seed))
        plain.append(float(np.std(fitted, ddof=1) / error))
        fitted, as_model, independent = fit_lab.offset_fits_with_correlated_noise(
            np.random.default_rng(seed)
        )
        spread = float(np.std(fitted, ddof=1))
        correlated.append(spread / float(np.median(as_model)))
        understated.append(spread / float(np.median(independent)))
        print(f"  seed {seed}: {plain[-1]:.3f} {correlated[-1]:.3f} {understated[-1]:.3f}")
    out = {}
    for name, values, n_fits in (
        ("offset_spread", plain, 120),
        ("correlated_offset_spread", correlated, 150),
    ):
        centre = float(np.mean(values))
        # the centre's own uncertainty (sd over the seeds / sqrt(seeds)) widens the bounds
        centre_se = float(np.std(values, ddof=1) / math.sqrt(len(values)))
        lo, hi = fit_lab.RATES[name]
        out[name] = {
            **_summary(values, lo, hi),
            "centre": centre,
            "centre_stderr": centre_se,
            "chi2_rate_at_bounds": _chi2_rate(centre, n_fits, lo, hi),
            "chi2_rate_at_bounds_centre_2se_off": max(
                _chi2_rate(centre - 2 * centre_se, n_fits, lo, hi),
                _chi2_rate(centre + 2 * centre_se, n_fits, lo, hi),
            ),
            "bounds_for_1e-3": _chi2_bounds(centre, n_fits),
        }
    out["independent_understates"] = _summary(
        understated, fit_lab.RATES["independent_understates"], None
    )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=1000, help="seeds of the fast checks")
    parser.add_argument("--fit-seeds", type=int, default=8, help="seeds of the offset fits")
    parser.add_argument(
        "--only",
        choices=["lab_curve", "lab_curve_repeats", "synthetic_b", "delta_method", "offset_spreads"],
    )
    args = parser.parse_args()
    import jax

    jax.config.update("jax_enable_x64", True)
    fit_lab = _test_module("test_fit_lab")
    results = {}
    checks = {
        "lab_curve": lambda: lab_curve(args.seeds),
        "lab_curve_repeats": lambda: lab_curve_repeats(max(2, args.seeds // 30)),
        "synthetic_b": lambda: synthetic_b(args.seeds),
        "delta_method": lambda: delta_method(max(1, args.seeds // 10), fit_lab),
        "offset_spreads": lambda: offset_spreads(args.fit_seeds, fit_lab),
    }
    for name, run in checks.items():
        if args.only and name != args.only:
            continue
        start = time.perf_counter()
        print(f"{name} ...", flush=True)
        results[name] = {**run(), "seconds": time.perf_counter() - start}
        print(results[name], flush=True)
    path = save_json(
        f"monte_carlo_rates{'_' + args.only if args.only else ''}",
        {
            "command": "python -m benchmarks.accuracy.monte_carlo_rates " + " ".join(sys.argv[1:]),
            "machine": machine(),
            "load": load_average(),
            "results": results,
        },
    )
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
