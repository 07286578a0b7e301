r"""The magnitude offset c that minimizes the loss on fixed events, and the overlap checks.

Every curve with a free offset shares one c. At fixed events (one run per curve), the loss

$$\chi^2(c) = \sum_i \sum_j \frac{(\ln P_{ij}(c) - y_{ij})^2}{\sigma_{ij}^2 + v_{ij}}$$

is a function of c alone (`_curve_statistic.py`), smooth on the scale of the kernel width h,
so it is minimized exactly, with no simulation: over every c at which each curve has at least
two points inside the range of its model events (and inside `FreeOffset.bounds`), on a coarse
grid of one bin width, then on a fine grid of step min(0.05, w/10) around each of the three
lowest coarse minima, zoomed twice (16 points between the best point's neighbours) and finished
by a parabola through the best point and its neighbours. Values only: with the narrow kernel of
a hard-binned curve (h = w/32), chi^2 can change on a scale that no slope follows. The weights
hold the model's variance v at a reference offset (fixed while c moves, as in iteratively
reweighted least squares: a c that merely inflates the model's noise must not look better);
the search is run twice, the second time, around the first answer, with the weights there.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ._curve_statistic import EventGroups, curve_values
from ._targets import CurveTarget

_GRID_STEP = 0.05
_ZOOMS = 2  # zooms of the fine grid around its best point
_ZOOM_POINTS = 16  # points of each zoom (a compiled grid size)
_CANDIDATES = 3  # the lowest minima of the coarse grid that are refined


@dataclasses.dataclass(frozen=True)
class OffsetCurve:
    """A curve with a free offset and the model events it is compared with (one parameter set)."""

    target: CurveTarget
    groups: EventGroups

    def weights(self, offset: float | None) -> np.ndarray:
        """1 / (sigma^2 + v(offset)) per point (v = 0 when offset is None; ones without sigma)."""
        sigma = self.target.sigmas
        if sigma is None:
            return np.ones(len(self.target.mu))
        variance = (
            0.0
            if offset is None
            else curve_values(self.target.statistic_at(0.0), self.groups, [offset])[1][0]
        )
        return 1.0 / (sigma**2 + variance)

    def chi2(self, offsets, weights: np.ndarray) -> np.ndarray:
        values, _ = curve_values(self.target.statistic_at(0.0), self.groups, offsets)
        return np.sum((values - np.asarray(self.target.log_density)) ** 2 * weights, axis=-1)


def model_range(groups: EventGroups) -> tuple[float, float]:
    """The model's magnitude range: from the smallest possible event (ln dx_min, where known,
    else the smallest seen) to the largest event seen."""
    lo, hi = groups.mu_range()
    return (groups.floor if math.isfinite(groups.floor) else lo), hi


def points_inside(target: CurveTarget, groups: EventGroups, offset: float) -> int:
    """How many of the curve's points lie inside the model's magnitude range after the offset."""
    lo, hi = model_range(groups)
    if not math.isfinite(hi):
        return 0
    mu = np.asarray(target.mu)
    return int(np.sum((mu >= lo + offset) & (mu <= hi + offset)))


def describe_overlap(target: CurveTarget, groups: EventGroups, offset: float) -> str:
    lo, hi = model_range(groups)
    name = target.name or "the target curve"
    floor = " (ln dx_min)" if math.isfinite(groups.floor) else ""
    return (
        f"{name} spans mu = {min(target.mu):g} .. {max(target.mu):g}; the model's "
        f"magnitudes span {lo:.3g}{floor} .. {hi:.3g} (its largest of {groups.n_events} "
        f"events) in its own units, {lo + offset:.3g} .. {hi + offset:.3g} after the "
        f"magnitude offset {offset:+g}"
    )


def feasible_range(curves: list[OffsetCurve], bounds) -> tuple[float, float]:
    """The offsets at which every curve has >= 2 points inside its model events' range."""
    lo, hi = (-math.inf, math.inf) if bounds is None else bounds
    for curve in curves:
        m_lo, m_hi = curve.groups.mu_range()
        if not math.isfinite(m_lo):
            raise ValueError(
                f"the model made no events to compare "
                f"{curve.target.name or 'the target curve'} with; use more "
                "realizations or cycles"
            )
        mu = np.asarray(curve.target.mu)
        lo, hi = max(lo, mu[1] - m_hi), min(hi, mu[-2] - m_lo)
    if not lo <= hi:
        described = "; ".join(describe_overlap(c.target, c.groups, 0.0) for c in curves)
        where = "" if bounds is None else f" inside the offset bounds {bounds}"
        raise ValueError(
            f"no magnitude offset{where} puts two points of every curve inside the "
            f"range of the model's events: {described}"
        )
    return lo, hi


