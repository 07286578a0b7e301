"""Fits to lab curves (issue 14): the magnitude offset, the normalization over observed events,
several targets at fixed settings, and the curvature errors.

Most tests work on fixed or synthetic event magnitudes (no simulation): the statistic against an
independent implementation and finite differences, the offset's error against the spread of the
offset fitted to many noisy curves (a case with a known answer), the Gauss-Newton covariance and
its noise correction against Monte Carlo. A few run tiny ensembles (N = 16): the offset recovered
from a curve made, shifted, cut and renormalized from the same events, one ensemble per setting on
the same potentials, and the command line (`tests/test_cli_fit.py` has the older fit checks).
"""

import dataclasses
import json
import math

import jax.numpy as jnp
import numpy as np
import pytest

import jaxslip
from jaxslip._cli import main
from jaxslip._cli._fit_targets import split_spec
from jaxslip._cli._common import _UsageError
from jaxslip._fit._curve_statistic import (
    CurveStatistic,
    EventGroups,
    curve_value_and_slope,
    curve_values,
    model_covariance,
)
from jaxslip._fit._ensembles import stack
from jaxslip._fit._evaluation import covariance_weights, evaluate, fit_offset
from jaxslip._fit._uncertainty import (
    determinacy_warnings,
    gauss_newton,
    target_covariance,
    with_correlated_noise,
)

N_SMALL = 16
# Bounds of the Monte Carlo checks below, set from their measured distributions over many seeds
# so that a correct code fails less than once in a thousand runs
# (`python -m benchmarks.accuracy.monte_carlo_rates`, benchmarks/results/monte_carlo_rates.json).
RATES = {
    # 100 seeds: the smallest ratio 0.981 +- 0.017 (lowest 0.921), the largest 1.060 +- 0.017
    # (highest 1.101): 4.8 and 6 sd inside; a variance 25 % off fails
    "delta_method": (0.9, 1.16),
    # The sample sd of n Gaussian fits over the reported error: chi^2(n - 1) about a centre
    # measured over 6 seeds (1.016 +- 0.036 for 120 fits, 1.000 +- 0.030 for 150): these bounds
    # fail 2.5e-4 and 2.0e-4 of the seeds there (at most 1.4e-3 and 8.8e-4 with the centre one
    # error off). The old (0.8, 1.2) and (0.82, 1.18) failed 0.33 % and 0.19 %. With 120 fits a
    # reported error must be about 30 % off to fail reliably: the noise of 120 fits allows no more.
    "offset_spread": (0.78, 1.26),
    "correlated_offset_spread": (0.79, 1.22),
    "independent_understates": 1.3,
}


def _groups(rng, n_groups=30, per_group=150, center=-3.0, width=1.2):
    """Gaussian magnitudes (ln P a parabola: a curve whose shape fixes its position)."""
    return [rng.normal(center, width, rng.poisson(per_group)) for _ in range(n_groups)]


# ------------------------------------------------------------------------------------------------
# The statistic on fixed events


def test_curve_statistic_matches_smoothed_log_density(rng):
    mu = rng.normal(-3.0, 1.0, 2000)
    points = np.arange(-5.0, -0.9, 0.5)
    ours = CurveStatistic(points=tuple(points), bin_width=0.25)(mu)
    theirs = jaxslip.SmoothedLogDensity(points=points, bin_width=0.25)(mu)
    np.testing.assert_allclose(np.asarray(ours), np.asarray(theirs), rtol=1e-12)


def test_offset_shifts_the_curve_not_the_density(rng):
    # lnP of events shifted by c at x equals lnP of the unshifted events at x - c, for either
    # normalization: the offset is a change of unit, with no Jacobian (P is per unit mu).
    mu = rng.normal(-3.0, 1.0, 3000)
    x, c = np.arange(-4.0, 0.1, 0.25), 1.7
    for observed in (None, (-3.0, 0.0)):
        shifted = CurveStatistic(points=tuple(x), bin_width=0.25, observed=observed, offset=c)
        back = CurveStatistic(
            points=tuple(x - c),
            bin_width=0.25,
            offset=0.0,
            observed=None if observed is None else tuple(np.subtract(observed, c)),
        )
        np.testing.assert_allclose(np.asarray(shifted(mu)), np.asarray(back(mu)), atol=1e-10)


def test_observed_normalization_divides_by_the_events_in_range(rng):
    # With a tiny kernel the smoothed counts are histogram counts: ln P_j = ln((n_j + c0) /
    # (n_inside w)), with n_inside counted directly.
    mu = rng.normal(-3.0, 1.0, 5000)
    w, lo, hi = 0.25, -3.5, -1.0
    points = np.arange(lo + w / 2, hi, w)
    statistic = CurveStatistic(points=tuple(points), bin_width=w, bandwidth=1e-7, observed=(lo, hi))
    counts, _ = np.histogram(mu, bins=np.append(points - w / 2, points[-1] + w / 2))
    inside = np.sum((mu >= lo) & (mu <= hi))
    expected = np.log((counts + 0.5) / (inside * w))
    np.testing.assert_allclose(np.asarray(statistic(mu)), expected, rtol=1e-9)


