"""The continuous two-segment ("hinge") least-squares fit of ln P, for many histograms at once: the
fit on all events and on every bootstrap resample are rows of one computation.

For a breakpoint c the model is `y = alpha + beta_1 min(x - c, 0) + beta_2 max(x - c, 0)` over the
bin centres x, with y = ln P and weights w = bin counts. With u = x - c, sums over the bins left
(L, x <= c) and right (R) of c, and y centred on its weighted mean (so that the normal equations'
first right-hand side is 0), the weighted normal equations

    [ W      S_L     S_R  ] [alpha  ]   [ 0    ]      S = sum w u,  Q = sum w u^2,
    [ S_L    Q_L     0    ] [beta_1 ] = [ T_L  ]      T = sum w u y,
    [ S_R    0       Q_R  ] [beta_2 ]   [ T_R  ]      W = sum w (all bins)

solve in closed form: `alpha = -(S_L T_L / Q_L + S_R T_R / Q_R) / (W - S_L^2 / Q_L - S_R^2 / Q_R)`,
`beta_1 = (T_L - S_L alpha) / Q_L`, `beta_2 = (T_R - S_R alpha) / Q_R`. The breakpoint is scanned on
a grid of `bin_width / 20` between the 3rd and the 3rd-last used bin centre (the residual sum of
squares from cumulative sums over the bins, for all grid points and resamples at once), then
polished by Brent's bounded search (`_bounded_minimum`) on the residuals themselves.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from jaxtyping import Bool, Float

from ._minimize import _bounded_minimum

# Breakpoint grid spacing as a fraction of the bin width; a bounded 1-D search then polishes it.
_GRID_PER_BIN = 20
# At least 3 bins on each side: the breakpoint stays between the 3rd and the 3rd-last centre.
_MIN_BINS_PER_SIDE = 3
# The polish stops within this fraction of a bin width.
_POLISH_TOLERANCE = 1e-6
# Grid points (rows x points) whose residual sums of squares are computed at once.
_GRID_VALUES_PER_CHUNK = 2**18


@dataclasses.dataclass(frozen=True)
class _Hinges:
    """Two-segment fits of many histograms (one row each; nan where `ok` is False)."""

    ok: Bool[np.ndarray, " rows"]  # >= 6 bins qualified
    n_bins_used: np.ndarray
    mu_0: Float[np.ndarray, " rows"]
    b: Float[np.ndarray, " rows"]
    b_prime: Float[np.ndarray, " rows"]
    intercept: Float[np.ndarray, " rows"]
    rss: Float[np.ndarray, " rows"]
    search_range: Float[np.ndarray, "rows 2"]  # (3rd, 3rd-last used centre)
    use: Bool[np.ndarray, "rows bins"]  # the bins each fit used
    weight: Float[np.ndarray, "rows bins"]


def _coefficients(x, y, w, c):
    """(alpha, beta_1, beta_2) at breakpoint c (rows,) for bins x (bins,), data y, w (rows, bins);
    y is centred in here and alpha returned for the uncentred y."""
    total = w.sum(axis=1)
    y_mean = (w * y).sum(axis=1) / total
    yc = y - y_mean[:, None]
    u = x[None, :] - c[:, None]
    left, right = np.minimum(u, 0.0), np.maximum(u, 0.0)
    s_l, s_r = (w * left).sum(axis=1), (w * right).sum(axis=1)
    q_l, q_r = (w * left**2).sum(axis=1), (w * right**2).sum(axis=1)
    t_l, t_r = (w * left * yc).sum(axis=1), (w * right * yc).sum(axis=1)
    alpha = -(s_l * t_l / q_l + s_r * t_r / q_r) / (total - s_l**2 / q_l - s_r**2 / q_r)
    beta_1 = (t_l - s_l * alpha) / q_l
    beta_2 = (t_r - s_r * alpha) / q_r
    return alpha + y_mean, beta_1, beta_2


def _residual_sum_of_squares(x, y, w, c):
    """Weighted residual sum of squares at breakpoint c, one per row, from the residuals."""
    alpha, beta_1, beta_2 = _coefficients(x, y, w, c)
    u = x[None, :] - c[:, None]
    fitted = (
        alpha[:, None] + beta_1[:, None] * np.minimum(u, 0.0) + beta_2[:, None] * np.maximum(u, 0.0)
    )
    return np.sum(w * (y - fitted) ** 2, axis=1)


def _grid_rss(x, y, w, grid):
    """Residual sum of squares at every grid point (rows, points) from cumulative sums."""
    total = w.sum(axis=1)
    y_mean = (w * y).sum(axis=1) / total
    yc = y - y_mean[:, None]
    x_mean = (w * x[None, :]).sum(axis=1) / total
    xs = x[None, :] - x_mean[:, None]  # shifted, so the sums stay of the size of the data
    cs = grid - x_mean[:, None]
    # Sums over the bins at or below each grid point (x <= c), and the rest: cumulative sums of
    # the five columns, stacked so that one gather serves them all.
    columns = np.stack([w, w * xs, w * xs**2, w * yc, w * xs * yc])
    below = np.concatenate([np.zeros((5, w.shape[0], 1)), np.cumsum(columns, axis=2)], axis=2)
    split = np.searchsorted(x, np.where(np.isfinite(grid), grid, x[0]), side="right")
    left = np.take_along_axis(below, np.broadcast_to(split, (5, *split.shape)), axis=2)
    right = below[:, :, -1:] - left
    w_l, x_l, xx_l, y_l, xy_l = left
    w_r, x_r, xx_r, y_r, xy_r = right
    s_l, s_r = x_l - cs * w_l, x_r - cs * w_r
    q_l = xx_l - 2.0 * cs * x_l + cs**2 * w_l
    q_r = xx_r - 2.0 * cs * x_r + cs**2 * w_r
    t_l, t_r = xy_l - cs * y_l, xy_r - cs * y_r
    with np.errstate(divide="ignore", invalid="ignore"):
        alpha = -(s_l * t_l / q_l + s_r * t_r / q_r) / (
            total[:, None] - s_l**2 / q_l - s_r**2 / q_r
        )
        beta_1 = (t_l - s_l * alpha) / q_l
        beta_2 = (t_r - s_r * alpha) / q_r
    yy = (w * yc**2).sum(axis=1)[:, None]
    rss = yy - beta_1 * t_l - beta_2 * t_r
    return np.where(np.isfinite(grid), rss, np.inf)


def _hinge_fits(
    histograms: Float[np.ndarray, "rows bins"],
    centres: Float[np.ndarray, " bins"],
    bin_width: float,
    min_count: int,
    fit_range: tuple[float, float],
) -> _Hinges:
    """Two-segment fits of ln P for each row of bin counts on the bins `centres` (see the module
    docstring): the bins with at least `min_count` events and centres in `fit_range`, weighted
    by their counts; rows with fewer than 6 such bins are not fitted (`ok` False)."""
    counts = np.asarray(histograms, float)
    rows = counts.shape[0]
    n_total = counts.sum(axis=1)
    use = (
        (counts >= min_count)
        & (centres >= fit_range[0])[None, :]
        & (centres <= fit_range[1])[None, :]
    )
    n_bins_used = use.sum(axis=1)
    ok = n_bins_used >= 2 * _MIN_BINS_PER_SIDE
    nan = np.full(rows, np.nan)
    empty = _Hinges(
        ok,
        n_bins_used,
        nan,
        nan,
        nan,
        nan,
        nan,
        np.full((rows, 2), np.nan),
        use,
        np.zeros_like(counts),
    )
    if not ok.any():
        return empty
    fitted = np.flatnonzero(ok)
    use_f = use[fitted]
    weight = np.where(use_f, counts[fitted], 0.0)
    with np.errstate(divide="ignore"):
        density = counts[fitted] / (np.maximum(n_total[fitted], 1)[:, None] * bin_width)
        y = np.where(use_f, np.log(density), 0.0)
    rank = np.cumsum(use_f, axis=1)
    first = centres[np.argmax(rank >= _MIN_BINS_PER_SIDE, axis=1)]
    last = centres[
        np.argmax(rank >= (n_bins_used[fitted] - _MIN_BINS_PER_SIDE + 1)[:, None], axis=1)
    ]
    step = bin_width / _GRID_PER_BIN
    grids = [np.append(np.arange(lo, hi, step), hi) for lo, hi in zip(first, last)]
    grid = np.full((fitted.size, max(g.size for g in grids)), np.nan)
    for row, points in enumerate(grids):
        grid[row, : points.size] = points
    best = np.empty(fitted.size)
    chunk = max(1, _GRID_VALUES_PER_CHUNK // grid.shape[1])  # bounds the memory of the scan
    for start in range(0, fitted.size, chunk):
        part = slice(start, start + chunk)
        rss = _grid_rss(centres, y[part], weight[part], grid[part])
        best[part] = grid[part][np.arange(rss.shape[0]), np.argmin(rss, axis=1)]
    x, fun = _bounded_minimum(
        lambda c: _residual_sum_of_squares(centres, y, weight, c),
        np.maximum(first, best - step),
        np.minimum(last, best + step),
        xatol=_POLISH_TOLERANCE * bin_width,
    )
    mu_0 = np.where(fun < _residual_sum_of_squares(centres, y, weight, best), x, best)
    alpha, beta_small, beta_large = _coefficients(centres, y, weight, mu_0)

    def spread(values):
        out = np.full(rows, np.nan)
        out[fitted] = values
        return out

    search_range = np.full((rows, 2), np.nan)
    search_range[fitted] = np.stack([first, last], axis=1)
    all_weight = np.zeros_like(counts)
    all_weight[fitted] = weight
    return _Hinges(
        ok=ok,
        n_bins_used=n_bins_used,
        mu_0=spread(mu_0),
        b=spread(-beta_small),
        b_prime=spread(-beta_large),
        intercept=spread(alpha - beta_small * mu_0),
        rss=spread(_residual_sum_of_squares(centres, y, weight, mu_0)),
        search_range=search_range,
        use=use,
        weight=all_weight,
    )
