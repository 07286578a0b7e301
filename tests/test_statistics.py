"""Tests of the event-magnitude statistics against synthetic samples with known answers.

Samples come from inverse-CDF sampling written here, independently of the module under test.
"""

import decimal
import inspect
import math
import re

import numpy as np
import pytest
import scipy.optimize
import scipy.stats

import jaxslip._statistics as st


def truncated_exponential(rng, b, lo, hi, size):
    """Samples of the density b e^{-b mu} on [lo, hi] (uniform for b = 0) by inverting the CDF."""
    if b < 0:  # mirror a falling sample: keeps e^{-b L} from overflowing
        return lo + hi - truncated_exponential(rng, -b, lo, hi, size)
    u = rng.random(size)
    if b == 0:
        return lo + u * (hi - lo)
    return lo - np.log1p(-u * -np.expm1(-b * (hi - lo))) / b


def two_regime(rng, size, *, lo=-4.0, mu_0=-1.0, hi=3.0, b=1.0, b_prime=1.5):
    """Continuous piecewise-exponential density: slope -b below mu_0, -b_prime above it."""
    mass_small = -np.expm1(-b * (mu_0 - lo)) / b
    mass_large = np.exp(-b * (mu_0 - lo)) * -np.expm1(-b_prime * (hi - mu_0)) / b_prime
    n_large = rng.binomial(size, mass_large / (mass_small + mass_large))
    return np.concatenate([
        truncated_exponential(rng, b, lo, mu_0, size - n_large),
        truncated_exponential(rng, b_prime, mu_0, hi, n_large),
    ])  # fmt: skip


def negative_log_likelihood(b, x, length):
    """-sum ln f for f(x) = b e^{-b x} / (1 - e^{-b L}) on [0, L], valid for either sign of b."""
    return -np.sum(np.log(abs(b)) - b * x - np.log(abs(-np.expm1(-b * length))))


# ------------------------------------------------------------------------------------------------
# P(mu)


def test_density_normalized_by_all_events():
    rng = np.random.default_rng(1)
    mu = rng.normal(-1.0, 1.0, 5000)
    everything = st.magnitude_distribution(mu, bin_width=0.25)
    assert everything.n_total == mu.size == everything.counts.sum()
    assert np.sum(everything.density * everything.bin_width) == pytest.approx(1.0, abs=1e-12)

    part = st.magnitude_distribution(mu, bin_width=0.25, mu_range=(-2.0, 0.0))
    in_range = np.mean((mu >= -2.0) & (mu < 0.0))
    assert part.n_total == mu.size
    assert part.edges[0] == -2.0 and part.edges[-1] == 0.0
    assert np.sum(part.density * part.bin_width) == pytest.approx(in_range, abs=1e-12)
    assert in_range < 0.8
    # Same bins as the full histogram, hence the same P there.
    shared = np.isin(everything.centers, part.centers)
    np.testing.assert_allclose(everything.density[shared], part.density)


def test_bins_sit_on_multiples_of_the_width():
    rng = np.random.default_rng(2)
    a = st.magnitude_distribution(rng.normal(0.0, 1.0, 300), bin_width=0.1)
    b = st.magnitude_distribution(rng.normal(0.3, 2.0, 300), bin_width=0.1)
    for dist in (a, b):
        np.testing.assert_allclose(dist.edges / 0.1, np.round(dist.edges / 0.1), atol=1e-9)
    # A value on an edge goes to the bin above it, despite float noise in -1.1 / 0.1.
    edge = st.magnitude_distribution(np.array([-1.1, -1.0, -0.75]), bin_width=0.1)
    assert edge.edges[0] == pytest.approx(-1.1)
    np.testing.assert_array_equal(edge.counts, [1, 1, 0, 1])
    # mu_range edges off the grid widen outwards to it.
    widened = st.magnitude_distribution(np.array([0.0]), bin_width=0.25, mu_range=(-0.3, 0.1))
    np.testing.assert_allclose(widened.edges, [-0.5, -0.25, 0.0, 0.25])


def test_log_density_is_minus_infinity_in_empty_bins():
    dist = st.magnitude_distribution(np.array([0.1, 0.2, 1.1]), bin_width=0.5)
    np.testing.assert_array_equal(dist.counts, [2, 0, 1])
    assert dist.log_density[1] == -np.inf
    np.testing.assert_allclose(dist.log_density[[0, 2]], np.log([2 / 1.5, 1 / 1.5]))


# ------------------------------------------------------------------------------------------------
# b: maximum likelihood and least squares on truncated exponentials