def _padded(grid: np.ndarray) -> np.ndarray:
    """A power-of-two length (at least 16), repeating the last offset: few compiled shapes."""
    size = max(16, 1 << (grid.size - 1).bit_length())
    return np.concatenate([grid, np.full(size - grid.size, grid[-1])])


class _Loss:
    """chi^2(c) of the curves at fixed weights, on a grid of offsets."""

    def __init__(self, curves, weights):
        self.curves, self.weights = curves, weights

    def on(self, grid: np.ndarray) -> np.ndarray:
        total = sum(c.chi2(_padded(grid), w) for c, w in zip(self.curves, self.weights))
        return np.asarray(total)[: grid.size]  # (an array: there is at least one curve)

    def refine(self, lo: float, hi: float) -> tuple[float, float]:
        """The best offset in [lo, hi]: a fine grid, two zooms around its best point (16
        points between its neighbours each), then the vertex of the parabola through the best
        point and its neighbours, kept if it lowers chi^2. Values only: with a narrow kernel
        chi^2 may change on a scale (a sharp peak of events crossing a bin edge) that no
        derivative from a smoother kernel follows."""
        step = min(_GRID_STEP, self.curves[0].target.bin_width / 10)
        grid = np.linspace(lo, hi, max(3, math.ceil((hi - lo) / step) + 1))
        values = self.on(grid)
        best = int(np.nanargmin(values))
        for _ in range(_ZOOMS):
            a, b = grid[max(best - 1, 0)], grid[min(best + 1, grid.size - 1)]
            if not b > a:
                break
            grid = np.linspace(a, b, _ZOOM_POINTS)
            values = self.on(grid)
            best = int(np.nanargmin(values))
        c, value = float(grid[best]), float(values[best])
        if 0 < best < grid.size - 1:
            (x0, x1, x2), (y0, y1, y2) = grid[best - 1 : best + 2], values[best - 1 : best + 2]
            denominator = (x1 - x0) * (y1 - y2) - (x1 - x2) * (y1 - y0)
            if denominator != 0:
                vertex = (
                    x1
                    - 0.5 * ((x1 - x0) ** 2 * (y1 - y2) - (x1 - x2) ** 2 * (y1 - y0)) / denominator
                )
                vertex = float(np.clip(vertex, x0, x2))
                trial = float(self.on(np.array([vertex]))[0])
                if trial < value:
                    c, value = vertex, trial
        return c, value


def _search(curves, lo, hi, reference, weights=None, around=None) -> float:
    """Coarse grid (one bin width) over [lo, hi], fine grids around its lowest minima, zooms;
    with `around`, only the neighbourhood of that offset."""
    loss = _Loss(curves, [c.weights(reference) for c in curves] if weights is None else weights)
    if hi <= lo:
        return float(lo)
    width = curves[0].target.bin_width
    if around is not None:
        return loss.refine(max(lo, around - width), min(hi, around + width))[0]
    coarse = np.linspace(lo, hi, max(3, math.ceil((hi - lo) / width) + 1))
    values = loss.on(coarse)
    interior = np.r_[True, values[1:] <= values[:-1]] & np.r_[values[:-1] <= values[1:], True]
    minima = np.flatnonzero(interior)
    minima = minima[np.argsort(values[minima])][:_CANDIDATES]
    found = [
        loss.refine(coarse[max(k - 1, 0)], coarse[min(k + 1, coarse.size - 1)]) for k in minima
    ]
    return min(found, key=lambda cv: cv[1])[0]


def best_offset(
    curves: list[OffsetCurve],
    bounds=None,
    reference: float | None = None,
    weights: list[np.ndarray] | None = None,
) -> float:
    """The shared offset c that minimizes the chi^2 of `curves` at fixed events.

    **Arguments:** `curves`; `bounds` (`FreeOffset.bounds` or None); `reference`: the offset whose
    model variance weighs the first search (None: the targets' sigma alone); `weights`: fixed
    weights per curve instead (one search).

    **Returns:** c (raises ValueError when no offset gives every curve an overlap).
    """
    lo, hi = feasible_range(curves, bounds)
    if weights is not None:
        return _search(curves, lo, hi, None, weights)
    first = _search(curves, lo, hi, reference)
    return _search(curves, lo, hi, first, around=first)
