r"""The reference gradient: regression finite differences with common random numbers.

For each parameter p, the statistic S is measured at `n_points` values
`theta_p (1 + span * x_j)`, `x_j` evenly spaced in [-1, 1] (the centre is shared by all
parameters), every set run from the same snapshot with the same realizations. The derivative is the
slope of the least-squares line through the points,

$$\hat g_p = \frac{\sum_j (\theta_{p,j} - \bar\theta_p)(S_j - \bar S)}
                  {\sum_j (\theta_{p,j} - \bar\theta_p)^2},$$

exact for a quadratic S (the design is symmetric), so curvature does not bias it; the fitted
quadratic term is reported as a linearity check. The standard error comes from a bootstrap over
realizations paired across all sets (`_base.py`).

This costs `1 + len(names) (n_points - 1)` parameter sets and measures the derivative of the
*ensemble mean* directly; it is what every other estimator is validated against.
`CentralDifferences` is its three-point case (`2 P + 1` sets).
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


def _slopes(x: np.ndarray, y: np.ndarray):
    """x: (points,); y: (B, points, *out) -> slope and quadratic coefficient, (B, *out)."""
    xc = x - x.mean()
    shape = (1, -1) + (1,) * (y.ndim - 2)
    xc_b = xc.reshape(shape)
    yc = y - y.mean(axis=1, keepdims=True)
    slope = np.sum(xc_b * yc, axis=1) / np.sum(xc**2)
    design = np.stack([np.ones_like(x), xc, xc**2], axis=1)  # (points, 3)
    pinv = np.linalg.pinv(design)  # (3, points)
    quadratic = np.tensordot(pinv[2], y, axes=([0], [1]))
    return slope, quadratic


class FiniteDifferences(AbstractGradientEstimator):
    r"""Regression finite differences over `n_points` per parameter, common random numbers,
    paired bootstrap over realizations (the reference of the validation).

    **Arguments:**

    - `n_points`: points per parameter including the centre, odd, >= 3 (5-7 recommended).
    - `span`: relative half-width of the points, `theta (1 -/+ span)` at the ends (default 0.2:
      wide enough that the change of the statistic stands above its sampling noise).
    - `n_bootstrap`: bootstrap resamples of the realizations.

    **Diagnostics:** `offsets` (relative x_j), `values` (S at every set), `quadratic` (curvature
    term `c` of `S = a + g d + c d^2` per parameter, with `quadratic_stderr`), `paired_correlation`
    (per parameter, the median over points of the correlation across realizations of the
    per-realization statistic at the point and at the centre), `events_per_set`.
    """

    n_points: int = eqx.field(static=True, default=5)
    span: float = eqx.field(static=True, default=0.2)
    n_bootstrap: int = eqx.field(static=True, default=200)

    def __check_init__(self):
        if not (isinstance(self.n_points, int) and self.n_points >= 3 and self.n_points % 2 == 1):
            raise ValueError(
                f"n_points={self.n_points!r} must be an odd integer >= 3 (5-7 recommended)"
            )
        if not 0 < self.span < 1:
            raise ValueError(f"span={self.span} must lie in (0, 1), e.g. 0.2")
        if self.n_bootstrap < 2:
            raise ValueError(f"n_bootstrap={self.n_bootstrap} must be >= 2")

    @property
    def description(self):
        return (
            f"finite differences ({self.n_points} points per parameter over +/-"
            f"{100 * self.span:g}%, common random numbers, paired bootstrap)"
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
        offsets = np.linspace(-1.0, 1.0, self.n_points) * self.span
        return regression_estimate(
            statistic,
            ensemble,
            names,
            theta,
            offsets,
            n_bootstrap=self.n_bootstrap,
            seed=seed,
            progress=progress,
            description=self.description,
        )


class CentralDifferences(AbstractGradientEstimator):
    r"""Central differences with common random numbers: 2 P + 1 parameter sets per gradient.

    For each parameter p the statistic is measured at `theta_p (1 -/+ span)`, every set run from
    the same snapshot with the same realizations as the centre, and

    $$\hat g_p = \frac{S(\theta_p (1 + h)) - S(\theta_p (1 - h))}{2 h \theta_p}, \qquad
    h = \mathrm{span},$$

    exact for a quadratic S (its bias is `(h theta_p)^2 / 6` times the third derivative). It runs
    `2 P + 1` parameter sets: the centre (the run a fit needs anyway, for the statistic and the
    events at theta) and one pair per parameter. This is `FiniteDifferences(n_points=3,
    span=span)` (the same numbers), named for what it is. Errors: a bootstrap over realizations,
    paired across the sets; there is no other randomness to resample.

    **Arguments:**

    - `span`: relative half-width h (default 0.2, the reference's span, at which docs/gradients.md
      "Over five seeds" validates it: b is discontinuous realization by realization, so its
      noise grows as 1 / h, and the curvature bias, (h theta)^2 / 6 times the third derivative,
      is that of Gaussian smoothing at a relative scale h / sqrt(3), 0.115 for h = 0.2; other
      spans were not compared there).
    - `n_bootstrap`: bootstrap resamples of the realizations.

    **Diagnostics:** as `FiniteDifferences` (`values`, `quadratic`, `paired_correlation`, ...).

    **Example:**

    ```python
    import jaxslip
    ensemble = jaxslip.Ensemble.prepare(jaxslip.Params(), jaxslip.Chain(n_blocks=16),
                                        realizations=4, burn_cycles=2, relax_cycles=0.5, cycles=1)
    estimate = jaxslip.CentralDifferences().estimate(jaxslip.MaximumLikelihoodB(), ensemble,
                                                     ("k", "gamma"))
    print(estimate.gradient, estimate.stderr, estimate.diagnostics["n_sets"])  # 5 sets
    ```
    """

    span: float = eqx.field(static=True, default=0.2)
    n_bootstrap: int = eqx.field(static=True, default=200)

    def __check_init__(self):
        if not 0 < self.span < 1:
            raise ValueError(f"span={self.span} must lie in (0, 1), e.g. 0.2")
        if self.n_bootstrap < 2:
            raise ValueError(f"n_bootstrap={self.n_bootstrap} must be >= 2")

    @property
    def description(self):
        return (
            f"central differences (+/-{100 * self.span:g}% per parameter, common random numbers, "
            "paired bootstrap over realizations)"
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
        return regression_estimate(
            statistic,
            ensemble,
            names,
            theta,
            np.array([-self.span, 0.0, self.span]),
            n_bootstrap=self.n_bootstrap,
            seed=seed,
            progress=progress,
            description=self.description,
        )


def regression_estimate(
    statistic: AbstractStatistic,
    ensemble: Ensemble,
    names,
    theta,
    offsets: np.ndarray,
    *,
    n_bootstrap: int,
    seed: int,
    progress: bool,
    description: str,
) -> GradientEstimate:
    """The regression slope of the statistic over `theta_p (1 + offsets)` for each parameter p
    (the centre, offset 0, shared), one batched run from the ensemble's snapshot, with a paired
    bootstrap over realizations (see the module docstring)."""
    start = time.perf_counter()
    names = check_names(names)
    theta0 = resolve_theta(ensemble, names, theta)
    off_center = offsets[offsets != 0]
    n_params, n_points = len(names), offsets.size
    thetas = [theta0]
    index = np.zeros((n_params, n_points), np.int64)  # set of each (parameter, point)
    for p in range(n_params):
        for j, x in enumerate(offsets):
            if x == 0:
                continue
            t = theta0.copy()
            t[p] *= 1.0 + x
            index[p, j] = len(thetas)
            thetas.append(t)
    thetas = np.asarray(thetas)
    run = ensemble.run(parameter_sets(ensemble, names, thetas), progress=progress)
    summaries = set_summaries(statistic, run, ensemble.cycle_steps)  # (S, R, k)
    values = statistic.finalize_many(summaries.sum(axis=1))  # (S, *out)
    rng = np.random.default_rng(seed)
    picks = bootstrap_picks(rng, n_bootstrap, ensemble.realizations)
    boot = statistic.finalize_many(resampled_totals(summaries, picks))  # (B, S, *out)

    gradient, stderr, quadratic, quadratic_se, correlations = [], [], [], [], []
    per_realization = statistic.finalize_many(summaries)  # (S, R, *out)
    for p in range(n_params):
        x = theta0[p] * (1.0 + offsets)
        g, c = _slopes(x, values[index[p]][None])
        gb, cb = _slopes(x, boot[:, index[p]])
        gradient.append(g[0])
        stderr.append(nan_std(gb))
        quadratic.append(c[0])
        quadratic_se.append(nan_std(cb))
        if per_realization.ndim == 2:
            pairs = paired_correlations(per_realization, 0, index[p][offsets != 0])
            correlations.append(
                float(np.median(pairs[np.isfinite(pairs)])) if np.isfinite(pairs).any() else np.nan
            )
    gradient = np.stack(gradient, axis=-1)
    stderr = np.stack(stderr, axis=-1)
    diagnostics = {
        "offsets": offsets,
        "values": values,
        "thetas": thetas,
        "quadratic": np.stack(quadratic, axis=-1),
        "quadratic_stderr": np.stack(quadratic_se, axis=-1),
        "paired_correlation": np.asarray(correlations) if correlations else None,
        "events_per_set": np.array([count_events(run, s) for s in range(len(thetas))]),
        "n_sets": len(thetas),
        "n_off_center": len(off_center),
    }
    member_steps = run.n_param_sets * run.realizations * (run.relax_steps + run.steps)
    return GradientEstimate(
        names=names,
        theta=theta0,
        value=values[0],
        value_stderr=nan_std(boot[:, 0]),
        gradient=gradient,
        stderr=stderr,
        estimator=description,
        diagnostics=diagnostics,
        n_events=count_events(run, 0),
        member_steps=member_steps,
        wall_time=time.perf_counter() - start,
        snapshot=run.snapshot_of(0),
        run=run,
    )