@pytest.mark.parametrize("b_true", [0.65, 1.0, 1.5])
def test_b_estimators_calibrated_on_truncated_exponentials(b_true):
    lo, hi, n_events, repetitions = -3.0, -1.0, 2000, 200
    rng = np.random.default_rng(int(100 * b_true))
    ml, ml_stderr, ml_intercept, covered, ls = [], [], [], [], []
    for _ in range(repetitions):
        mu = truncated_exponential(rng, b_true, lo, hi, n_events)
        fit = st.fit_b_maximum_likelihood(mu, (lo, hi), n_bootstrap=0)
        low, high = fit.confidence_interval(0.95)
        ml.append(fit.b)
        ml_stderr.append(fit.stderr)
        ml_intercept.append(fit.intercept)
        covered.append(low <= b_true <= high)
        ls.append(st.fit_b_least_squares(mu, (lo, hi), bin_width=0.1, n_bootstrap=0).b)
    ml, ml_stderr, ls = np.array(ml), np.array(ml_stderr), np.array(ls)
    spread = ml.std(ddof=1)

    # Each estimate within 3 of its standard errors (allowing 1% of 200 beyond, 0.3% expected) ...
    assert np.mean(np.abs(ml - b_true) > 3 * ml_stderr) <= 0.01
    # ... no bias beyond the noise of the mean ...
    assert abs(ml.mean() - b_true) < 3 * spread / math.sqrt(repetitions)
    # ... the reported error matches the spread (its own noise is ~5% here) ...
    assert np.median(ml_stderr) / spread == pytest.approx(1.0, abs=0.2)
    # ... and the 95% interval covers 95% (binomial sd 1.5%: 3 sd either side).
    assert 0.905 <= np.mean(covered) <= 0.995
    # The intercept is that of the true ln P = a - b mu (all events lie in the window).
    a_true = math.log(b_true / (math.exp(-b_true * lo) - math.exp(-b_true * hi)))
    assert abs(np.mean(ml_intercept) - a_true) < 3 * np.std(ml_intercept) / math.sqrt(repetitions)
    # The paper's least squares on 20 bins of 0.1: close, and not much noisier.
    assert abs(ls.mean() - b_true) < 0.05
    assert ls.std(ddof=1) < 1.5 * spread


@pytest.mark.parametrize("b_true", [1.0, 0.0, -0.5, 8.0])
def test_maximum_likelihood_matches_direct_minimization(b_true):
    lo, hi = -2.5, -0.5
    rng = np.random.default_rng(7)
    mu = truncated_exponential(rng, b_true, lo, hi, 400)
    # Events outside the window must be ignored.
    mu_all = np.concatenate([mu, [-5.0, 0.0, 3.0]])
    fit = st.fit_b_maximum_likelihood(mu_all, (lo, hi), n_bootstrap=0)
    direct = scipy.optimize.minimize_scalar(
        negative_log_likelihood, bounds=(-20, 20), args=(mu - lo, hi - lo), method="bounded",
        options={"xatol": 1e-10},
    )  # fmt: skip
    assert fit.n_used == mu.size
    assert fit.b == pytest.approx(direct.x, abs=1e-6)
    # Observed information against a finite-difference second derivative of the same NLL.
    h = 1e-3
    curvature = (
        negative_log_likelihood(fit.b + h, mu - lo, hi - lo)
        - 2 * negative_log_likelihood(fit.b, mu - lo, hi - lo)
        + negative_log_likelihood(fit.b - h, mu - lo, hi - lo)
    ) / h**2
    assert fit.stderr_analytic == pytest.approx(1 / math.sqrt(curvature), rel=1e-4)


@pytest.mark.parametrize("b_true", [500.0, -500.0])
def test_maximum_likelihood_survives_extreme_rates(b_true):
    # t = b L = +-1000: e^t overflows a float, the fit must not.
    rng = np.random.default_rng(8)
    mu = truncated_exponential(rng, b_true, -3.0, -1.0, 200)
    fit = st.fit_b_maximum_likelihood(mu, (-3.0, -1.0), n_bootstrap=0)
    assert abs(fit.b - b_true) < 4 * fit.stderr
    assert math.isfinite(fit.intercept) and fit.stderr == pytest.approx(
        abs(b_true) / 200**0.5, rel=0.1
    )


