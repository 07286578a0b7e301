"""The maximum-likelihood b of an exponential truncated to the window."""

from __future__ import annotations

import math

import numpy as np

from ._b_fit import BFit, _fit_b, _groups_with, _Line
from ._bootstrap import _Resamples, _resamples
from ._checks import _check_count, _check_groups, _check_interval, _check_mu, _FitError

# The truncated exponential on [lo, hi] depends on b only through t = b (hi - lo). With x = mu - lo
# and L = hi - lo, the mean of x / L is h(t) = 1/t - 1/(e^t - 1) and its variance is
# q(t) = 1/t^2 - 1/(4 sinh^2(t/2)) = -h'(t). Both have a removable singularity at t = 0 (b -> 0,
# the uniform limit), where the Bernoulli series take over.
_SERIES_BELOW = 1e-2


def _scaled_mean(t: float) -> float:
    if abs(t) < _SERIES_BELOW:
        return 0.5 - t / 12 + t**3 / 720 - t**5 / 30240
    if t < 0:
        return 1.0 - _scaled_mean(-t)  # h(-t) = 1 - h(t); avoids overflow of e^t - 1 for t << 0
    return 1.0 / t - math.exp(-t) / -math.expm1(-t)  # 1 / (e^t - 1) without overflow


def _scaled_variance(t: float) -> float:
    if abs(t) < _SERIES_BELOW:
        return 1 / 12 - t**2 / 240 + t**4 / 6048
    a = abs(t)  # q is even in t
    return 1.0 / a**2 - math.exp(-a) / math.expm1(-a) ** 2


def _log_scaled_normalizer(t: float) -> float:
    """ln(t / (1 - e^{-t})), the log density at x = 0 of the truncated exponential times L."""
    if t == 0:
        return 0.0
    if t > 0:
        return math.log(t) - math.log(-math.expm1(-t))
    a = -t  # t / (1 - e^{-t}) = a e^{-a} / (1 - e^{-a}), computed without overflow
    return math.log(a) - a - math.log(-math.expm1(-a))


def _solve_scaled_rate(scaled_mean: float) -> float:
    """t = b L from the score equation h(t) = mean(mu - lo) / L, for 0 < scaled_mean < 1.

    h is strictly decreasing with h' = -q < 0; since 1 - 1/|t| < h(t) < 1/t on either side of 0,
    [-1 / (1 - r), 1 / r] always brackets the root. Newton steps on h, kept inside a bracket that
    every step narrows (a step that would leave it bisects instead), to a few ulp of t. Written
    here rather than `scipy.optimize.brentq` (the reference in the tests) because importing
    `scipy.optimize` costs 0.1-0.25 s of every command's time to a result (issue 12)."""
    lo, hi = -1.0 / (1.0 - scaled_mean), 1.0 / scaled_mean
    t = 1.0 / scaled_mean - 1.0 / (1.0 - scaled_mean)  # inside; the root's limits
    for _ in range(200):
        residual = _scaled_mean(t) - scaled_mean
        if residual == 0.0:
            return t
        if residual > 0:  # h decreasing: the root lies right of t
            lo = t
        else:
            hi = t
        slope = _scaled_variance(t)
        step = t + residual / slope if slope > 0 else 0.5 * (lo + hi)
        if not lo < step < hi:
            step = 0.5 * (lo + hi)
        if abs(step - t) <= 4 * np.finfo(float).eps * abs(t) + 1e-300 or hi - lo <= 1e-14:
            return step
        t = step
    return t


def _window_columns(mu: np.ndarray, window: tuple[float, float]) -> np.ndarray:
    """Per event: in the window; mu - lo there (else 0); at lo; at hi. Summed over a resample's
    events they are all the maximum-likelihood b needs (`_maximum_likelihood_slopes`)."""
    lo, hi = window
    inside = (mu >= lo) & (mu <= hi)
    return np.stack(
        [inside, np.where(inside, mu - lo, 0.0), inside & (mu == lo), inside & (mu == hi)], axis=1
    ).astype(float)


def _maximum_likelihood_slopes(sums: np.ndarray, window: tuple[float, float]) -> np.ndarray:
    """`_maximum_likelihood_line(...).b` of every resample from its sums of `_window_columns`
    (nan where it cannot be fitted)."""
    lo, hi = window
    length = hi - lo
    out = np.full(sums.shape[0], np.nan)
    for row, (n_used, total, at_lo, at_hi) in enumerate(sums):
        if n_used < 2 or at_lo == n_used or at_hi == n_used:
            continue
        scaled_mean = total / n_used / length
        if 0 < scaled_mean < 1:
            out[row] = _solve_scaled_rate(scaled_mean) / length
    return out


