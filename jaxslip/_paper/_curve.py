"""The objects the reproduction's measurements work on: a `Curve` (the events of one parameter
set over independent realizations), a `Value` (an estimate with its 95% interval) and the `Shape`
of ln P(mu). The measurements themselves, one function per kind of statistic, are in
`_magnitude_statistics.py` and `_time_statistics.py`.

A `Curve` holds the events of one parameter set (from a stored run, or synthetic in tests); a
`Value` is an estimate with its 95% interval. Intervals:

- b, mu_0, b': `jaxslip.summarize` with the realizations as bootstrap groups (200 resamples),
  estimate +/- 1.96 bootstrap standard errors;
- per-realization statistics (fractions, maxima, periods, waiting times, velocities): the mean
  over realizations +/- t(0.975, R - 1) standard errors of the mean.

Conventions (the paper leaves them open; docs/conventions.md says which and why): natural-log b of `ln P = a - b mu`;
b by maximum likelihood for an exponential truncated to the window from the most populated bin
to mu = -1 (`jaxslip.summarize`'s automatic window); mu_0 and b' from `summarize`'s continuous
two-segment fit between the most populated bin and the large-event peak, with the rising slope
reported as `-b'` (the paper's "b' about 1.5" describes P *increasing* towards the peak).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import statistics

import numpy as np

from .._events import Events
from .._statistics import EventSummary, magnitude_distribution, summarize

Z95 = statistics.NormalDist().inv_cdf(0.975)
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
        """`value [lo, hi]`; an interval that is none is said so in words: "(no spread)" when
        every resample or realization gave the same value, "(no interval)" when there is none
        (one realization, or a fit that gave no error)."""
        if not math.isfinite(self.value):
            return "n/a"
        if math.isfinite(self.lo) and math.isfinite(self.hi):
            if self.lo == self.hi:
                return f"{self.value:.{digits}f} (no spread)"
            return f"{self.value:.{digits}f} [{self.lo:.{digits}f}, {self.hi:.{digits}f}]"
        return f"{self.value:.{digits}f} (no interval)"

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
    import scipy.stats  # here: importing it costs 0.5-1 s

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
            [statistic(self.events.select(self.group == g)) for g in range(self.n_groups)]
        )

    @classmethod
    def from_saved(cls, saved, param_index: int, label: str, description: str = "") -> Curve:
        keep = saved.param_index == param_index
        meta = saved.meta
        n = int(meta["realizations"])
        return cls(
            label=label,
            events=saved.events.select(keep),
            group=np.asarray(saved.realization)[keep],
            n_groups=n,
            cycle_steps=float(meta["cycle_steps"]),
            cycles=float(meta["cycles"]),
            params=dict(meta["param_sets"][param_index]),
            description=description,
            final_positions=np.asarray(saved.final_positions)[
                param_index * n : (param_index + 1) * n
            ],
        )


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
            log_smooth = np.log(smooth[mode_index : low_index + 1])
        steps = np.diff(log_smooth)
        if np.isfinite(steps).any():
            j = int(np.nanargmin(np.where(np.isfinite(steps), steps, np.nan)))
            fall = float(centers[mode_index + j] + 0.5 * bin_width)
    return Shape(
        float(centers[mode_index]),
        float(centers[peak_index]),
        float(centers[low_index]),
        rise,
        fall,
    )
