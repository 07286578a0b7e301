r"""The model's ln P at a measured curve's magnitudes, for any magnitude offset, on fixed events.

For model events mu_e, the offset c (`mu_lab = mu_model + c`) and the curve's points x_j (lab
units, bins of width w, kernel width h):

$$c_j(c) = \sum_e \left[\Phi\!\left(\frac{x_j + w/2 - \mu_e - c}{h}\right)
                        - \Phi\!\left(\frac{x_j - w/2 - \mu_e - c}{h}\right)\right],\qquad
  \ln P_j = \ln\frac{c_j + c_0}{n\,w},$$

with `n` the number of events (`AllEvents`) or their kernel mass inside the observed range
(`ObservedEvents`), and `c_0` a pseudo-count (an empty bin reads as half an event, not -inf). With
c = 0 and all events it is `jaxslip.SmoothedLogDensity`. Everything is a smooth JAX function of c
at fixed events, so `d ln P_j / dc` is exact (forward-mode autodiff), and the loss can be
minimized over c without a new run.

**Sampling variance.** From the per-realization summaries `t_r` (R realizations, `T = sum_r t_r`)
by the delta method: `var(ln P_j) = R/(R-1) sum_r (g_j . (t_r - mean t))^2` with `g_j` the
gradient of ln P_j in T -- the linear (infinitesimal-jackknife) version of the bootstrap over
realizations, smooth in c and free of resampling noise.
"""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import ndtr
from jaxtyping import Array

from .._gradients import AbstractStatistic, Ensemble, EnsembleRun

_MAP_BATCH = 8  # offsets evaluated together (bounds the memory of the (events x points) kernels)


def _plain_floats(values) -> tuple[float, ...]:
    """Python floats (a static field must hold no array, not even a NumPy scalar)."""
    return tuple(float(x) for x in values)


def _plain_range(bounds) -> tuple[float, float] | None:
    """An observed range `(lo, hi)` as Python floats, or None."""
    if bounds is None:
        return None
    lo, hi = _plain_floats(bounds)
    return lo, hi


class CurveStatistic(AbstractStatistic):
    r"""Kernel-smoothed ln P at a curve's magnitudes for model events shifted by `offset` (module
    docstring); an `AbstractStatistic`, so every gradient estimator differentiates it in the
    model's parameters.

    Summaries: the number of events, their kernel mass in the observed range, and the kernel mass
    in each bin. The offset is an array leaf: other offsets reuse the compiled functions.

    **Arguments:** `points` (the curve's mu, its units), `bin_width`, `bandwidth` (default
    bin_width / 2), `pseudo_count` (0.5), `observed` (the observed range in the curve's units, or
    None to normalize by every event), `offset` (c).
    """

    points: tuple[float, ...] = eqx.field(static=True, converter=_plain_floats)
    bin_width: float = eqx.field(static=True, converter=float)
    bandwidth: float | None = eqx.field(static=True, default=None)
    pseudo_count: float = eqx.field(static=True, default=0.5)
    observed: tuple[float, float] | None = eqx.field(
        static=True, default=None, converter=_plain_range
    )
    offset: Array = eqx.field(default=0.0, converter=lambda c: jnp.asarray(c, float))

    def __check_init__(self):
        if not self.points or not all(math.isfinite(x) for x in self.points):
            raise ValueError("points must be one or more finite magnitudes mu")
        if not (math.isfinite(self.bin_width) and self.bin_width > 0):
            raise ValueError(f"bin_width={self.bin_width} must be positive, e.g. 0.25")

    @property
    def kernel_width(self) -> float:
        return 0.5 * self.bin_width if self.bandwidth is None else float(self.bandwidth)

    def _edges(self):
        """The distinct bin edges (and observed-range ends), and where each bin's lie."""
        n = len(self.points)
        lower = np.asarray(self.points) - 0.5 * self.bin_width
        edges = [lower, lower + self.bin_width]
        if self.observed is not None:
            edges.append(np.asarray(self.observed))
        edges = np.concatenate(edges)
        finite = np.isfinite(edges)
        edges[finite] = np.round(edges[finite], 9)  # adjacent bins share their edge
        unique, index = np.unique(edges, return_inverse=True)
        return unique, index[:n], index[n : 2 * n], index[2 * n :]

    def summaries(self, mu, weights, cycles):
        # sum_e Phi((edge - mu_e - c) / h) at each distinct edge, then differences: one normal
        # CDF per event and edge (a bin's kernel mass is the difference at its two edges).
        unique, lower, upper, observed = self._edges()
        h = self.kernel_width
        finite = np.isfinite(unique)
        z = (jnp.asarray(np.where(finite, unique, 0.0))[None, :] - (mu + self.offset)[:, None]) / h
        cdf = jnp.where(
            jnp.asarray(finite)[None, :], ndtr(z), jnp.asarray((unique > 0).astype(float))[None, :]
        )
        below = jnp.sum(cdf * weights[:, None], axis=0)  # weighted events below each edge
        counts = below[upper] - below[lower]
        seen = (
            jnp.sum(weights) if self.observed is None else below[observed[1]] - below[observed[0]]
        )
        return jnp.concatenate([jnp.sum(weights)[None], seen[None], counts])

    def finalize(self, totals):
        n = totals[0] if self.observed is None else totals[1]
        return jnp.log(totals[2:] + self.pseudo_count) - jnp.log(
            jnp.maximum(n, 1e-300) * self.bin_width
        )

    @property
    def label(self):
        return f"smoothed ln P(mu) at {len(self.points)} points, offset {float(self.offset):+.4g}"

    def at(self, offset) -> CurveStatistic:
        """The same statistic at another offset."""
        return eqx.tree_at(lambda s: s.offset, self, jnp.asarray(offset, float))

    def for_slope(self) -> CurveStatistic:
        """The statistic whose derivative in the offset stands for this one's: the same, with a
        kernel at least `bin_width / 2` wide. A narrow kernel (a hard histogram's, `CurveTarget`'s
        `binning="histogram"`) makes ln P nearly a step function of c, whose exact derivative
        counts only the few events within h of a bin edge; the wider kernel's derivative is that
        of the curve smoothed over c on the scale of the offset's error, and it is the offset's
        column of the Jacobian in the fit's Gauss-Newton steps and errors (the offset search
        itself uses values only, `_offset.py`)."""
        if self.kernel_width >= 0.5 * self.bin_width:
            return self
        return CurveStatistic(
            points=self.points,
            bin_width=self.bin_width,
            bandwidth=None,
            pseudo_count=self.pseudo_count,
            observed=self.observed,
            offset=self.offset,
        )