def test_offset_slope_is_exact(rng):
    groups = EventGroups.of_groups(_groups(rng, n_groups=6))
    statistic = CurveStatistic(
        points=tuple(np.arange(-1.5, 1.6, 0.5)), bin_width=0.25, observed=(-1.75, 1.75), offset=2.6
    )
    _, _, slope = curve_value_and_slope(statistic, groups)
    h = 1e-5
    plus, _ = curve_values(statistic, groups, [2.6 + h])
    minus, _ = curve_values(statistic, groups, [2.6 - h])
    np.testing.assert_allclose(slope, (plus[0] - minus[0]) / (2 * h), rtol=1e-6, atol=1e-9)
    assert np.all(np.abs(slope) > 1e-3)  # the check is not of zeros


def test_narrow_kernel_takes_its_offset_slope_from_the_wide_one(rng):
    # A hard histogram's kernel (h = w/32) gives the values; the slope in c is the exact one of
    # the same statistic with h = w/2 (smooth on the scale of the offset's error).
    groups = EventGroups.of_groups(_groups(rng, n_groups=6))
    narrow = CurveStatistic(
        points=tuple(np.arange(-1.5, 1.6, 0.5)),
        bin_width=0.25,
        bandwidth=0.25 / 32,
        observed=(-1.75, 1.75),
        offset=2.6,
    )
    wide = narrow.for_slope()
    assert wide.kernel_width == 0.125 and wide.for_slope() is wide
    value, variance, slope = curve_value_and_slope(narrow, groups)
    expected_value, expected_variance = curve_values(narrow, groups, [2.6])
    np.testing.assert_allclose(value, expected_value[0], rtol=1e-12)
    np.testing.assert_allclose(variance, expected_variance[0], rtol=1e-12)
    np.testing.assert_allclose(slope, curve_value_and_slope(wide, groups)[2], rtol=1e-12)
    assert not np.allclose(value, curve_values(wide, groups, [2.6])[0][0], rtol=1e-3)


