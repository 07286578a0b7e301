"""What `jaxslip.fit` returns: the fitted parameters with their errors and correlations, and one
`TargetFit` per target (the model against that target at the fit)."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from ._comparison import FreeOffset
from ._targets import AbstractTarget, BTarget, CurveTarget, settings_of


@dataclasses.dataclass(frozen=True, eq=False)
class TargetFit:
    """One target of a fit and the model at the fitted parameters.

    **Fields:**

    - `target`; `settings`: its fixed model parameters (dict).
    - `offset`: the magnitude offset the model was compared at (fitted or fixed; None for a b).
    - `fitted_value`, `fitted_value_stderr`: the statistic at the fit (in the target's units) and
      its sampling error; `initial_value`: at the start.
    - `fitted_mu`: the magnitudes of the fitted run's events (the model's units).
    - `chi2`, `n_points`: this target's chi^2 at the fit (the model's variance included) and its
      number of points; `points_inside`: points inside the range of the model's events.
    """

    target: AbstractTarget
    settings: dict
    offset: float | None
    fitted_value: np.ndarray
    fitted_value_stderr: np.ndarray
    initial_value: np.ndarray
    fitted_mu: np.ndarray
    chi2: float
    n_points: int
    points_inside: int | None

    def as_dict(self) -> dict:
        def plain(x):
            return np.asarray(x, float).tolist()

        target = self.target
        out = {"label": target.label, "settings": dict(self.settings)}
        if isinstance(target, CurveTarget):
            offset = target.magnitude_offset
            out.update(
                kind="curve",
                name=target.name,
                mu=list(target.mu),
                lnP=list(target.log_density),
                sigma=None if target.sigma is None else plain(target.sigmas),
                bin_width=target.bin_width,
                binning=target.binning,
                kernel_width=target.kernel_width,
                magnitude_offset=str(offset) if isinstance(offset, FreeOffset) else float(offset),
                normalization=target.normalization.label,
                correlation=target.correlation,
            )
        elif isinstance(target, BTarget):
            out.update(kind="b", b=target.b, window=list(target.window), sigma=target.sigma)
        else:
            out.update(kind=type(target).__name__)
        out.update(
            offset_used=self.offset,
            fitted_value=plain(self.fitted_value),
            fitted_value_stderr=plain(self.fitted_value_stderr),
            initial_value=plain(self.initial_value),
            chi2=float(self.chi2),
            n_points=self.n_points,
            points_inside=self.points_inside,
            fitted_events=int(self.fitted_mu.size),
        )
        return out


@dataclasses.dataclass(frozen=True, eq=False)
class FitResult:
    """The outcome of `jaxslip.fit`.

    **Fields:**

    - `names`: the fitted parameters, `"magnitude_offset"` last when a target's offset is free;
      `params`, `stderr`: fitted values and their standard errors from the curvature of the loss
      (Gauss-Newton, `_uncertainty.py`); `iterate_sd`: the optimizer's noise in their mean (the
      averaged iterates' spread over the root of their number of independent ones: with
      `GaussNewton`, whose residuals pool `window` steps, one per `window` steps), by name;
      `total_stderr` (property) combines the two.
    - `correlations`: the parameters' correlation matrix (in `names` order).
    - `init`, `bounds`: where the fit started, and the box it was kept in.
    - `loss_history`: chi^2 at every step (at the step's parameters, before its update);
      `history`: per step theta, offset, chi^2, values and the loss gradient in z = ln theta.
    - `targets`: one `TargetFit` per target; `chi2`, `dof`, `chi2_probability`: the total at the
      fit, its degrees of freedom (points with an uncertainty minus parameters) and the chance of
      a chi^2 this large if the model and the errors are right.
    - `noise_share`: per parameter, the share of the curvature that was the gradient estimator's
      noise (subtracted).
    - `best_step`, `best_params`: the step with the lowest (noisy) loss and its parameters.
    - `estimator`, `optimizer`, `steps`, `wall_time`.
    - `warnings`: plain-word warnings (a parameter the data do not determine, degenerate pairs,
      a misfit); `notes`: every warning and note in one string.
    - `ensembles`: the ensembles at the end of the fit, one per target (not written to JSON;
      `jaxslip.profile_fit` starts from them).

    With one target, `target`, `fitted_value`, `fitted_value_stderr`, `fitted_mu` and
    `initial_value` are that target's.
    """

    names: tuple[str, ...]
    params: dict
    stderr: dict
    iterate_sd: dict
    correlations: np.ndarray
    init: dict
    bounds: dict
    loss_history: np.ndarray
    history: list
    targets: tuple[TargetFit, ...]
    chi2: float
    dof: int
    chi2_probability: float
    noise_share: dict
    best_step: int
    best_params: dict
    estimator: str
    optimizer: str
    steps: int
    warnings: tuple[str, ...]
    notes: str
    wall_time: float
    ensembles: tuple = ()

    @property
    def total_stderr(self) -> dict:
        """sqrt(stderr^2 + iterate_sd^2) (the iterate spread taken as 0 where it is unknown)."""
        out = {}
        for n in self.names:
            spread = self.iterate_sd.get(n, math.nan)
            spread = 0.0 if not math.isfinite(spread) else spread
            out[n] = math.sqrt(self.stderr[n] ** 2 + spread**2)
        return out

    def _single(self) -> TargetFit:
        if len(self.targets) != 1:
            raise AttributeError(
                f"this fit has {len(self.targets)} targets; read result.targets[i] instead"
            )
        return self.targets[0]

    @property
    def target(self) -> AbstractTarget:
        return self._single().target

    @property
    def fitted_value(self) -> np.ndarray:
        return self._single().fitted_value

    @property
    def fitted_value_stderr(self) -> np.ndarray:
        return self._single().fitted_value_stderr

    @property
    def fitted_mu(self) -> np.ndarray:
        return self._single().fitted_mu

    @property
    def initial_value(self) -> np.ndarray:
        return self._single().initial_value

    def as_dict(self) -> dict:
        """Plain Python values: the fitted values under "params", their errors beside them
        (non-finite numbers become None, so the result is valid JSON)."""
        return _finite_or_none(self._as_dict())

    def _as_dict(self) -> dict:
        def plain(x):
            return np.asarray(x, float).tolist()

        targets = [t.as_dict() for t in self.targets]
        out = {
            "params": {n: float(v) for n, v in self.params.items()},
            "stderr": {n: float(v) for n, v in self.stderr.items()},
            "iterate_sd": {n: float(v) for n, v in self.iterate_sd.items()},
            "total_stderr": self.total_stderr,
            "correlations": {"names": list(self.names), "matrix": plain(self.correlations)},
            "noise_share": {n: float(v) for n, v in self.noise_share.items()},
            "init": {n: float(v) for n, v in self.init.items()},
            "bounds": {n: [float(a), float(b)] for n, (a, b) in self.bounds.items()},
            "chi2": float(self.chi2),
            "dof": int(self.dof),
            "chi2_probability": float(self.chi2_probability),
            "loss_history": plain(self.loss_history),
            "history": [{k: _plain(v) for k, v in h.items()} for h in self.history],
            "targets": targets,
            "best_step": self.best_step,
            "best_params": {n: float(v) for n, v in self.best_params.items()},
            "estimator": self.estimator,
            "optimizer": self.optimizer,
            "steps": self.steps,
            "warnings": list(self.warnings),
            "notes": self.notes,
            "wall_time": self.wall_time,
        }
        if len(self.targets) == 1:  # the layout of a one-target fit, as before several targets
            single = targets[0]
            out["target"] = {
                k: v
                for k, v in single.items()
                if k not in ("fitted_value", "fitted_value_stderr", "initial_value")
            }
            out.update(
                fitted_value=single["fitted_value"],
                fitted_value_stderr=single["fitted_value_stderr"],
                initial_value=single["initial_value"],
            )
        return out


def _plain(value):
    """Plain Python numbers and (nested, possibly ragged) lists."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    return value


def _finite_or_none(value: Any) -> Any:
    """`value` with its non-finite floats as None (JSON's values: a dict stays a dict)."""
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_or_none(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def target_settings(target: AbstractTarget) -> dict:
    return dict(settings_of(target))