@dataclasses.dataclass(frozen=True)
class EventGroups:
    """The magnitudes of one parameter set of a run, one row per realization (padded with zero
    weights to a power of two, so few shapes are compiled).

    **Fields:** `mu`, `weights`: shape (realizations, width); `cycles`: loading cycles observed;
    `floor`: the smallest magnitude an event can have, ln of the slip threshold dx_min (an event
    holds at least one point that moved more than dx_min), or -inf where unknown.
    """

    mu: np.ndarray
    weights: np.ndarray
    cycles: float
    floor: float = -math.inf

    @classmethod
    def of_run(cls, run: EnsembleRun, ensemble: Ensemble, param_index: int = 0) -> EventGroups:
        groups = [run.mu_of(param_index, r) for r in range(run.realizations)]
        plan = ensemble.plan
        v = float(np.min(np.asarray(run.params.v)))
        threshold = plan.event_options.threshold_factor * v * plan.dt * plan.integrator.sample_every
        return cls.of_groups(groups, run.steps / ensemble.cycle_steps, math.log(threshold))

    @classmethod
    def of_groups(cls, groups, cycles: float = 1.0, floor: float = -math.inf) -> EventGroups:
        width = max([len(g) for g in groups] + [1])
        width = 1 << (width - 1).bit_length()
        mu = np.zeros((len(groups), width))
        weights = np.zeros_like(mu)
        for i, g in enumerate(groups):
            mu[i, : len(g)] = g
            weights[i, : len(g)] = 1.0
        return cls(mu, weights, float(cycles), float(floor))

    @classmethod
    def pool(cls, items) -> EventGroups:
        """The events of several runs of the same realizations together (each realization's
        events of every run in its row; the cycles add up)."""
        items = list(items)
        rows = [
            np.concatenate([g.mu[r, g.weights[r] > 0] for g in items])
            for r in range(items[0].mu.shape[0])
        ]
        return cls.of_groups(rows, sum(g.cycles for g in items), min(g.floor for g in items))

    @property
    def n_events(self) -> int:
        return int(self.weights.sum())

    def mu_range(self) -> tuple[float, float]:
        """Smallest and largest magnitude (model units); (nan, nan) without events."""
        mu = self.mu[self.weights > 0]
        return (float(mu.min()), float(mu.max())) if mu.size else (math.nan, math.nan)

    def pooled(self) -> np.ndarray:
        return self.mu[self.weights > 0]