def _peaked(rng, n, peak_at):
    """Exponential magnitudes with a sharp peak (5 % of the events, sd 0.03) at `peak_at`, in
    the units of the curve below: a system-spanning event size, as an N-block chain makes."""
    return np.concatenate(
        [-6.0 + rng.exponential(1.5, n), rng.normal(peak_at - 2.0, 0.03, n // 20)]
    )


@pytest.mark.parametrize("binning", ["histogram", "smoothed"])
def test_hard_binned_curve_gives_the_true_offset_on_its_own_events(rng, binning):
    # The model compared with a lab curve made from the very same events (no noise at all):
    # the right offset reproduces every count, so the fit must return it. A kernel as wide as
    # half a bin smears a peak 0.04 above a bin edge across that edge, which the fit can undo
    # only by moving the peak away from it: the offset comes out biased, the other way when
    # the peak lies 0.04 below an edge (docs/fits.md, "Lab curves").
    c_true = 2.0
    for peak_at, sign in ((-1.46, 1), (-1.54, -1)):  # edges at -3 + k/4, lab units
        groups = [_peaked(rng, 7500, peak_at) for _ in range(8)]
        target = jaxslip.lab_curve(
            groups,
            shift=c_true,
            detection_limit=-3.0,
            min_count=200,
            magnitude_offset=jaxslip.FreeOffset(bounds=(1.5, 2.5)),
        )
        assert target.binning == "histogram" and target.kernel_width == 0.25 / 32
        target = dataclasses.replace(target, binning=binning)
        c = fit_offset([target], [EventGroups.of_groups(groups)], (1.5, 2.5), c_true)
        if binning == "smoothed":
            assert sign * (c - c_true) > 0.05, (peak_at, c)
        else:
            assert abs(c - c_true) < 0.004, (peak_at, c)


def delta_method_to_bootstrap_ratio(rng) -> np.ndarray:
    """Per point: the delta method's variance of the curve over a 3000-resample bootstrap's."""
    groups = _groups(rng, n_groups=40, per_group=100)
    events = EventGroups.of_groups(groups)
    statistic = CurveStatistic(
        points=tuple(np.arange(-5.0, -0.9, 0.5)), bin_width=0.25, observed=(-5.5, -0.5)
    )
    _, variance = curve_values(statistic, events, [0.0])
    per_group = statistic.group_summaries(groups, 1.0)
    picks = rng.integers(0, len(groups), (3000, len(groups)))
    counts = np.stack([np.bincount(p, minlength=len(groups)) for p in picks])
    boot = statistic.finalize_many(counts.astype(float) @ per_group)
    return variance[0] / np.var(boot, axis=0, ddof=1)


def test_delta_method_variance_matches_the_bootstrap(rng):
    ratio = delta_method_to_bootstrap_ratio(rng)
    # The delta method has the factor R/(R-1) the plain bootstrap lacks: ratio ~ 1.03. Bounds
    # from RATES["delta_method"]: a correct code fails less than once in a thousand seeds.
    assert np.all((ratio > RATES["delta_method"][0]) & (ratio < RATES["delta_method"][1])), ratio


def test_stacked_statistic_concatenates_its_parts(rng):
    mu = jnp.asarray(rng.normal(-3.0, 1.0, 500))
    curve = CurveStatistic(points=(-4.0, -3.0, -2.0), bin_width=0.25)
    b = jaxslip.MaximumLikelihoodB(window=(-5.0, -1.0))
    stacked = stack([curve, b])
    np.testing.assert_allclose(
        np.asarray(stacked(mu)), np.append(np.asarray(curve(mu)), float(b(mu))), rtol=1e-12
    )


# ------------------------------------------------------------------------------------------------
# The offset's error: a case with a known answer


def offset_fits_to_noisy_curves(rng, n_fits=120) -> tuple[np.ndarray, float]:
    """The offsets fitted to `n_fits` noisy copies of one curve, and the median error reported."""
    events = EventGroups.of_groups(_groups(rng, n_groups=30, per_group=150))
    c_true, sigma, bounds = 2.0, 0.3, (1.0, 3.0)
    points = np.arange(-2.75, 0.8, 0.25)  # the model's -4.75 .. -1.25: mu ~ N(-3, 1.2^2)
    exact = CurveStatistic(
        points=tuple(points), bin_width=0.25, observed=(-2.875, 0.875), offset=c_true
    )
    truth, model_variance = curve_values(exact, events, [c_true])
    assert np.max(model_variance) < 0.1 * sigma**2  # the noise is the curve's, as assumed
    weights = [1.0 / (sigma**2 + model_variance[0])]
    fitted, errors = [], []
    for _ in range(n_fits):
        noisy = truth[0] + sigma * rng.standard_normal(points.size)
        target = jaxslip.CurveTarget(
            mu=points,
            log_density=noisy,
            sigma=sigma,
            magnitude_offset=jaxslip.FreeOffset(bounds=bounds),
            normalization=jaxslip.ObservedEvents(),
            binning="smoothed",
        )
        c = fit_offset([target], [events], bounds, None, weights)
        e = evaluate(target, events, c)
        curvature = gauss_newton(
            ("magnitude_offset",),
            [e.offset_slope[:, None]],
            covariance_weights([target], [e], 1),
            [np.zeros((points.size, 1))],
        )
        fitted.append(c)
        errors.append(float(curvature.stderr[0]))
    return np.asarray(fitted), float(np.median(errors))


def test_offset_error_matches_the_spread_of_fits_to_noisy_curves(rng):
    # The events are fixed; each noisy curve is the model's own curve at c_true = 2 plus Gaussian
    # noise of known sigma. The spread of the fitted offsets must match the error the fit
    # reports (the Gauss-Newton error of `summarize_fit`, built from the same pieces). The sample
    # sd of 120 fits scatters by 6.5 % about the true one (chi^2 with 119 degrees of freedom);
    # the bounds are RATES' (0.05 % and 99.95 % points about the measured centre).
    fitted, error = offset_fits_to_noisy_curves(rng)
    spread = float(np.std(fitted, ddof=1))
    lo, hi = RATES["offset_spread"]
    assert lo < spread / error < hi, (spread, error)
    # the mean of 120 fits: within 3.3 of its errors
    assert abs(fitted.mean() - 2.0) < 3.3 * error / math.sqrt(fitted.size), fitted.mean()


def offset_fits_with_correlated_noise(rng, n_fits=150):
    """Offsets fitted to `n_fits` curves with correlated noise; the errors reported with
    correlation="as-model" and with independent points."""
    centres = -3.0 + 0.5 * rng.standard_normal(40)
    events = EventGroups.of_groups([rng.normal(c, 1.2, rng.poisson(100)) for c in centres])
    c_true, sigma, bounds = 2.0, 0.1, (1.0, 3.0)
    points = np.arange(-2.75, 0.8, 0.25)
    exact = CurveStatistic(
        points=tuple(points), bin_width=0.25, observed=(-2.875, 0.875), offset=c_true
    )
    truth, _ = curve_values(exact, events, [c_true])
    model_cov = model_covariance(exact, events)
    scale = np.sqrt(np.diag(model_cov))
    rho = model_cov / np.outer(scale, scale)
    # strongly correlated (a shifted group raises one end of the curve and lowers the other)
    assert np.median(np.abs(rho[np.triu_indices(points.size, 2)])) > 0.3
    factor = np.linalg.cholesky(rho * sigma**2 + 1e-12 * np.eye(points.size))
    weights = [np.full(points.size, sigma**-2)]
    fitted, as_model, independent = [], [], []
    for _ in range(n_fits):
        noisy = truth[0] + factor @ rng.standard_normal(points.size)
        target = jaxslip.CurveTarget(
            mu=points,
            log_density=noisy,
            sigma=sigma,
            magnitude_offset=jaxslip.FreeOffset(bounds=bounds),
            normalization=jaxslip.ObservedEvents(),
            binning="smoothed",
        )
        c = fit_offset([target], [events], bounds, None, weights)
        jac = [evaluate(target, events, c).offset_slope[:, None]]
        base = gauss_newton(("magnitude_offset",), jac, weights, [np.zeros((points.size, 1))])
        own = target_covariance(target, model_cov)
        np.testing.assert_allclose(np.diag(own), sigma**2)
        assert (
            target_covariance(dataclasses.replace(target, correlation="independent"), model_cov)
            is None
        )
        as_model.append(float(with_correlated_noise(base, jac, weights, [own]).stderr[0]))
        independent.append(float(base.stderr[0]))
        fitted.append(c)
    return np.asarray(fitted), np.asarray(as_model), np.asarray(independent)


def test_offset_error_with_correlated_target_noise_matches_the_spread(rng):
    # Each group (realization) has its own centre, so the model's curve errors are correlated
    # between points, and the noisy curves share that correlation (a curve made from other
    # realizations of the same system). The model's events are fixed here (no model noise), so
    # the weights are the curve's alone: with correlation="as-model" the sandwich must give the
    # spread of the fitted offsets; one independent sigma per point understates it. 150 fits:
    # the sample sd scatters by 5.8 % about the true one; bounds as above (RATES).
    fitted, as_model, independent = offset_fits_with_correlated_noise(rng)
    spread = float(np.std(fitted, ddof=1))
    lo, hi = RATES["correlated_offset_spread"]
    assert lo < spread / np.median(as_model) < hi, (spread, np.median(as_model))
    assert spread / np.median(independent) > RATES["independent_understates"], (
        spread,
        np.median(independent),
    )


# ------------------------------------------------------------------------------------------------
# Gauss-Newton


def test_gauss_newton_covariance_is_the_spread_of_least_squares_fits(rng):
    n, sigma = 20, 0.3
    x = np.linspace(-1, 1, n)
    design = np.column_stack([np.ones(n), x, x**2])
    truth = np.array([1.0, -0.5, 0.8])
    estimates = []
    for _ in range(4000):
        y = design @ truth + sigma * rng.standard_normal(n)
        estimates.append(np.linalg.lstsq(design, y, rcond=None)[0])
    covariance = np.cov(np.asarray(estimates).T)
    curvature = gauss_newton(("a", "b", "c"), [design], [np.full(n, sigma**-2)], [np.zeros((n, 3))])
    np.testing.assert_allclose(curvature.stderr, np.sqrt(np.diag(covariance)), rtol=0.06)
    np.testing.assert_allclose(
        curvature.correlations, np.corrcoef(np.asarray(estimates).T), atol=0.05
    )


def test_gauss_newton_subtracts_the_jacobian_noise(rng):
    # A Jacobian estimated with noise of known variance: the corrected curvature is unbiased, the
    # uncorrected one is too large by sum_j w_j var_j.
    n, p = 15, 2
    jac = rng.normal(0.0, 1.0, (n, p))
    weights = np.full(n, 4.0)
    variance = np.full((n, p), 0.09)
    exact = jac.T @ (jac * weights[:, None])
    corrected, raw = [], []
    for _ in range(4000):
        noisy = jac + 0.3 * rng.standard_normal((n, p))
        c = gauss_newton(("a", "b"), [noisy], [weights], [variance])
        raw.append(np.diag(c.fisher))
        corrected.append(np.diag(c.fisher) - c.noise)
    np.testing.assert_allclose(np.mean(corrected, axis=0), np.diag(exact), rtol=0.03)
    assert np.all(np.mean(raw, axis=0) > np.diag(exact) + 0.8 * n * 4.0 * 0.09)


def test_warnings_say_what_the_data_do_not_determine():
    n = 10
    x = np.linspace(-1, 1, n)
    zero = gauss_newton(
        ("k", "gamma"), [np.column_stack([x, np.zeros(n)])], [np.ones(n)], [np.zeros((n, 2))]
    )
    text = " ".join(determinacy_warnings(zero, {"k": 250.0, "gamma": 3.0}))
    assert "gamma is not determined by the data: the loss does not change along it" in text
    assert math.isfinite(zero.stderr[0]) and not math.isfinite(zero.stderr[1])
    twin = gauss_newton(
        ("k", "gamma"), [np.column_stack([x, 2 * x])], [np.ones(n)], [np.zeros((n, 2))]
    )
    text = " ".join(determinacy_warnings(twin, {"k": 250.0, "gamma": 3.0}))
    assert "only a combination of it with" in text
    near = gauss_newton(
        ("k", "gamma"),
        [np.column_stack([x, 2 * x + 0.05 * x**2])],
        [np.full(n, 1e4)],
        [np.zeros((n, 2))],
    )
    text = " ".join(determinacy_warnings(near, {"k": 250.0, "gamma": 3.0}))
    assert "nearly degenerate" in text
    weak = gauss_newton(("k",), [0.1 * x[:, None]], [np.ones(n)], [np.zeros((n, 1))])
    text = " ".join(determinacy_warnings(weak, {"k": 250.0}))
    assert "k is not determined by the data: its standard error is" in text


# ------------------------------------------------------------------------------------------------
# Targets, files, lab curves


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"mu": [-1.0, -2.0, -3.0]}, "must increase strictly: point 2"),
        ({"mu": [-1.0, -1.0, -3.0]}, "repeats point 1"),
        ({"log_density": [-1.0, math.nan, -2.0]}, "lnP at point 2 is nan"),
        ({"sigma": [0.1, 0.0, 0.1]}, "sigma at point 2 is 0.0"),
        ({"sigma": [0.1, -0.2, 0.1]}, "sigma at point 2 is -0.2"),
        ({"settings": {"gama": 3.0}}, "setting 'gama' is not a model parameter"),
        ({"magnitude_offset": math.inf}, "must be a finite number or jaxslip.FreeOffset()"),
    ],
)
def test_curve_target_refuses_bad_input(kwargs, message):
    base = {"mu": [-3.0, -2.0, -1.0], "log_density": [-1.0, -1.5, -2.0]}
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        jaxslip.CurveTarget(**{**base, **kwargs})