def test_maximum_likelihood_uniform_limit_is_analytic():
    lo, hi = -3.0, -1.0
    mu = lo + (hi - lo) * np.array([0.1, 0.9, 0.3, 0.7, 0.5])  # mean exactly mid-window
    fit = st.fit_b_maximum_likelihood(mu, (lo, hi), n_bootstrap=0)
    assert abs(fit.b) < 1e-12
    # Var of the uniform is L^2 / 12, so the Fisher information is n L^2 / 12.
    assert fit.stderr_analytic == pytest.approx(math.sqrt(12 / 5) / (hi - lo), rel=1e-9)
    # Just off the limit the answer is continuous.
    nudged = st.fit_b_maximum_likelihood(mu - 1e-4, (lo, hi), n_bootstrap=0)
    assert 0 < nudged.b < 1e-2


def exact_scaled_mean_and_variance(t: float) -> tuple[float, float]:
    """h(t) = 1/t - 1/(e^t - 1) and q(t) = 1/t^2 - 1/(4 sinh^2(t/2)) = 1/t^2 - e^t/(e^t - 1)^2,
    evaluated in 60-digit decimal arithmetic (exp correctly rounded at that precision) from the
    exact binary value of t: the float64 formulas lose ~1e-16 / t^2 to cancellation (7e-6
    relative at t = 2e-5), here the error is ~1e-60 / t^2, far below any tolerance."""
    with decimal.localcontext() as context:
        context.prec = 60
        x = decimal.Decimal(t)
        e = x.exp()
        mean = 1 / x - 1 / (e - 1)
        variance = 1 / x**2 - e / (e - 1) ** 2
        return float(mean), float(variance)


def test_exact_reference_agrees_with_the_direct_formulas_where_they_are_accurate():
    # The reference of the next test, checked where float64 is good (t ~ 1: no cancellation).
    for t in (1.0, 3.0, -2.0):
        mean, variance = exact_scaled_mean_and_variance(t)
        assert mean == pytest.approx(1 / t - 1 / math.expm1(t), rel=1e-14)
        assert variance == pytest.approx(1 / t**2 - 1 / (4 * math.sinh(t / 2) ** 2), rel=1e-13)
    # ... and the uniform limit: h -> 1/2 - t/12, q -> 1/12 - t^2/240.
    mean, variance = exact_scaled_mean_and_variance(1e-6)
    assert mean == pytest.approx(0.5 - 1e-6 / 12, rel=1e-15)
    assert variance == pytest.approx(1 / 12 - 1e-12 / 240, rel=1e-15)


@pytest.mark.parametrize("shift", [1e-5, -3e-4, 1e-3, 3e-3])
def test_maximum_likelihood_near_uniform_limit_solves_the_score_equation(shift):
    # t = b L between 1e-4 and 4e-2 straddles the switch to series expansions at |t| = 1e-2.
    lo, hi = -3.0, -1.0
    length = hi - lo
    mu = lo + length * (np.linspace(0.0, 1.0, 101) + shift).clip(0, 1)
    fit = st.fit_b_maximum_likelihood(mu, (lo, hi), n_bootstrap=0)
    t = fit.b * length
    assert 1e-5 < abs(t) < 5e-2
    # The score equation h(t) = mean(mu - lo) / L and the Fisher information n L^2 q(t), with h
    # and q computed exactly enough (decimal arithmetic) not to fail on their own rounding.
    mean_of_fit, variance = exact_scaled_mean_and_variance(t)
    # The module's h loses up to ~100 eps ~ 2e-14 to cancellation just above the switch.
    assert mean_of_fit == pytest.approx(np.mean(mu - lo) / length, abs=1e-13)
    # The module's direct formula just above the series switch (|t| = 1e-2) loses up to
    # ~12 eps / t^2 = 3e-11 relative; a wrong series term shows at 3e-10 or more.
    assert fit.stderr_analytic == pytest.approx(
        1 / (length * np.sqrt(mu.size * variance)), rel=1e-10, abs=0
    )


def test_score_equation_solver_matches_brentq_and_covers_large_rates():
    # jaxslip solves h(t) = r by bracketed Newton steps (no scipy.optimize on the run path);
    # SciPy's brentq is the reference wherever its bracket [-1/(1 - r), 1/r] works.
    from jaxslip._statistics._maximum_likelihood import _scaled_mean, _solve_scaled_rate

    failed = []
    for r in np.linspace(1e-4, 1 - 1e-4, 2001):
        t = _solve_scaled_rate(r)
        try:
            reference = scipy.optimize.brentq(
                lambda s, r=r: _scaled_mean(s) - r,
                -1 / (1 - r),
                1 / r,
                xtol=1e-14,
                rtol=4 * np.finfo(float).eps,
            )
        except ValueError:  # h(1/r) rounds to r: the bracket's end does not change sign
            failed.append((r, t))
            continue
        # 1e-10: far above either solver's rounding (~1e-13 relative where h is flat, |t| ~ 1e3)
        assert t == pytest.approx(reference, rel=1e-10, abs=1e-12), r
    # Where brentq gives up (t = b L > 68 here), the root still solves the equation, checked with
    # h in 60-digit arithmetic.
    assert failed
    for r, t in failed:
        assert exact_scaled_mean_and_variance(t)[0] == pytest.approx(r, rel=1e-13)


