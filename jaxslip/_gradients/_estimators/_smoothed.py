r"""Gaussian-smoothing gradient: unbiased for the smoothed objective, with antithetic pairs.

The statistic S(theta) of an ensemble is discontinuous in theta realization by realization, but its
Gaussian smoothing

$$S_\sigma(\theta) = \mathbb{E}_{\varepsilon \sim N(0, I)}\, S(\theta + \sigma \circ \varepsilon)$$

is smooth, and Stein's identity gives its gradient without differentiating S:

$$\partial_p S_\sigma(\theta) = \frac{1}{\sigma_p}\,\mathbb{E}\left[
    \tfrac12 \big(S(\theta + \sigma\circ\varepsilon) - S(\theta - \sigma\circ\varepsilon)\big)
    \varepsilon_p\right].$$

`Smoothed` draws M directions, runs the 2M sets `theta +/- sigma o eps_m` (antithetic: the
constant and every even term of S cancel) and the centre in one batched run from one snapshot with
the same realizations (common random numbers), so each pair differs by the parameters only. With
`sigma_p = scale * theta_p` the smoothing is relative.

**Control variate.** A single direction also picks up the other parameters' slopes,
`eps eps^T grad S`, whose mean is `grad S` but whose spread dominates with few directions. Each
direction's estimate `G_m = y_m eps_m` (y_m the half difference) is corrected by
`(eps_m eps_m^T - I) G_{-m}`, with `G_{-m}` the least-squares slope of the *other* directions'
half differences on their eps (needs M - 1 >= the number of parameters; else their mean estimate).
The correction has mean zero because eps_m is independent of G_{-m}, so the estimator stays
unbiased for grad S_sigma; for a linear S without noise it is exact.

Errors: a bootstrap over realizations, paired over all sets, with the directions held fixed. The
directions are not resampled too: every half difference already holds the realizations' noise,
so resampling both counted that noise twice (docs/gradients.md, "Over five seeds": at 20 pairs
the errors came out about 1.4x too wide with both, calibrated with the realizations alone),
while the spread that the directions add on their own, the `(eps eps^T - I) grad S` term, is
what the control variate removes (exactly, for a linear S). With few pairs per parameter it
removes too little: at 4 pairs for 4 parameters these errors are about 2x too small (the same
record), so use many pairs, or `CentralDifferences` at that cost.
"""

from __future__ import annotations

import time

import equinox as eqx
import numpy as np

from .._ensemble import Ensemble
from .._ensemble_statistics import AbstractStatistic
from ._base import (
    AbstractGradientEstimator,
    GradientEstimate,
    bootstrap_picks,
    check_names,
    count_events,
    nan_std,
    paired_correlations,
    parameter_sets,
    resampled_totals,
    resolve_theta,
    set_summaries,
)


def _leave_one_out_slopes(y: np.ndarray, eps: np.ndarray) -> np.ndarray:
    """Least-squares slopes of y on eps leaving each direction out in turn, (batch, M, *out, P),
    from one fit by the exact deletion identity beta_{-m} = beta - (E^T E)^{-1} e_m r_m / (1 - h_m)
    (r the residuals, h the leverages)."""
    inverse = np.linalg.pinv(eps.T @ eps)  # (P, P); pinv: resampled directions may repeat
    beta = np.einsum("pq,mq,bm...->b...p", inverse, eps, y)  # (batch, *out, P)
    fitted = np.einsum("mp,b...p->bm...", eps, beta)
    residual = y - fitted  # (batch, M, *out)
    leverage = np.einsum("mp,pq,mq->m", eps, inverse, eps)
    with np.errstate(divide="ignore", invalid="ignore"):  # h_m = 1: no fit without m (nan)
        step = (eps @ inverse) / (1.0 - leverage)[:, None]  # (M, P): (E^T E)^{-1} e_m / (1-h_m)
    ones = (1,) * (y.ndim - 2)
    with np.errstate(invalid="ignore"):
        return beta[:, None] - residual[..., None] * step.reshape(
            (1,) + step.shape[:1] + ones + step.shape[1:]
        )


def smoothed_gradient(
    half_differences: np.ndarray, directions: np.ndarray, control_variate: bool
) -> np.ndarray:
    """Gradient in units of sigma from the half differences and the directions.

    **Arguments:** `half_differences`: y of shape (batch, M, *out); `directions`: eps (M, P);
    `control_variate`: apply the leave-one-out correction.

    **Returns:** shape (batch, *out, P).
    """
    y = np.asarray(half_differences, float)
    eps = np.asarray(directions, float)
    n_dir, n_par = eps.shape
    ones = (1,) * (y.ndim - 2)
    g = y[..., None] * eps.reshape((1, n_dir) + ones + (n_par,))  # G_m: (batch, M, *out, P)
    if not control_variate or n_dir < 2:
        return g.mean(axis=1)
    others = (
        _leave_one_out_slopes(y, eps)
        if n_dir - 1 >= n_par
        else ((g.sum(axis=1, keepdims=True) - g) / (n_dir - 1))
    )  # G_{-m}: the other directions'
    outer = eps[:, :, None] * eps[:, None, :] - np.eye(n_par)  # eps eps^T - I: (M, P, P)
    outer = outer.reshape((1, n_dir) + ones + (n_par, n_par))
    correction = np.einsum("...q,...pq->...p", others, outer)
    return (g - correction).mean(axis=1)