@pytest.mark.parametrize(
    "text, message",
    [
        ("mu,lnP\n-3,-1\nnan,-2\n", "line 3: mu is nan"),
        ("mu,lnP,sigma\n-3,-1,0.1\n-2,-2,0\n", "line 3: sigma=0 must be positive"),
        ("mu,lnP,sigma\n-3,-1,0.1\n-2,-2,-1\n", "line 3: sigma=-1 must be positive"),
        ("mu,lnP\n-2,-1\n-3,-2\n", "line 3: mu=-3 is below the mu=-2 of line 2"),
        ("mu,lnP\n-2,-1\n-2,-2\n", "line 3: mu=-2 repeats the mu=-2 of line 2"),
        ("m,lnP\n-2,-1\n-1,-2\n", "needs a header with columns mu and lnP"),
        ("mu,lnP\n-2,\n-1,-2\n", "line 2: no lnP value"),
        ("mu,lnP\n-2,abc\n-1,-2\n", "line 2: lnP='abc' is not a number"),
        ("mu,lnP\n-2,-inf\n-1,-2\n", "line 2: lnP is -inf (drop empty bins)"),
        ("", "is empty"),
    ],
)
def test_curve_file_refuses_bad_input(tmp_path, text, message):
    path = tmp_path / "curve.csv"
    path.write_text(text)
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        jaxslip.load_target_curve(path)


