r"""Standard errors from the curvature of the loss, parameter correlations, and warnings in plain
words when the data do not determine a parameter.

**Gauss-Newton.** With the residuals `r_ij = S_ij(p) - y_ij` of every target i, weights
`w_ij = 1 / (sigma_ij^2 + v_ij)` (the target's variance plus the model's sampling variance at the
fit) and the Jacobian `J_i = dS_i / dp` in the fit's coordinates p = (ln theta, c), the loss
`chi^2 = sum_ij w_ij r_ij^2` has the curvature `2 F` with

$$F = \sum_i J_i^T W_i J_i, \qquad \mathrm{Cov}(p) = F^{-1}$$

(`Delta chi^2 = 1` at one standard deviation), widened where the model's errors are correlated
between points (`with_correlated_noise`: a sandwich with the realizations' covariance). The
theta columns of J are the validated gradient
estimator's: the elementwise median of the last steps' estimates (`_stages._errors.robust_mean`: the
estimator's errors are heavy-tailed, and a mean follows its outliers); the offset's column is
exact (`_curve_statistic.py`).

**The estimator's noise.** A noisy Jacobian makes F too large on average: for an estimate
`J + e`, `E[(J + e)^T W (J + e)] = J^T W J + E[e^T W e]`. The diagonal of the second term,
`sum_ij w_ij var(e_ijp)`, is measured and subtracted: var(e) is the median's variance from the
averaged steps' scatter (1.4826 MAD, times pi / 2 over their number; from 4 steps on; below that
the mean and the estimator's own bootstrap errors, which with few directions overstate it), so
any drift of J along the last steps counts as noise too. The cross terms between parameters are
not subtracted. Its share of the curvature is reported as `noise_share`; where it leaves no
curvature, that parameter is not determined above the estimator's noise.

Weights for targets without sigma: a curve's from the scatter of its residuals,
`s^2 = max(RSS / (n - p n / N), mean v)` (N points in all, p parameters); a b without sigma (or a
user's own target) from the model's variance alone.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ._comparison import OFFSET_NAME

# A parameter is reported as not determined when its error exceeds these (ln-theta units for the
# model's parameters: 0.5 is about +/- 50 %; magnitude units for the offset: a factor e of moment).
RELATIVE_ERROR_LIMIT = 0.5
OFFSET_ERROR_LIMIT = 1.0
CORRELATION_LIMIT = 0.95
NOISE_SHARE_LIMIT = 0.3
_INVOLVED = 0.01  # weight in the flat directions above which a parameter is not determined


@dataclasses.dataclass(frozen=True)
class Curvature:
    """The Gauss-Newton covariance of the fit's coordinates (ln theta, then the offset).

    **Fields:** `names`; `covariance` (P x P; inf rows/columns where not determined);
    `fisher`, `noise` (the curvature F before the correction, and the subtracted diagonal);
    `determined` (per parameter).
    """

    names: tuple[str, ...]
    covariance: np.ndarray
    fisher: np.ndarray
    noise: np.ndarray
    determined: np.ndarray

    @property
    def stderr(self) -> np.ndarray:
        with np.errstate(invalid="ignore"):
            return np.sqrt(np.diag(self.covariance))

    @property
    def correlations(self) -> np.ndarray:
        se = self.stderr
        with np.errstate(invalid="ignore", divide="ignore"):
            out = self.covariance / np.outer(se, se)
        out[~np.isfinite(out)] = np.nan
        np.fill_diagonal(out, 1.0)
        return out

    @property
    def noise_share(self) -> np.ndarray:
        diagonal = np.diag(self.fisher)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(diagonal > 0, self.noise / diagonal, np.nan)


def gauss_newton(names, jacobians, weights, jacobian_variances) -> Curvature:
    """`Cov = (sum_i J_i^T W_i J_i - noise)^{-1}` (module docstring).

    **Arguments:** `names`; per target: `jacobians` (n_i, P), `weights` (n_i,),
    `jacobian_variances` (n_i, P): the variance of each Jacobian entry (0 where exact).
    """
    size = len(names)
    fisher = np.zeros((size, size))
    noise = np.zeros(size)
    for jac, w, var in zip(jacobians, weights, jacobian_variances):
        jac = np.asarray(jac, float).reshape(-1, size)
        w = np.asarray(w, float).reshape(-1)
        fisher += jac.T @ (jac * w[:, None])
        noise += np.sum(np.asarray(var, float).reshape(-1, size) * w[:, None], axis=0)
    determined = np.ones(size, bool)
    if not (np.all(np.isfinite(fisher)) and np.all(np.isfinite(noise))):
        return Curvature(tuple(names), np.full((size, size), np.nan), fisher, noise, determined)
    corrected = fisher - np.diag(noise)
    scale = max(float(np.abs(fisher).max()), 1e-300)
    values, vectors = np.linalg.eigh(corrected)
    flat = values <= 1e-10 * scale
    if flat.any():  # the parameters in the flat directions are not determined
        weight = np.sum(vectors[:, flat] ** 2, axis=1)
        determined = weight < _INVOLVED
        covariance = np.full((size, size), np.inf)
        keep = np.flatnonzero(determined)
        if keep.size:
            sub = corrected[np.ix_(keep, keep)]
            if np.all(np.linalg.eigvalsh(sub) > 1e-10 * scale):
                covariance[np.ix_(keep, keep)] = np.linalg.inv(sub)
        return Curvature(tuple(names), covariance, fisher, noise, determined)
    return Curvature(tuple(names), np.linalg.inv(corrected), fisher, noise, determined)


def with_correlated_noise(curvature: Curvature, jacobians, weights, covariances) -> Curvature:
    """The covariance with the model's errors correlated between points (a sandwich).

    The loss weighs each point by `w = 1 / (sigma^2 + v)` as if the errors were independent, but
    the model's errors at a curve's points share each realization's potential: their covariance
    `V` (`model_covariance`) has off-diagonal terms. Then
    `Cov = C (F + sum_i J_i^T W_i (V_i - diag V_i) W_i J_i) C` with `C` the curvature's covariance
    and `F` its (noise-corrected) curvature; with independent errors it is `C` again.

    **Arguments:** `curvature` (`gauss_newton`'s); per target: `jacobians` (n_i, P),
    `weights` (n_i,), `covariances` (n_i, n_i) of the model's values.
    """
    size = len(curvature.names)
    keep = np.flatnonzero(curvature.determined & np.isfinite(np.diag(curvature.covariance)))
    if keep.size == 0:
        return curvature
    extra = np.zeros((size, size))
    for jac, w, cov in zip(jacobians, weights, covariances):
        jac = np.asarray(jac, float).reshape(-1, size)
        w = np.asarray(w, float).reshape(-1)
        cov = np.asarray(cov, float).reshape(w.size, w.size)
        off = cov - np.diag(np.diag(cov))
        weighted = jac * w[:, None]
        extra += weighted.T @ off @ weighted
    if not np.all(np.isfinite(extra)):
        return curvature
    c = curvature.covariance[np.ix_(keep, keep)]
    corrected = curvature.fisher - np.diag(curvature.noise)
    meat = corrected[np.ix_(keep, keep)] + extra[np.ix_(keep, keep)]
    values, vectors = np.linalg.eigh(0.5 * (meat + meat.T))
    meat = (vectors * np.clip(values, 0.0, None)) @ vectors.T  # a covariance is never negative
    covariance = curvature.covariance.copy()
    covariance[np.ix_(keep, keep)] = c @ meat @ c
    return dataclasses.replace(curvature, covariance=covariance)


def target_covariance(target, model_cov: np.ndarray) -> np.ndarray | None:
    """The covariance of a curve target's values between its points, for the sandwich of
    `with_correlated_noise`, or None (independent, or not a curve with sigma).

    With `correlation="as-model"` the target's points are assumed correlated as the model's are
    at the fit: `V_jk = sigma_j sigma_k rho_jk` with `rho` the correlation of `model_cov` (the
    delta-method covariance over the fit's realizations, `model_covariance`). Points where the
    model has no variance get no correlation.
    """
    if getattr(target, "correlation", "independent") != "as-model" or target.sigma is None:
        return None
    model_cov = np.asarray(model_cov, float)
    scale = np.sqrt(np.clip(np.diag(model_cov), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        rho = model_cov / np.outer(scale, scale)
    rho[~np.isfinite(rho)] = 0.0
    np.fill_diagonal(rho, 1.0)
    sigma = target.sigmas
    return np.clip(rho, -1.0, 1.0) * np.outer(sigma, sigma)


def chi2_probability(chi2: float, dof: int) -> float:
    """P(chi^2_dof >= chi2): the chance of a misfit this large if the model and the errors are
    right (nan without degrees of freedom)."""
    if dof < 1 or not math.isfinite(chi2):
        return math.nan
    from scipy.stats import chi2 as distribution

    return float(distribution.sf(chi2, dof))


def determinacy_warnings(curvature: Curvature, values: dict) -> list[str]:
    """Plain-word warnings: a parameter the data do not determine (no curvature, a huge error,
    a curvature lost in the estimator's noise, a degenerate combination) and nearly degenerate
    pairs."""
    out = []
    se = curvature.stderr
    share = curvature.noise_share
    names = curvature.names
    undetermined = [n for n, ok in zip(names, curvature.determined) if not ok]
    for i, name in enumerate(names):
        label = "the magnitude offset" if name == OFFSET_NAME else name
        if not np.isfinite(se[i]):
            if not curvature.fisher[i, i] > 0:
                why = "the loss does not change along it"
            elif np.isfinite(share[i]) and share[i] >= 1:
                why = "its curvature is not distinguishable from the gradient estimator's noise"
            else:
                others = [n for n in undetermined if n != name]
                why = (
                    f"only a combination of it with {', '.join(others)} is determined"
                    if others
                    else "the curvature is not positive along it"
                )
            fix = "--magnitude-offset VALUE" if name == OFFSET_NAME else "--params"
            out.append(
                f"{label} is not determined by the data: {why}; fix it ({fix}), or add "
                "data that depend on it"
            )
            continue
        if name == OFFSET_NAME:
            if se[i] > OFFSET_ERROR_LIMIT:
                out.append(
                    f"the magnitude offset is poorly determined: +/- {se[i]:.2g} "
                    f"(a factor {math.exp(se[i]):.2g} in the moment's unit)"
                )
        elif se[i] > RELATIVE_ERROR_LIMIT:
            out.append(
                f"{name} is not determined by the data: its standard error is "
                f"{100 * (math.exp(se[i]) - 1):.0f}% of its value "
                f"({values[name]:.4g} +/- {values[name] * se[i]:.2g})"
            )
        elif np.isfinite(share[i]) and share[i] > NOISE_SHARE_LIMIT:
            out.append(
                f"the error of {name} is uncertain: the gradient estimator's noise makes "
                f"up {100 * share[i]:.0f}% of the curvature along it (more directions or "
                "steps would sharpen it)"
            )
    if undetermined and len(undetermined) < len(names):
        held = [n for n in names if n not in undetermined]
        out.append(
            f"the errors of {', '.join(held)} hold {', '.join(undetermined)} at their "
            "fitted values (conditional errors)"
        )
    rho = curvature.correlations
    for i in range(len(curvature.names)):
        for j in range(i + 1, len(curvature.names)):
            if np.isfinite(rho[i, j]) and abs(rho[i, j]) > CORRELATION_LIMIT:
                a, b = curvature.names[i], curvature.names[j]
                out.append(
                    f"{a} and {b} are nearly degenerate (correlation {rho[i, j]:+.2f}): "
                    "the data determine one combination of them, not each"
                )
    return out
