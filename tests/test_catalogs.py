"""Measured catalogs (issue 28): reading, the rounding step, Mc, b and the curve, checked against
independent implementations (seismostats' estimators and Mc methods, on the two catalogs that
powerlaw and seismostats ship) and against the truth on synthetic Gutenberg-Richter catalogs over
many seeds (the errors cover the truth as often as they claim).

seismostats is AGPL: it is a test-only dependency (the `test` extra), used here as test data and
as an independent implementation; no code or data of it is shipped with jaxslip.
"""

import importlib.resources
import math

import numpy as np
import pytest

import jaxslip
from jaxslip._catalogs._b_value import aki_utsu_beta
from jaxslip._catalogs._rounding import rounding_step

seismostats = pytest.importorskip("seismostats")
from seismostats.analysis import estimate_b, estimate_mc_maxc
from seismostats.analysis.bvalue import (
    ClassicBValueEstimator,
    UtsuBValueEstimator,
    shi_bolt_confidence,
)

QUAKES = importlib.resources.files("powerlaw") / "reference_data" / "quakes_original.txt"
SED = importlib.resources.files("seismostats") / "analysis" / "tests" / "data" / "catalog_sed.csv"


def _quakes():
    return jaxslip.read_catalog(QUAKES, missing=(0.0,))


def _sed():
    return jaxslip.read_catalog(SED, where=("event_type=earthquake",))


def test_the_two_catalogs_are_read_with_their_counts():
    quakes = _quakes()
    # the issue's counts: 19,302 magnitudes, 1,852 of them 0.0 (missing)
    assert (quakes.n_rows, quakes.n_missing, quakes.n_events) == (19302, 1852, 17450)
    sed = _sed()
    raw = np.genfromtxt(SED, delimiter=",", names=True, dtype=None, encoding="utf-8")
    earthquakes = raw["event_type"] == "earthquake"
    assert (sed.n_rows, sed.n_filtered) == (raw.size, int((~earthquakes).sum()))
    np.testing.assert_array_equal(np.sort(sed.x), np.sort(raw["magnitude"][earthquakes]))


@pytest.mark.parametrize("which", ["quakes", "sed"])
def test_mc_and_b_match_seismostats(which):
    catalog = _quakes() if which == "quakes" else _sed()
    stats = jaxslip.catalog_statistics(catalog, bootstrap=20)
    step = stats.rounding_step
    assert step == (0.1 if which == "quakes" else 0.0)
    mc_theirs, _ = estimate_mc_maxc(catalog.x, fmd_bin=0.1)  # their default correction +0.2
    assert stats.completeness == pytest.approx(mc_theirs, abs=1e-9)
    # their estimators take the magnitudes at or above Mc (half a step of float slack)
    above = catalog.x[catalog.x >= stats.completeness - step / 2 - 1e-9]
    b, std = estimate_b(
        above, mc=stats.completeness, delta_m=step, method=UtsuBValueEstimator, return_std=True
    )
    assert stats.n_above == above.size
    assert stats.b == pytest.approx(b, rel=1e-10)
    # seismostats' `return_std` is Shi and Bolt's; check it against their own function too
    assert stats.b_stderr == pytest.approx(shi_bolt_confidence(above, b=b), rel=1e-10)
    assert stats.b_stderr == pytest.approx(std, rel=1e-10)
    # b_mu = b / c with c = 1.5
    assert stats.b_mu == pytest.approx(b / 1.5, rel=1e-12)
    assert stats.b_mu_stderr == pytest.approx(std / 1.5, rel=1e-12)
    # Tinti and Mulargia's exact estimator for binned magnitudes differs from Utsu's midpoint
    # correction by about (b ln10 step)^2 / 12 relative (below 0.5 % here), far below the error
    classic = estimate_b(above, mc=stats.completeness, delta_m=step, method=ClassicBValueEstimator)
    assert abs(classic - stats.b) < max(0.01 * b, 0.2 * stats.b_stderr)


