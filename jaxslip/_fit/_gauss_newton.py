r"""Damped Gauss-Newton steps for a loss that is a sum of squares measured with noise.

The loss of a fit is `chi^2 = sum_ij w_ij r_ij^2` (residuals `r = S(p) - y`, weights from the
target's and the model's variances), and every step of a fit has an estimate of the Jacobian
`J = dS/dp` in p = (ln theta, c). Adam follows the sign of a noisy gradient with steps of a fixed
size (a random walk where the gradient is mostly noise); Gauss-Newton takes the step to the
minimum of the local quadratic model instead,

$$(F + \lambda\,\mathrm{diag} F)\,\delta = -J^T W r, \qquad F = J^T W J,$$

whose size follows the residuals. Three things make it robust to the estimator's noise:

- the residuals are those of the model's events of the last `window` steps together (the fit's
  realizations over all those steps' cycles, `EventGroups.pool`), moved from the steps' mean
  ln theta to the current one with the Jacobian (`r + J (z - mean z)`): one step's ensemble
  holds few events in the tail of a curve, where ln of a small count is biased (and the
  pseudo-count with it) and noisy, and a fit to single steps inherits that bias;

- the Jacobian is the **elementwise median of the last `window` steps' estimates** (the gradient
  estimator's errors are heavy-tailed: one step's entry can be off by orders of magnitude, and a
  median ignores it where a mean follows it), while the residuals are the current step's;
- the step is **clipped to `max_step`** in ln theta (a trust region, the direction kept), so a
  parameter the data barely determine (small F) cannot jump across the box.

A free magnitude offset is a column of J with its exact slope: the joint solve moves theta along
the profile `min_c chi^2` (the offset itself is re-fitted exactly on every step's events).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ._curve_statistic import EventGroups
from ._evaluation import evaluate, fit_offset


@dataclasses.dataclass(frozen=True)
class GaussNewton:
    r"""The fit's Gauss-Newton optimizer (pass as `jaxslip.fit(..., optimizer=GaussNewton())`).

    **Fields:**

    - `max_step`: the largest change of any ln theta in one step (0.15: 16 %).
    - `damping`: the Levenberg-Marquardt factor lambda (`F + lambda diag F`).
    - `window`: the Jacobian is the elementwise median of the last `window` steps' estimates.
    """

    max_step: float = 0.15
    damping: float = 0.1
    window: int = 6

    __name__ = "gauss-newton"

    def __post_init__(self):
        if not (math.isfinite(self.max_step) and self.max_step > 0):
            raise ValueError(f"GaussNewton(max_step={self.max_step}) must be positive")
        if not (math.isfinite(self.damping) and self.damping >= 0):
            raise ValueError(f"GaussNewton(damping={self.damping}) must be >= 0")
        if not (isinstance(self.window, int) and self.window >= 1):
            raise ValueError(f"GaussNewton(window={self.window!r}) must be a positive integer")

    @property
    def description(self) -> str:
        return (
            f"gauss-newton(max_step={self.max_step:g}, damping={self.damping:g}, "
            f"window={self.window})"
        )

    def step(self, residuals, weights, jacobian_history, offset_slopes, shift=None) -> np.ndarray:
        """The step in ln theta.

        **Arguments:** per target, `residuals` (n_i,) and `weights` (n_i,); `jacobian_history`:
        one entry per past step (the newest last), each a list over targets of (n_i, P)
        Jacobians in ln theta; `offset_slopes`: per target (n_i,) d value / dc, or None when no
        offset is free; `shift` (P,): where the current ln theta lies from the point the
        residuals were measured at (they are moved there with the Jacobian, `r + J shift`).
        """
        recent = jacobian_history[-self.window :]
        n_theta = np.asarray(recent[-1][0]).reshape(len(residuals[0]), -1).shape[1]
        size = n_theta + (offset_slopes is not None)
        fisher = np.zeros((size, size))
        gradient = np.zeros(size)
        for i, (r, w) in enumerate(zip(residuals, weights)):
            r = np.asarray(r, float).reshape(-1)
            w = np.asarray(w, float).reshape(-1)
            stacked = np.stack(
                [np.asarray(step[i], float).reshape(r.size, n_theta) for step in recent]
            )
            jac = np.median(stacked, axis=0)
            if shift is not None:
                r = r + jac @ np.asarray(shift, float)
            if offset_slopes is not None:
                jac = np.concatenate(
                    [jac, np.asarray(offset_slopes[i], float).reshape(-1, 1)], axis=1
                )
            good = np.isfinite(r) & np.isfinite(w) & np.all(np.isfinite(jac), axis=1)
            jac, r, w = jac[good], r[good], w[good]
            fisher += jac.T @ (jac * w[:, None])
            gradient += jac.T @ (w * r)
        diagonal = np.diag(fisher).copy()
        scale = max(float(diagonal.max(initial=0.0)), 1e-300)
        # damping, and a floor for a column that is all zeros (that parameter does not move)
        lhs = fisher + np.diag(self.damping * diagonal + 1e-12 * scale)
        try:
            delta = -np.linalg.solve(lhs, gradient)
        except np.linalg.LinAlgError:
            return np.zeros(n_theta)
        delta = delta[:n_theta]
        if not np.all(np.isfinite(delta)):
            return np.zeros(n_theta)
        largest = float(np.max(np.abs(delta), initial=0.0))
        if largest > self.max_step:
            delta = delta * (self.max_step / largest)
        return delta

    def pooled_step(
        self, targets, offset_bounds, recent, jacobian_history, z, offset
    ) -> np.ndarray:
        """The step from the events of the last `window` steps pooled (the module docstring).

        **Arguments:** `targets`; `offset_bounds` (the free offsets' shared bounds, or None);
        `recent`: per finite step, the newest last, `(z, events)` with `events[i]` the
        `EventGroups` target i was compared with; `jacobian_history` (as `step`'s); `z`, the
        current ln theta; `offset`, the current free offset (None: no offset is free).
        """
        recent = recent[-self.window :]
        pooled = [
            EventGroups.pool([groups[i] for _, groups in recent]) for i in range(len(targets))
        ]
        if offset is not None:
            offset = fit_offset(targets, pooled, offset_bounds, offset)
        evaluations = [evaluate(t, pooled[i], offset) for i, t in enumerate(targets)]
        squares = [e.least_squares(t) for e, t in zip(evaluations, targets)]
        slopes = [e.offset_slope for e in evaluations] if offset is not None else None
        shift = z - np.mean([past for past, _ in recent], axis=0)
        return self.step(
            [r for r, _ in squares], [w for _, w in squares], jacobian_history, slopes, shift
        )
