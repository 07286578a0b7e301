"""The fit's errors: the curvature of the loss from the averaged steps' Jacobians (the offset's
column exact), widened by the model's correlated noise (`_uncertainty.py`), the spread of the
averaged iterates, and the chi^2 at the fit with its probability."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .._comparison import OFFSET_NAME
from .._curve_statistic import model_covariance
from .._evaluation import covariance_weights, has_uncertainty
from .._gauss_newton import GaussNewton
from .._targets import BTarget, CurveTarget
from .._uncertainty import (
    Curvature,
    chi2_probability,
    gauss_newton,
    target_covariance,
    with_correlated_noise,
)
from ._final import FinalRun
from ._loop import FitPath
from ._prepare import FitProblem

_SCATTER_STEPS = 4  # from this many averaged steps on: their median, its noise from their scatter


@dataclasses.dataclass(frozen=True, eq=False)
class FitErrors:
    """The fit's errors.

    **Fields:** `names` (the fitted names, the offset last when it is free); `curvature`
    (`_uncertainty.Curvature`: standard errors in ln theta and c, correlations, noise shares);
    `stderr`, `iterate_sd` (`{name: value}` in the parameters' units); `chi2_terms` (per target);
    `chi2`, `dof`, `probability` (over the targets that state their own errors; nan without
    any); `with_errors` (whether some target states its errors); `assumed_correlation` (a
    target's point errors were assumed correlated as the model's).
    """

    names: tuple[str, ...]
    curvature: Curvature
    stderr: dict
    iterate_sd: dict
    chi2_terms: list[float]
    chi2: float
    dof: int
    probability: float
    with_errors: bool
    assumed_correlation: bool


def fit_errors(problem: FitProblem, path: FitPath, final: FinalRun) -> FitErrors:
    """The errors of the fit at `final` from the averaged steps of `path`."""
    targets, names = problem.targets, problem.names
    free = final.offset is not None
    all_names = tuple(names) + ((OFFSET_NAME,) if free else ())
    evaluations = final.evaluations
    weights = covariance_weights(targets, evaluations, len(all_names))
    jacobians = [path.jacobians[i] for i in final.averaged]
    jacobian_vars = [path.jacobian_vars[i] for i in final.averaged]
    jac, jac_var = _averaged_jacobians(evaluations, jacobians, jacobian_vars, len(names), free)
    # The sandwich: the model's errors correlated between a curve's points (each realization's
    # potential), and the target's, assumed to share that correlation unless it says otherwise.
    covariances, assumed = [], False
    for t, e, g in zip(targets, evaluations, final.groups_of):
        model_cov = model_covariance(_statistic_of(t, e), g)
        own = target_covariance(t, model_cov)
        assumed |= own is not None
        covariances.append(model_cov if own is None else model_cov + own)
    curvature = with_correlated_noise(
        gauss_newton(all_names, jac, weights, jac_var), jac, weights, covariances
    )
    se = curvature.stderr
    # the error of the iterates' mean: consecutive iterates that share `correlated_steps` steps'
    # events (Gauss-Newton's pooled residuals) count as one independent iterate per that many
    n_avg = len(final.averaged)
    optimizer = problem.optimizer
    correlated_steps = optimizer.window if isinstance(optimizer, GaussNewton) else 1
    independent = max(1.0, n_avg / correlated_steps)
    iterates = [path.iterates[i] for i in final.averaged]
    z_sd = (
        np.std(np.asarray(iterates), axis=0, ddof=1) / math.sqrt(independent)
        if n_avg >= 2
        else np.full(len(names), np.nan)
    )
    fitted = np.exp(final.z)
    stderr = dict(zip(names, (fitted * se[: len(names)]).tolist()))
    iterate_sd = dict(zip(names, (fitted * z_sd).tolist()))
    if free:
        offsets = [path.offsets[i] for i in final.averaged]
        stderr[OFFSET_NAME] = float(se[-1])
        iterate_sd[OFFSET_NAME] = (
            float(np.std(offsets, ddof=1) / math.sqrt(independent))
            if len(offsets) >= 2
            else math.nan
        )
    # The chi^2 at the fit, with the weights of the covariance; the misfit test counts only the
    # targets that state their own errors.
    chi2_terms = [
        float(np.sum((e.value - _target_values(t)) ** 2 * w))
        if isinstance(t, (CurveTarget, BTarget))
        else e.chi2(t)
        for t, e, w in zip(targets, evaluations, weights)
    ]
    with_errors = [i for i, t in enumerate(targets) if has_uncertainty(t)]
    chi2 = sum(chi2_terms[i] for i in with_errors)
    dof = sum(evaluations[i].value.size for i in with_errors) - len(all_names)
    probability = chi2_probability(chi2, dof) if with_errors else math.nan
    return FitErrors(
        names=all_names,
        curvature=curvature,
        stderr=stderr,
        iterate_sd=iterate_sd,
        chi2_terms=chi2_terms,
        chi2=chi2,
        dof=dof,
        probability=probability,
        with_errors=bool(with_errors),
        assumed_correlation=assumed,
    )


def _averaged_jacobians(evaluations, jacobians, jacobian_vars, n_names: int, free: bool):
    """Per target, the Jacobian in (ln theta, c) over the averaged steps and its variance: their
    median and its noise from their scatter (from `_SCATTER_STEPS` steps on), else their mean and
    its noise from the estimator's bootstrap errors; the offset's column exact."""
    n_avg = len(jacobians)
    jac, jac_var = [], []
    for i, e in enumerate(evaluations):
        size = e.value.size
        if n_avg:
            per_step = np.asarray([j[i] for j in jacobians]).reshape(n_avg, size, n_names)
            if n_avg >= _SCATTER_STEPS:
                theta_part, theta_var = robust_mean(per_step)
            else:  # the mean, its noise from the estimator's bootstrap errors
                theta_part = per_step.mean(axis=0)
                theta_var = (
                    np.sum([v[i] for v in jacobian_vars], axis=0).reshape(size, n_names) / n_avg**2
                )
        else:
            theta_part = np.zeros((size, n_names))
            theta_var = np.zeros((size, n_names))
        if free:
            theta_part = np.column_stack([theta_part, e.offset_slope])
            theta_var = np.column_stack([theta_var, np.zeros(size)])
        jac.append(theta_part)
        jac_var.append(theta_var)
    return jac, jac_var


def robust_mean(samples: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The elementwise median over the first axis and its variance, `(pi / 2) s^2 / n` with s the
    normal-equivalent scatter from the median absolute deviation (1.4826 MAD).

    The gradient estimator's errors are heavy-tailed (one step's entry can be off by orders of
    magnitude): the mean and the variance of the steps follow such an outlier, and then the
    Jacobian's noise swamps the curvature. The median and the MAD ignore it; for errors that are
    normal after all, they cost a factor pi / 2 in variance."""
    n = samples.shape[0]
    centre = np.median(samples, axis=0)
    scatter = 1.4826 * np.median(np.abs(samples - centre), axis=0)
    return centre, (math.pi / 2) * scatter**2 / n


def _statistic_of(target, evaluation):
    """The statistic a target was evaluated with (a curve's at the evaluation's offset)."""
    if isinstance(target, CurveTarget):
        return target.statistic_at(evaluation.offset)
    return target.statistic


def _target_values(target) -> np.ndarray:
    if isinstance(target, CurveTarget):
        return np.asarray(target.log_density)
    return np.atleast_1d(target.b)
