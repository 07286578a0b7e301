"""Honest statistics (issue 12, item 5): no error is ever exactly zero, warnings appear exactly
when a fit holds too few events or independent groups, a bimodal mu_0 is reported as such, and the
fast summary (all bootstrap resamples as one weighted sum of per-group rows) gives what the plain
loop over resamples gives.

The reference implementation below is the one the package had before: a Python loop over
resamples, each materialized as an array of events and refitted (least squares with `np.polyfit`,
maximum likelihood with `brentq` on the score equation written out here, the two-segment fit with
its grid and `scipy.optimize.minimize_scalar`).
"""

import math
import re
import types

import numpy as np
import pytest
import scipy.optimize

import jaxslip
import jaxslip._statistics as st
from jaxslip._cli._scan import _table
from jaxslip._scans._options import ScanStatistics
from jaxslip._scans._point_statistics import STDERR_FLAG_MEANINGS, STDERR_FLAGS
from jaxslip._scans._scan import scan
from jaxslip._statistics._bootstrap import _resamples
from jaxslip._statistics._crossover import _modes
from jaxslip._statistics._warnings import MODE_GAP_BINS, MODE_MIN_SHARE


def truncated_exponential(rng, b, lo, hi, size):
    """Samples of the density b e^{-b mu} on [lo, hi] by inverting the CDF (b > 0)."""
    return lo - np.log1p(-rng.random(size) * -np.expm1(-b * (hi - lo))) / b


def two_regime(rng, size, *, lo=-4.0, mu_0=-1.0, hi=3.0, b=1.0, b_prime=1.5):
    """Continuous piecewise-exponential density: slope -b below mu_0, -b_prime above it."""
    mass_small = -np.expm1(-b * (mu_0 - lo)) / b
    mass_large = np.exp(-b * (mu_0 - lo)) * -np.expm1(-b_prime * (hi - mu_0)) / b_prime
    n_large = rng.binomial(size, mass_large / (mass_small + mass_large))
    return np.concatenate(
        [
            truncated_exponential(rng, b, lo, mu_0, size - n_large),
            truncated_exponential(rng, b_prime, mu_0, hi, n_large),
        ]
    )


# A zero error printed with any number of decimals ("+/- 0.000", "+-0.00", "+/- 0").
ZERO_ERROR = re.compile(r"(\+/- ?|\+-)0(\.0*)?(?![0-9.e])")


def assert_no_zero_error(text: str):
    assert ZERO_ERROR.search(text) is None, text


# ------------------------------------------------------------------------------------------------
# The reference: the plain loop over resamples


def reference_bootstrap(statistic, mu, groups, n_bootstrap, seed):
    """Replicates of `statistic` over resamples of whole groups (single events without groups),
    each resample an array of its events; the draws of `numpy.random.default_rng(seed)`, the
    groups taken in the order of their contents (size, then sorted magnitudes: the library's
    canonical order, which relabelling leaves as it is)."""
    rng = np.random.default_rng(seed)
    if groups is None:
        members = [np.array([value]) for value in mu]
    else:
        members = [np.sort(mu[groups == label]) for label in np.unique(groups)]
        members.sort(key=lambda m: (m.size, tuple(m)))
    replicates = []
    for _ in range(n_bootstrap):
        pick = rng.integers(0, len(members), size=len(members))
        replicates.append(statistic(np.concatenate([members[i] for i in pick])))
    return np.asarray(replicates, float)


def reference_histogram(mu, bin_width):
    index = np.floor(mu / bin_width).astype(np.int64)
    first = index.min()
    counts = np.bincount(index - first)
    centres = (np.arange(first, first + counts.size) + 0.5) * bin_width
    return centres, counts


def reference_least_squares_b(mu, window, bin_width):
    centres, counts = reference_histogram(mu, bin_width)
    use = (centres >= window[0]) & (centres <= window[1]) & (counts > 0)
    if use.sum() < 3:
        return math.nan
    slope, _ = np.polyfit(centres[use], np.log(counts[use] / (mu.size * bin_width)), 1)
    return -slope


def reference_maximum_likelihood_b(mu, window):
    lo, hi = window
    x = mu[(mu >= lo) & (mu <= hi)] - lo
    if x.size < 2:
        return math.nan
    length, ratio = hi - lo, x.mean() / (hi - lo)
    # The truncated exponential's mean on [0, L] is L (1/t - 1/(e^t - 1)), t = b L; b > 0 here.
    t = scipy.optimize.brentq(
        lambda t: 1 / t - 1 / np.expm1(t) - ratio, 1e-8, 1 / ratio, xtol=1e-14, rtol=1e-15
    )
    return t / length


