"""The targets of a fit against the model's events at one parameter set: values, sampling
variances, the exact slopes in the magnitude offset, the chi^2 and its gradient, the overlap
checks, and the weights of the final covariance."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from ._comparison import FreeOffset
from ._curve_statistic import EventGroups, curve_value_and_slope, value_and_variance
from ._offset import OffsetCurve, best_offset, describe_overlap, points_inside
from ._targets import AbstractTarget, BTarget, CurveTarget, target_chi2


@dataclasses.dataclass(frozen=True)
class Evaluation:
    """One target against one set of model events.

    **Fields:** `value`, `variance` (flattened); `offset_slope` (d value / dc, zeros where the
    offset is not free); `offset` (the one used; None for a b); `points_inside`; `shape` (the
    statistic's own shape).
    """

    value: np.ndarray
    variance: np.ndarray
    offset_slope: np.ndarray
    offset: float | None
    points_inside: int | None
    shape: tuple[int, ...]

    def chi2(self, target: AbstractTarget) -> float:
        return float(_chi2(target, self.shape, self.value, self.variance))

    def chi2_gradient(self, target: AbstractTarget) -> np.ndarray:
        """d chi^2 / d value (the model's variance held fixed), flattened."""
        return np.asarray(
            jax.grad(lambda v: _chi2(target, self.shape, v, self.variance))(jnp.asarray(self.value))
        )

    def least_squares(self, target: AbstractTarget) -> tuple[np.ndarray, np.ndarray]:
        """The residuals `r` and weights `w` with `chi2 = sum w r^2` (flattened); a target
        that is not a sum of squares (a user's own `loss`) raises TypeError."""
        if isinstance(target, CurveTarget):
            residual = self.value - np.asarray(target.log_density, float)
            weight = (
                np.ones_like(residual)
                if target.sigma is None
                else 1.0 / (np.asarray(target.sigmas, float) ** 2 + self.variance)
            )
        elif isinstance(target, BTarget):
            residual = self.value - target.b
            weight = (
                np.ones_like(residual)
                if target.sigma is None
                else 1.0 / (target.sigma**2 + self.variance)
            )
        else:
            raise TypeError(
                f"{type(target).__name__} is not a least-squares target (a b or a "
                "curve); fit it with an optax optimizer instead of GaussNewton"
            )
        return np.asarray(residual, float).reshape(-1), np.asarray(weight, float).reshape(-1)


def _chi2(target, shape, value, variance):
    return jnp.sum(target_chi2(target, jnp.reshape(value, shape), jnp.reshape(variance, shape)))


def evaluate(target: AbstractTarget, groups: EventGroups, offset: float | None) -> Evaluation:
    """`target` against `groups`; a curve with a free offset is compared at `offset`."""
    if isinstance(target, CurveTarget):
        c = target.magnitude_offset
        if isinstance(c, FreeOffset):
            assert offset is not None  # fit_offset gives a number when a curve's offset is free
            c = offset
        value, variance, slope = curve_value_and_slope(target.statistic_at(c), groups)
        if not target.free_offset:
            slope = np.zeros_like(slope)
        return Evaluation(
            value, variance, slope, float(c), points_inside(target, groups, c), (len(target.mu),)
        )
    value, variance = value_and_variance(target.statistic, groups)
    shape = () if value.size == 1 else (value.size,)
    return Evaluation(value, variance, np.zeros_like(value), None, None, shape)


def shared_offset_bounds(targets) -> tuple[float, float] | None:
    """The intersection of the bounds of every free offset (None: unbounded)."""
    lo, hi, bounded = -math.inf, math.inf, False
    for t in targets:
        c = t.magnitude_offset if isinstance(t, CurveTarget) else None
        if isinstance(c, FreeOffset) and c.bounds:
            bounded = True
            lo, hi = max(lo, c.bounds[0]), min(hi, c.bounds[1])
    if bounded and not lo < hi:
        raise ValueError(
            "the bounds of the free magnitude offsets do not overlap; one lab unit "
            "means one offset for every curve"
        )
    return (lo, hi) if bounded else None


def fit_offset(targets, groups_of, bounds, reference, weights=None) -> float | None:
    """The shared free offset minimizing the chi^2 at the given events (None: no free offset).
    `groups_of[i]` are the events target i is compared with; `weights[i]`, if given, fixed
    weights of its points."""
    free = [i for i, t in enumerate(targets) if isinstance(t, CurveTarget) and t.free_offset]
    if not free:
        return None
    curves = [OffsetCurve(targets[i], groups_of[i]) for i in free]
    chosen = None if weights is None else [weights[i] for i in free]
    return best_offset(curves, bounds, reference, chosen)


def check_overlap(targets, groups_of, offset, evaluations) -> list[str]:
    """Refuse a curve with fewer than two points inside the model's events after the offset;
    returns notes for curves only partly inside, or compared with no events at all."""
    notes = []
    for i, (target, evaluation) in enumerate(zip(targets, evaluations)):
        inside = evaluation.points_inside
        if inside is None:
            continue
        name = target.name or "the curve"
        if groups_of[i].n_events == 0:
            notes.append(
                f"the model made no events to compare {name} with at some point of the "
                "fit; use more realizations or cycles"
            )
            continue
        what = describe_overlap(target, groups_of[i], evaluation.offset)
        if inside < 2:
            hint = (
                ""
                if target.free_offset
                else "; fit the offset (jaxslip.FreeOffset(), --magnitude-offset free) or give "
                "the right one"
            )
            raise ValueError(
                f"the curve does not overlap the model's range after the offset: {what}{hint}"
            )
        if inside < len(target.mu):
            notes.append(
                f"{len(target.mu) - inside} of the {len(target.mu)} points of "
                f"{name} lie outside the range of the model's "
                f"events at the fit ({what}); there the model's ln P is its pseudo-count"
            )
    return notes


def covariance_weights(targets, evaluations, n_parameters: int) -> list[np.ndarray]:
    """Per target, 1 / variance of each residual for the covariance (`_uncertainty.py`)."""
    total = sum(e.value.size for e in evaluations)
    out = []
    for target, e in zip(targets, evaluations):
        if isinstance(target, CurveTarget) and (sigmas := target.sigmas) is not None:
            out.append(1.0 / (sigmas**2 + e.variance))
        elif isinstance(target, CurveTarget):
            residual = e.value - np.asarray(target.log_density)
            dof = max(e.value.size - n_parameters * e.value.size / total, 1.0)
            scatter = max(float(np.sum(residual**2)) / dof, float(np.mean(e.variance)))
            out.append(np.full(e.value.size, 1.0 / scatter))
        elif isinstance(target, BTarget) and target.sigma is not None:
            out.append(1.0 / (target.sigma**2 + e.variance))
        else:
            with np.errstate(divide="ignore"):
                out.append(1.0 / e.variance)
    return out


def has_uncertainty(target) -> bool:
    """Whether a target states its own errors (its chi^2 then counts towards the misfit test)."""
    return isinstance(target, (CurveTarget, BTarget)) and target.sigma is not None
