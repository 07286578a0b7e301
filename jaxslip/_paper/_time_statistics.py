"""Time and velocity statistics of the reproduction: the period of the big events, the quiet
period after them and the small events before them, and the block velocities of the runs that
kept positions (each a `Value` over realizations)."""

from __future__ import annotations

import math

import numpy as np
import scipy.ndimage

from .._events import Events, label_points
from ._curve import BIG_MU, SMALL_MU, Curve, Value, over_realizations


def _moment_rate(events: Events, cycle_steps: float, cycles: float, resolution: float):
    n_bins = max(1, round(cycles / resolution))
    time = np.asarray(events.step_start, float) / cycle_steps
    rate, _ = np.histogram(
        time, bins=n_bins, range=(0.0, n_bins * resolution), weights=events.moment
    )
    return rate


def dominant_period(
    curve: Curve, *, resolution: float = 0.02, search: tuple[float, float] = (0.5, 1.5)
) -> Value:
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
    return (over_realizations([v[0] for v in values]), over_realizations([v[1] for v in values]))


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


def velocity_claims(trajectories) -> dict[str, Value | int]:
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
    return {
        "small_median": over_realizations(small),
        "big_max": over_realizations(big),
        "max": over_realizations(overall),
        "n": len(overall),
    }
