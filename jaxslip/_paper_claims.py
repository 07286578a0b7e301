"""Measurements behind the reproduction report: one function per kind of statistic, each with a
95% interval over independent realizations.

A `Curve` holds the events of one parameter set (from a stored run, or synthetic in tests); a
`Value` is an estimate with its 95% interval. Intervals:

- b, mu_0, b': `jaxslip.summarize` with the realizations as bootstrap groups (200 resamples),
  estimate +/- 1.96 bootstrap standard errors;
- per-realization statistics (fractions, maxima, periods, waiting times, velocities): the mean
  over realizations +/- t(0.975, R - 1) standard errors of the mean.

Conventions (the paper leaves them open; DESIGN.md fixes them): natural-log b of `ln P = a - b mu`;
b by maximum likelihood for an exponential truncated to the window from the most populated bin
to mu = -1 (`jaxslip.summarize`'s automatic window); mu_0 and b' from `summarize`'s continuous
two-segment fit between the most populated bin and the large-event peak, with the rising slope
reported as `-b'` (the paper's "b' about 1.5" describes P *increasing* towards the peak).
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import scipy.ndimage
import scipy.stats

from ._events import Events, label_points
from ._statistics import (
    EventSummary,
    fit_b_least_squares,
    fit_b_maximum_likelihood,
    magnitude_distribution,
    summarize,
)

Z95 = float(scipy.stats.norm.ppf(0.975))
BIG_MU = 1.0  # events with mu > 1 (M > e lattice spacings) count as "big"
SMALL_MU = -1.0  # events with mu < -1 (below the paper's mu_0) count as "small"
N_BOOTSTRAP = 200


@dataclasses.dataclass(frozen=True)
class Value:
    """An estimate and its 95% interval (nan when it cannot be computed)."""

    value: float
    lo: float = math.nan
    hi: float = math.nan

    def format(self, digits: int = 2) -> str:
        if not math.isfinite(self.value):
            return "n/a"
        if math.isfinite(self.lo) and math.isfinite(self.hi):
            return f"{self.value:.{digits}f} [{self.lo:.{digits}f}, {self.hi:.{digits}f}]"
        return f"{self.value:.{digits}f}"

    def overlaps(self, lo: float, hi: float) -> bool:
        """Whether the interval meets [lo, hi] (the estimate alone when there is no interval)."""
        a, b = (self.lo, self.hi) if math.isfinite(self.lo) else (self.value, self.value)
        return a <= hi and b >= lo

    def __sub__(self, other: Value) -> Value:
        """Difference with an interval from independent errors (conservative for paired runs)."""
        half = math.hypot(self.hi - self.value, other.hi - other.value)
        diff = self.value - other.value
        return Value(diff, diff - half, diff + half)

    @property
    def excludes_zero(self) -> bool:
        return math.isfinite(self.lo) and (self.lo > 0 or self.hi < 0)


def from_stderr(value: float, stderr: float) -> Value:
    return Value(value, value - Z95 * stderr, value + Z95 * stderr)


def over_realizations(values) -> Value:
    """Mean over realizations with a t interval (nan entries dropped)."""
    x = np.asarray(values, float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return Value(math.nan)
    mean = float(x.mean())
    if x.size < 2:
        return Value(mean)
    half = float(scipy.stats.t.ppf(0.975, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size))
    return Value(mean, mean - half, mean + half)


@dataclasses.dataclass(frozen=True, eq=False)
class Curve:
    """The events of one parameter set over independent realizations.

    - `label`; `events` (`jaxslip.Events`, `step_start` in steps after burn-in); `group`: the
      realization of each event; `n_groups`: number of realizations (some may have no events).
    - `cycle_steps`: steps per loading cycle 1/v; `cycles`: collected cycles per realization.
    - `params`: the physical parameters; `description`: how the run was made.
    """

    label: str
    events: Events
    group: np.ndarray
    n_groups: int
    cycle_steps: float
    cycles: float
    params: dict
    description: str = ""
    final_positions: np.ndarray | None = None  # (realizations, N) at the end of the run

    @property
    def mu(self) -> np.ndarray:
        return self.events.mu

    @functools.cached_property
    def summary(self) -> EventSummary:
        return summarize(self.mu, groups=self.group, n_bootstrap=N_BOOTSTRAP)

    @functools.cached_property
    def shape(self) -> Shape:
        return shape(self.mu)

    def per_realization(self, statistic) -> Value:
        """`statistic(events)` in each realization, averaged with a t interval."""
        return over_realizations(
            [statistic(self.events.select(self.group == g)) for g in range(self.n_groups)])

    @classmethod
    def from_saved(cls, saved, param_index: int, label: str, description: str = "") -> Curve:
        keep = saved.param_index == param_index
        meta = saved.meta
        n = int(meta["realizations"])
        return cls(label=label, events=saved.events.select(keep),
                   group=np.asarray(saved.realization)[keep], n_groups=n,
                   cycle_steps=float(meta["cycle_steps"]), cycles=float(meta["cycles"]),
                   params=dict(meta["param_sets"][param_index]), description=description,
                   final_positions=np.asarray(saved.final_positions)[param_index * n:
                                                                     (param_index + 1) * n])


# ---------------------------------------------------------------------------------------------
# Magnitude statistics


WINDOW_END = -1.0  # the b window ends at the paper's mu_0


def default_window(curve: Curve) -> tuple[float, float]:
    """The b window: from the small-event mode (`Shape.mode`) to mu = -1 (as `summarize`, whose
    mode is the most populated bin of all)."""
    lo = curve.shape.mode
    if not (math.isfinite(lo) and lo < WINDOW_END - 1.0):
        return (math.nan, math.nan)
    return (lo, WINDOW_END)


def b_value(curve: Curve, *, window=None, method: str = "maximum_likelihood",
            bin_width: float = 0.25) -> Value:
    """Natural-log b with its 95% interval (bootstrap over realizations)."""
    window = default_window(curve) if window is None else tuple(window)
    if not all(math.isfinite(w) for w in window):
        return Value(math.nan)
    common = {"groups": curve.group, "n_bootstrap": N_BOOTSTRAP}
    if method == "maximum_likelihood":
        fit = fit_b_maximum_likelihood(curve.mu, window, **common)
    else:
        fit = fit_b_least_squares(curve.mu, window, bin_width=bin_width, **common)
    return from_stderr(fit.b, fit.stderr)


@dataclasses.dataclass(frozen=True)
class Shape:
    """The paper's description of ln P(mu) read off a histogram (bins of `bin_width`, counts
    smoothed over 3 bins): `mode` (most populated small-event bin above the comb of clusters of at
    most 4 lattice points, mu > min(mu) + ln 4), `peak` (most populated bin
    with mu > 0, the large-event peak), `mu_0` (the minimum of ln P between them: where the
    decreasing small-event part turns into the increasing large-event part) and `rise` (least
    squares slope of ln P from mu_0 to the peak: the paper's "very rough linear fit from mu_0 to
    the peak", whose value it calls b'). `fall` is a second reading of the crossover: the centre
    of the steepest descent of the smoothed ln P between the mode and mu_0, where the small-event
    regime ends."""

    mode: float
    peak: float
    mu_0: float
    rise: float
    fall: float


def shape(mu, *, bin_width: float = 0.25) -> Shape:
    mu = np.asarray(mu, float)
    nothing = Shape(math.nan, math.nan, math.nan, math.nan, math.nan)
    if mu.size < 10:
        return nothing
    dist = magnitude_distribution(mu, bin_width=bin_width)
    centers, counts = dist.centers, dist.counts.astype(float)
    smooth = np.convolve(counts, np.ones(3) / 3, mode="same")
    # small-event mode, above the comb of clusters of <= 4 lattice points at the threshold
    above_comb = (centers < 0) & (centers > mu.min() + math.log(4.0))
    if not above_comb.any():
        return nothing
    mode_index = int(np.argmax(np.where(above_comb, counts, -1)))
    positive = np.flatnonzero(centers > 0)
    if positive.size == 0 or counts[positive].max() == 0 or counts[mode_index] == 0:
        return nothing
    peak_index = int(positive[np.argmax(counts[positive])])
    if peak_index - mode_index < 3:
        return nothing
    between = slice(mode_index + 1, peak_index)
    low_index = mode_index + 1 + int(np.argmin(smooth[between]))
    rise = math.nan
    use = np.arange(low_index, peak_index + 1)
    use = use[counts[use] > 0]
    if use.size >= 3:
        rise = float(np.polyfit(centers[use], np.log(counts[use]), 1)[0])
    fall = math.nan
    if low_index - mode_index >= 2:
        with np.errstate(divide="ignore"):
            log_smooth = np.log(smooth[mode_index:low_index + 1])
        steps = np.diff(log_smooth)
        if np.isfinite(steps).any():
            j = int(np.nanargmin(np.where(np.isfinite(steps), steps, np.nan)))
            fall = float(centers[mode_index + j] + 0.5 * bin_width)
    return Shape(float(centers[mode_index]), float(centers[peak_index]),
                 float(centers[low_index]), rise, fall)


def _bootstrap_over_groups(curve: Curve, statistic, n: int = N_BOOTSTRAP, seed: int = 0):
    """Standard deviation of `statistic(mu)` over resamples of whole realizations."""
    rng = np.random.default_rng(seed)
    parts = [curve.mu[curve.group == g] for g in range(curve.n_groups)]
    values = []
    for _ in range(n):
        pick = rng.integers(0, len(parts), len(parts))
        values.append(statistic(np.concatenate([parts[i] for i in pick])))
    values = np.asarray(values, float)
    values = values[np.isfinite(values)]
    return float(values.std(ddof=1)) if values.size >= 2 else math.nan


def _shape_value(curve: Curve, field: str) -> Value:
    estimate = getattr(curve.shape, field)
    if not math.isfinite(estimate):
        return Value(math.nan)
    stderr = _bootstrap_over_groups(curve, lambda mu: getattr(shape(mu), field))
    return from_stderr(estimate, stderr)


def mu_0(curve: Curve) -> Value:
    """Crossover mu_0: the minimum of ln P between the small-event mode and the large peak."""
    return _shape_value(curve, "mu_0")


def rising_slope(curve: Curve) -> Value:
    """The paper's b': slope of ln P from mu_0 up to the large-event peak (positive: rising)."""
    return _shape_value(curve, "rise")


def steepest_fall(curve: Curve) -> Value:
    """Second reading of mu_0: where ln P falls fastest between the small-event mode and mu_0."""
    return _shape_value(curve, "fall")


def hinge_mu_0(curve: Curve) -> Value:
    """mu_0 of `jaxslip.summarize`'s two-segment fit (mode to large-event peak), for comparison."""
    cross = curve.summary.crossover
    return from_stderr(cross.mu_0, cross.stderr_mu_0)


def fraction(curve: Curve, predicate) -> Value:
    """Fraction of a realization's events whose mu satisfies `predicate` (interval clipped to
    [0, 1])."""
    value = curve.per_realization(
        lambda e: float(np.mean(predicate(e.mu))) if len(e) else math.nan)
    return Value(value.value, max(value.lo, 0.0), min(value.hi, 1.0))


def quantile(curve: Curve, q: float) -> Value:
    return curve.per_realization(lambda e: float(np.quantile(e.mu, q)) if len(e) else math.nan)


def moment_span_decades(curve: Curve) -> Value:
    """log10(M_max / M_min) within a realization."""
    return curve.per_realization(
        lambda e: float(np.log10(e.moment.max() / e.moment.min())) if len(e) else math.nan)


def local_slopes(curve: Curve, centers, width: float = 1.0) -> list[Value]:
    """Maximum-likelihood b over windows [c - width/2, c + width/2]: the local slope profile."""
    return [b_value(curve, window=(c - width / 2, c + width / 2)) for c in centers]


def quantization(curve: Curve) -> dict:
    """Where the lattice makes P(mu) discrete: the smallest moments are whole lattice points."""
    n = curve.events.n_points
    mu = curve.mu
    return {
        "fraction_single_point": float(np.mean(n == 1)) if n.size else math.nan,
        "fraction_le_3_points": float(np.mean(n <= 3)) if n.size else math.nan,
        "mu_max_single_point": float(mu[n == 1].max()) if np.any(n == 1) else math.nan,
        "mu_min": float(mu.min()) if mu.size else math.nan,
        "mode": float(curve.shape.mode),
    }


# ---------------------------------------------------------------------------------------------
# Time statistics


def _moment_rate(events: Events, cycle_steps: float, cycles: float, resolution: float):
    n_bins = max(1, round(cycles / resolution))
    time = np.asarray(events.step_start, float) / cycle_steps
    rate, _ = np.histogram(time, bins=n_bins, range=(0.0, n_bins * resolution),
                           weights=events.moment)
    return rate


def dominant_period(curve: Curve, *, resolution: float = 0.02,
                    search: tuple[float, float] = (0.5, 1.5)) -> Value:
    """Lag (in cycles 1/v) of the largest autocorrelation of the moment-release rate within
    `search`: the period of the big events."""

    def period(events):
        rate = _moment_rate(events, curve.cycle_steps, curve.cycles, resolution)
        rate = rate - rate.mean()
        if rate.size < 4 or not np.any(rate):
            return math.nan
        spectrum = np.fft.rfft(rate, 2 * rate.size)
        acf = np.fft.irfft(spectrum * np.conj(spectrum))[: rate.size]
        lags = np.arange(rate.size) * resolution
        inside = (lags >= search[0]) & (lags <= search[1])
        return float(lags[inside][np.argmax(acf[inside])]) if inside.any() else math.nan

    return curve.per_realization(period)


def _quiet_gaps(events: Events, cycle_steps: float, cycles: float):
    """Longest event-free gap of each cycle (in cycles) and whether it begins within 0.25 cycles
    of the end of a big event (mu > BIG_MU)."""
    if not len(events):
        return np.zeros(0), np.zeros(0, bool)
    order = np.argsort(events.step_start, kind="stable")
    start = np.asarray(events.step_start, float)[order] / cycle_steps
    end = (np.asarray(events.step_start + events.duration, float)[order]) / cycle_steps
    big_end = end[events.mu[order] > BIG_MU]
    covered = np.maximum.accumulate(end)
    gap_start, gap_end = covered[:-1], start[1:]
    keep = gap_end > gap_start
    gap_start, gap_end = gap_start[keep], gap_end[keep]
    longest, after_big = [], []
    for c in range(math.floor(cycles)):
        inside = (gap_start >= c) & (gap_start < c + 1)
        if not inside.any():
            continue
        j = np.flatnonzero(inside)[np.argmax((gap_end - gap_start)[inside])]
        longest.append(gap_end[j] - gap_start[j])
        previous = big_end[big_end <= gap_start[j] + 1e-12]
        after_big.append(previous.size > 0 and gap_start[j] - previous[-1] <= 0.25)
    return np.asarray(longest), np.asarray(after_big, bool)


def quiet_after_big(curve: Curve) -> tuple[Value, Value]:
    """Median length (cycles) of the longest event-free gap of each cycle, and the fraction of
    those gaps that begin within 0.25 cycles after a big event ends (the paper's "quiet period
    after big events")."""

    def statistics(events):
        longest, after = _quiet_gaps(events, curve.cycle_steps, curve.cycles)
        if not longest.size:
            return math.nan, math.nan
        return float(np.median(longest)), float(np.mean(after))

    values = [statistics(curve.events.select(curve.group == g)) for g in range(curve.n_groups)]
    return (over_realizations([v[0] for v in values]),
            over_realizations([v[1] for v in values]))


def foreshock_fraction(curve: Curve) -> Value:
    """Fraction of small events (mu < SMALL_MU) that start closer to the next big event's start
    than to the previous big event's end: small events that precede big ones rather than follow
    them."""

    def statistic(events):
        big = events.mu > BIG_MU
        small = events.mu < SMALL_MU
        if not (big.any() and small.any()):
            return math.nan
        starts = np.sort(np.asarray(events.step_start)[big])
        ends = np.sort(np.asarray(events.step_start + events.duration)[big])
        t = np.asarray(events.step_start)[small]
        following = np.searchsorted(starts, t, side="left")
        preceding = np.searchsorted(ends, t, side="right") - 1
        ok = (following < starts.size) & (preceding >= 0)
        if not ok.any():
            return math.nan
        to_next = starts[following[ok]] - t[ok]
        since_last = t[ok] - ends[preceding[ok]]
        return float(np.mean(to_next < since_last))

    return curve.per_realization(statistic)


# ---------------------------------------------------------------------------------------------
# Velocities (runs that kept positions)


def event_velocities(positions, *, dt: float, v: float, threshold_factor: float = 2.0):
    """(mu, peak velocity / v) of every event of a stored trajectory, detected as in the run."""
    dx = np.diff(np.asarray(positions, float), axis=0)
    labels, n = label_points(dx > threshold_factor * v * dt)
    if n == 0:
        return np.zeros(0), np.zeros(0)
    index = np.arange(1, n + 1)
    moment = scipy.ndimage.sum_labels(dx, labels, index)
    peak = scipy.ndimage.maximum(dx, labels, index)
    return np.log(moment), np.asarray(peak) / (v * dt)


def velocity_claims(trajectories) -> dict[str, Value]:
    """Over realizations: median peak velocity of small events (mu < -1), largest velocity of big
    events (mu > 1) and largest velocity of any block, in units of v.

    `trajectories`: iterable of (positions, dt, v, threshold_factor), one per realization.
    """
    small, big, overall = [], [], []
    for positions, dt, v, factor in trajectories:
        mu, peak = event_velocities(positions, dt=dt, v=v, threshold_factor=factor)
        small.append(float(np.median(peak[mu < SMALL_MU])) if np.any(mu < SMALL_MU) else math.nan)
        big.append(float(peak[mu > BIG_MU].max()) if np.any(mu > BIG_MU) else math.nan)
        overall.append(float(np.max(np.diff(positions, axis=0))) / (v * dt))
    return {"small_median": over_realizations(small), "big_max": over_realizations(big),
            "max": over_realizations(overall), "n": len(overall)}


def histogram_distance(a: Curve, b: Curve, *, bin_width: float = 0.5, min_count: int = 20):
    """Largest |ln P_a - ln P_b| over bins above both small-event modes (out of the comb of the
    smallest clusters) where both curves have >= min_count events."""
    edges = magnitude_distribution(np.concatenate([a.mu, b.mu]), bin_width=bin_width).edges
    pa, _ = np.histogram(a.mu, edges)
    pb, _ = np.histogram(b.mu, edges)
    start = max(a.shape.mode, b.shape.mode)
    use = (pa >= min_count) & (pb >= min_count) & (edges[:-1] >= start - 1e-9)
    if not use.any():
        return math.nan
    diff = np.log(pa[use] / a.mu.size) - np.log(pb[use] / b.mu.size)
    return float(np.max(np.abs(diff)))