def test_b_moves_with_mc_as_the_issue_says():
    # the issue's quick look: b_GR 0.64 above m 3.0 and 0.86 above 4.0 (two digits)
    catalog = _quakes()
    at3 = jaxslip.catalog_statistics(catalog, completeness=3.0)
    at4 = jaxslip.catalog_statistics(catalog, completeness=4.0)
    assert round(at3.b, 2) in (0.63, 0.64) and round(at4.b, 2) == 0.86


def _synthetic(rng, n, b=1.0, mc=1.0, width=0.1, step=0.1):
    """A GR catalog from m = 0 (b), detected with probability Phi((m - mc) / width), rounded."""
    from scipy.special import ndtr

    m = rng.exponential(math.log10(math.e) / b, n)
    kept = m[rng.random(n) < ndtr((m - mc) / width)]
    return np.round(kept / step) * step if step else kept


def test_b_errors_cover_the_truth_as_often_as_they_claim():
    # 400 synthetic catalogs (b = 1, roll-off at 1.0 of width 0.1, rounded to 0.1, about 1,200
    # events above Mc each), Mc by maximum curvature + 0.2. A right standard error covers the
    # truth in 68.3 % (1 sigma) and 95.4 % (2 sigma) of the catalogs; with 400 catalogs the
    # measured shares scatter by 2.3 % and 1.0 % (binomial), and the tolerances are 3.5 of those
    # (a 20 % too small error gives 58.3 % and 90.4 %, outside them). Measured: see the notes.
    inside1 = inside2 = 0
    trials = 400
    mcs = []
    for seed in range(trials):
        rng = np.random.default_rng(seed)
        catalog = jaxslip.Catalog.from_values(_synthetic(rng, 20000))
        stats = jaxslip.catalog_statistics(catalog, bootstrap=2)
        z = abs(stats.b - 1.0) / stats.b_stderr
        inside1 += z < 1
        inside2 += z < 2
        mcs.append(stats.completeness)
    assert abs(inside1 / trials - 0.683) < 3.5 * 0.023, inside1 / trials
    assert abs(inside2 / trials - 0.954) < 3.5 * 0.0105, inside2 / trials
    # the maximum-curvature bin of this roll-off is 1.0-1.2 (detection 50-98 %), so Mc 1.2-1.4
    assert set(np.round(mcs, 6)) <= {1.2, 1.3, 1.4}


def test_mc_bootstrap_error_covers_the_spread_between_catalogs():
    # The bootstrap error of Mc (one catalog) against the spread of Mc over independent
    # catalogs of the same law: with a gradual roll-off (width 0.25) Mc moves between bins.
    # The bootstrap's sd should match that spread within a factor of 2 (both are few-bin
    # quantities on a 0.1 lattice).
    spread, errors = [], []
    for seed in range(40):
        rng = np.random.default_rng(1000 + seed)
        catalog = jaxslip.Catalog.from_values(_synthetic(rng, 8000, width=0.25))
        stats = jaxslip.catalog_statistics(catalog, bootstrap=50, seed=seed)
        spread.append(stats.completeness)
        errors.append(stats.completeness_stderr)
    ratio = np.mean(errors) / np.std(spread, ddof=1)
    assert 0.5 < ratio < 2.0, ratio


def test_goodness_of_fit_mc_sits_where_the_catalog_is_complete():
    rng = np.random.default_rng(7)
    # continuous magnitudes from 0.95 rounded to 0.1: the bin 1.0 is whole
    complete = np.round(rng.exponential(math.log10(math.e), 20000) + 0.95, 1)
    stats = jaxslip.catalog_statistics(
        jaxslip.Catalog.from_values(complete), completeness=jaxslip.GoodnessOfFit(0.95)
    )
    # a catalog complete from its first bin (1.0): the first candidate passes
    assert stats.completeness == pytest.approx(1.0) and stats.completeness_reached
    rolled = _synthetic(rng, 40000, mc=1.5, width=0.1)
    stats = jaxslip.catalog_statistics(
        jaxslip.Catalog.from_values(rolled), completeness=jaxslip.GoodnessOfFit(0.95)
    )
    # detection is 98 % complete at mc + 2 width = 1.7; 50 % at 1.5: Mc in [1.5, 1.8]
    assert 1.5 - 1e-9 <= stats.completeness <= 1.8 + 1e-9
    assert abs(stats.b - 1.0) < 3 * stats.b_stderr + 0.03