def test_maximum_likelihood_without_a_maximum_reports_instead_of_raising():
    fit = st.fit_b_maximum_likelihood(np.array([-2.0, -2.0, -2.0, 0.5]), (-2.0, -1.0))
    assert math.isnan(fit.b) and math.isnan(fit.stderr)
    assert "edge" in fit.notes
    few = st.fit_b_least_squares(np.array([-2.0, -1.9]), (-2.0, -1.0))
    assert math.isnan(few.b) and ">= 3" in few.notes


def test_bootstrap_over_events_matches_analytic_on_independent_events():
    rng = np.random.default_rng(11)
    mu = truncated_exponential(rng, 1.0, -3.0, -1.0, 3000)
    fit = st.fit_b_maximum_likelihood(mu, (-3.0, -1.0), n_bootstrap=300, seed=3)
    assert fit.stderr == fit.stderr_analytic  # no groups: the analytic error is the one quoted
    assert fit.stderr_bootstrap == pytest.approx(fit.stderr_analytic, rel=0.15)
    assert "individual events" in fit.notes and "underestimates" in fit.notes
    assert fit.n_groups is None and fit.n_bootstrap_ok == 300


# ------------------------------------------------------------------------------------------------
# Bootstrap over correlated groups


def correlated_groups(rng, n_groups=40, per_group=150, b_mean=1.0, b_spread=0.3):
    """Each group (a realization) has its own b: events share a random offset within a group."""
    slopes = b_mean + b_spread * rng.standard_normal(n_groups)
    mu = np.concatenate([truncated_exponential(rng, s, -3.0, -1.0, per_group) for s in slopes])
    return mu, np.repeat(np.arange(n_groups), per_group)


def test_bootstrap_over_groups_captures_correlation():
    rng = np.random.default_rng(5)
    replicates = [correlated_groups(rng) for _ in range(200)]
    estimates = [
        st.fit_b_maximum_likelihood(mu, (-3.0, -1.0), n_bootstrap=0) for mu, _ in replicates
    ]
    spread = np.std([fit.b for fit in estimates], ddof=1)
    naive = np.mean([fit.stderr_analytic for fit in estimates])
    assert spread > 1.5 * naive  # the construction really is correlated

    grouped = [
        st.fit_b_maximum_likelihood(mu, (-3.0, -1.0), groups=groups, n_bootstrap=200, seed=i)
        for i, (mu, groups) in enumerate(replicates[:10])
    ]
    assert all(fit.stderr == fit.stderr_bootstrap and fit.n_groups == 40 for fit in grouped)
    grouped_stderr = np.mean([fit.stderr for fit in grouped])
    assert grouped_stderr > 1.5 * naive
    assert grouped_stderr / spread == pytest.approx(1.0, abs=0.25)

    per_event = st.fit_b_maximum_likelihood(replicates[0][0], (-3.0, -1.0), n_bootstrap=200)
    assert per_event.stderr_bootstrap < 0.7 * grouped[0].stderr

    # The least-squares fit bootstraps the same way.
    ls_spread = np.std(
        [st.fit_b_least_squares(mu, (-3.0, -1.0), n_bootstrap=0).b for mu, _ in replicates], ddof=1
    )
    ls_grouped = [
        st.fit_b_least_squares(mu, (-3.0, -1.0), groups=groups, n_bootstrap=200, seed=i)
        for i, (mu, groups) in enumerate(replicates[:10])
    ]
    assert all(fit.stderr == fit.stderr_bootstrap for fit in ls_grouped)
    assert np.mean([fit.stderr for fit in ls_grouped]) / ls_spread == pytest.approx(1.0, abs=0.25)