def reference_hinge(mu, bin_width, fit_range, min_count=5):
    """The two-segment fit as the package computed it before: weighted least squares at each
    breakpoint of a grid of bin_width / 20, polished by minimize_scalar(method="bounded")."""
    centres, counts = reference_histogram(mu, bin_width)
    use = (counts >= min_count) & (centres >= fit_range[0]) & (centres <= fit_range[1])
    x, w = centres[use], counts[use].astype(float)
    y = np.log(counts[use] / (mu.size * bin_width))
    if x.size < 6:
        return np.full(3, math.nan)

    def solve(c):
        design = np.stack([np.ones_like(x), np.minimum(x - c, 0), np.maximum(x - c, 0)], axis=1)
        coefficients = np.linalg.solve(design.T @ (w[:, None] * design), design.T @ (w * y))
        return coefficients, float(np.sum(w * (y - design @ coefficients) ** 2))

    first, last, step = x[2], x[-3], bin_width / 20
    grid = np.append(np.arange(first, last, step), last)
    rss = np.array([solve(c)[1] for c in grid])
    best = int(np.argmin(rss))
    polish = scipy.optimize.minimize_scalar(
        lambda c: solve(c)[1],
        bounds=(max(first, grid[best] - step), min(last, grid[best] + step)),
        method="bounded",
        options={"xatol": 1e-6 * bin_width},
    )
    mu_0 = float(polish.x) if polish.fun < rss[best] else float(grid[best])
    (_, beta_small, beta_large), _ = solve(mu_0)
    return np.array([mu_0, -beta_small, -beta_large])


# ------------------------------------------------------------------------------------------------
# The fast summary equals the loop


@pytest.fixture(scope="module")
def known_b_sample():
    rng = np.random.default_rng(12)
    mu = two_regime(rng, 24000)  # b = 1 up to mu_0 = -1, b' = 1.5 above
    return mu, rng.integers(0, 12, mu.size)


def test_resamples_are_the_loops_draws(known_b_sample):
    mu, groups = known_b_sample
    resamples = _resamples(groups, mu.size, 40, seed=7)
    rng = np.random.default_rng(7)
    loop = np.stack([np.bincount(rng.integers(0, 12, size=12), minlength=12) for _ in range(40)])
    np.testing.assert_array_equal(resamples.counts, loop)


def test_fast_summary_equals_the_plain_loop(known_b_sample):
    mu, groups = known_b_sample
    n, seed, width = 60, 3, 0.25
    summary = st.summarize(mu, groups=groups, n_bootstrap=n, seed=seed, bin_width=width)
    window = summary.window
    ml, ls, cross = summary.maximum_likelihood, summary.least_squares, summary.crossover

    assert ml.b == pytest.approx(reference_maximum_likelihood_b(mu, window), rel=1e-12)
    assert ls.b == pytest.approx(reference_least_squares_b(mu, window, width), rel=1e-12)
    assert abs(ml.b - 1.0) < 3 * ml.stderr  # the data's b
    ml_loop = reference_bootstrap(
        lambda s: reference_maximum_likelihood_b(s, window), mu, groups, n, seed
    )
    ls_loop = reference_bootstrap(
        lambda s: reference_least_squares_b(s, window, width), mu, groups, n, seed
    )
    assert ml.stderr_bootstrap == pytest.approx(np.std(ml_loop, ddof=1), rel=1e-9)
    assert ls.stderr_bootstrap == pytest.approx(np.std(ls_loop, ddof=1), rel=1e-9)

    # The breakpoint polish stops within 1e-6 bin widths: the old and new searches agree to that.
    point = reference_hinge(mu, width, cross.fit_range)
    assert cross.mu_0 == pytest.approx(point[0], abs=1e-6 * width)
    assert (cross.b, cross.b_prime) == pytest.approx(tuple(point[1:]), abs=1e-6)
    loop = reference_bootstrap(
        lambda s: reference_hinge(s, width, cross.fit_range), mu, groups, n, seed
    )
    stderr = np.std(loop, axis=0, ddof=1)
    assert cross.mu_0_error == "bootstrap" and cross.n_bootstrap_ok == n
    assert cross.stderr_mu_0 == pytest.approx(stderr[0], rel=1e-4)
    assert cross.stderr_b == pytest.approx(stderr[1], rel=1e-4)
    assert cross.stderr_b_prime == pytest.approx(stderr[2], rel=1e-4)


