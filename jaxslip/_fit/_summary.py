"""From the fit's iterates and final runs to a `FitResult`: the averaged parameters, the offset,
the curvature errors and correlations, the chi^2 and its probability, and the warnings."""

from __future__ import annotations

import math
import time

import numpy as np

from ._comparison import OFFSET_NAME
from ._curve_statistic import model_covariance
from ._evaluation import (
    check_overlap,
    covariance_weights,
    evaluate,
    has_uncertainty,
)
from ._result import FitResult, TargetFit, target_settings
from ._targets import BTarget, CurveTarget
from ._uncertainty import (
    chi2_probability,
    determinacy_warnings,
    gauss_newton,
    target_covariance,
    with_correlated_noise,
)

_MISFIT_PROBABILITY = 1e-3
# Below this many realizations the model's quenched noise is not trusted (docs/fits.md, "Lab curves":
# with 8 the offset's spread between seeds was 0.053 against 0.02-0.034 reported; with 16,
# 0.017 against 0.03-0.045)
_TRUSTED_REALIZATIONS = 16
_SCATTER_STEPS = 4  # from this many averaged steps on: their median, its noise from their scatter


def summarize_fit(
    *,
    targets,
    names,
    z_fit,
    theta0,
    box,
    offset,
    offset_bounds,
    final_groups,
    start,
    start_offset,
    history,
    losses,
    iterates,
    offsets,
    jacobians,
    jacobian_vars,
    finite,
    skipped,
    estimator,
    optimizer,
    steps,
    ensembles,
    start_time,
    correlated_steps: int = 1,
) -> FitResult:
    """Assemble the `FitResult` (see `_fit.py` for what each argument holds;
    `correlated_steps`: over how many consecutive steps the iterates share their data)."""
    free = offset is not None
    all_names = tuple(names) + ((OFFSET_NAME,) if free else ())
    fitted = np.exp(z_fit)
    evaluations = [evaluate(t, final_groups[i], offset) for i, t in enumerate(targets)]
    notes = check_overlap(targets, final_groups, offset, evaluations)
    weights = covariance_weights(targets, evaluations, len(all_names))

    # The curvature: the averaged Jacobians in ln theta, the exact offset column.
    n_avg = len(iterates)
    jac, jac_var = [], []
    for i, e in enumerate(evaluations):
        size = e.value.size
        if n_avg:
            per_step = np.asarray([j[i] for j in jacobians]).reshape(n_avg, size, len(names))
            if n_avg >= _SCATTER_STEPS:
                theta_part, theta_var = robust_mean(per_step)
            else:  # the mean, its noise from the estimator's bootstrap errors
                theta_part = per_step.mean(axis=0)
                theta_var = (
                    np.sum([v[i] for v in jacobian_vars], axis=0).reshape(size, len(names))
                    / n_avg**2
                )
        else:
            theta_part = np.zeros((size, len(names)))
            theta_var = np.zeros((size, len(names)))
        if free:
            theta_part = np.column_stack([theta_part, e.offset_slope])
            theta_var = np.column_stack([theta_var, np.zeros(size)])
        jac.append(theta_part)
        jac_var.append(theta_var)
    # The sandwich: the model's errors correlated between a curve's points (each realization's
    # potential), and the target's, assumed to share that correlation unless it says otherwise.
    covariances, assumed = [], False
    for t, e, g in zip(targets, evaluations, final_groups):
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
    independent = max(1.0, n_avg / correlated_steps)
    z_sd = (
        np.std(np.asarray(iterates), axis=0, ddof=1) / math.sqrt(independent)
        if n_avg >= 2
        else np.full(len(names), np.nan)
    )
    params = dict(zip(names, fitted.tolist()))
    stderr = dict(zip(names, (fitted * se[: len(names)]).tolist()))
    iterate_sd = dict(zip(names, (fitted * z_sd).tolist()))
    init = dict(zip(names, np.asarray(theta0, float).tolist()))
    bounds = dict(box)
    if free:
        params[OFFSET_NAME] = float(offset)
        stderr[OFFSET_NAME] = float(se[-1])
        iterate_sd[OFFSET_NAME] = (
            float(np.std(offsets, ddof=1) / math.sqrt(independent))
            if len(offsets) >= 2
            else math.nan
        )
        init[OFFSET_NAME] = float(start_offset)
        bounds[OFFSET_NAME] = offset_bounds or (-math.inf, math.inf)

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

    warnings = determinacy_warnings(curvature, params)
    if with_errors and math.isfinite(probability) and probability < _MISFIT_PROBABILITY:
        warnings.append(
            f"the model does not fit the data within their errors (chi2 = "
            f"{chi2:.1f} for {dof} degrees of freedom, probability {probability:.1g});"
            " the standard errors assume it does: read them as lower bounds"
        )
    if assumed:
        notes.append(
            "the errors assume that a curve's points are correlated as the model's "
            "realizations make them (each potential shifts and tilts a curve); with "
            "independent errors per point, set correlation='independent' "
            "(--target-correlation independent)"
        )
    if any(not has_uncertainty(t) for t in targets):
        notes.append(
            "a target without sigma: its errors come from the scatter of its residuals "
            "(curves) or the model's sampling noise alone (b)"
        )
    fewest = min(e.realizations for e in ensembles)
    if names and fewest < _TRUSTED_REALIZATIONS:
        notes.append(
            f"the errors count the model's noise from the scatter between the fit's {fewest} "
            "realizations; with 8, benchmarks/fits/fit_lab.py found that scatter too small (docs/fits.md, "
            "'Lab curves'): read the errors as lower bounds, or use more realizations"
        )
    if skipped:
        notes.append(f"{skipped} step(s) skipped: their estimate was not finite")
    if finite and n_avg and np.mean(np.asarray(losses)[finite][-n_avg:]) > losses[finite[0]]:
        notes.append("the loss did not decrease: try a smaller learning rate or more steps")
    if not names:
        notes.append("only the magnitude offset was fitted (no model parameter named)")
    best = min(finite, key=lambda i: losses[i]) if finite else 0
    best_params = dict(zip(names, history[best]["theta"])) if finite else dict(params)
    if finite and free:
        best_params[OFFSET_NAME] = history[best]["offset"]
    target_fits = tuple(
        TargetFit(
            target=t,
            settings=target_settings(t),
            offset=e.offset,
            fitted_value=e.value.reshape(e.shape),
            fitted_value_stderr=np.sqrt(e.variance).reshape(e.shape),
            initial_value=start[i].value.reshape(start[i].shape),
            fitted_mu=final_groups[i].pooled(),
            chi2=chi2_terms[i],
            n_points=int(e.value.size),
            points_inside=e.points_inside,
        )
        for i, (t, e) in enumerate(zip(targets, evaluations))
    )
    loss_history = (
        np.asarray(losses)
        if losses
        else np.asarray([sum(e.chi2(t) for e, t in zip(start, targets))])
    )
    return FitResult(
        names=all_names,
        params=params,
        stderr=stderr,
        iterate_sd=iterate_sd,
        correlations=curvature.correlations,
        init=init,
        bounds=bounds,
        loss_history=loss_history,
        history=history,
        targets=target_fits,
        chi2=chi2,
        dof=dof,
        chi2_probability=probability,
        noise_share=dict(zip(all_names, curvature.noise_share.tolist())),
        best_step=int(best),
        best_params=best_params,
        estimator=estimator,
        optimizer=optimizer,
        steps=steps,
        warnings=tuple(warnings),
        notes="; ".join(warnings + notes),
        wall_time=time.perf_counter() - start_time,
        ensembles=tuple(ensembles),
    )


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
