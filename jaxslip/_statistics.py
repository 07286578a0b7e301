"""Statistics of event magnitudes: P(mu), the b value, the crossover mu_0 and the slope b'.

Host-side NumPy/SciPy: the simulator hands over one magnitude `mu = ln M` per event (paper Eq. 10)
and everything here works on those floats.

Conventions used throughout (see `../shared/DESIGN.md`, "Events"):

- **Natural-log b.** Every b here is the slope of `ln P = a - b mu` for the *natural-log* magnitude
  `mu = ln M`. Seismology's b for `log10` of the moment (moment magnitude `M_w = (2/3) log10 M + c`)
  is `1.5 x` this b.
- **b' sign.** The large-event slope uses the same form, `ln P = a' - b' mu`: `b' > 0` means P falls
  with mu, `b' < 0` means it rises.
- **Normalization.** `P_j = count_j / (n_total * bin_width)` with `n_total` = *all* events handed
  in, also those outside the bins shown (paper Sec. III).
- **Errors.** Events are correlated in time (they cluster within loading cycles), so honest standard
  errors come from a bootstrap over independent *groups*: realizations, or time blocks of one run
  (`bootstrap_groups_from_time`). Without groups the bootstrap resamples single events and says so:
  that underestimates the error.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Literal

import numpy as np
import scipy.optimize
import scipy.stats
from jaxtyping import Float, Int

# ------------------------------------------------------------------------------------------------
# Input checks: malformed input raises here, at the public boundary, never deep inside a fit.


def _check_mu(mu) -> Float[np.ndarray, " events"]:
    values = np.asarray(mu, dtype=float)
    if values.ndim != 1:
        raise ValueError(f"mu must be a 1-D array of magnitudes, got shape {values.shape}")
    bad = ~np.isfinite(values)
    if bad.any():
        raise ValueError(
            f"mu has {int(bad.sum())} non-finite value(s); magnitudes are ln(moment) of detected "
            "events and must be finite: drop or fix those events first"
        )
    return values


def _check_interval(interval, name: str, *, finite: bool = True) -> tuple[float, float]:
    try:
        lo, hi = (float(value) for value in interval)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (lo, hi) of numbers, got {interval!r}") from None
    if (
        math.isnan(lo)
        or math.isnan(hi)
        or (finite and not (math.isfinite(lo) and math.isfinite(hi)))
    ):
        raise ValueError(f"{name}=({lo}, {hi}) must hold finite numbers")
    if not lo < hi:
        raise ValueError(f"{name}=({lo}, {hi}) needs lo < hi")
    return lo, hi


def _check_bin_width(bin_width) -> float:
    width = float(bin_width)
    if not (math.isfinite(width) and width > 0):
        raise ValueError(f"bin_width={bin_width!r} must be a finite number > 0 (e.g. 0.25)")
    return width


def _check_groups(groups, n_events: int) -> np.ndarray | None:
    if groups is None:
        return None
    labels = np.asarray(groups)
    if labels.ndim != 1 or labels.shape[0] != n_events:
        raise ValueError(
            f"groups must give one label per event: expected shape ({n_events},), "
            f"got {labels.shape}"
        )
    if labels.dtype.kind == "f" and not np.isfinite(labels).all():
        raise ValueError("groups holds non-finite labels; use integer ids (realization or block)")
    return labels


def _check_count(value, name: str, minimum: int) -> int:
    if isinstance(value, bool) or int(value) != value or value < minimum:
        raise ValueError(f"{name}={value!r} must be an integer >= {minimum}")
    return int(value)


class _FitError(Exception):
    """A fit the data cannot support; caught at the public boundary and turned into nan + notes."""


# ------------------------------------------------------------------------------------------------
# P(mu)


@dataclasses.dataclass(frozen=True, eq=False)
class MagnitudeDistribution:
    """The event magnitude distribution P(mu) of paper Sec. III.

    `P_j = counts_j / (n_total * bin_width)`: events per unit mu, divided by the number of *all*
    events, so `sum(density * bin_width)` is the fraction of events that fall inside the bins (1
    when the bins cover every event). Bins are half-open, `[edges[j], edges[j + 1])`, with edges on
    integer multiples of `bin_width`, so histograms of different runs share bins.

    **Fields:**

    - `centers`, `edges`, `counts`: the bins (`len(edges) == len(centers) + 1`).
    - `density`: P(mu) per bin.
    - `log_density`: ln P, **-inf** where a bin is empty.
    - `n_total`: number of events used for the normalization (all events handed in).
    - `bin_width`: the bin width in mu.
    """

    centers: Float[np.ndarray, " bins"]
    edges: Float[np.ndarray, " bins+1"]
    counts: Int[np.ndarray, " bins"]
    density: Float[np.ndarray, " bins"]
    log_density: Float[np.ndarray, " bins"]
    n_total: int
    bin_width: float

    @property
    def n_in_range(self) -> int:
        """Number of events inside the bins."""
        return int(self.counts.sum())


# Float noise in mu / bin_width (e.g. -1.1 / 0.1 = -11.000000000000002) must not move a value
# that sits on an edge into the bin below it.
_EDGE_SNAP = 1e-9


def _bin_index(x, bin_width: float) -> np.ndarray:
    quotient = np.asarray(x, dtype=float) / bin_width
    nearest = np.round(quotient)
    on_edge = np.abs(quotient - nearest) <= _EDGE_SNAP * np.maximum(1.0, np.abs(quotient))
    return np.floor(np.where(on_edge, nearest, quotient)).astype(np.int64)


_MAX_BINS = 10_000_000


def magnitude_distribution(
    mu, *, bin_width: float = 0.25, mu_range: tuple[float, float] | None = None
) -> MagnitudeDistribution:
    """Histogram of magnitudes normalized as in the paper: `P_j = count_j / (n_total * bin_width)`.

    **Arguments:**

    - `mu`: 1-D array of event magnitudes `ln M`, finite.
    - `bin_width`: bin width in mu; edges sit on integer multiples of it.
    - `mu_range`: `(lo, hi)` to restrict the bins to those overlapping `[lo, hi)` (widened outwards
      to the nearest multiples of `bin_width`). It does **not** change the normalization: `n_total`
      still counts every event. `None` covers all events.

    **Returns:**

    A `MagnitudeDistribution`; `log_density` is -inf in empty bins.

    **Example:**

    ```python
    import numpy as np
    import jaxslip._statistics as st

    mu = np.random.default_rng(0).exponential(1.0, 1000) - 3.0
    dist = st.magnitude_distribution(mu, bin_width=0.25, mu_range=(-3.0, -1.0))
    print(dist.centers[:2], np.sum(dist.density * dist.bin_width))  # [-2.875 -2.625], ~0.86
    ```
    """
    mu = _check_mu(mu)
    bin_width = _check_bin_width(bin_width)
    index = _bin_index(mu, bin_width)
    if mu_range is not None:
        lo, hi = _check_interval(mu_range, "mu_range")
        first, stop = int(_bin_index(lo, bin_width)), int(-_bin_index(-hi, bin_width))
    elif mu.size:
        first, stop = int(index.min()), int(index.max()) + 1
    else:
        first = stop = 0
    if stop - first > _MAX_BINS:
        raise ValueError(
            f"{stop - first} bins of width {bin_width}: "
            "choose a larger bin_width or a narrower mu_range"
        )
    inside = (index >= first) & (index < stop)
    counts = np.bincount(index[inside] - first, minlength=stop - first).astype(np.int64)
    edges = np.arange(first, stop + 1, dtype=np.int64) * bin_width
    n_total = int(mu.size)
    density = counts / (max(n_total, 1) * bin_width)
    with np.errstate(divide="ignore"):
        log_density = np.log(density)
    arrays = [edges[:-1] + 0.5 * bin_width, edges, counts, density, log_density]
    for array in arrays:
        array.setflags(write=False)
    return MagnitudeDistribution(*arrays, n_total=n_total, bin_width=bin_width)


# ------------------------------------------------------------------------------------------------
# Bootstrap over groups


@dataclasses.dataclass(frozen=True)
class _Bootstrap:
    stderr: Float[np.ndarray, " statistics"]
    n_ok: int
    n_failed: int
    n_groups: int | None
    notes: str


def _bootstrap(
    statistic: Callable[[np.ndarray], np.ndarray],
    mu: np.ndarray,
    groups: np.ndarray | None,
    n_bootstrap: int,
    seed: int,
    n_statistics: int,
) -> _Bootstrap:
    """Standard deviation of `statistic` over resamples of whole groups, drawn with replacement.

    `statistic` returns an array with nan where a resample cannot be fitted; such resamples are
    dropped and counted.
    """
    nothing = np.full(n_statistics, np.nan)
    if groups is None:
        n_units, n_groups = mu.size, None
        kind = (
            "bootstrap over individual events (no groups given): events are correlated in time, "
            "so this underestimates the error; pass groups (realizations or "
            "bootstrap_groups_from_time)"
        )
    else:
        _, codes = np.unique(groups, return_inverse=True)
        sizes = np.bincount(codes)
        n_units = n_groups = int(sizes.size)
        order = np.argsort(codes, kind="stable")
        starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        kind = f"bootstrap over {n_groups} groups"
        if n_groups < 2:
            return _Bootstrap(nothing, 0, 0, n_groups, "one group only: no bootstrap possible")
    if n_bootstrap == 0:
        return _Bootstrap(nothing, 0, 0, n_groups, "bootstrap switched off (n_bootstrap=0)")
    rng = np.random.default_rng(seed)
    replicates = []
    for _ in range(n_bootstrap):
        pick = rng.integers(0, n_units, size=n_units)
        if groups is None:
            sample = mu[pick]
        else:
            # Concatenate the members of each drawn group without a Python loop over groups.
            lengths = sizes[pick]
            within = np.arange(lengths.sum()) - np.repeat(np.cumsum(lengths) - lengths, lengths)
            sample = mu[order[np.repeat(starts[pick], lengths) + within]]
        replicates.append(statistic(sample))
    replicates = np.asarray(replicates, dtype=float).reshape(n_bootstrap, n_statistics)
    ok = np.isfinite(replicates).all(axis=1)
    n_ok = int(ok.sum())
    stderr = replicates[ok].std(axis=0, ddof=1) if n_ok >= 2 else nothing
    notes = f"{kind}; {n_bootstrap - n_ok} of {n_bootstrap} resamples failed and were dropped"
    return _Bootstrap(stderr, n_ok, n_bootstrap - n_ok, n_groups, notes)


def bootstrap_groups_from_time(step_start, block_steps) -> Int[np.ndarray, " events"]:
    """Bootstrap group of each event from its start step: the index of its time block.

    `group = floor(step_start / block_steps)`. An event belongs to the block in which it starts.
    Blocks must be long against the correlation time of the events for the bootstrap to be honest:
    events cluster within a loading cycle (`1 / (v dt)` steps, 5000 by default), so use blocks of
    several cycles.

    **Arguments:**

    - `step_start`: 1-D array, the step at which each event starts.
    - `block_steps`: block length in steps, > 0.

    **Returns:**

    Integer array of block indices, one per event.

    **Example:**

    ```python
    import jaxslip._statistics as st

    print(st.bootstrap_groups_from_time([0, 4999, 5000, 12000], 5000))  # [0 0 1 2]
    ```
    """
    steps = np.asarray(step_start, dtype=float)
    if steps.ndim != 1 or not np.isfinite(steps).all():
        raise ValueError("step_start must be a 1-D array of finite step numbers")
    block = float(block_steps)
    if not (math.isfinite(block) and block > 0):
        raise ValueError(
            f"block_steps={block_steps!r} must be > 0 (e.g. 10 loading cycles of steps)"
        )
    return np.floor(steps / block).astype(np.int64)


# ------------------------------------------------------------------------------------------------
# b fits


@dataclasses.dataclass(frozen=True)
class BFit:
    """A fit of `ln P = a - b mu` for the natural-log magnitude mu (seismic log10 b = 1.5 x this b).

    **Fields:**

    - `b`: the slope (natural-log magnitude); nan if the fit failed (see `notes`).
    - `stderr`: the error to quote: the bootstrap one when `groups` had >= 2 groups, else
      `stderr_analytic`.
    - `stderr_analytic`: regression standard error (least squares) or inverse observed Fisher
      information (maximum likelihood). Both treat events as independent.
    - `stderr_bootstrap`: standard deviation over bootstrap resamples (of groups, or of single
      events when no groups were given; nan when the bootstrap was off or impossible).
    - `intercept`: a in `ln P = a - b mu`, with P normalized by all events handed in.
    - `window`: `(lo, hi)` in mu.
    - `n_used`: events inside the window (least squares: inside the bins used).
    - `n_bins`: histogram bins used (least squares), `None` for maximum likelihood.
    - `method`: `"least_squares"` or `"maximum_likelihood"`.
    - `n_groups`: bootstrap groups (`None`: no groups given).
    - `n_bootstrap_ok`, `n_bootstrap_failed`: resamples used and dropped.
    - `notes`: how the errors were obtained, and why a fit failed.
    """

    b: float
    stderr: float
    stderr_analytic: float
    stderr_bootstrap: float
    intercept: float
    window: tuple[float, float]
    n_used: int
    n_bins: int | None
    method: Literal["least_squares", "maximum_likelihood"]
    n_groups: int | None
    n_bootstrap_ok: int
    n_bootstrap_failed: int
    notes: str

    def confidence_interval(self, level: float = 0.95) -> tuple[float, float]:
        """Normal-approximation interval `b -/+ z stderr` at confidence `level` in (0, 1)."""
        if not 0 < level < 1:
            raise ValueError(f"level={level!r} must lie in (0, 1), e.g. 0.95")
        half = scipy.stats.norm.ppf(0.5 + 0.5 * level) * self.stderr
        return self.b - half, self.b + half


@dataclasses.dataclass(frozen=True)
class _Line:
    b: float
    intercept: float
    stderr: float
    n_used: int
    n_bins: int | None


def _ordinary_least_squares(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    """Slope, intercept and the slope's regression standard error of y on x."""
    x_mean, y_mean = x.mean(), y.mean()
    sxx = np.sum((x - x_mean) ** 2)
    slope = np.sum((x - x_mean) * (y - y_mean)) / sxx
    intercept = y_mean - slope * x_mean
    residual_variance = np.sum((y - intercept - slope * x) ** 2) / (x.size - 2)
    return float(slope), float(intercept), float(np.sqrt(residual_variance / sxx))


