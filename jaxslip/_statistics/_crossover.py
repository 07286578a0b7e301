"""The crossover mu_0 and the large-event slope b': a continuous two-segment fit of ln P(mu)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.optimize

from ._bootstrap import _bootstrap
from ._checks import _check_bin_width, _check_count, _check_groups, _check_interval, _check_mu
from ._checks import _FitError
from ._distribution import magnitude_distribution


@dataclasses.dataclass(frozen=True)
class CrossoverFit:
    """Continuous two-segment fit of ln P: `a - b mu` below `mu_0`, `a' - b' mu` above it.

    Natural-log magnitudes throughout (seismic log10 slopes are 1.5 x these). `b' > 0` means P falls
    above `mu_0`, `b' < 0` that it rises.

    **Fields:**

    - `mu_0`, `b`, `b_prime`, `intercept` (the small-event a); nan if the fit failed.
    - `stderr_mu_0`, `stderr_b`, `stderr_b_prime`: bootstrap standard errors (over groups, or over
      single events when no groups were given, which underestimates them).
    - `rss`: count-weighted residual sum of squares of ln P (about chi-square with
      (bins used - 4) degrees of freedom when the two-segment model holds).
    - `n_bins_small`, `n_bins_large`: bins at or below / at or above `mu_0`.
    - `n_used`: events in the bins used.
    - `bin_width`, `min_count`, `fit_range`: the settings used.
    - `n_groups`, `n_bootstrap_ok`, `n_bootstrap_failed`, `notes`: as in `BFit`.
    """

    mu_0: float
    b: float
    b_prime: float
    intercept: float
    stderr_mu_0: float
    stderr_b: float
    stderr_b_prime: float
    rss: float
    n_bins_small: int
    n_bins_large: int
    n_used: int
    bin_width: float
    min_count: int
    fit_range: tuple[float, float]
    n_groups: int | None
    n_bootstrap_ok: int
    n_bootstrap_failed: int
    notes: str


@dataclasses.dataclass(frozen=True)
class _Hinge:
    mu_0: float
    b: float
    b_prime: float
    intercept: float
    rss: float
    n_bins_small: int
    n_bins_large: int
    n_used: int


def _hinge_design(x: np.ndarray, breakpoints: np.ndarray) -> np.ndarray:
    # y = alpha + beta_1 min(x - c, 0) + beta_2 max(x - c, 0) is continuous at c by construction.
    offset = x[None, :] - breakpoints[:, None]
    ones = np.ones_like(offset)
    return np.stack([ones, np.minimum(offset, 0.0), np.maximum(offset, 0.0)], axis=-1)


def _hinge_solve(x: np.ndarray, y: np.ndarray, weight: np.ndarray, breakpoints: np.ndarray):
    """Weighted least-squares coefficients and residual sum of squares, one per breakpoint."""
    design = _hinge_design(x, breakpoints)
    normal = np.einsum("gni,n,gnj->gij", design, weight, design)
    moment = np.einsum("gni,n,n->gi", design, weight, y)
    coefficients = np.linalg.solve(normal, moment[..., None])[..., 0]
    residual = y[None, :] - np.einsum("gni,gi->gn", design, coefficients)
    return coefficients, np.sum(weight * residual**2, axis=1)


# Breakpoint grid spacing as a fraction of the bin width; a bounded 1-D search then polishes it.
_GRID_PER_BIN = 20


_MIN_BINS_PER_SIDE = 3


def _hinge_fit(
    mu: np.ndarray, bin_width: float, min_count: int, fit_range: tuple[float, float]
) -> _Hinge:
    dist = magnitude_distribution(mu, bin_width=bin_width)
    use = (
        (dist.counts >= min_count) & (dist.centers >= fit_range[0]) & (dist.centers <= fit_range[1])
    )
    x, y = dist.centers[use], dist.log_density[use]
    # Var(ln count) ~ 1 / count for Poisson counts: weight bins by their count, so the sparse
    # large-event bins do not pull the breakpoint around.
    weight = dist.counts[use].astype(float)
    if x.size < 2 * _MIN_BINS_PER_SIDE:
        raise _FitError(
            f"{x.size} bin(s) with >= {min_count} events in the fit range; the crossover fit needs "
            f">= {2 * _MIN_BINS_PER_SIDE} (more events, wider bins or a smaller min_count)"
        )
    # At least 3 bins on each side: the breakpoint stays between the 3rd and the 3rd-last centre.
    first, last = x[_MIN_BINS_PER_SIDE - 1], x[-_MIN_BINS_PER_SIDE]
    step = bin_width / _GRID_PER_BIN
    grid = np.append(np.arange(first, last, step), last)
    _, rss = _hinge_solve(x, y, weight, grid)
    best = int(np.argmin(rss))
    polish = scipy.optimize.minimize_scalar(
        lambda c: float(_hinge_solve(x, y, weight, np.array([c]))[1][0]),
        bounds=(max(first, grid[best] - step), min(last, grid[best] + step)),
        method="bounded",
        options={"xatol": 1e-6 * bin_width},
    )
    mu_0 = float(polish.x) if polish.fun < rss[best] else float(grid[best])
    coefficients, final_rss = _hinge_solve(x, y, weight, np.array([mu_0]))
    alpha, beta_small, beta_large = coefficients[0]
    return _Hinge(
        mu_0=mu_0,
        b=float(-beta_small),
        b_prime=float(-beta_large),
        intercept=float(alpha - beta_small * mu_0),
        rss=float(final_rss[0]),
        n_bins_small=int(np.sum(x <= mu_0)),
        n_bins_large=int(np.sum(x >= mu_0)),
        n_used=int(dist.counts[use].sum()),
    )


def fit_crossover(
    mu,
    *,
    bin_width: float = 0.25,
    groups=None,
    n_bootstrap: int = 200,
    seed: int = 0,
    min_count: int = 5,
    fit_range: tuple[float, float] | None = None,
) -> CrossoverFit:
    """Crossover magnitude mu_0 and slopes b, b' from a continuous two-segment fit of ln P(mu).

    Least squares of `ln P = a - b mu` for `mu <= mu_0` and `a - b mu_0 - b' (mu - mu_0)` above,
    over the bins with at least `min_count` events (below ~5 events ln P is noisy and, since empty
    bins cannot enter, biased upwards). Bins are weighted by their count, the inverse of the Poisson
    variance of ln(count): unweighted, the few sparse large-event bins move the breakpoint by more
    than a unit of mu in some resamples. The breakpoint is scanned on a grid of `bin_width / 20`
    between the 3rd and the 3rd-last bin centre, so each side has >= 3 bins, then polished by a
    bounded 1-D search. Natural-log slopes; `b' > 0` means falling, `b' < 0` rising.

    The paper calls its b' "very rough", fits it "from mu_0 to the peak in the positive mu side" and
    describes P as *increasing* in the large-event region; if that segment rises, this sign
    convention gives a negative b' (the paper's "about 1.5" would read b' ~ -1.5). Use `fit_range`
    to stop the fit at that peak when the distribution rises and falls again.

    **Arguments:**

    - `mu`: 1-D array of all event magnitudes.
    - `bin_width`: histogram bin width.
    - `groups`: optional group label per event for the bootstrap.
    - `n_bootstrap`: number of bootstrap resamples (0 switches the bootstrap off).
    - `seed`: seed of the bootstrap's `numpy.random.Generator`.
    - `min_count`: minimum count of a bin to enter the fit.
    - `fit_range`: `(lo, hi)` range of bin centres to use (may be infinite); `None` uses all bins.
      Start it at the most populated bin when the detection threshold thins the smallest events
      (`summarize` does).

    **Returns:**

    A `CrossoverFit`; nan fields and `notes` if fewer than 6 bins qualify.

    **Example:**

    ```python
    import numpy as np
    import jaxslip._statistics as st

    rng = np.random.default_rng(0)  # b = 1 up to mu_0 = -1, then b' = 1.5, continuous at mu_0
    small = rng.exponential(1.0, 20000) - 4.0
    mu = np.concatenate([small[small < -1.0], rng.exponential(1 / 1.5, 660) - 1.0])
    fit = st.fit_crossover(mu, n_bootstrap=20)
    print(f"mu_0 = {fit.mu_0:.2f}, b = {fit.b:.2f}, b' = {fit.b_prime:.2f}")
    ```
    """
    mu = _check_mu(mu)
    bin_width = _check_bin_width(bin_width)
    groups = _check_groups(groups, mu.size)
    n_bootstrap = _check_count(n_bootstrap, "n_bootstrap", 0)
    min_count = _check_count(min_count, "min_count", 1)
    fit_range = (
        (-math.inf, math.inf)
        if fit_range is None
        else _check_interval(fit_range, "fit_range", finite=False)
    )
    try:
        fit = _hinge_fit(mu, bin_width, min_count, fit_range)
    except _FitError as error:
        return CrossoverFit(
            mu_0=np.nan, b=np.nan, b_prime=np.nan, intercept=np.nan, stderr_mu_0=np.nan,
            stderr_b=np.nan, stderr_b_prime=np.nan, rss=np.nan, n_bins_small=0, n_bins_large=0,
            n_used=0, bin_width=bin_width, min_count=min_count, fit_range=fit_range,
            n_groups=None if groups is None else int(np.unique(groups).size),
            n_bootstrap_ok=0, n_bootstrap_failed=0, notes=f"fit failed: {error}",
        )  # fmt: skip

    def statistics(sample: np.ndarray) -> np.ndarray:
        try:
            refit = _hinge_fit(sample, bin_width, min_count, fit_range)
        except _FitError:
            return np.full(3, np.nan)
        return np.array([refit.mu_0, refit.b, refit.b_prime])

    boot = _bootstrap(statistics, mu, groups, n_bootstrap, seed, 3)
    return CrossoverFit(
        mu_0=fit.mu_0,
        b=fit.b,
        b_prime=fit.b_prime,
        intercept=fit.intercept,
        stderr_mu_0=float(boot.stderr[0]),
        stderr_b=float(boot.stderr[1]),
        stderr_b_prime=float(boot.stderr[2]),
        rss=fit.rss,
        n_bins_small=fit.n_bins_small,
        n_bins_large=fit.n_bins_large,
        n_used=fit.n_used,
        bin_width=bin_width,
        min_count=min_count,
        fit_range=fit_range,
        n_groups=boot.n_groups,
        n_bootstrap_ok=boot.n_ok,
        n_bootstrap_failed=boot.n_failed,
        notes=boot.notes,
    )