def test_failed_resamples_are_dropped_and_counted():
    # Three groups, each in its own bin: only resamples holding all three can be fitted (2/9).
    mu = np.repeat([-2.9, -2.4, -1.9], 10) + np.tile(np.linspace(0, 0.1, 10), 3)
    groups = np.repeat([0, 1, 2], 10)
    fit = st.fit_b_least_squares(mu, (-3.0, -1.0), bin_width=0.5, groups=groups, n_bootstrap=90)
    assert fit.n_bins == 3 and math.isfinite(fit.b)
    assert fit.n_bootstrap_ok + fit.n_bootstrap_failed == 90
    assert 5 <= fit.n_bootstrap_ok <= 40
    assert f"{fit.n_bootstrap_failed} of 90 resamples failed" in fit.notes


def test_groups_from_time_blocks():
    groups = st.bootstrap_groups_from_time(np.array([0, 4999, 5000, 12000]), 5000)
    np.testing.assert_array_equal(groups, [0, 0, 1, 2])
    assert groups.dtype.kind == "i"


# ------------------------------------------------------------------------------------------------
# Crossover


@pytest.mark.parametrize("b_prime", [1.5, -1.5])
def test_crossover_recovered_on_two_regime_sample(b_prime):
    rng = np.random.default_rng(21)
    hi = 3.0 if b_prime > 0 else 0.5  # a rising tail stays short, as up to the paper's peak
    mu = two_regime(rng, 20000, mu_0=-1.0, b=1.0, b_prime=b_prime, hi=hi)
    fit = st.fit_crossover(mu, n_bootstrap=100, seed=1)
    # The errors must be informative, or 3 of them would pass anything: bounds at about twice
    # the measured bootstrap errors (mu_0, b, b': 0.20, 0.013, 0.067 for b' = 1.5; 0.021,
    # 0.011, 0.039 for b' = -1.5), so that b' = 0.4 instead of 1.5 fails (and mu_0 = 0 for -1.5).
    bounds = {1.5: (0.4, 0.03, 0.15), -1.5: (0.05, 0.03, 0.1)}[b_prime]
    for value, stderr, truth, bound in zip(
        (fit.mu_0, fit.b, fit.b_prime),
        (fit.stderr_mu_0, fit.stderr_b, fit.stderr_b_prime),
        (-1.0, 1.0, b_prime),
        bounds,
    ):
        assert 0 < stderr < bound
        assert abs(value - truth) < 3 * stderr
    assert fit.n_bins_small >= 3 and fit.n_bins_large >= 3
    assert fit.n_bootstrap_failed == 0
    # The small-event line a - b mu against the true ln P = -(mu - lo) - ln Z (b = 1, lo = -4),
    # compared mid-segment where the error of b hardly matters.
    z = -np.expm1(-3.0) + np.exp(-3.0) * -np.expm1(-b_prime * (hi + 1.0)) / b_prime
    assert fit.intercept - fit.b * -2.5 == pytest.approx(-1.5 - np.log(z), abs=0.05)


def test_crossover_reports_too_few_bins():
    fit = st.fit_crossover(np.array([-1.0, -0.9, 0.1, 0.2, 1.3]))
    assert math.isnan(fit.mu_0) and "needs >= 6" in fit.notes


# ------------------------------------------------------------------------------------------------
# Summary


def test_summary_with_threshold_incomplete_low_end():
    rng = np.random.default_rng(31)
    mu = two_regime(rng, 30000)
    # A detection threshold: the smallest events are seen with a probability rising to 1 at -3.
    mu = mu[rng.random(mu.size) < np.clip(mu + 4.0, 0.0, 1.0)]
    groups = rng.integers(0, 30, mu.size)
    summary = st.summarize(mu, groups=groups, n_bootstrap=50)

    dist = st.magnitude_distribution(mu)
    assert summary.window == (dist.centers[np.argmax(dist.counts)], st.AUTOMATIC_WINDOW_END)
    assert summary.window_is_automatic and summary.window[0] > -3.5
    assert summary.n_events == mu.size and summary.n_groups == 30
    assert summary.mu_max == mu.max()
    assert summary.fraction_positive == pytest.approx(np.mean(mu > 0))
    ml = summary.maximum_likelihood
    # Within the noise, and the noise bounded (measured errors 0.017 for both b, so 3 sigma is
    # 0.05): an error bar grown large would otherwise pass anything.
    assert abs(ml.b - 1.0) < 3 * ml.stderr < 0.1 and ml.n_groups == 30
    ls = summary.least_squares
    assert 0 < ls.stderr < 0.035
    # Least squares on ln P of 0.25-wide bins is biased low here (measured b = 0.949): a bound
    # on the answer itself, not on 3 of its errors, which it only just meets.
    assert abs(ls.b - 1.0) < 0.08
    cross = summary.crossover
    # Here the fit range ends at the large-event peak (0.125): a third of the resamples put the
    # breakpoint at the low end of its range, far from the rest, so mu_0 is reported as bimodal
    # (no error bar), with its main mode at the truth. Otherwise its bootstrap error is large
    # (the low end is incomplete), so 3 of it says nothing: the estimate itself is within two
    # bins of the truth.
    if cross.bimodal:
        main, share = max(cross.modes, key=lambda mode: mode[1])
        assert share > 0.5 and abs(main + 1.0) < 2 * cross.bin_width
    else:
        assert abs(cross.mu_0 + 1.0) < 0.5 and cross.stderr_mu_0 > 0
    text = str(summary)
    assert "b (natural-log magnitude; seismic log10 b = 1.5 x this)" in text
    assert f"{ml.b:.3f} +/- {ml.stderr:.3f}" in text and "30 groups" in text
    assert summary.notes == ""
    assert {w.kind for w in summary.warnings} <= {"bimodal", "at_edge"}  # mu_0's only