class Smoothed(AbstractGradientEstimator):
    r"""Antithetic Gaussian-smoothing gradient with common random numbers and a leave-one-out
    control variate; unbiased for the gradient of the smoothed statistic S_sigma.

    **Arguments:**

    - `scale`: relative smoothing scale, `sigma_p = scale * theta_p` (default 0.1, the scale of the
      validation in docs/gradients.md). The estimate is the gradient of S smoothed over this scale, not
      of S at a point: S_sigma's gradient differs from the local slope by O(scale^2) times the
      third derivative. b is far from linear over tens of percent of the parameters (it rises and
      falls again with k), and at scale 0.2 the smoothed gradients came out 0.3-0.6 times the
      finite-difference slopes; at 0.1 they did not.
    - `n_directions`: antithetic pairs M (2M + 1 parameter sets per estimate; default 20). With
      common random numbers the spread over the directions, not the realizations, dominates the
      error, so more directions on fewer realizations are the better buy.
    - `control_variate`: apply the leave-one-out correction (module docstring).
    - `n_bootstrap`: bootstrap resamples of the realizations (the directions held fixed).

    **Diagnostics:** `scale`, `sigma` (absolute smoothing scale per parameter), `directions`,
    `half_differences`, `paired_correlation` (median over pairs of the correlation across
    realizations of the per-realization statistic at theta + sigma eps and theta - sigma eps),
    `events_per_set`.
    """

    scale: float = eqx.field(static=True, default=0.1)
    n_directions: int = eqx.field(static=True, default=20)
    control_variate: bool = eqx.field(static=True, default=True)
    n_bootstrap: int = eqx.field(static=True, default=200)

    def __check_init__(self):
        if not 0 < self.scale < 0.3:
            raise ValueError(
                f"scale={self.scale} must lie in (0, 0.3) (relative smoothing); "
                "larger scales put perturbed parameters near zero"
            )
        if not (isinstance(self.n_directions, int) and self.n_directions >= 2):
            raise ValueError(f"n_directions={self.n_directions!r} must be an integer >= 2")
        if self.n_bootstrap < 2:
            raise ValueError(f"n_bootstrap={self.n_bootstrap} must be >= 2")

    @property
    def description(self):
        cv = ", control variate" if self.control_variate else ""
        return (
            f"Gaussian smoothing (scale {100 * self.scale:g}% of theta, "
            f"{self.n_directions} antithetic pairs{cv}, common random numbers)"
        )

    def estimate(
        self,
        statistic: AbstractStatistic,
        ensemble: Ensemble,
        names=("s1", "s2", "k", "gamma"),
        theta=None,
        *,
        seed=0,
        progress=False,
    ):
        start = time.perf_counter()
        names = check_names(names)
        theta0 = resolve_theta(ensemble, names, theta)
        sigma = self.scale * np.abs(theta0)
        if np.any(sigma == 0):
            zero = [n for n, s in zip(names, sigma) if s == 0]
            raise ValueError(f"relative smoothing needs nonzero parameters; {zero} are 0")
        rng = np.random.default_rng(seed)
        eps = rng.standard_normal((self.n_directions, len(names)))
        thetas = np.concatenate([theta0[None], theta0 + sigma * eps, theta0 - sigma * eps])
        run = ensemble.run(parameter_sets(ensemble, names, thetas), progress=progress)
        summaries = set_summaries(statistic, run, ensemble.cycle_steps)  # (S, R, k)
        m = self.n_directions
        plus, minus = slice(1, 1 + m), slice(1 + m, 1 + 2 * m)

        def gradient_of(values, directions):  # values (B, S, *out); nan where S is undefined
            with np.errstate(invalid="ignore"):
                half = 0.5 * (values[:, plus] - values[:, minus])
                return smoothed_gradient(half, directions, self.control_variate) / sigma

        values = statistic.finalize_many(summaries.sum(axis=1))  # (S, *out)
        gradient = gradient_of(values[None], eps)[0]
        picks = bootstrap_picks(rng, self.n_bootstrap, ensemble.realizations)
        boot_values = statistic.finalize_many(resampled_totals(summaries, picks))  # (B, S, *out)
        stderr = nan_std(gradient_of(boot_values, eps))
        per_realization = statistic.finalize_many(summaries)  # (S, R, *out)
        correlation = None
        if per_realization.ndim == 2:
            pairs = np.array(
                [paired_correlations(per_realization, 1 + i, [1 + m + i])[0] for i in range(m)]
            )
            correlation = (
                float(np.median(pairs[np.isfinite(pairs)])) if np.isfinite(pairs).any() else None
            )
        with np.errstate(invalid="ignore"):
            half_differences = 0.5 * (values[plus] - values[minus])
        diagnostics = {
            "scale": self.scale,
            "sigma": sigma,
            "directions": eps,
            "half_differences": half_differences,
            "paired_correlation": correlation,
            "events_per_set": np.array([count_events(run, s) for s in range(len(thetas))]),
            "n_sets": len(thetas),
        }
        member_steps = run.n_param_sets * run.realizations * (run.relax_steps + run.steps)
        return GradientEstimate(
            names=names,
            theta=theta0,
            value=values[0],
            value_stderr=nan_std(boot_values[:, 0]),
            gradient=gradient,
            stderr=stderr,
            estimator=self.description,
            diagnostics=diagnostics,
            n_events=count_events(run, 0),
            member_steps=member_steps,
            wall_time=time.perf_counter() - start,
            snapshot=run.snapshot_of(0),
            run=run,
        )
