"""Property tests of the magnitude statistics (hypothesis): what must not change when nothing
physical changed.

- Shifting every magnitude and the b window by the same amount `s` (a change of the moment's
  unit, M -> M e^s) leaves both b estimates and all their errors unchanged, and moves the
  least-squares intercept by `b s` (ln P = a - b mu). Least squares bins on multiples of the bin
  width, so its shifts are whole bins; maximum likelihood takes any shift.
- Relabelling the realizations (any one-to-one map of the group labels), or listing the events
  in another order, leaves every estimate and every error of `summarize` unchanged for the same
  seed: the bootstrap draws groups in an order fixed by their contents, not their labels.

The magnitudes are drawn from a two-regime law (b = 1 below mu_0 = -1, 1.5 above) and put on a
dyadic grid offset by half a grid step (k / 4096 + 1 / 8192), so that no magnitude falls on a bin
edge and every shift by a multiple of 1/4096 is exact in floating point: the comparisons are then
exact up to the order of summation (rtol 1e-9 where sums are reordered, far above the ~1e-15 of
reordering a few thousand terms, far below any real change of b).

Cost (ci profile, 2-core Zen 3): about 20 s for the file (NumPy and SciPy only).
"""

import math

import numpy as np
import pytest
import scipy.optimize
from conftest import examples
from hypothesis import given, settings
from hypothesis import strategies as st

import jaxslip._statistics as stats

BIN = 0.25


def on_grid(mu):
    return np.floor(mu * 4096) / 4096 + 1 / 8192


@st.composite
def catalogs(draw):
    """(mu, groups): a two-regime sample of a few thousand events in a few groups."""
    seed = draw(st.integers(0, 2**32 - 1))
    n = draw(st.integers(300, 3000))
    n_groups = draw(st.integers(2, 12))
    rng = np.random.default_rng(seed)
    small = rng.exponential(1.0, n) - 4.0
    large = rng.exponential(1 / 1.5, max(n // 30, 1)) - 1.0
    mu = on_grid(np.concatenate([small[small < -1.0], large]))
    return mu, rng.integers(0, n_groups, mu.size)


BFIT_FIELDS = ("b", "stderr", "stderr_analytic", "stderr_bootstrap")


def assert_same_fit(a, b, *, rtol, fields=BFIT_FIELDS):
    for name in fields:
        x, y = getattr(a, name), getattr(b, name)
        assert (math.isnan(x) and math.isnan(y)) or x == pytest.approx(y, rel=rtol), (name, x, y)
    assert (a.n_used, a.n_bins, a.n_groups, a.n_groups_used, a.error_source) == (
        b.n_used,
        b.n_bins,
        b.n_groups,
        b.n_groups_used,
        b.error_source,
    )
    assert [w.kind for w in a.warnings] == [w.kind for w in b.warnings]


@settings(max_examples=examples(25))  # ~60 ms each (two fits with 40 resamples, twice)
@given(catalogs(), st.integers(-40, 40), st.integers(-(2**18), 2**18), st.integers(0, 2**16))
def test_shifting_mu_and_the_window_leaves_b_unchanged(catalog, bins, steps, seed):
    mu, groups = catalog
    window = (-3.5, -1.25)
    common = {"groups": groups, "n_bootstrap": 40, "seed": seed}

    # Least squares: a shift by whole bins moves every event to the same bin, shifted.
    s = bins * BIN
    ls = stats.fit_b_least_squares(mu, window, bin_width=BIN, **common)
    moved = stats.fit_b_least_squares(
        mu + s, (window[0] + s, window[1] + s), bin_width=BIN, **common
    )
    assert_same_fit(ls, moved, rtol=1e-9)
    if math.isfinite(ls.b):
        assert moved.intercept == pytest.approx(ls.intercept + ls.b * s, rel=1e-9, abs=1e-9)

    # Maximum likelihood depends on mu - lo only: any shift, here on the grid of 1/4096 (up to
    # +-64), where mu + shift is exact (a rounded shift would change the data in its last bits).
    shift = steps / 4096
    ml = stats.fit_b_maximum_likelihood(mu, window, **common)
    moved = stats.fit_b_maximum_likelihood(
        mu + shift, (window[0] + shift, window[1] + shift), **common
    )
    assert_same_fit(ml, moved, rtol=1e-9)


SUMMARY_VALUES = {
    "least_squares": BFIT_FIELDS,
    "maximum_likelihood": BFIT_FIELDS,
    "crossover": ("mu_0", "b", "b_prime", "stderr_mu_0", "stderr_b", "stderr_b_prime"),
}


def assert_same_summary(a, b, *, rtol):
    assert a.n_events == b.n_events and a.n_groups == b.n_groups
    assert a.window == pytest.approx(b.window, rel=rtol)
    for part, fields in SUMMARY_VALUES.items():
        for name in fields:
            x, y = getattr(getattr(a, part), name), getattr(getattr(b, part), name)
            both_nan = math.isnan(x) and math.isnan(y)
            assert both_nan or x == pytest.approx(y, rel=rtol, abs=1e-12), (part, name, x, y)
    assert [w.kind for w in a.warnings] == [w.kind for w in b.warnings]
    assert a.notes == b.notes


@settings(max_examples=examples(20))  # ~150 ms each (three summaries with 50 resamples)
@given(catalogs(), st.integers(0, 2**16), st.data())
def test_relabelling_realizations_changes_no_estimate_and_no_error(catalog, seed, data):
    mu, groups = catalog
    common = {"n_bootstrap": 50, "seed": seed, "bin_width": BIN}
    summary = stats.summarize(mu, groups=groups, **common)

    # Any one-to-one relabelling: a permutation of the labels, mapped to arbitrary integers.
    labels = np.unique(groups)
    new = data.draw(
        st.lists(
            st.integers(-(2**40), 2**40), min_size=labels.size, max_size=labels.size, unique=True
        ),
        label="new labels",
    )
    relabelled = np.asarray(new, np.int64)[np.searchsorted(labels, groups)]
    assert_same_summary(stats.summarize(mu, groups=relabelled, **common), summary, rtol=0)

    # The same events listed in another order (their group labels with them).
    order = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1), label="order")).permutation(
        mu.size
    )
    shuffled = stats.summarize(mu[order], groups=relabelled[order], **common)
    assert_same_summary(shuffled, summary, rtol=1e-9)