def test_curve_file_reads_comments_and_any_case(tmp_path):
    path = tmp_path / "lab.csv"
    path.write_text("# rubber sheet, damping 1\nMU, LnP ,Sigma,note\n-2,-1,0.1,a\n\n-1,-2,0.2,b\n")
    target = jaxslip.load_target_curve(
        path, magnitude_offset=jaxslip.FreeOffset(), settings={"gamma": 3}
    )
    assert target.mu == (-2.0, -1.0) and target.sigma == (0.1, 0.2) and target.free_offset
    assert target.settings == (("gamma", 3.0),) and target.name == "lab.csv"


def test_lab_curve_bins_and_normalizes_like_a_lab(rng):
    # Exponential magnitudes above a cut: ln P = ln(b / (1 - e^{-b (hi - lo)})) - b (mu - lo),
    # normalized over the observed range; Poisson errors (independent groups: phi ~ 1).
    b, shift, limit = 0.6, 2.0, -1.0
    groups = [rng.exponential(1 / b, rng.poisson(2000)) - 4.5 for _ in range(20)]
    target = jaxslip.lab_curve(
        groups, shift=shift, detection_limit=limit, bin_width=0.25, min_count=30
    )
    mu = np.asarray(target.mu)
    lo, hi = mu[0] - 0.125, mu[-1] + 0.125
    assert lo == pytest.approx(limit) and isinstance(target.normalization, jaxslip.ObservedEvents)
    expected = (
        math.log(b / (1 - math.exp(-b * (hi - lo))))
        - b * (mu - lo)
        + math.log(math.sinh(b * 0.125) / (b * 0.125))
    )  # the bin average of an exponential
    z = (np.asarray(target.log_density) - expected) / np.asarray(target.sigma)
    # Over 300 seeds the sd of z (27 bins) ran 0.57..1.39 (0.1 % and 99.9 % points 0.60, 1.37):
    # bounds that a correct code fails about once in a thousand seeds. The sd of 27 numbers is
    # too noisy to see sigma 25 % off; the next two checks are not.
    assert abs(np.mean(z)) < 4 / math.sqrt(z.size) and 0.5 < np.std(z) < 1.6, z
    counts = (
        np.exp(np.asarray(target.log_density))
        * 0.25
        * sum(np.sum((g + shift >= lo) & (g + shift < hi)) for g in groups)
    )
    poisson = np.asarray(target.sigma) ** 2 * counts  # a/n + tau^2 with a ~ 1, tau ~ 0
    assert np.all((poisson > 0.6) & (poisson < 1.6)), poisson
    # The median of sigma^2 n_j: 0.81..1.15 over 300 seeds (median 0.96); sigma 25 % off gives
    # 0.56 or 1.56.
    assert 0.72 < np.median(poisson) < 1.3, np.median(poisson)
    # ... and sigma is the scatter of ln P over repeated experiments: 100 curves of the same
    # construction, the sd of each bin's ln P over them against the median sigma reported. The
    # mean over bins of that ratio, in 30 sets of 100 curves: 1.006 +- 0.013 (sd), so 0.95..1.07
    # is 4 sd either side (benchmarks/accuracy/monte_carlo_rates.py); sigma 10 % off fails.
    values = {}
    for _ in range(100):
        repeat = jaxslip.lab_curve(
            [rng.exponential(1 / b, rng.poisson(2000)) - 4.5 for _ in range(20)],
            shift=shift,
            detection_limit=limit,
            bin_width=0.25,
            min_count=30,
        )
        for m, value, sigma in zip(repeat.mu, repeat.log_density, repeat.sigma):
            values.setdefault(round(m, 9), []).append((value, sigma))
    ratios = [
        np.std(np.asarray(v)[:, 0], ddof=1) / np.median(np.asarray(v)[:, 1])
        for v in values.values()
        if len(v) == 100
    ]
    assert len(ratios) > 20 and 0.95 < np.mean(ratios) < 1.07, ratios


