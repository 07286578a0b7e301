"""The fit's first stage: every argument checked, before any simulation starts, into a
`FitProblem` (the targets, their ensembles, the fitted names, the optimizer and estimator, the box
in ln theta and the start point)."""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import numpy as np

from ..._gradients import AbstractGradientEstimator, check_names, default_estimator, resolve_theta
from .._comparison import OFFSET_NAME
from .._ensembles import as_targets, match_ensembles
from .._evaluation import shared_offset_bounds
from .._gauss_newton import GaussNewton
from .._targets import BTarget, CurveTarget

if TYPE_CHECKING:
    import optax

DEFAULT_BOUNDS = {
    "s1": (1.0, 400.0),
    "s2": (1.0, 200.0),
    "k": (10.0, 2000.0),
    "gamma": (0.2, 20.0),
    "d": (5.0, 500.0),
}


@dataclasses.dataclass(frozen=True, eq=False)
class FitProblem:
    """A fit's checked arguments.

    **Fields:** `targets`; `ensembles` (one per target, prepared at its settings); `names` (the
    fitted model parameters; empty when only a free offset is fitted); `optimizer`
    (`GaussNewton` or an optax optimizer); `estimator`; `steps` (optimizer steps, 0 when no
    model parameter is fitted); `box` (`{name: (lo, hi)}`) and `lower`, `upper` (the same in
    ln theta); `theta0`, `z0` (the start, z0 = ln theta0 clipped to the box); `offset_bounds`
    (the shared bounds of the free offsets, or None); `free` (whether an offset is fitted);
    `average_last`; `final_cycles` (None: as many as the averaged steps saw).
    """

    targets: tuple
    ensembles: tuple
    names: tuple[str, ...]
    optimizer: GaussNewton | optax.GradientTransformation
    estimator: AbstractGradientEstimator
    steps: int
    box: dict
    lower: np.ndarray
    upper: np.ndarray
    theta0: np.ndarray
    z0: np.ndarray
    offset_bounds: tuple[float, float] | None
    free: bool
    average_last: float
    final_cycles: float | None

    @property
    def newton(self) -> bool:
        return isinstance(self.optimizer, GaussNewton)

    def clip(self, z: np.ndarray) -> np.ndarray:
        """z projected onto the box."""
        return np.clip(z, self.lower, self.upper)


def prepare(
    targets,
    ensembles,
    names,
    init,
    *,
    optimizer,
    estimator,
    steps,
    bounds,
    average_last,
    final_cycles,
) -> FitProblem:
    """Check `jaxslip.fit`'s arguments (see there) and resolve their defaults; raises ValueError
    or TypeError with what to change."""
    targets = as_targets(targets)
    optimizer = GaussNewton() if optimizer is None else optimizer
    if isinstance(optimizer, GaussNewton):
        bad = [t for t in targets if not isinstance(t, (CurveTarget, BTarget))]
        if bad:
            raise TypeError(
                f"GaussNewton needs least-squares targets (b values, curves); "
                f"{type(bad[0]).__name__} is not one: pass an optax optimizer"
            )
    names = tuple(names)
    free = any(isinstance(t, CurveTarget) and t.free_offset for t in targets)
    if OFFSET_NAME in names:
        raise ValueError(
            f"{OFFSET_NAME} is not a model parameter: it is fitted when a curve's "
            "magnitude_offset is jaxslip.FreeOffset()"
        )
    if names or not free:
        names = check_names(names)
    ensembles = match_ensembles(targets, ensembles, names)
    if not (isinstance(steps, int) and steps >= 1):
        raise ValueError(f"steps={steps!r} must be a positive integer")
    if not 0 < average_last <= 1:
        raise ValueError(f"average_last={average_last} must lie in (0, 1]")
    if final_cycles is not None and not (math.isfinite(final_cycles) and final_cycles > 0):
        raise ValueError(f"final_cycles={final_cycles} must be a positive number of cycles")
    estimator = default_estimator() if estimator is None else estimator
    if not isinstance(estimator, AbstractGradientEstimator):
        raise TypeError(f"estimator must be a jaxslip gradient estimator, got {estimator!r}")
    box = _bounds(names, bounds)
    offset_bounds = shared_offset_bounds(targets)
    theta0 = resolve_theta(ensembles[0], names, init) if names else np.zeros(0)
    lower = np.log([box[n][0] for n in names])
    upper = np.log([box[n][1] for n in names])
    z0 = np.clip(np.log(theta0), lower, upper) if names else np.zeros(0)
    return FitProblem(
        targets=targets,
        ensembles=ensembles,
        names=names,
        optimizer=optimizer,
        estimator=estimator,
        steps=steps if names else 0,
        box=box,
        lower=lower,
        upper=upper,
        theta0=theta0,
        z0=z0,
        offset_bounds=offset_bounds,
        free=free,
        average_last=average_last,
        final_cycles=final_cycles,
    )


def _bounds(names, bounds) -> dict:
    extra = set(bounds or {}) - set(names)
    if extra:
        raise ValueError(f"bounds name {sorted(extra)}, which are not fitted ({', '.join(names)})")
    out = {}
    for n in names:
        lo, hi = (bounds or {}).get(n, DEFAULT_BOUNDS[n])
        if not (0 < lo < hi and math.isfinite(hi)):
            raise ValueError(f"bounds for {n} must satisfy 0 < lo < hi, got ({lo}, {hi})")
        out[n] = (float(lo), float(hi))
    return out