def _fit_b_maximum_likelihood(
    mu: np.ndarray, window: tuple[float, float], resamples: _Resamples, sums=None
) -> BFit:
    """`fit_b_maximum_likelihood` on checked input, with given resamples (and, optionally, their
    sums of `_window_columns`)."""
    columns = _window_columns(mu, window)

    def resampled(resamples: _Resamples) -> np.ndarray:
        totals = (
            sums
            if sums is not None
            else resamples.tally(np.zeros(mu.size, np.int64), 1, columns)[1]
        )
        return _maximum_likelihood_slopes(totals, window)

    return _fit_b(
        lambda sample: _maximum_likelihood_line(sample, window),
        resampled,
        mu,
        window,
        resamples,
        _groups_with(resamples.codes, columns[:, 0] > 0),
        "maximum_likelihood",
    )


def _maximum_likelihood_line(mu: np.ndarray, window: tuple[float, float]) -> _Line:
    lo, hi = window
    length = hi - lo
    inside = mu[(mu >= lo) & (mu <= hi)]
    n_used = int(inside.size)
    if n_used < 2:
        raise _FitError(f"{n_used} event(s) in [{lo:.3g}, {hi:.3g}]; maximum likelihood needs >= 2")
    scaled_mean = float(np.mean(inside - lo)) / length
    if not 0 < scaled_mean < 1 or np.all(inside == hi):
        raise _FitError(
            "all events in the window sit at one edge: the likelihood has no finite maximum"
        )
    t = _solve_scaled_rate(scaled_mean)
    b = t / length
    stderr = 1.0 / (length * math.sqrt(n_used * _scaled_variance(t)))
    # P(mu) ~ (n_used / n_total) b e^{-b mu} / (e^{-b lo} - e^{-b hi}) inside the window.
    intercept = math.log(n_used / mu.size) + b * lo + _log_scaled_normalizer(t) - math.log(length)
    return _Line(b, intercept, stderr, n_used, None)


def fit_b_maximum_likelihood(
    mu,
    window: tuple[float, float],
    *,
    groups=None,
    n_bootstrap: int = 200,
    seed: int = 0,
) -> BFit:
    """Maximum-likelihood b for the density `b e^{-b mu} / (e^{-b lo} - e^{-b hi})` on `[lo, hi]`.

    Events outside the window are ignored. With `L = hi - lo` and `t = b L` the score equation is
    `mean(mu - lo) / L = 1/t - 1/(e^t - 1)`, solved with `scipy.optimize.brentq` on a bracket that
    always holds the root. `b` may be ~0 (the limit is analytic) or negative (data rising with mu).
    The analytic error is the inverse observed Fisher information,
    `1 / (L sqrt(n (1/t^2 - 1/(4 sinh^2(t/2)))))`. Natural-log b: seismic log10 b = 1.5 x this b.
    The estimate depends on the events only through the count and the sum of `mu - lo` inside the
    window, so a bootstrap resample's b comes from the sums of its groups (`_bootstrap.py`); a zero
    spread over the resamples is reported as an unavailable error (nan), never as 0.

    **Arguments:**

    - `mu`: 1-D array of all event magnitudes.
    - `window`: `(lo, hi)`, finite, lo < hi.
    - `groups`: optional group label per event (realization or time block) for the bootstrap.
    - `n_bootstrap`: number of bootstrap resamples (0 switches the bootstrap off).
    - `seed`: seed of the bootstrap's `numpy.random.Generator`.

    **Returns:**

    A `BFit` with `method="maximum_likelihood"`; its `intercept` is the a of
    `ln P = a - b mu` implied by the fitted density and the fraction of events in the window.

    **Example:**

    ```python
    import numpy as np
    import jaxslip._statistics as st

    mu = np.random.default_rng(0).exponential(1.0, 5000) - 3.0  # b = 1
    fit = st.fit_b_maximum_likelihood(mu, (-3.0, -1.0), n_bootstrap=20)
    print(f"b = {fit.b:.2f} +/- {fit.stderr:.2f}", fit.confidence_interval(0.95))
    ```
    """
    mu = _check_mu(mu)
    window = _check_interval(window, "window")
    groups = _check_groups(groups, mu.size)
    n_bootstrap = _check_count(n_bootstrap, "n_bootstrap", 0)
    return _fit_b_maximum_likelihood(mu, window, _resamples(groups, mu.size, n_bootstrap, seed, mu))
