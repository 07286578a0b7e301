"""Magnitude statistics of the reproduction, each a `Value` with its 95% interval over
realizations: b, the crossover mu_0 and the rising slope b' read off ln P(mu), fractions and
quantiles of mu, the span of moments, local slopes, the lattice's quantization, and the distance
between two curves' histograms."""

from __future__ import annotations

import math

import numpy as np

from .._statistics import fit_b_least_squares, fit_b_maximum_likelihood, magnitude_distribution
from ._curve import N_BOOTSTRAP, Curve, Value, from_stderr, shape

WINDOW_END = -1.0  # the b window ends at the paper's mu_0


def default_window(curve: Curve) -> tuple[float, float]:
    """The b window: from the small-event mode (`Shape.mode`) to mu = -1 (as `summarize`, whose
    mode is the most populated bin of all)."""
    lo = curve.shape.mode
    if not (math.isfinite(lo) and lo < WINDOW_END - 1.0):
        return (math.nan, math.nan)
    return (lo, WINDOW_END)


def b_value(
    curve: Curve, *, window=None, method: str = "maximum_likelihood", bin_width: float = 0.25
) -> Value:
    """Natural-log b with its 95% interval (bootstrap over realizations)."""
    window = default_window(curve) if window is None else tuple(window)
    if not all(math.isfinite(w) for w in window):
        return Value(math.nan)
    common = {"groups": curve.group, "n_bootstrap": N_BOOTSTRAP}
    if method == "maximum_likelihood":
        fit = fit_b_maximum_likelihood(curve.mu, window, **common)
    else:
        fit = fit_b_least_squares(curve.mu, window, bin_width=bin_width, **common)
    return from_stderr(fit.b, fit.stderr)


def _bootstrap_over_groups(curve: Curve, statistic, n: int = N_BOOTSTRAP, seed: int = 0):
    """Standard deviation of `statistic(mu)` over resamples of whole realizations."""
    rng = np.random.default_rng(seed)
    parts = [curve.mu[curve.group == g] for g in range(curve.n_groups)]
    values = []
    for _ in range(n):
        pick = rng.integers(0, len(parts), len(parts))
        values.append(statistic(np.concatenate([parts[i] for i in pick])))
    values = np.asarray(values, float)
    values = values[np.isfinite(values)]
    return float(values.std(ddof=1)) if values.size >= 2 else math.nan


def _shape_value(curve: Curve, field: str) -> Value:
    estimate = getattr(curve.shape, field)
    if not math.isfinite(estimate):
        return Value(math.nan)
    stderr = _bootstrap_over_groups(curve, lambda mu: getattr(shape(mu), field))
    return from_stderr(estimate, stderr)


def mu_0(curve: Curve) -> Value:
    """Crossover mu_0: the minimum of ln P between the small-event mode and the large peak."""
    return _shape_value(curve, "mu_0")


def rising_slope(curve: Curve) -> Value:
    """The paper's b': slope of ln P from mu_0 up to the large-event peak (positive: rising)."""
    return _shape_value(curve, "rise")


def steepest_fall(curve: Curve) -> Value:
    """Second reading of mu_0: where ln P falls fastest between the small-event mode and mu_0."""
    return _shape_value(curve, "fall")


def hinge_mu_0(curve: Curve) -> Value:
    """mu_0 of `jaxslip.summarize`'s two-segment fit (mode to large-event peak), for comparison."""
    cross = curve.summary.crossover
    return from_stderr(cross.mu_0, cross.stderr_mu_0)


def fraction(curve: Curve, predicate) -> Value:
    """Fraction of a realization's events whose mu satisfies `predicate` (interval clipped to
    [0, 1])."""
    value = curve.per_realization(lambda e: float(np.mean(predicate(e.mu))) if len(e) else math.nan)
    return Value(value.value, max(value.lo, 0.0), min(value.hi, 1.0))


def quantile(curve: Curve, q: float) -> Value:
    return curve.per_realization(lambda e: float(np.quantile(e.mu, q)) if len(e) else math.nan)


def moment_span_decades(curve: Curve) -> Value:
    """log10(M_max / M_min) within a realization."""
    return curve.per_realization(
        lambda e: float(np.log10(e.moment.max() / e.moment.min())) if len(e) else math.nan
    )


def local_slopes(curve: Curve, centers, width: float = 1.0) -> list[Value]:
    """Maximum-likelihood b over windows [c - width/2, c + width/2]: the local slope profile."""
    return [b_value(curve, window=(c - width / 2, c + width / 2)) for c in centers]


def quantization(curve: Curve) -> dict:
    """Where the lattice makes P(mu) discrete: the smallest moments are whole lattice points."""
    n = curve.events.n_points
    mu = curve.mu
    return {
        "fraction_single_point": float(np.mean(n == 1)) if n.size else math.nan,
        "fraction_le_3_points": float(np.mean(n <= 3)) if n.size else math.nan,
        "mu_max_single_point": float(mu[n == 1].max()) if np.any(n == 1) else math.nan,
        "mu_min": float(mu.min()) if mu.size else math.nan,
        "mode": float(curve.shape.mode),
    }


def histogram_distance(a: Curve, b: Curve, *, bin_width: float = 0.5, min_count: int = 20):
    """Largest |ln P_a - ln P_b| over bins above both small-event modes (out of the comb of the
    smallest clusters) where both curves have >= min_count events."""
    edges = magnitude_distribution(np.concatenate([a.mu, b.mu]), bin_width=bin_width).edges
    pa, _ = np.histogram(a.mu, edges)
    pb, _ = np.histogram(b.mu, edges)
    start = max(a.shape.mode, b.shape.mode)
    use = (pa >= min_count) & (pb >= min_count) & (edges[:-1] >= start - 1e-9)
    if not use.any():
        return math.nan
    diff = np.log(pa[use] / a.mu.size) - np.log(pb[use] / b.mu.size)
    return float(np.max(np.abs(diff)))