def test_summary_with_given_window_and_too_few_events():
    rng = np.random.default_rng(32)
    mu = truncated_exponential(rng, 1.0, -3.0, -1.0, 500)
    given = st.summarize(mu, window=(-3.0, -1.5), n_bootstrap=10)
    assert given.window == (-3.0, -1.5) and not given.window_is_automatic
    assert given.maximum_likelihood.window == (-3.0, -1.5)

    few = st.summarize(mu[:8], n_bootstrap=10)
    assert math.isnan(few.crossover.mu_0)  # b still has the fixed automatic window
    assert "crossover" in few.notes and "notes:" in str(few)
    empty = st.summarize(np.array([]))
    assert empty.n_events == 0 and "no events" in empty.notes and math.isnan(empty.mu_max)


# ------------------------------------------------------------------------------------------------
# Malformed input


NON_FINITE = r"mu has 1 non-finite value\(s\); magnitudes .* must be finite: drop or fix"
BIN_WIDTH = r"must be a finite number > 0 \(e\.g\. 0\.25\)"


# Each refusal names the argument, its value and what is wanted (a bare ValueError would also
# pass on an error raised for another reason, deeper down).
@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: st.magnitude_distribution(np.array([0.0, np.nan])), NON_FINITE),
        (
            lambda: st.magnitude_distribution(np.zeros((2, 2))),
            r"mu must be a 1-D array of magnitudes, got shape \(2, 2\)",
        ),
        (
            lambda: st.magnitude_distribution(np.zeros(3), bin_width=0.0),
            "bin_width=0.0 " + BIN_WIDTH,
        ),
        (
            lambda: st.magnitude_distribution(np.zeros(3), bin_width=-0.1),
            "bin_width=-0.1 " + BIN_WIDTH,
        ),
        (
            lambda: st.magnitude_distribution(np.zeros(3), mu_range=(1.0, 0.0)),
            r"mu_range=\(1\.0, 0\.0\) needs lo < hi",
        ),
        (lambda: st.fit_b_maximum_likelihood(np.array([0.0, np.inf]), (-1.0, 1.0)), NON_FINITE),
        (
            lambda: st.fit_b_maximum_likelihood(np.zeros(3), (1.0, 1.0)),
            r"window=\(1\.0, 1\.0\) needs lo < hi",
        ),
        (
            lambda: st.fit_b_maximum_likelihood(np.zeros(3), (-1.0, np.inf)),
            r"window=\(-1\.0, inf\) must hold finite numbers",
        ),
        (
            lambda: st.fit_b_maximum_likelihood(np.zeros(3), (-1.0, 1.0), groups=[0, 1]),
            r"groups must give one label per event: expected shape \(3,\), got \(2,\)",
        ),
        (
            lambda: st.fit_b_maximum_likelihood(np.zeros(3), (-1.0, 1.0), n_bootstrap=-1),
            "n_bootstrap=-1 must be an integer >= 0",
        ),
        (
            lambda: st.fit_b_least_squares(np.zeros(3), (-1.0, 1.0), bin_width=0.0),
            "bin_width=0.0 " + BIN_WIDTH,
        ),
        (
            lambda: st.fit_b_least_squares(np.zeros(3), (2.0, 1.0)),
            r"window=\(2\.0, 1\.0\) needs lo < hi",
        ),
        (
            lambda: st.fit_crossover(np.zeros(3), groups=np.zeros(4)),
            r"groups must give one label per event: expected shape \(3,\), got \(4,\)",
        ),
        (
            lambda: st.fit_crossover(np.zeros(3), min_count=0),
            "min_count=0 must be an integer >= 1",
        ),
        (lambda: st.summarize(np.array([np.nan])), NON_FINITE),
        (
            lambda: st.summarize(np.zeros(3), window=(0.0, -1.0)),
            r"window=\(0\.0, -1\.0\) needs lo < hi",
        ),
        (lambda: st.summarize(np.zeros(3), bin_width=0), "bin_width=0 " + BIN_WIDTH),
        (
            lambda: st.summarize(np.zeros(3), groups=np.zeros(2)),
            r"groups must give one label per event: expected shape \(3,\), got \(2,\)",
        ),
        (
            lambda: st.bootstrap_groups_from_time(np.arange(3), 0),
            r"block_steps=0 must be > 0 \(e\.g\. N loading cycles of steps\)",
        ),
        (
            lambda: st.bootstrap_groups_from_time(np.array([0.0, np.nan]), 10),
            "step_start must be a 1-D array of finite step numbers",
        ),
    ],
)
def test_malformed_input_raises(call, message):
    with pytest.raises(ValueError, match=f"^{message}"):
        call()


