"""The paper's b: ordinary least squares of ln P on the histogram."""

from __future__ import annotations

import numpy as np

from ._b_fit import BFit, _fit_b, _groups_with, _Line
from ._bootstrap import _Resamples, _resamples
from ._checks import (
    _check_bin_width,
    _check_count,
    _check_groups,
    _check_interval,
    _check_mu,
    _FitError,
)
from ._distribution import _EDGE_SNAP, _bins, magnitude_distribution


def _ordinary_least_squares(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    """Slope, intercept and the slope's regression standard error of y on x."""
    x_mean, y_mean = x.mean(), y.mean()
    sxx = np.sum((x - x_mean) ** 2)
    slope = np.sum((x - x_mean) * (y - y_mean)) / sxx
    intercept = y_mean - slope * x_mean
    residual_variance = np.sum((y - intercept - slope * x) ** 2) / (x.size - 2)
    return float(slope), float(intercept), float(np.sqrt(residual_variance / sxx))


def _in_window(centres: np.ndarray, window: tuple[float, float], bin_width: float) -> np.ndarray:
    slack = _EDGE_SNAP * bin_width
    return (centres >= window[0] - slack) & (centres <= window[1] + slack)


def _least_squares_line(mu: np.ndarray, window: tuple[float, float], bin_width: float) -> _Line:
    dist = magnitude_distribution(mu, bin_width=bin_width)
    lo, hi = window
    use = _in_window(dist.centers, window, bin_width) & (dist.counts > 0)
    n_bins = int(use.sum())
    if n_bins < 3:
        raise _FitError(
            f"{n_bins} populated bin(s) of width {bin_width} have centres in [{lo:.3g}, {hi:.3g}]; "
            "least squares needs >= 3 (widen the window or narrow the bins)"
        )
    slope, intercept, stderr = _ordinary_least_squares(dist.centers[use], dist.log_density[use])
    return _Line(-slope, intercept, stderr, int(dist.counts[use].sum()), n_bins)


def _least_squares_slopes(
    histograms: np.ndarray, centres: np.ndarray, window: tuple[float, float], bin_width: float
) -> np.ndarray:
    """`_least_squares_line(...).b` of every row of bin counts on the bins `centres` at once (nan
    where fewer than 3 bins qualify): masked sums instead of one fit per row."""
    n_total = histograms.sum(axis=1)
    use = _in_window(centres, window, bin_width)[None, :] & (histograms > 0)
    n_bins = use.sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        density = histograms / (np.maximum(n_total, 1)[:, None] * bin_width)
        y = np.where(use, np.log(density), 0.0)
        x_mean = np.where(use, centres, 0.0).sum(axis=1) / n_bins
        y_mean = y.sum(axis=1) / n_bins
        dx = np.where(use, centres[None, :] - x_mean[:, None], 0.0)
        dy = np.where(use, y - y_mean[:, None], 0.0)
        slope = np.sum(dx * dy, axis=1) / np.sum(dx**2, axis=1)
    return np.where(n_bins >= 3, -slope, np.nan)


def _fit_b_least_squares(
    mu: np.ndarray, window: tuple[float, float], bin_width: float, resamples: _Resamples, tally=None
) -> BFit:
    """`fit_b_least_squares` on checked input, with given resamples (and, optionally, their
    histograms on the bins of all events: `tally = (labels, centres, histograms)`)."""
    labels, centres, histograms = tally if tally is not None else (*_bins(mu, bin_width), None)

    def resampled(resamples: _Resamples) -> np.ndarray:
        counts = histograms if histograms is not None else resamples.tally(labels, centres.size)[0]
        return _least_squares_slopes(counts, centres, window, bin_width)

    in_bins = _in_window(centres, window, bin_width)[labels] if mu.size else np.zeros(0, bool)
    return _fit_b(
        lambda sample: _least_squares_line(sample, window, bin_width),
        resampled,
        mu,
        window,
        resamples,
        _groups_with(resamples.codes, in_bins),
        "least_squares",
    )


def fit_b_least_squares(
    mu,
    window: tuple[float, float],
    *,
    bin_width: float = 0.25,
    groups=None,
    n_bootstrap: int = 200,
    seed: int = 0,
) -> BFit:
    """The paper's b: ordinary least squares of `ln P = a - b mu` on the histogram (natural-log b).

    Uses the bins of `magnitude_distribution(mu, bin_width=bin_width)` whose centres lie in `window`
    (inclusive) and whose count is > 0, unweighted as in the paper. Sparse bins make `ln P` noisy
    and biased (empty bins are dropped); prefer `fit_b_maximum_likelihood` for the number you quote.
    Seismic log10 b = 1.5 x this b. The bootstrap refits every resample's histogram, summed from
    per-group histograms (`_bootstrap.py`); a zero spread over the resamples is reported as an
    unavailable error (nan, `error_source="unavailable"`), never as 0.

    **Arguments:**

    - `mu`: 1-D array of all event magnitudes (all of them: they set the normalization).
    - `window`: `(lo, hi)`, the range of bin centres to fit.
    - `bin_width`: histogram bin width.
    - `groups`: optional group label per event (realization or time block) for the bootstrap.
    - `n_bootstrap`: number of bootstrap resamples (0 switches the bootstrap off).
    - `seed`: seed of the bootstrap's `numpy.random.Generator`.

    **Returns:**

    A `BFit` with `method="least_squares"`; nan fields and `notes` if fewer than 3 bins qualify.

    **Example:**

    ```python
    import numpy as np
    import jaxslip._statistics as st

    mu = np.random.default_rng(0).exponential(1.0, 5000) - 3.0  # b = 1
    fit = st.fit_b_least_squares(mu, (-3.0, -1.0), n_bootstrap=20)
    print(f"b = {fit.b:.2f} +/- {fit.stderr:.2f}")
    ```
    """
    mu = _check_mu(mu)
    window = _check_interval(window, "window")
    bin_width = _check_bin_width(bin_width)
    groups = _check_groups(groups, mu.size)
    n_bootstrap = _check_count(n_bootstrap, "n_bootstrap", 0)
    return _fit_b_least_squares(
        mu, window, bin_width, _resamples(groups, mu.size, n_bootstrap, seed, mu)
    )