def test_split_spec():
    assert split_spec("low.csv@gamma=3", "--target") == ("low.csv", {"gamma": 3.0})
    assert split_spec("a@b.csv", "--target") == ("a@b.csv", {})
    assert split_spec("x@y/c.csv@k=250,gamma=5", "--target") == (
        "x@y/c.csv",
        {"k": 250.0, "gamma": 5.0},
    )
    for bad in ("c.csv@gama=3", "c.csv@gamma=x", "c.csv@gamma=3,gamma=4", "c.csv@gamma=-1"):
        with pytest.raises(_UsageError):
            split_spec(bad, "--target")


# ------------------------------------------------------------------------------------------------
# Tiny simulations


@pytest.fixture(scope="module")
def tiny_ensemble():
    return jaxslip.Ensemble.prepare(
        jaxslip.Params(),
        jaxslip.Chain(n_blocks=N_SMALL),
        realizations=6,
        burn_cycles=3.0,
        relax_cycles=0.5,
        cycles=2.0,
        seed=3,
        horizon_cycles=80.0,
    )


def test_offset_only_fit_recovers_a_known_shift(tiny_ensemble):
    # The lab curve is binned from the very events the fit's first run makes (the same snapshot,
    # potentials and parameters), shifted by c, cut below a detection limit and renormalized
    # over what is left: the fit must find c back within its error.
    run = tiny_ensemble.run()
    groups = [run.mu_of(0, r) for r in range(run.realizations)]
    c_true = 3.1
    target = jaxslip.lab_curve(
        groups,
        shift=c_true,
        detection_limit=-3.5 + c_true,
        min_count=5,
        magnitude_offset=jaxslip.FreeOffset(),
    )
    result = jaxslip.fit(target, tiny_ensemble, names=(), progress=False)
    c, error = result.params["magnitude_offset"], result.stderr["magnitude_offset"]
    assert result.names == ("magnitude_offset",) and 0 < error < 0.3, result.stderr
    assert abs(c - c_true) < error, (c, error)
    payload = json.loads(json.dumps(result.as_dict()))
    assert payload["params"]["magnitude_offset"] == pytest.approx(c)
    # A fixed offset far off: refused in one line, saying what to do.
    wrong = jaxslip.lab_curve(groups, shift=40.0, min_count=5)
    with pytest.raises(ValueError, match="does not overlap the model's range after the offset"):
        jaxslip.fit(
            wrong,
            tiny_ensemble.with_lengths(cycles=0.25),
            names=("k",),
            steps=1,
            estimator=jaxslip.Smoothed(n_directions=2),
            progress=False,
        )