def test_confidence_interval_level_checked_and_normal():
    fit = st.fit_b_maximum_likelihood(np.linspace(-3, -1.2, 50), (-3.0, -1.0), n_bootstrap=0)
    low, high = fit.confidence_interval(0.95)
    assert (high - low) / 2 == pytest.approx(1.959964 * fit.stderr, rel=1e-6)
    with pytest.raises(ValueError, match=r"^level=1\.0 must lie in \(0, 1\), e\.g\. 0\.95"):
        fit.confidence_interval(1.0)


# ------------------------------------------------------------------------------------------------
# Docstring examples: what they print, against numbers computed here without the module


def run_example(function, capsys) -> tuple[dict, str]:
    """Execute the one example of `function`'s docstring; its namespace and what it printed."""
    examples = re.findall(r"```python\n(.*?)```", inspect.getdoc(function), flags=re.DOTALL)
    assert len(examples) == 1
    namespace = {}
    exec(examples[0], namespace)  # noqa: S102 (running our own docstring examples is the point)
    return namespace, capsys.readouterr().out


NUMBER = r"-?\d+(?:\.\d*)?(?:e[-+]?\d+)?"


def printed_numbers(text: str) -> list[float]:
    return [float(x) for x in re.findall(NUMBER, text)]


def least_squares_b(mu, lo, hi, width):
    """The paper's b by hand: ln of the counts per unit mu over all events, in the bins of
    width `width` on multiples of it inside [lo, hi], fitted by a straight line (numpy)."""
    edges = np.arange(lo, hi + width / 2, width)
    counts, _ = np.histogram(mu, bins=edges)
    centres = edges[:-1] + width / 2
    used = counts > 0
    slope, _ = np.polyfit(centres[used], np.log(counts[used] / (mu.size * width)), 1)
    return -slope


def test_docstring_example_of_magnitude_distribution(capsys):
    namespace, out = run_example(st.magnitude_distribution, capsys)
    mu = namespace["mu"]
    first, second, total = printed_numbers(out)
    assert (first, second) == (-2.875, -2.625)  # the first bins' centres of [-3, -1] by 0.25
    # sum P w over the range = the share of all events inside it, counted here; the comment's
    # ~0.86 is 1 - e^-2 = 0.865 for this exponential sample.
    assert total == pytest.approx(np.mean((mu >= -3.0) & (mu < -1.0)), rel=1e-6)
    assert total == pytest.approx(1 - math.exp(-2.0), abs=0.03)  # 0.03: 3 binomial sd at n=1000


