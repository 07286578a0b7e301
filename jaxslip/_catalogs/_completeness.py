r"""The completeness magnitude of a catalog: the size above which it holds every event.

Two standard methods, both on the catalog's axis x and with the bins of its rounding step (or,
for unrounded values, bins of 0.1 magnitude units):

- `MaximumCurvature(correction=0.2)` (Wiemer and Wyss 2000): the most populated bin of the
  frequency-magnitude distribution, plus a correction; +0.2 magnitude units is Woessner and
  Wiemer (2005)'s, since the bare maximum curvature underestimates Mc where the roll-off is
  gradual.
- `GoodnessOfFit(level=0.9)` (Wiemer and Wyss 2000): the lowest candidate Mc at which a
  Gutenberg-Richter law fitted above it (Aki-Utsu b) explains the observed cumulative counts with
  a residual $R = 100 - 100 \sum_i |B_i - S_i| / \sum_i B_i$ of at least 90 % (or 95 %); where
  no candidate reaches the level, the maximum curvature's Mc, as Wiemer and Wyss do, and the
  result says so.

The uncertainty is the standard deviation of the method's Mc over bootstrap resamples of the
catalog (Woessner and Wiemer 2005), 200 by default, seeded.
"""

from __future__ import annotations

import abc
import math

import equinox as eqx
import numpy as np

from ._b_value import aki_utsu_beta

MIN_GFT_EVENTS = 25  # the fewest events above a candidate Mc for its goodness of fit


def lattice_counts(x: np.ndarray, width: float) -> tuple[np.ndarray, np.ndarray]:
    """Bin centres (multiples of `width`) and their counts, each value in its nearest centre."""
    index = np.round(np.asarray(x, float) / width).astype(np.int64)
    lo = index.min()
    counts = np.bincount(index - lo)
    return (lo + np.arange(counts.size)) * width, counts


class AbstractCompleteness(eqx.Module):
    """A method for the completeness magnitude (module docstring)."""

    @property
    @abc.abstractmethod
    def description(self) -> str:
        """The method in words, for the printed output and `completeness_method`."""

    @abc.abstractmethod
    def estimate(self, x: np.ndarray, width: float, x_per_magnitude: float) -> tuple[float, bool]:
        """Mc on the axis x from bins of `width`; returns `(mc, reached)` (False where the method
        fell back to another)."""


class MaximumCurvature(AbstractCompleteness):
    """Mc = the most populated bin + `correction` magnitude units (Wiemer and Wyss 2000; the
    correction +0.2 is Woessner and Wiemer 2005's).

    **Arguments:** `correction`: added to the maximum-curvature bin, in magnitude units (0.2).

    **Example:** `jaxslip.catalog_statistics(catalog, completeness=jaxslip.MaximumCurvature())`.
    """

    correction: float = 0.2

    @property
    def description(self) -> str:
        return f"maximum curvature + {self.correction:g} (Wiemer and Wyss 2000; Woessner and Wiemer 2005)"

    def estimate(self, x, width, x_per_magnitude):
        centres, counts = lattice_counts(x, width)
        return float(centres[np.argmax(counts)] + self.correction * x_per_magnitude), True


class GoodnessOfFit(AbstractCompleteness):
    """Mc = the lowest bin above which a Gutenberg-Richter law explains the cumulative counts to
    `level` (Wiemer and Wyss 2000; 0.9 or 0.95).

    **Arguments:** `level`: the residual R/100 to reach (0.9).

    **Example:** `jaxslip.catalog_statistics(catalog, completeness=jaxslip.GoodnessOfFit(0.95))`.
    """

    level: float = 0.9

    def __check_init__(self):
        if not 0 < self.level < 1:
            raise ValueError(f"level={self.level} must lie in (0, 1), e.g. 0.9 or 0.95")

    @property
    def description(self) -> str:
        return f"goodness of fit, R >= {100 * self.level:g} % (Wiemer and Wyss 2000)"

    def residuals(self, x, width) -> tuple[np.ndarray, np.ndarray]:
        """The candidate Mc (bin centres) and their residual R/100 (nan with too few events)."""
        centres, counts = lattice_counts(x, width)
        out = np.full(centres.size, math.nan)
        for i, mc in enumerate(centres):
            beta, _, n = aki_utsu_beta(x, mc, width)
            if n < MIN_GFT_EVENTS or not math.isfinite(beta):
                continue
            observed = np.cumsum(counts[i:][::-1])[::-1]  # N(>= centre_j)
            # the GR law's cumulative count at the lower edges of the bins above Mc
            synthetic = n * np.exp(-beta * (centres[i:] - mc))
            out[i] = 1.0 - np.sum(np.abs(observed - synthetic)) / np.sum(observed)
        return centres, out

    def estimate(self, x, width, x_per_magnitude):
        centres, r = self.residuals(x, width)
        passed = np.flatnonzero(r >= self.level)
        if passed.size:
            return float(centres[passed[0]]), True
        return MaximumCurvature().estimate(x, width, x_per_magnitude)[0], False


def bootstrap_completeness(
    method: AbstractCompleteness,
    x: np.ndarray,
    width: float,
    x_per_magnitude: float,
    resamples: int,
    seed: int,
) -> np.ndarray:
    """The method's Mc on `resamples` bootstrap resamples of the catalog (seeded)."""
    rng = np.random.default_rng(seed)
    return np.array(
        [
            method.estimate(x[rng.integers(0, x.size, x.size)], width, x_per_magnitude)[0]
            for _ in range(resamples)
        ]
    )