def test_ensembles_per_setting_share_their_potentials():
    targets = [
        jaxslip.CurveTarget(mu=[-4.0, -3.0], log_density=[-1.0, -1.5], settings={"gamma": g})
        for g in (3.0, 4.0, 3.0)
    ]
    ensembles = jaxslip.prepare_ensembles(
        targets,
        chain=jaxslip.Chain(n_blocks=8),
        realizations=2,
        burn_cycles=0.2,
        cycles=0.2,
        horizon_cycles=10.0,
    )
    assert ensembles[0] is ensembles[2] and ensembles[0] is not ensembles[1]
    np.testing.assert_array_equal(ensembles[0].plan.depths, ensembles[1].plan.depths)
    assert [float(e.params.gamma) for e in ensembles] == [3.0, 4.0, 3.0]
    with pytest.raises(ValueError, match="prepare one ensemble per setting"):
        jaxslip.fit(targets, ensembles[0], names=("k",), steps=1, progress=False)
    with pytest.raises(ValueError, match="settings must be parameters the fit holds fixed"):
        jaxslip.fit(targets, ensembles, names=("gamma",), steps=1, progress=False)


def test_two_curves_at_one_setting_share_one_run_and_one_offset(tiny_ensemble):
    run = tiny_ensemble.run()
    groups = [run.mu_of(0, r) for r in range(run.realizations)]
    first = jaxslip.lab_curve(
        groups[:3],
        shift=1.0,
        detection_limit=-2.5,
        min_count=3,
        magnitude_offset=jaxslip.FreeOffset(),
    )
    second = jaxslip.lab_curve(
        groups[3:],
        shift=1.0,
        detection_limit=-2.0,
        min_count=3,
        magnitude_offset=jaxslip.FreeOffset(),
    )
    seen = []
    result = jaxslip.fit(
        [first, second],
        tiny_ensemble.with_lengths(cycles=0.5),
        names=("k",),
        steps=2,
        estimator=jaxslip.Smoothed(n_directions=2),
        progress=False,
        callback=lambda *args: seen.append(args[-1]),
    )
    assert len(result.targets) == 2 and result.names == ("k", "magnitude_offset")
    assert all(isinstance(e, jaxslip.GradientEstimate) for e in seen)  # one run per step
    assert {t.offset for t in result.targets} == {result.params["magnitude_offset"]}
    assert result.chi2 == pytest.approx(sum(t.chi2 for t in result.targets))
    assert result.dof == len(first.mu) + len(second.mu) - 2
    with pytest.raises(AttributeError, match="2 targets"):
        result.fitted_value  # noqa: B018


def _write_lab_curves(folder, ensembles):
    paths = []
    for name, ensemble in zip(("low", "high"), ensembles):
        run = ensemble.run()
        target = jaxslip.lab_curve(
            [run.mu_of(0, r) for r in range(run.realizations)],
            shift=2.0,
            detection_limit=-2.0,
            min_count=3,
        )
        paths.append(
            jaxslip.write_target_curve(
                folder / f"{name}.csv", target.mu, target.log_density, target.sigma
            )
        )
    return paths


def test_cli_fits_two_lab_curves_with_a_free_offset(tmp_path, capsys):
    chain = jaxslip.Chain(n_blocks=N_SMALL)
    truth = [
        jaxslip.Ensemble.prepare(
            jaxslip.Params(k=270.0, gamma=g),
            chain,
            realizations=3,
            burn_cycles=1.0,
            relax_cycles=0.25,
            cycles=2.0,
            seed=40,
            horizon_cycles=20.0,
        )
        for g in (3.0, 4.0)
    ]
    low, high = _write_lab_curves(tmp_path, truth)
    out = tmp_path / "fit.json"
    status = main(
        [
            "fit",
            "--target",
            f"{low}@gamma=3",
            "--target",
            f"{high}@gamma=4",
            "--params",
            "k",
            "--magnitude-offset",
            "free",
            "--normalized-over",
            "observed",
            "--profile",
            "--profile-points",
            "3",
            "--profile-cycles",
            "1",
            "--N",
            str(N_SMALL),
            "--realizations",
            "4",
            "--cycles",
            "1",
            "--burn-cycles",
            "1",
            "--relax-cycles",
            "0.25",
            "--iterations",
            "2",
            "--quiet",
            "--out",
            str(out),
        ]
    )
    captured = capsys.readouterr()
    printed = captured.out
    assert status == 0, captured.err
    payload = json.loads(out.read_text())
    assert set(payload["params"]) == {"k", "magnitude_offset"}
    assert set(payload["stderr"]) == {"k", "magnitude_offset"}
    assert payload["correlations"]["names"] == ["k", "magnitude_offset"]
    assert [t["settings"] for t in payload["targets"]] == [{"gamma": 3.0}, {"gamma": 4.0}]
    assert all(t["normalization"].startswith("observed") for t in payload["targets"])
    assert [p["name"] for p in payload["profile"]["parameters"]] == ["k", "magnitude_offset"]
    assert "magnitude_offset = " in printed and "chi2 = " in printed
    assert (tmp_path / "fit.png").stat().st_size > 10_000
    assert (tmp_path / "fit_profile.png").stat().st_size > 10_000
    # The curves were made at k = 270 in the lab's unit mu + 2. Two steps of 4 realizations of
    # one cycle do not determine k (measured: k = 249.6 from 250, its error not finite): the fit
    # must say so rather than print an error bar, and the offset, fitted with k held where it is,
    # lands near the truth (measured 2.27 +- 0.058: conditional on k = 250, whose 20 too few it
    # absorbs; 0.5 is about twice that shift).
    k, c = payload["params"]["k"], payload["params"]["magnitude_offset"]
    k_error = payload["total_stderr"]["k"]
    if k_error is None:  # not finite
        assert any("k is not determined by the data" in w for w in payload["warnings"]), payload
        assert "k = " in printed and "(not determined)" in printed
    else:
        assert abs(k - 270.0) < 3.3 * k_error, (k, k_error)
    c_error = payload["total_stderr"]["magnitude_offset"]
    assert 0 < c_error < 0.2 and abs(c - 2.0) < 0.5, (c, c_error)