def test_bootstrap_over_single_events_equals_the_loop(known_b_sample):
    mu = known_b_sample[0][:3000]
    fit = st.fit_b_least_squares(mu, (-3.5, -1.5), n_bootstrap=25, seed=5)
    loop = reference_bootstrap(
        lambda s: reference_least_squares_b(s, (-3.5, -1.5), 0.25), mu, None, 25, 5
    )
    assert fit.stderr_bootstrap == pytest.approx(np.std(loop, ddof=1), rel=1e-9)
    ml = st.fit_b_maximum_likelihood(mu, (-3.5, -1.5), n_bootstrap=25, seed=5)
    loop = reference_bootstrap(
        lambda s: reference_maximum_likelihood_b(s, (-3.5, -1.5)), mu, None, 25, 5
    )
    assert ml.stderr_bootstrap == pytest.approx(np.std(loop, ddof=1), rel=1e-9)
    assert ml.error_source == "analytic" and {w.kind for w in ml.warnings} == {"no_groups"}


# ------------------------------------------------------------------------------------------------
# No exact-zero error, whatever the cause


def test_identical_groups_give_no_error_instead_of_zero():
    # Every resample of identical groups is the sample itself: every spread is exactly 0.
    base = two_regime(np.random.default_rng(4), 6000)
    mu, groups = np.tile(base, 6), np.repeat(np.arange(6), base.size)
    summary = st.summarize(mu, groups=groups, n_bootstrap=30)
    for fit in (summary.maximum_likelihood, summary.least_squares):
        assert math.isfinite(fit.b) and math.isnan(fit.stderr) and math.isnan(fit.stderr_bootstrap)
        assert fit.error_source == "unavailable" and math.isfinite(fit.stderr_analytic)
        assert "no_spread" in {w.kind for w in fit.warnings}
    cross = summary.crossover
    assert math.isnan(cross.stderr_mu_0) and math.isnan(cross.stderr_b_prime)
    assert cross.mu_0_error in ("no_spread", "at_edge")
    text = str(summary)
    assert_no_zero_error(text)
    assert "b = " in text and "+/- n/a" in text and "every bootstrap resample gave the same" in text


def test_one_group_holding_the_window_gives_no_error_instead_of_zero():
    # Realization 1 has no event in the b window: its resamples either fail (no events) or equal
    # realization 0's b, which is the b of all events: the old bootstrap said +/- 0.000.
    rng = np.random.default_rng(5)
    inside = truncated_exponential(rng, 1.0, -3.0, -1.0, 800)
    outside = rng.uniform(0.0, 2.0, 300)
    mu = np.concatenate([inside, outside, rng.uniform(0.0, 2.0, 300)])
    groups = np.repeat([0, 0, 1], [800, 300, 300])
    for fit in (
        st.fit_b_maximum_likelihood(mu, (-3.0, -1.0), groups=groups, n_bootstrap=80),
        st.fit_b_least_squares(mu, (-3.0, -1.0), groups=groups, n_bootstrap=80),
    ):
        assert math.isnan(fit.stderr) and fit.error_source == "unavailable"
        assert fit.n_bootstrap_failed > 0 and fit.n_groups == 2 and fit.n_groups_used == 1
        kinds = {w.kind for w in fit.warnings}
        assert {"no_spread", "few_groups", "failed_resamples"} <= kinds


def test_points_exactly_on_the_line_give_no_error_instead_of_zero():
    # Three bins of 4, 2 and 1 events: ln P falls by exactly ln 2 per bin, a zero residual.
    mu = np.repeat([-2.875, -2.625, -2.375], [4, 2, 1])
    fit = st.fit_b_least_squares(mu, (-3.0, -2.25), n_bootstrap=0)
    assert fit.b == pytest.approx(4 * math.log(2)) and fit.stderr_analytic < 1e-12
    assert math.isnan(fit.stderr) and fit.error_source == "unavailable"
    assert {"no_spread", "few_events", "no_groups"} <= {w.kind for w in fit.warnings}