def test_docstring_example_of_bootstrap_groups_from_time(capsys):
    _, out = run_example(st.bootstrap_groups_from_time, capsys)
    assert out.strip() == str(np.array([0, 4999, 5000, 12000]) // 5000)  # "[0 0 1 2]"


def test_docstring_example_of_fit_b_least_squares(capsys):
    namespace, out = run_example(st.fit_b_least_squares, capsys)
    b, stderr = printed_numbers(out)
    assert b == round(least_squares_b(namespace["mu"], -3.0, -1.0, 0.25), 2)
    assert 0 < stderr < 0.1 and abs(b - 1.0) < 3 * stderr + 0.005  # b = 1 drawn; 0.005: rounding


def test_docstring_example_of_fit_b_maximum_likelihood(capsys):
    namespace, out = run_example(st.fit_b_maximum_likelihood, capsys)
    b, stderr, low, high = printed_numbers(out)
    x = namespace["mu"][(namespace["mu"] >= -3.0) & (namespace["mu"] <= -1.0)] + 3.0
    direct = scipy.optimize.minimize_scalar(
        negative_log_likelihood, bounds=(0.1, 5), args=(x, 2.0), method="bounded",
        options={"xatol": 1e-10},
    )  # fmt: skip
    h = 1e-3
    curvature = (
        negative_log_likelihood(direct.x + h, x, 2.0)
        - 2 * negative_log_likelihood(direct.x, x, 2.0)
        + negative_log_likelihood(direct.x - h, x, 2.0)
    ) / h**2
    assert b == round(direct.x, 2) and stderr == round(1 / math.sqrt(curvature), 2)
    # The 95 % interval: b +- 1.96 sigma (no groups: the analytic sigma), to the printed digits.
    z = scipy.stats.norm.ppf(0.975)
    assert low == pytest.approx(direct.x - z / math.sqrt(curvature), abs=1e-6)
    assert high == pytest.approx(direct.x + z / math.sqrt(curvature), abs=1e-6)


def test_docstring_example_of_fit_crossover(capsys):
    namespace, out = run_example(st.fit_crossover, capsys)
    found = re.fullmatch(rf"mu_0 = ({NUMBER}) \+/- ({NUMBER}), b' = ({NUMBER})\n", out)
    mu_0, stderr_mu_0, b_prime = map(float, found.groups())
    fit = namespace["fit"]
    # The sample is drawn with mu_0 = -1 and b' = 1.5: both within 3 of their errors, and the
    # errors informative (measured 0.47 and 0.17 here).
    assert 0 < stderr_mu_0 < 0.7 and abs(mu_0 + 1.0) < 3 * stderr_mu_0
    assert 0 < fit.stderr_b_prime < 0.3 and abs(b_prime - 1.5) < 3 * fit.stderr_b_prime


def test_docstring_example_of_summarize(capsys):
    namespace, out = run_example(st.summarize, capsys)
    mu = namespace["mu"]
    assert out.startswith(f"{mu.size} events; mu_max = {mu.max():.2g}")
    lo, hi = map(float, re.search(rf"for mu in \[({NUMBER}), ({NUMBER})\]", out).groups())
    # the automatic window: the most populated bin's centre to -1 (counted here)
    edges = np.arange(np.floor(mu.min() / 0.25) * 0.25, mu.max() + 0.25, 0.25)
    counts, _ = np.histogram(mu, bins=edges)
    assert (lo, hi) == (round(edges[np.argmax(counts)] + 0.125, 2), -1.0)
    exact_lo = edges[np.argmax(counts)] + 0.125
    x = mu[(mu >= exact_lo) & (mu <= hi)] - exact_lo
    direct = scipy.optimize.minimize_scalar(
        negative_log_likelihood, bounds=(0.1, 5), args=(x, hi - exact_lo), method="bounded",
        options={"xatol": 1e-10},
    )  # fmt: skip
    ml = re.search(rf"maximum likelihood  b = ({NUMBER}) \+/- ({NUMBER})  \((\d+) events\)", out)
    assert float(ml.group(1)) == round(direct.x, 3) and int(ml.group(3)) == x.size
    ls = re.search(rf"least squares       b = ({NUMBER}) \+/-", out)
    assert float(ls.group(1)) == round(least_squares_b(mu, exact_lo - 0.125, -1.0, 0.25), 3)
    assert "bootstrap over 20 groups" in out


def test_summary_when_the_mode_is_the_large_event_peak():
    # The most populated bin is also the positive-mu peak: nothing lies between it and -1, so
    # b has no window and the crossover too few bins. Each is reported, with why, and nothing
    # raises; the plain counts are still right.
    mu = np.array([0.9] * 10 + [-3.0])
    summary = st.summarize(mu, n_bootstrap=0)
    assert summary.n_events == 11 and summary.mu_max == 0.9
    assert summary.fraction_positive == pytest.approx(10 / 11, rel=1e-15)
    assert math.isnan(summary.maximum_likelihood.b) and math.isnan(summary.least_squares.b)
    assert "from the most populated bin (0.875) to -1.0" in summary.notes
    assert "pass window=(lo, hi)" in summary.notes
    assert math.isnan(summary.crossover.mu_0)
    assert "1 bin(s) with >= 5 events in the fit range; the crossover fit needs >= 6" in (
        summary.notes
    )