@pytest.mark.parametrize(
    "rows, extra, message",
    [
        ("mu,lnP,sigma\n-2,-1,0.1\n-1,nan,0.1\n", [], "line 3: lnP is nan"),
        ("mu,lnP,sigma\n-2,-1,0.1\n-1,-2,0\n", [], "sigma=0 must be positive"),
        ("mu,lnP,sigma\n-2,-1,0.1\n-1,-2,-0.3\n", [], "sigma=-0.3 must be positive"),
        ("mu,lnP\n-1,-1\n-2,-2\n", [], "must be sorted by mu"),
        ("mu,lnP\n-1,-1\n-1,-2\n", [], "repeats"),
        ("mu,P\n-1,-1\n-2,-2\n", [], "needs a header with columns mu and lnP"),
        ("mu,lnP\n-2,-1\n-1,-2\n", ["--magnitude-offset", "big"], "write free or a number"),
        (
            "mu,lnP\n-2,-1\n-1,-2\n",
            ["--offset-bounds", "0", "1"],
            "applies to --magnitude-offset free only",
        ),
        (
            "mu,lnP\n-2,-1\n-1,-2\n",
            ["--observed-range", "0", "1"],
            "applies to --normalized-over observed only",
        ),
    ],
)
def test_cli_refuses_bad_curves(tmp_path, capsys, rows, extra, message):
    path = tmp_path / "lab.csv"
    path.write_text(rows)
    assert main(["fit", "--target", str(path), "--params", "k", *extra]) == 2
    err = capsys.readouterr().err
    assert err.startswith("jaxslip: error:") and message in err and err.count("\n") == 1, err


@pytest.mark.parametrize(
    "suffix, message",
    [
        ("@gama=3", "'gama' is not a model parameter"),
        ("@k=300", "k is fitted (--params) and set for this target"),
        ("@gamma=fast", "does not hold a number"),
    ],
)
def test_cli_refuses_bad_overrides(tmp_path, capsys, suffix, message):
    path = jaxslip.write_target_curve(tmp_path / "lab.csv", [-2.0, -1.0], [-1.0, -2.0])
    assert main(["fit", "--target", f"{path}{suffix}", "--params", "k"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("jaxslip: error:") and message in err and err.count("\n") == 1, err


def test_cli_refuses_a_curve_outside_the_model(tmp_path, capsys):
    path = jaxslip.write_target_curve(
        tmp_path / "lab.csv", [30.0, 30.5, 31.0], [-1.0, -1.5, -2.0], sigma=[0.1, 0.1, 0.1]
    )
    assert (
        main(
            [
                "fit",
                "--target",
                str(path),
                "--params",
                "k",
                "--N",
                "8",
                "--realizations",
                "2",
                "--cycles",
                "0.3",
                "--burn-cycles",
                "0.3",
                "--relax-cycles",
                "0.1",
                "--iterations",
                "1",
                "--quiet",
                "--out",
                str(tmp_path / "fit.json"),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert "does not overlap the model's range after the offset" in err and err.count("\n") == 1
    assert "--magnitude-offset free" in err and not (tmp_path / "fit.json").exists()


def test_command_line_binnings_are_the_library_s():
    from jaxslip._cli._fit_targets import BINNINGS as command_line
    from jaxslip._fit._targets import BINNINGS

    assert command_line == BINNINGS
    with pytest.raises(ValueError, match="binning='hard'"):
        jaxslip.CurveTarget(mu=[-1.0, 0.0], log_density=[-1.0, -1.5], binning="hard")