def test_mu_0_at_the_edge_of_its_range_is_not_determined():
    # An exponential with a spike in its last bin: the break wants to sit beyond the 3rd-last
    # bin, the end of its range, in the fit of all events and in every resample.
    rng = np.random.default_rng(1)
    mu = np.concatenate(
        [truncated_exponential(rng, 1.0, -4.0, 1.0, 20000), rng.uniform(0.8, 1.0, 3000)]
    )
    fit = st.fit_crossover(mu, groups=rng.integers(0, 20, mu.size), n_bootstrap=50)
    assert fit.at_edge and fit.mu_0 == fit.search_range[1] and fit.edge_share == 1.0
    assert fit.mu_0_error == "at_edge" and math.isnan(fit.stderr_mu_0)
    assert fit.search_range == (-3.375, 0.375)  # the 3rd and 3rd-last centres of -4 .. 1
    assert "at_edge" in {w.kind for w in fit.warnings}
    summary = st.summarize(
        mu, groups=rng.integers(0, 20, mu.size), n_bootstrap=30, window=(-3.5, -1.5)
    )
    text = str(summary)
    assert_no_zero_error(text)
    assert "not determined (at the edge of its search range" in text


def test_a_well_determined_mu_0_keeps_its_error():
    rng = np.random.default_rng(6)
    mu = two_regime(rng, 30000)
    fit = st.fit_crossover(mu, groups=rng.integers(0, 20, mu.size), n_bootstrap=100)
    assert not fit.at_edge and not fit.bimodal and fit.mu_0_error == "bootstrap"
    # Over 200 seeds of this construction the bootstrap error ran 0.042..0.29 (median 0.13; here
    # 0.085) and (mu_0 + 1) / error had sd 0.96, beyond 3 in 0.5 % of the seeds: 3.3 errors
    # (about 0.06 % for that sd) and an error below 0.35 keep a correct code failing less than
    # once in a thousand seeds, and an error bar grown useless (or mu_0 = 0 here) fails.
    assert 0 < fit.stderr_mu_0 < 0.35 and abs(fit.mu_0 + 1.0) < 3.3 * fit.stderr_mu_0
    assert fit.search_range[0] < fit.mu_0 < fit.search_range[1]


def test_small_errors_are_printed_with_significant_digits():
    for stderr, text in [
        (0.0123, "0.012"),
        (0.0004, "0.0004"),
        (3.1e-5, "3.1e-05"),
        (math.nan, "n/a"),
        (0.0, "n/a"),
    ]:
        assert st.format_error(stderr) == text


# ------------------------------------------------------------------------------------------------
# Warnings appear exactly when they should


@pytest.mark.parametrize("n_inside", [st.MIN_EVENTS - 1, st.MIN_EVENTS])
def test_few_events_warning_at_the_threshold(n_inside):
    rng = np.random.default_rng(n_inside)
    mu = np.concatenate(
        [truncated_exponential(rng, 1.0, -3.0, -1.0, n_inside), rng.uniform(0.0, 2.0, 500)]
    )
    fit = st.fit_b_maximum_likelihood(
        mu, (-3.0, -1.0), groups=rng.integers(0, 10, mu.size), n_bootstrap=20
    )
    assert fit.n_used == n_inside
    assert ("few_events" in {w.kind for w in fit.warnings}) == (n_inside < st.MIN_EVENTS)


@pytest.mark.parametrize(
    "n_groups, empty_groups, warned",
    [
        (st.MIN_GROUPS, 0, False),
        (st.MIN_GROUPS - 1, 0, True),
        (st.MIN_GROUPS, 1, True),  # one group has no event in the window: it does not count
    ],
)
def test_few_groups_warning_at_the_threshold(n_groups, empty_groups, warned):
    rng = np.random.default_rng(n_groups)
    mu = truncated_exponential(rng, 1.0, -3.0, -1.0, 3000)
    groups = rng.integers(0, n_groups - empty_groups, mu.size)
    extra = rng.uniform(0.0, 1.0, 200 * empty_groups)
    mu = np.concatenate([mu, extra])
    groups = np.concatenate([groups, np.full(extra.size, n_groups - 1)])
    summary = st.summarize(mu, groups=groups, window=(-3.0, -1.0), n_bootstrap=30)
    ml = summary.maximum_likelihood
    assert ml.n_groups == n_groups and ml.n_groups_used == n_groups - empty_groups
    assert ("few_groups" in {w.kind for w in ml.warnings}) == warned
    assert ("only" in str(summary) and "independent group" in str(summary)) == warned