def maximum_likelihood_b(mu, window):
    """The truncated exponential's b by its score equation, solved with scipy's brentq: the mean
    of mu - lo on [0, L] is L (1/t - 1/(e^t - 1)) with t = b L (b > 0 here)."""
    lo, hi = window
    ratio = np.mean(mu[(mu >= lo) & (mu <= hi)] - lo) / (hi - lo)
    t = scipy.optimize.brentq(
        lambda t: 1 / t - 1 / np.expm1(t) - ratio, 1e-8, 1 / ratio, xtol=1e-14, rtol=1e-15
    )
    return t / (hi - lo)


@pytest.mark.parametrize("sizes", [(200, 300, 400), (300, 300, 300)])
def test_the_bootstrap_order_is_the_contents_order(sizes):
    # A reference for the canonical order, by hand: three groups whose labels run against their
    # sizes (or of one size); the draws of default_rng(seed) pick the groups in the order of
    # their size, then of their sorted magnitudes compared as numbers, so the replicates are those
    # of the plain loop over the groups sorted so.
    rng = np.random.default_rng(3)
    mu = on_grid(rng.exponential(1.0, sum(sizes)) - 4.0)
    groups = np.repeat([7, 3, 5], sizes)
    window = (-3.9, -1.0)
    fit = stats.fit_b_maximum_likelihood(mu, window, groups=groups, n_bootstrap=30, seed=11)
    parts = sorted(
        (np.sort(mu[groups == label]) for label in (7, 3, 5)), key=lambda m: (m.size, tuple(m))
    )
    draws = np.random.default_rng(11)
    replicates = []
    for _ in range(30):
        pick = draws.integers(0, 3, size=3)
        sample = np.concatenate([parts[i] for i in pick])
        replicates.append(maximum_likelihood_b(sample, window))
    assert fit.stderr_bootstrap == pytest.approx(np.std(replicates, ddof=1), rel=1e-9)