def _least_squares_line(mu: np.ndarray, window: tuple[float, float], bin_width: float) -> _Line:
    dist = magnitude_distribution(mu, bin_width=bin_width)
    lo, hi = window
    slack = _EDGE_SNAP * bin_width
    use = (dist.centers >= lo - slack) & (dist.centers <= hi + slack) & (dist.counts > 0)
    n_bins = int(use.sum())
    if n_bins < 3:
        raise _FitError(
            f"{n_bins} populated bin(s) of width {bin_width} have centres in [{lo:.3g}, {hi:.3g}]; "
            "least squares needs >= 3 (widen the window or narrow the bins)"
        )
    slope, intercept, stderr = _ordinary_least_squares(dist.centers[use], dist.log_density[use])
    return _Line(-slope, intercept, stderr, int(dist.counts[use].sum()), n_bins)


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


def _maximum_likelihood_line(mu: np.ndarray, window: tuple[float, float]) -> _Line:
    lo, hi = window
    length = hi - lo
    inside = mu[(mu >= lo) & (mu <= hi)]
    n_used = int(inside.size)
    if n_used < 2:
        raise _FitError(f"{n_used} event(s) in [{lo:.3g}, {hi:.3g}]; maximum likelihood needs >= 2")
    scaled_mean = float(np.mean(inside - lo)) / length
    if not 0 < scaled_mean < 1:
        raise _FitError(
            "all events in the window sit at one edge: the likelihood has no finite maximum"
        )
    # The score equation is h(t) = mean(x) / L = r with h strictly decreasing; since
    # 1 - 1/|t| < h(t) < 1/t on either side of 0, [-1 / (1 - r), 1 / r] always brackets the root.
    t = scipy.optimize.brentq(
        lambda s: _scaled_mean(s) - scaled_mean,
        -1.0 / (1.0 - scaled_mean),
        1.0 / scaled_mean,
        xtol=1e-14,
        rtol=4 * np.finfo(float).eps,
    )
    b = t / length
    stderr = 1.0 / (length * math.sqrt(n_used * _scaled_variance(t)))
    # P(mu) ~ (n_used / n_total) b e^{-b mu} / (e^{-b lo} - e^{-b hi}) inside the window.
    intercept = math.log(n_used / mu.size) + b * lo + _log_scaled_normalizer(t) - math.log(length)
    return _Line(b, intercept, stderr, n_used, None)