def test_no_groups_warning():
    mu = truncated_exponential(np.random.default_rng(8), 1.0, -3.0, -1.0, 2000)
    assert "no_groups" in {
        w.kind for w in st.fit_b_least_squares(mu, (-3.0, -1.0), n_bootstrap=5).warnings
    }
    grouped = st.fit_b_least_squares(mu, (-3.0, -1.0), groups=np.arange(mu.size) % 8, n_bootstrap=5)
    assert "no_groups" not in {w.kind for w in grouped.warnings}


@pytest.mark.parametrize("size", [2000, 3000, 30000])
def test_crossover_few_events_warning_follows_its_smaller_segment(size):
    rng = np.random.default_rng(size)
    mu = two_regime(rng, size, b_prime=2.5)
    fit = st.fit_crossover(mu, groups=rng.integers(0, 10, mu.size), n_bootstrap=20)
    # The segment counts against the histogram of the bins the fit used.
    centres, counts = reference_histogram(mu, fit.bin_width)
    use = counts >= fit.min_count
    assert fit.n_used_small == counts[use & (centres <= fit.mu_0)].sum()
    assert fit.n_used_large == counts[use & (centres >= fit.mu_0)].sum()
    smaller = min(fit.n_used_small, fit.n_used_large)
    assert ("few_events" in {w.kind for w in fit.warnings}) == (smaller < st.MIN_EVENTS)


def test_the_thresholds_are_straddled_by_the_crossover_cases():
    # The parametrization above must see both sides of the threshold, or it tests nothing.
    smaller = []
    for size in (2000, 30000):
        rng = np.random.default_rng(size)
        fit = st.fit_crossover(two_regime(rng, size, b_prime=2.5), n_bootstrap=0)
        smaller.append(min(fit.n_used_small, fit.n_used_large))
    assert smaller[0] < st.MIN_EVENTS <= smaller[1]


# ------------------------------------------------------------------------------------------------
# Bimodal mu_0


def test_modes_of_a_synthetic_bootstrap_distribution():
    rng = np.random.default_rng(9)
    width = 0.25
    two = np.concatenate([rng.normal(-2.6, 0.1, 90), rng.normal(2.4, 0.1, 110)])
    modes = _modes(two, width)
    assert len(modes) == 2
    (low, low_share), (high, high_share) = modes
    assert low == pytest.approx(-2.6, abs=0.05) and high == pytest.approx(2.4, abs=0.05)
    assert (low_share, high_share) == (0.45, 0.55)
    assert _modes(rng.normal(0.0, 1.0, 200), width) == ()  # unimodal, even if wide
    # The share threshold: a far cluster of 10% is an outlier group, not a mode.
    assert (
        _modes(np.concatenate([rng.normal(-2.6, 0.1, 20), rng.normal(2.4, 0.1, 180)]), width) == ()
    )
    cut = int(MODE_MIN_SHARE * 200)
    assert len(_modes(np.concatenate([np.full(cut, -3.0), np.full(200 - cut, 3.0)]), width)) == 2
    # The gap threshold, on both sides.
    gap = MODE_GAP_BINS * width
    assert len(_modes(np.array([0.0] * 50 + [gap * 1.01] * 50), width)) == 2
    assert _modes(np.array([0.0] * 50 + [gap * 0.99] * 50), width) == ()


def test_bimodal_crossover_is_reported_with_both_modes():
    # Two realizations with their breaks far apart: the resamples of one realization alone
    # (a quarter each) and the mixture fall on two distant breakpoints.
    rng = np.random.default_rng(0)
    a = two_regime(rng, 20000, mu_0=-2.5, b=1.0, b_prime=0.3)
    b = two_regime(rng, 20000, mu_0=1.5, b=0.3, b_prime=1.5)
    mu, groups = np.concatenate([a, b]), np.repeat([0, 1], [a.size, b.size])
    fit = st.fit_crossover(mu, groups=groups, n_bootstrap=200)
    assert fit.bimodal and fit.mu_0_error == "bimodal" and math.isnan(fit.stderr_mu_0)
    (low, low_share), (high, high_share) = fit.modes
    assert low < -2.0 and high > 1.0 and low_share + high_share == pytest.approx(1.0)
    assert min(low_share, high_share) >= MODE_MIN_SHARE
    assert "bimodal" in {w.kind for w in fit.warnings}
    summary = st.summarize(mu, groups=groups, n_bootstrap=200, window=(-4.0, -3.0))
    assert summary.crossover.bimodal  # its fit range runs from the mode to the large-event peak
    text = str(summary)
    assert "2 distant values" in text and "bimodal" not in text.split("warnings:")[0]
    for value, share in summary.crossover.modes:
        assert f"{value:.2f} ({share:.0%} of resamples)" in text
    assert_no_zero_error(text)