def _value_and_variance(statistic: CurveStatistic, mu, weights, cycles):
    per_group = jax.vmap(lambda m, w: statistic.summaries(m, w, cycles))(mu, weights)  # (R, k)
    totals = per_group.sum(axis=0)
    value = statistic.finalize(totals)
    gradient = jax.jacfwd(statistic.finalize)(totals)  # (n, k)
    r = mu.shape[0]
    deviation = (per_group - per_group.mean(axis=0)) @ gradient.T  # (R, n)
    variance = jnp.sum(deviation**2, axis=0) * r / max(r - 1, 1)
    return value, variance


@eqx.filter_jit
def _covariance(statistic: CurveStatistic, mu, weights, cycles):
    """The delta-method covariance of ln P between the curve's points (the diagonal is
    `_value_and_variance`'s variance): a realization whose potential has its own density
    shifts or tilts many points at once, so the model's errors are correlated."""
    per_group = jax.vmap(lambda m, w: statistic.summaries(m, w, cycles))(mu, weights)
    gradient = jax.jacfwd(statistic.finalize)(per_group.sum(axis=0))
    r = mu.shape[0]
    deviation = (per_group - per_group.mean(axis=0)) @ gradient.T  # (R, n)
    return deviation.T @ deviation * r / max(r - 1, 1)


def model_covariance(statistic: AbstractStatistic, groups: EventGroups) -> np.ndarray:
    """The covariance (n, n) of a statistic of the groups' events between its values, from the
    scatter of the realizations (delta method, as `value_and_variance`)."""
    if isinstance(statistic, CurveStatistic):
        return np.asarray(
            _covariance(
                statistic,
                jnp.asarray(groups.mu),
                jnp.asarray(groups.weights),
                jnp.asarray(groups.cycles),
            )
        )
    _, deviation = _realization_deviations(statistic, groups)
    r = deviation.shape[0]
    return deviation.T @ deviation * r / max(r - 1, 1)


@eqx.filter_jit
def _values_at(statistic, offsets, mu, weights, cycles):
    def one(offset):
        return _value_and_variance(statistic.at(offset), mu, weights, cycles)

    return jax.lax.map(one, offsets, batch_size=_MAP_BATCH)


@eqx.filter_jit
def _value_slope(statistic, mu, weights, cycles):
    smooth = statistic.for_slope()

    def value(offset):
        return _value_and_variance(smooth.at(offset), mu, weights, cycles)

    (v, var), (slope, _) = jax.jvp(value, (statistic.offset,), (jnp.ones_like(statistic.offset),))
    if smooth is not statistic:
        v, var = _value_and_variance(statistic, mu, weights, cycles)
    return v, var, slope


def curve_values(
    statistic: CurveStatistic, groups: EventGroups, offsets
) -> tuple[np.ndarray, np.ndarray]:
    """ln P at every point for each offset, and its sampling variance: shape (offsets, points)."""
    offsets = np.atleast_1d(np.asarray(offsets, float))
    value, variance = _values_at(
        statistic,
        jnp.asarray(offsets),
        jnp.asarray(groups.mu),
        jnp.asarray(groups.weights),
        jnp.asarray(groups.cycles),
    )
    return np.asarray(value), np.asarray(variance)


def curve_value_and_slope(
    statistic: CurveStatistic, groups: EventGroups
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ln P at the statistic's offset, its sampling variance and `d ln P / dc`: exact, of the
    statistic itself, or of its `for_slope()` version where its kernel is narrower than
    `bin_width / 2`."""
    value, variance, slope = _value_slope(
        statistic, jnp.asarray(groups.mu), jnp.asarray(groups.weights), jnp.asarray(groups.cycles)
    )
    return np.asarray(value), np.asarray(variance), np.asarray(slope)


def value_and_variance(
    statistic: AbstractStatistic, groups: EventGroups
) -> tuple[np.ndarray, np.ndarray]:
    """Any statistic of the groups' events (pooled) and its delta-method sampling variance over
    realizations (module docstring), both flattened."""
    value, deviation = _realization_deviations(statistic, groups)
    r = deviation.shape[0]
    return value, np.sum(deviation**2, axis=0) * r / max(r - 1, 1)


def _realization_deviations(
    statistic: AbstractStatistic, groups: EventGroups
) -> tuple[np.ndarray, np.ndarray]:
    """The statistic of the pooled events (flattened) and each realization's linearized
    deviation from it, (R, n): the delta method's ingredients."""
    rows = [groups.mu[r, groups.weights[r] > 0] for r in range(groups.mu.shape[0])]
    per_group = statistic.group_summaries(rows, groups.cycles)  # (R, k)
    value, jacobian = statistic.finalize_with_jacobian(per_group.sum(axis=0))
    value = np.atleast_1d(value).reshape(-1)
    jacobian = np.asarray(jacobian).reshape(value.size, -1)
    return value, (per_group - per_group.mean(axis=0)) @ jacobian.T
