r"""Event statistics of an ensemble, in the form every gradient estimator needs.

A statistic is computed from the events of many realizations (and, for pathwise gradients, of many
windows). Each statistic here is split into

- `summaries(mu, weights, cycles)`: *additive* sufficient statistics of one group of events (a
  realization, a window), a JAX function of the magnitudes `mu`;
- `finalize(totals)`: the statistic from the summed summaries, a smooth JAX function.

so the pooled statistic is `finalize(sum over groups of summaries)`. Pooling, the paired bootstrap
over realizations (resample groups, re-sum) and the chain rule of pathwise gradients (the derivative
of `finalize` times the derivative of each group's summaries) then all work the same way for every
statistic.

Statistics are typed options (`equinox.Module`s), with their settings static.
"""

from __future__ import annotations

import abc
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._smooth_statistics import (
    _cdf_difference,
    b_from_window_sums,
    in_window,
    least_squares_slope,
    smoothed_counts,
    window_centers,
)


def _check_window(window, name="window") -> tuple[float, float]:
    try:
        lo, hi = (float(x) for x in window)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (lo, hi) of numbers, got {window!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"{name}=({lo}, {hi}) must be finite with lo < hi, e.g. (-5.5, -1.0)")
    return lo, hi


class AbstractStatistic(eqx.Module):
    """An event statistic: additive `summaries` per group of events, then `finalize`."""

    @abc.abstractmethod
    def summaries(
        self, mu: Float[Array, " events"], weights: Float[Array, " events"], cycles
    ) -> Float[Array, " k"]:
        """Additive summaries of one group of events (weights: 1 per event, 0 for padding;
        `cycles`: loading cycles observed)."""

    @abc.abstractmethod
    def finalize(self, totals: Float[Array, " k"]) -> Float[Array, "*out"]:
        """The statistic from summed summaries."""

    @property
    @abc.abstractmethod
    def label(self) -> str:
        """A short description for reports and plots."""

    def __call__(self, mu, cycles: float = 1.0):
        """The statistic of one pool of magnitudes."""
        mu = jnp.asarray(mu, float)
        return self.finalize(self.summaries(mu, jnp.ones_like(mu), cycles))

    def group_summaries(self, groups: list[np.ndarray], cycles: float) -> np.ndarray:
        """Summaries of each group of magnitudes, shape (groups, k) (host helper; the groups are
        padded to a common length with zero weights and summarized in one compiled call)."""
        width = max([len(g) for g in groups] + [1])
        width = 1 << (width - 1).bit_length()  # powers of two: few recompilations
        mu = np.zeros((len(groups), width))
        weights = np.zeros_like(mu)
        for i, g in enumerate(groups):
            mu[i, : len(g)] = g
            weights[i, : len(g)] = 1.0
        return np.asarray(
            _summaries_batch(
                self, jnp.asarray(mu), jnp.asarray(weights), jnp.asarray(float(cycles))
            )
        )

    def finalize_with_jacobian(self, totals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`finalize(totals)` and its Jacobian with respect to the totals (host helper)."""
        value, jacobian = _finalize_and_jacobian(self, jnp.asarray(totals, float))
        return np.asarray(value), np.asarray(jacobian)

    def finalize_many(self, totals: np.ndarray) -> np.ndarray:
        """`finalize` over a leading batch of totals (host helper)."""
        return np.asarray(_finalize_batch(self, jnp.asarray(totals, float)))


@eqx.filter_jit
def _summaries_batch(statistic, mu, weights, cycles):
    return jax.vmap(lambda m, w: statistic.summaries(m, w, cycles))(mu, weights)


@eqx.filter_jit
def _finalize_and_jacobian(statistic, totals):
    return statistic.finalize(totals), jax.jacobian(statistic.finalize)(totals)


@eqx.filter_jit
def _finalize_batch(statistic, totals):
    flat = totals.reshape(-1, totals.shape[-1])
    out = jax.vmap(statistic.finalize)(flat)
    return out.reshape(totals.shape[:-1] + out.shape[1:])


class MaximumLikelihoodB(AbstractStatistic):
    r"""b by maximum likelihood of the truncated exponential on `window` (natural-log magnitude).

    Summaries: the number of events in the window and `sum (mu - lo)` over them.

    **Arguments:**

    - `window`: `(lo, hi)` in mu. Default `(-5.5, -1.0)`: from just above the detection roll-off at
      the default threshold up to the paper's crossover mu_0 ~ -1.
    """

    window: tuple[float, float] = eqx.field(
        static=True, default=(-5.5, -1.0), converter=_check_window
    )

    def summaries(self, mu, weights, cycles):
        inside = in_window(mu, self.window) * weights
        return jnp.stack([jnp.sum(inside), jnp.sum(inside * (mu - self.window[0]))])

    def finalize(self, totals):
        return b_from_window_sums(totals[0], totals[1], self.window)

    @property
    def label(self):
        return f"b (maximum likelihood, mu in [{self.window[0]:g}, {self.window[1]:g}])"


class LeastSquaresB(AbstractStatistic):
    r"""The paper's b: least squares of the kernel-smoothed ln P over the bins of `window`.

    Summaries: the number of events and the smoothed count of each bin.

    **Arguments:** `window`, `bin_width` (0.25), `bandwidth` (kernel width, default bin_width / 2).
    """

    window: tuple[float, float] = eqx.field(
        static=True, default=(-5.5, -1.0), converter=_check_window
    )
    bin_width: float = eqx.field(static=True, default=0.25)
    bandwidth: float | None = eqx.field(static=True, default=None)

    def __check_init__(self):
        if window_centers(self.window, self.bin_width).size < 3:
            raise ValueError(
                f"window {self.window} holds fewer than 3 bins of width "
                f"{self.bin_width}; widen it or narrow the bins"
            )

    def _edges(self):
        centers = window_centers(self.window, self.bin_width)
        return centers, np.append(
            centers - 0.5 * self.bin_width, centers[-1] + 0.5 * self.bin_width
        )

    def summaries(self, mu, weights, cycles):
        _, edges = self._edges()
        h = 0.5 * self.bin_width if self.bandwidth is None else self.bandwidth
        counts = smoothed_counts(mu, edges, h, weights)
        return jnp.concatenate([jnp.sum(weights)[None], counts])

    def finalize(self, totals):
        centers, _ = self._edges()
        log_p = jnp.log(totals[1:]) - jnp.log(totals[0] * self.bin_width)
        return -least_squares_slope(centers, log_p)

    @property
    def label(self):
        return f"b (least squares, smoothed, mu in [{self.window[0]:g}, {self.window[1]:g}])"


class SmoothedLogDensity(AbstractStatistic):
    r"""The kernel-smoothed ln P(mu) at the given magnitudes (for fits to measured curves).

    `ln P(mu_j) = ln((c_j + c_0) / (n_total bin_width))` with `c_j` the kernel mass of the events in
    the bin `[mu_j - bin_width/2, mu_j + bin_width/2)` (see `_smooth_statistics.py`) and `c_0` a
    pseudo-count: a bin the ensemble leaves (almost) empty reads as holding `c_0` events instead of
    ln P -> -inf, so a fit to a curve is not dominated by one empty bin.

    **Arguments:** `points` (the mu_j, e.g. a target curve's), `bin_width` (0.25), `bandwidth`
    (default bin_width / 2), `pseudo_count` (c_0, default 0.5; 0 for the plain smoothed ln P).
    """

    points: tuple[float, ...] = eqx.field(
        static=True,
        converter=lambda p: tuple(float(x) for x in np.atleast_1d(np.asarray(p, float))),
    )
    bin_width: float = eqx.field(static=True, default=0.25)
    bandwidth: float | None = eqx.field(static=True, default=None)
    pseudo_count: float = eqx.field(static=True, default=0.5)

    def __check_init__(self):
        if not self.points or not np.all(np.isfinite(self.points)):
            raise ValueError("points must be one or more finite magnitudes mu")
        if not (math.isfinite(self.bin_width) and self.bin_width > 0):
            raise ValueError(f"bin_width={self.bin_width} must be positive")
        if not (math.isfinite(self.pseudo_count) and self.pseudo_count >= 0):
            raise ValueError(f"pseudo_count={self.pseudo_count} must be >= 0 (events)")

    def summaries(self, mu, weights, cycles):
        x = jnp.asarray(self.points)
        h = 0.5 * self.bin_width if self.bandwidth is None else self.bandwidth
        half = 0.5 * self.bin_width
        z_lo = (x[None, :] - half - mu[:, None]) / h
        z_hi = (x[None, :] + half - mu[:, None]) / h
        counts = jnp.sum(_cdf_difference(z_lo, z_hi) * weights[:, None], axis=0)
        return jnp.concatenate([jnp.sum(weights)[None], counts])

    def finalize(self, totals):
        return jnp.log(totals[1:] + self.pseudo_count) - jnp.log(totals[0] * self.bin_width)

    @property
    def label(self):
        return f"smoothed ln P(mu) at {len(self.points)} points"


class EventRate(AbstractStatistic):
    r"""Events per loading cycle (per realization) with mu in `mu_range`.

    Summaries: the count and the observed cycles. A count is piecewise constant in the parameters,
    so its pathwise derivative (labels fixed) is exactly zero: only the smoothed and
    finite-difference estimators see how the rate changes.

    **Arguments:** `mu_range` (default: every event).
    """

    mu_range: tuple[float, float] = eqx.field(static=True, default=(-math.inf, math.inf))

    def summaries(self, mu, weights, cycles):
        lo, hi = self.mu_range
        mu = jax.lax.stop_gradient(mu)
        inside = ((mu >= lo) & (mu <= hi)).astype(mu.dtype) * weights
        return jnp.stack([jnp.sum(inside), jnp.asarray(cycles, mu.dtype)])

    def finalize(self, totals):
        return totals[0] / totals[1]

    @property
    def label(self):
        lo, hi = self.mu_range
        return f"events per cycle (mu in [{lo:g}, {hi:g}])"