def test_unimodal_crossover_is_not_called_bimodal():
    rng = np.random.default_rng(10)
    fit = st.fit_crossover(
        two_regime(rng, 30000), groups=rng.integers(0, 30, 30000), n_bootstrap=200
    )
    assert not fit.bimodal and fit.modes == ()


# ------------------------------------------------------------------------------------------------
# The groups of a run


def fake_run(realizations, cycles, n_blocks=50, v=0.015):
    dt = 0.0002 / v
    steps = int(round(cycles / (v * dt)))
    step_start = np.tile(np.arange(0, steps, 100), realizations)
    member = np.repeat(np.arange(realizations), steps // 100)
    plan = types.SimpleNamespace(
        realizations=realizations,
        steps=steps,
        dt=dt,
        params=types.SimpleNamespace(v=v),
        chain=types.SimpleNamespace(n_blocks=n_blocks),
    )
    return types.SimpleNamespace(
        plan=plan, member=member, events=types.SimpleNamespace(step_start=step_start)
    )


@pytest.mark.parametrize(
    "realizations, cycles, expected",
    [
        (16, 40, 16),  # enough realizations: the realizations
        (2, 40, 2),  # too short for a block of N = 50 cycles: one group per realization
        (2, 120, 4),  # 2 blocks of 60 cycles per realization
        (1, 260, 5),  # 5 blocks of 52 cycles
    ],
)
def test_bootstrap_groups_are_realizations_or_blocks_of_n_cycles(realizations, cycles, expected):
    run = fake_run(realizations, cycles)
    groups = jaxslip.bootstrap_groups(run)
    assert np.unique(groups).size == expected
    # A group never spans two realizations, and its events lie within one block of >= N cycles.
    cycle_steps = 1 / (0.015 * run.plan.dt)
    for label in np.unique(groups):
        inside = groups == label
        assert np.unique(run.member[inside]).size == 1
        if expected > realizations:
            span = np.ptp(run.events.step_start[inside]) + 100
            assert 50 * cycle_steps <= span <= run.plan.steps


# ------------------------------------------------------------------------------------------------
# The scan: table and dataset of a tiny 2-realization scan


def test_tiny_two_realization_scan_shows_no_zero_error():
    ds = scan(
        {"k": [250.0, 320.0], "gamma": [3.0, 5.0]},
        chain=jaxslip.Chain(n_blocks=8),
        steps=4000,
        burn_steps=1000,
        seed=5,
        realizations=2,
        statistics=ScanStatistics(n_bootstrap=30),
    )
    not_fitted = STDERR_FLAG_MEANINGS.index("not_fitted")
    with_error = [STDERR_FLAG_MEANINGS.index(m) for m in ("bootstrap", "analytic")]
    for flag in STDERR_FLAGS:
        stderr = ds[flag.removesuffix("_flag")].values
        assert not np.any(stderr == 0.0), flag
        assert np.all(np.isfinite(stderr) == np.isin(ds[flag].values, with_error)), flag
        value = ds[flag.removesuffix("_stderr_flag")].values
        assert np.all(np.isnan(value) == (ds[flag].values == not_fitted)), flag
        assert ds[flag].attrs["flag_meanings"].split() == list(STDERR_FLAG_MEANINGS)
    fitted = np.isfinite(ds.b_maximum_likelihood.values)
    assert fitted.any() and np.all(ds.n_groups.values == 2)
    assert np.all(ds.b_too_few_groups.values == fitted)  # 2 groups < 5
    assert np.all(ds.b_too_few_events.values == (fitted & (ds.n_events.values < 100)))
    assert all("independent group" in str(text) for text in ds.warnings.values[fitted])
    table = _table(ds)
    assert_no_zero_error(table)
    assert "2 group(s)" in table and "n_groups" not in table
