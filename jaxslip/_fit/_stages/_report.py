"""The fit's report: the warnings and notes in plain words, one `TargetFit` per target, and the
`FitResult`. Every line a user reads beside the numbers is written in `_warnings` and `_notes`."""

from __future__ import annotations

import math

import numpy as np

from .._comparison import OFFSET_NAME
from .._ensembles import FitEnsembles
from .._evaluation import has_uncertainty
from .._gauss_newton import GaussNewton
from .._result import FitResult, TargetFit, target_settings
from .._uncertainty import determinacy_warnings
from ._errors import FitErrors
from ._final import FinalRun
from ._loop import FitPath
from ._prepare import FitProblem
from ._start import Start

_MISFIT_PROBABILITY = 1e-3
# Below this many realizations the model's quenched noise is not trusted (docs/fits.md, "Lab curves":
# with 8 the offset's spread between seeds was 0.053 against 0.02-0.034 reported; with 16,
# 0.017 against 0.03-0.045)
_TRUSTED_REALIZATIONS = 16


def report(
    problem: FitProblem,
    ensembles: FitEnsembles,
    path: FitPath,
    final: FinalRun,
    errors: FitErrors,
    *,
    wall_time: float,
) -> FitResult:
    """The `FitResult` of a fit (`wall_time`: seconds from the call to the end)."""
    names, start = problem.names, path.start
    assert start.evaluations is not None  # the loop's first step settles the start
    free = final.offset is not None
    params = dict(zip(names, np.exp(final.z).tolist()))
    init = dict(zip(names, np.asarray(problem.theta0, float).tolist()))
    bounds = dict(problem.box)
    if final.offset is not None:  # free
        assert start.offset is not None  # a free offset's first value came with the start
        params[OFFSET_NAME] = float(final.offset)
        init[OFFSET_NAME] = float(start.offset)
        bounds[OFFSET_NAME] = problem.offset_bounds or (-math.inf, math.inf)
    warnings = _warnings(errors, params)
    notes = _notes(problem, ensembles, path, final, errors)
    finite = path.finite
    best = min(finite, key=lambda i: path.losses[i]) if finite else 0
    best_params = dict(zip(names, path.history[best]["theta"])) if finite else dict(params)
    if finite and free:
        best_params[OFFSET_NAME] = path.history[best]["offset"]
    loss_history = (
        np.asarray(path.losses)
        if path.losses
        else np.asarray([sum(e.chi2(t) for e, t in zip(start.evaluations, problem.targets))])
    )
    return FitResult(
        names=errors.names,
        params=params,
        stderr=errors.stderr,
        iterate_sd=errors.iterate_sd,
        correlations=errors.curvature.correlations,
        init=init,
        bounds=bounds,
        loss_history=loss_history,
        history=path.history,
        targets=_target_fits(problem, start, final, errors),
        chi2=errors.chi2,
        dof=errors.dof,
        chi2_probability=errors.probability,
        noise_share=dict(zip(errors.names, errors.curvature.noise_share.tolist())),
        best_step=int(best),
        best_params=best_params,
        estimator=problem.estimator.description if names else "none (only the offset is fitted)",
        optimizer=_optimizer_name(problem) if names else "none",
        steps=problem.steps,
        warnings=tuple(warnings),
        notes="; ".join(warnings + notes),
        wall_time=wall_time,
        ensembles=ensembles.per_target(),
    )


def _warnings(errors: FitErrors, params: dict) -> list[str]:
    """What makes the errors unreliable: undetermined parameters, a model that misses the data."""
    warnings = determinacy_warnings(errors.curvature, params)
    chi2, dof, probability = errors.chi2, errors.dof, errors.probability
    if errors.with_errors and math.isfinite(probability) and probability < _MISFIT_PROBABILITY:
        warnings.append(
            f"the model does not fit the data within their errors (chi2 = "
            f"{chi2:.1f} for {dof} degrees of freedom, probability {probability:.1g});"
            " the standard errors assume it does: read them as lower bounds"
        )
    return warnings


def _notes(
    problem: FitProblem, ensembles: FitEnsembles, path: FitPath, final: FinalRun, errors
) -> list[str]:
    """What a reader should know beside the numbers: the final run's overlap, the errors'
    assumptions, the steps that went wrong."""
    names, targets = problem.names, problem.targets
    notes = list(final.notes)
    if errors.assumed_correlation:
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
    fewest = min(e.realizations for e in ensembles.per_target())
    if names and fewest < _TRUSTED_REALIZATIONS:
        notes.append(
            f"the errors count the model's noise from the scatter between the fit's {fewest} "
            "realizations; with 8, benchmarks/fits/fit_lab.py found that scatter too small (docs/fits.md, "
            "'Lab curves'): read the errors as lower bounds, or use more realizations"
        )
    if path.skipped:
        notes.append(f"{path.skipped} step(s) skipped: their estimate was not finite")
    finite, n_avg = path.finite, len(final.averaged)
    losses = np.asarray(path.losses)
    if finite and n_avg and np.mean(losses[finite][-n_avg:]) > path.losses[finite[0]]:
        notes.append("the loss did not decrease: try a smaller learning rate or more steps")
    if not names:
        notes.append("only the magnitude offset was fitted (no model parameter named)")
    return notes


def _target_fits(problem: FitProblem, start: Start, final: FinalRun, errors: FitErrors):
    assert start.evaluations is not None  # settled (`report`)
    return tuple(
        TargetFit(
            target=t,
            settings=target_settings(t),
            offset=e.offset,
            fitted_value=e.value.reshape(e.shape),
            fitted_value_stderr=np.sqrt(e.variance).reshape(e.shape),
            initial_value=start.evaluations[i].value.reshape(start.evaluations[i].shape),
            fitted_mu=final.groups_of[i].pooled(),
            chi2=errors.chi2_terms[i],
            n_points=int(e.value.size),
            points_inside=e.points_inside,
        )
        for i, (t, e) in enumerate(zip(problem.targets, final.evaluations))
    )


def _optimizer_name(problem: FitProblem) -> str:
    optimizer = problem.optimizer
    if isinstance(optimizer, GaussNewton):
        return optimizer.description
    return getattr(optimizer, "__name__", None) or type(optimizer).__name__