def _failed_b_fit(
    method: Literal["least_squares", "maximum_likelihood"],
    window: tuple[float, float],
    n_groups: int | None,
    reason: str,
) -> BFit:
    return BFit(
        b=np.nan, stderr=np.nan, stderr_analytic=np.nan, stderr_bootstrap=np.nan, intercept=np.nan,
        window=window, n_used=0, n_bins=None, method=method, n_groups=n_groups,
        n_bootstrap_ok=0, n_bootstrap_failed=0, notes=f"fit failed: {reason}",
    )  # fmt: skip


def _fit_b(
    line: Callable[[np.ndarray], _Line],
    mu: np.ndarray,
    window: tuple[float, float],
    groups: np.ndarray | None,
    n_bootstrap: int,
    seed: int,
    method: Literal["least_squares", "maximum_likelihood"],
) -> BFit:
    try:
        fit = line(mu)
    except _FitError as error:
        n_groups = None if groups is None else int(np.unique(groups).size)
        return _failed_b_fit(method, window, n_groups, str(error))

    def slope(sample: np.ndarray) -> np.ndarray:
        try:
            return np.array([line(sample).b])
        except _FitError:
            return np.array([np.nan])

    boot = _bootstrap(slope, mu, groups, n_bootstrap, seed, 1)
    stderr_bootstrap = float(boot.stderr[0])
    use_bootstrap = groups is not None and math.isfinite(stderr_bootstrap)
    notes = boot.notes + (
        "; stderr is the bootstrap one" if use_bootstrap else "; stderr is the analytic one"
    )
    return BFit(
        b=fit.b,
        stderr=stderr_bootstrap if use_bootstrap else fit.stderr,
        stderr_analytic=fit.stderr,
        stderr_bootstrap=stderr_bootstrap,
        intercept=fit.intercept,
        window=window,
        n_used=fit.n_used,
        n_bins=fit.n_bins,
        method=method,
        n_groups=boot.n_groups,
        n_bootstrap_ok=boot.n_ok,
        n_bootstrap_failed=boot.n_failed,
        notes=notes,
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
    Seismic log10 b = 1.5 x this b.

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
    return _fit_b(
        lambda sample: _least_squares_line(sample, window, bin_width),
        mu, window, groups, n_bootstrap, seed, "least_squares",
    )  # fmt: skip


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
    return _fit_b(
        lambda sample: _maximum_likelihood_line(sample, window),
        mu, window, groups, n_bootstrap, seed, "maximum_likelihood",
    )  # fmt: skip


# ------------------------------------------------------------------------------------------------
# Crossover mu_0 and large-event slope b'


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


# ------------------------------------------------------------------------------------------------
# Summary


@dataclasses.dataclass(frozen=True)
class EventSummary:
    """The magnitude statistics of one run or ensemble; `str(summary)` is the CLI's text.

    **Fields:**

    - `n_events`, `mu_max`, `fraction_positive` (events with mu > 0).
    - `window`: the b window `(lo, hi)` used (nan, nan if none could be chosen).
    - `window_is_automatic`: whether `window` was chosen as lo = centre of the most populated bin,
      hi = -1 (the paper's mu_0; see `summarize`).
    - `least_squares`, `maximum_likelihood`: `BFit`s of the natural-log b.
    - `crossover`: the `CrossoverFit` (mu_0, b').
    - `bin_width`, `n_groups` (`None`: no groups given).
    - `notes`: why fields are nan, if any are.
    """

    n_events: int
    mu_max: float
    fraction_positive: float
    window: tuple[float, float]
    window_is_automatic: bool
    least_squares: BFit
    maximum_likelihood: BFit
    crossover: CrossoverFit
    bin_width: float
    n_groups: int | None
    notes: str

    def format(self) -> str:
        """A short multi-line, human-readable text."""
        ls, ml, cross = self.least_squares, self.maximum_likelihood, self.crossover
        if self.n_groups is not None and self.n_groups >= 2:
            errors = f"errors: bootstrap over {self.n_groups} groups"
        else:
            errors = (
                "errors: no independent groups, so analytic for b and bootstrap over single events "
                "for mu_0, b' (too small for correlated events)"
            )
        how = "automatic: most populated bin to -1" if self.window_is_automatic else "given"
        lines = [
            (
                f"{self.n_events} events; mu_max = {self.mu_max:.3g}; "
                f"fraction with mu > 0 = {self.fraction_positive:.3g}"
            ),
            (
                "b (natural-log magnitude; seismic log10 b = 1.5 x this) for mu in "
                f"[{self.window[0]:.3g}, {self.window[1]:.3g}] ({how}):"
            ),
            f"  maximum likelihood  b = {ml.b:.3f} +/- {ml.stderr:.3f}  ({ml.n_used} events)",
            (
                f"  least squares       b = {ls.b:.3f} +/- {ls.stderr:.3f}  "
                f"({ls.n_bins or 0} bins of {self.bin_width:g})"
            ),
            (
                f"crossover mu_0 = {cross.mu_0:.3f} +/- {cross.stderr_mu_0:.3f}; large-event slope "
                f"b' = {cross.b_prime:.3f} +/- {cross.stderr_b_prime:.3f} (ln P = a' - b' mu)"
            ),
            errors,
        ]
        if self.notes:
            lines.append(f"notes: {self.notes}")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.format()


AUTOMATIC_WINDOW_END = -1.0


def summarize(
    mu,
    *,
    groups=None,
    window: tuple[float, float] | None = None,
    bin_width: float = 0.25,
    n_bootstrap: int = 200,
    seed: int = 0,
) -> EventSummary:
    """All magnitude statistics of a run: b by both estimators, mu_0 and b', with errors.

    The crossover fit runs from the most populated bin (below it the detection threshold thins the
    smallest events, so P(mu) is incomplete there) to the large-event peak (the most populated bin
    with mu > 0, when there is one): the paper fits b' "from mu_0 to the peak in the positive mu
    side". With `window=None` the b window is the paper's small-event range, from the most
    populated bin to `AUTOMATIC_WINDOW_END` = -1 (the paper's mu_0); it is fixed rather than taken
    from the fitted mu_0 because the two-segment fit is unstable where P(mu) is not two exponentials
    (measured at the standard set: the fitted mu_0 jumped between -3.9 and 1.9 across runs). The
    window is held fixed in the bootstrap, so its own uncertainty is not in the b errors. Data that
    cannot support a fit give nan fields and a `notes` string; only malformed input raises.

    **Arguments:**

    - `mu`: 1-D array of all event magnitudes.
    - `groups`: optional group label per event (realization or time block) for the bootstrap.
    - `window`: `(lo, hi)` for b, or `None` for the automatic window.
    - `bin_width`: histogram bin width.
    - `n_bootstrap`: number of bootstrap resamples per statistic (0 switches it off).
    - `seed`: seed of the bootstrap's `numpy.random.Generator`.

    **Returns:**

    An `EventSummary`; `print(summary)` gives a short text.

    **Example:**

    ```python
    import numpy as np
    import jaxslip._statistics as st

    rng = np.random.default_rng(0)  # b = 1 up to mu_0 = -1, then b' = 1.5, continuous at mu_0
    small = rng.exponential(1.0, 20000) - 4.0
    mu = np.concatenate([small[small < -1.0], rng.exponential(1 / 1.5, 660) - 1.0])
    print(st.summarize(mu, groups=rng.integers(0, 20, mu.size), n_bootstrap=20))
    ```
    """
    mu = _check_mu(mu)
    groups = _check_groups(groups, mu.size)
    bin_width = _check_bin_width(bin_width)
    n_bootstrap = _check_count(n_bootstrap, "n_bootstrap", 0)
    if window is not None:
        window = _check_interval(window, "window")
    n_groups = None if groups is None else int(np.unique(groups).size)
    common = {"groups": groups, "n_bootstrap": n_bootstrap, "seed": seed}
    notes = []

    if mu.size:
        dist = magnitude_distribution(mu, bin_width=bin_width)
        mode_center = float(dist.centers[np.argmax(dist.counts)])
        mu_max, fraction_positive = float(mu.max()), float(np.mean(mu > 0))
    else:
        mode_center, mu_max, fraction_positive = math.nan, math.nan, math.nan
        notes.append("no events")
    upper = math.inf
    if mu.size:
        positive = dist.centers > 0
        if positive.any() and dist.counts[positive].max() > 0:
            peak = float(dist.centers[positive][np.argmax(dist.counts[positive])])
            # A peak at (or below) the mode leaves nothing to fit between them: fit to the end.
            upper = peak if peak > mode_center else math.inf
    crossover = fit_crossover(
        mu, bin_width=bin_width, fit_range=(mode_center, upper) if mu.size else None, **common
    )
    if not math.isfinite(crossover.mu_0):
        notes.append(f"crossover: {crossover.notes}")

    if window is None and math.isfinite(mode_center) and mode_center < AUTOMATIC_WINDOW_END - 1:
        b_window = (mode_center, AUTOMATIC_WINDOW_END)
    elif window is None:
        b_window = None
        notes.append(
            f"the automatic b window runs from the most populated bin ({mode_center:.3g}) to "
            f"{AUTOMATIC_WINDOW_END}, which leaves less than one unit of mu; pass window=(lo, hi)"
        )
    else:
        b_window = window
    if b_window is None:
        no_window = ((math.nan, math.nan), n_groups, "no b window")
        least_squares = _failed_b_fit("least_squares", *no_window)
        maximum_likelihood = _failed_b_fit("maximum_likelihood", *no_window)
    else:
        least_squares = fit_b_least_squares(mu, b_window, bin_width=bin_width, **common)
        maximum_likelihood = fit_b_maximum_likelihood(mu, b_window, **common)
    results = {
        "b (least squares)": least_squares,
        "b (maximum likelihood)": maximum_likelihood,
        "crossover": crossover,
    }
    if b_window is not None:
        notes += [
            f"{label}: {fit.notes}"
            for label, fit in (("b (least squares)", least_squares),
                               ("b (maximum likelihood)", maximum_likelihood))
            if math.isnan(fit.b)
        ]  # fmt: skip
    dropped = [
        f"{label} {result.n_bootstrap_failed}/{n_bootstrap}"
        for label, result in results.items()
        if result.n_bootstrap_failed
    ]
    if dropped:
        notes.append("failed bootstrap resamples dropped: " + ", ".join(dropped))
    return EventSummary(
        n_events=int(mu.size),
        mu_max=mu_max,
        fraction_positive=fraction_positive,
        window=b_window if b_window is not None else (math.nan, math.nan),
        window_is_automatic=window is None,
        least_squares=least_squares,
        maximum_likelihood=maximum_likelihood,
        crossover=crossover,
        bin_width=bin_width,
        n_groups=n_groups,
        notes="; ".join(notes),
    )