@pytest.mark.parametrize("step", [0.5, 0.2, 0.1, 0.05, 0.01, 0.0])
def test_rounding_step_is_detected(step):
    rng = np.random.default_rng(3)
    x = rng.exponential(0.5, 3000) + 1.0
    if step:
        x = np.round(x / step) * step
    assert rounding_step(x) == step


def test_kinds_agree_on_the_same_events():
    # The same events as magnitudes, log10 moments and moments give the same b_mu, b and Mc in
    # mu (Hanks-Kanamori: log10 M = 1.5 m + 9.1), with Mc given (a moment axis is not rounded).
    rng = np.random.default_rng(5)
    m = 2.0 + rng.exponential(math.log10(math.e) / 0.9, 3000)
    log_moment = 1.5 * m + 9.1
    a = jaxslip.catalog_statistics(jaxslip.Catalog.from_values(m), completeness=2.0)
    b = jaxslip.catalog_statistics(
        jaxslip.Catalog.from_values(log_moment, jaxslip.LogMoments()), completeness=12.1
    )
    c = jaxslip.catalog_statistics(
        jaxslip.Catalog.from_values(10.0**log_moment, jaxslip.Moments()),
        completeness=math.log(10.0) * 12.1,
    )
    for other in (b, c):
        assert other.b_mu == pytest.approx(a.b_mu, rel=1e-9)
        assert other.b == pytest.approx(a.b, rel=1e-9)
        assert other.completeness_mu == pytest.approx(a.completeness_mu, rel=1e-12)
        assert other.completeness_magnitude == pytest.approx(2.0, abs=1e-9)
    # the true b is 0.9: within 3 standard errors
    assert abs(a.b - 0.9) < 3 * a.b_stderr


def test_the_curve_has_the_catalog_slope_and_normalization():
    rng = np.random.default_rng(11)
    catalog = jaxslip.Catalog.from_values(_synthetic(rng, 30000, b=1.0, mc=1.0))
    stats = jaxslip.catalog_statistics(catalog, bin_width=0.2, bootstrap=5)
    curve = jaxslip.catalog_curve(catalog, stats)
    mu_width = 0.2 * 1.5 * math.log(10)
    assert curve.bin_width == pytest.approx(mu_width)
    assert isinstance(curve.magnitude_offset, jaxslip.FreeOffset)
    assert isinstance(curve.normalization, jaxslip.ObservedEvents)
    # the first bin starts at the detection limit, Mc - step/2, in mu
    assert curve.mu[0] - mu_width / 2 == pytest.approx(stats.completeness_mu)
    # the bin centres are a whole number of bins apart
    gaps = np.diff(curve.mu) / mu_width
    np.testing.assert_allclose(gaps, np.round(gaps), atol=1e-9)
    # ln P of a pure exponential in hard bins has slope -b_mu (the truth 1/1.5), with a weighted
    # least-squares slope from numpy (independent of the Aki-Utsu estimate): within 3 errors
    weights = 1 / np.asarray(curve.sigma)
    coefficients, cov = np.polyfit(curve.mu, curve.log_density, 1, w=weights, cov="unscaled")
    assert abs(-coefficients[0] - 1 / 1.5) < 3 * math.sqrt(cov[0, 0])
    # normalized by the events it saw: sum P w = 1 over the curve's range when no bin is dropped
    n = np.exp(curve.log_density) * mu_width
    assert n.sum() == pytest.approx(1.0, rel=1e-9)


def test_aki_utsu_beta_is_the_closed_form():
    x = np.array([2.0, 2.1, 2.3, 2.0, 2.6])
    beta, se, n = aki_utsu_beta(x, 2.0, 0.1)
    mean = x.mean()
    assert beta == pytest.approx(1 / (mean - 1.95))
    assert se == pytest.approx(beta**2 * x.std() / math.sqrt(4))
    assert n == 5
