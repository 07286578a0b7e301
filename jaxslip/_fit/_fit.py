r"""Fitting model parameters to a target b or ln P(mu) curve with any optax optimizer.

The loop is a plain optax loop over `z = ln theta` (so parameters stay positive), with
`jax.value_and_grad` of `target.loss(f(theta))`, where `f = differentiable_statistic(...)` runs the
chosen gradient estimator inside its custom JVP rule. After each update, z is projected onto the
bounds `[ln lo, ln hi]` (default bounds keep the parameters physical and RK4 stable).

**Warm starts.** Every estimate starts from the ensemble's snapshot; after each step the snapshot
becomes the final state of the run at the current theta, so the next estimate (at a nearby theta)
needs only the ensemble's short `relax` part to settle. The realizations (potentials) stay the
same throughout, the estimator's directions change with every step (`seed + step`).

**Result.** The estimate is noisy, so the fitted parameters are the average of the iterates over
the last `average_last` fraction of the steps (in z). Their standard errors come from the
Gauss-Newton covariance `(J^T C^{-1} J)^{-1}` with J the averaged Jacobian of the statistic over
those steps and C the target's variance plus the statistic's own sampling variance at the fit
(for a curve without sigma, the mean square residual). A single b cannot determine two parameters
(the solutions form a curve): then the covariance is singular, the errors are reported as infinite
and `notes` says so.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import dataclasses
import math
import time

import jax
import jax.numpy as jnp
import numpy as np

if TYPE_CHECKING:
    import optax

from .._gradients import (
    AbstractGradientEstimator,
    Ensemble,
    GradientEstimate,
    check_names,
    default_estimator,
    differentiable_statistic,
    estimate_value,
    resolve_theta,
)
from .._simulation import Progress
from ._targets import AbstractTarget, CurveTarget

DEFAULT_BOUNDS = {"s1": (1.0, 400.0), "s2": (1.0, 200.0), "k": (10.0, 2000.0),
                  "gamma": (0.2, 20.0), "d": (5.0, 500.0)}


@dataclasses.dataclass(frozen=True, eq=False)
class FitResult:
    """The outcome of `jaxslip.fit`.

    **Fields:**

    - `names`; `params`, `stderr`: fitted values and standard errors (dicts by name);
      `iterate_sd`: spread of the averaged iterates (optimizer noise), by name.
    - `init`, `bounds`: where the fit started, and the box it was kept in.
    - `loss_history`: loss at every step (at the step's theta, before its update);
      `history`: per step theta, loss, value, value_stderr and the loss gradient in z = ln theta.
    - `fitted_value`, `fitted_value_stderr`: the statistic at the fitted parameters (a final run);
      `fitted_mu`: the magnitudes of that run's events (for plots).
    - `initial_value`: the statistic at `init` (the first step's estimate).
    - `best_step`, `best_params`: the step with the lowest (noisy) loss and its parameters; far
      from `params` when the optimizer wandered off, e.g. past the maximum of an unreachable b.
    - `target`, `estimator`, `optimizer`, `steps`, `notes`, `wall_time`.
    """

    names: tuple[str, ...]
    params: dict
    stderr: dict
    iterate_sd: dict
    init: dict
    bounds: dict
    loss_history: np.ndarray
    history: list
    fitted_value: np.ndarray
    fitted_value_stderr: np.ndarray
    fitted_mu: np.ndarray
    initial_value: np.ndarray
    best_step: int
    best_params: dict
    target: AbstractTarget
    estimator: str
    optimizer: str
    steps: int
    notes: str
    wall_time: float

    def as_dict(self) -> dict:
        """Plain Python values: the fitted values under "params", their errors beside them
        (non-finite numbers become None, so the result is valid JSON)."""
        return _finite_or_none(self._as_dict())

    def _as_dict(self) -> dict:
        def plain(x):
            return np.asarray(x, float).tolist()

        target = {"label": self.target.label}
        if isinstance(self.target, CurveTarget):
            target.update(mu=list(self.target.mu), lnP=list(self.target.log_density),
                          sigma=None if self.target.sigma is None else list(self.target.sigma))
        else:
            target.update(b=self.target.b, window=list(self.target.window))
        return {
            "params": {n: float(v) for n, v in self.params.items()},
            "stderr": {n: float(v) for n, v in self.stderr.items()},
            "iterate_sd": {n: float(v) for n, v in self.iterate_sd.items()},
            "init": {n: float(v) for n, v in self.init.items()},
            "bounds": {n: [float(a), float(b)] for n, (a, b) in self.bounds.items()},
            "loss_history": plain(self.loss_history),
            "history": [{k: (plain(v) if isinstance(v, (np.ndarray, list, float)) else v)
                         for k, v in h.items()} for h in self.history],
            "fitted_value": plain(self.fitted_value),
            "fitted_value_stderr": plain(self.fitted_value_stderr),
            "initial_value": plain(self.initial_value),
            "best_step": self.best_step,
            "best_params": {n: float(v) for n, v in self.best_params.items()},
            "target": target,
            "estimator": self.estimator,
            "optimizer": self.optimizer,
            "steps": self.steps,
            "notes": self.notes,
            "wall_time": self.wall_time,
        }


def _finite_or_none(value):
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_or_none(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _bounds(names, bounds) -> dict:
    out = {}
    for n in names:
        lo, hi = (bounds or {}).get(n, DEFAULT_BOUNDS[n])
        if not (0 < lo < hi and math.isfinite(hi)):
            raise ValueError(f"bounds for {n} must satisfy 0 < lo < hi, got ({lo}, {hi})")
        out[n] = (float(lo), float(hi))
    return out


def _residual_variance(target, value, value_se, n_params) -> np.ndarray:
    """Variance of each residual: the target's sigma^2 plus the statistic's sampling variance;
    for a curve without sigma, the mean square residual of the fit (which holds both)."""
    sigma = getattr(target, "sigma", None)
    if sigma is not None:
        return np.atleast_1d(np.asarray(sigma, float) ** 2 + value_se**2)
    if isinstance(target, CurveTarget) and value.size > n_params:
        residual = value - np.asarray(target.log_density)
        return np.full(value.size, max(np.sum(residual**2) / (value.size - n_params),
                                       float(np.mean(value_se**2))))
    return np.atleast_1d(value_se**2)


def _covariance(jacobians: list[np.ndarray], variance: np.ndarray) -> tuple[np.ndarray, bool]:
    """Gauss-Newton covariance of theta from the averaged Jacobian (out, P) and the residual
    variance (out,); returns (covariance, identifiable)."""
    jac = np.mean(np.asarray(jacobians), axis=0).reshape(-1, jacobians[0].shape[-1])
    if not (np.all(np.isfinite(jac)) and np.all(np.isfinite(variance))):
        return np.full((jac.shape[1], jac.shape[1]), np.nan), True
    weight = jac.T @ (jac / np.maximum(variance.reshape(-1), 1e-300)[:, None])
    rank = np.linalg.matrix_rank(weight, tol=1e-10 * max(np.abs(weight).max(), 1e-300))
    if rank < weight.shape[0]:
        return np.full(weight.shape, np.inf), False
    return np.linalg.inv(weight), True


def fit(target: AbstractTarget, ensemble: Ensemble, names=("k", "gamma"), init: dict | None = None,
        *, optimizer: optax.GradientTransformation | None = None,
        estimator: AbstractGradientEstimator | None = None, steps: int = 30,
        bounds: dict | None = None, average_last: float = 0.5, seed: int = 0,
        progress: bool = True, callback=None) -> FitResult:
    r"""Fit the named parameters so that the ensemble's statistic matches `target`.

    **Arguments:**

    - `target`: `jaxslip.BTarget(b=...)` or `jaxslip.CurveTarget(...)` (`load_target_curve`).
    - `ensemble`: a `jaxslip.Ensemble`, best prepared at `init` (its snapshot is the first start).
    - `names`: the parameters to fit (others stay at the ensemble's base values).
    - `init`: starting values `{name: value}` (default: the ensemble's base parameters).
    - `optimizer`: any optax optimizer acting on z = ln theta (default `optax.adam(0.05)`: steps of
      about 5 % of theta).
    - `estimator`: the gradient estimator (default: the validated one, `jaxslip.Smoothed()`).
    - `steps`: optimizer steps (each one gradient estimate).
    - `bounds`: `{name: (lo, hi)}` (default `DEFAULT_BOUNDS`: physical and RK4-stable).
    - `average_last`: fraction of the last steps whose iterates are averaged into the result.
    - `seed`: the estimator's randomness (step i uses seed + i).
    - `progress`: a progress bar with the loss and the parameters.
    - `callback`: called as `callback(step, theta_dict, loss, estimate)` after every step.

    **Returns:** a `FitResult`.

    **Example:**

    ```python
    import jaxslip
    ensemble = jaxslip.Ensemble.prepare(jaxslip.Params(k=250.0, gamma=3.0),
                                        jaxslip.Chain(n_blocks=16), realizations=4,
                                        burn_cycles=2, relax_cycles=0.5, cycles=1)
    result = jaxslip.fit(jaxslip.BTarget(b=0.3), ensemble, names=("gamma",), steps=5)
    print(result.params, result.stderr)
    ```
    """
    start_time = time.perf_counter()
    names = check_names(names)
    if not isinstance(target, AbstractTarget):
        raise TypeError(f"target must be jaxslip.BTarget or jaxslip.CurveTarget, got {target!r}")
    if not (isinstance(steps, int) and steps >= 1):
        raise ValueError(f"steps={steps!r} must be a positive integer")
    if not 0 < average_last <= 1:
        raise ValueError(f"average_last={average_last} must lie in (0, 1]")
    estimator = default_estimator() if estimator is None else estimator
    import optax  # here: importing optax costs about a second, and `import jaxslip` skips it

    optimizer = optax.adam(0.05) if optimizer is None else optimizer
    box = _bounds(names, bounds)
    theta0 = resolve_theta(ensemble, names, init)
    lo = jnp.log(jnp.asarray([box[n][0] for n in names]))
    hi = jnp.log(jnp.asarray([box[n][1] for n in names]))
    z = jnp.clip(jnp.log(jnp.asarray(theta0)), lo, hi)
    state = optimizer.init(z)
    statistic = target.statistic
    history, iterates, jacobians, losses = [], [], [], []
    skipped = 0
    initial_value = None
    bar = Progress(total=steps, enabled=progress, unit="step")
    for step in range(steps):
        captured: list[GradientEstimate] = []
        f = differentiable_statistic(statistic, ensemble, estimator, names,
                                     on_estimate=captured.append)

        def loss_of(z, step=step, f=f):
            return target.loss(f(jnp.exp(z), seed + step))

        loss, grad = jax.value_and_grad(loss_of)(z)
        estimate = captured[-1]
        if initial_value is None:
            initial_value = np.asarray(estimate.value)
        theta = np.exp(np.asarray(z))
        history.append({"step": step, "theta": theta.tolist(), "loss": float(loss),
                        "value": np.asarray(estimate.value).tolist(),
                        "value_stderr": np.asarray(estimate.value_stderr).tolist(),
                        "gradient_z": np.asarray(grad).tolist()})
        losses.append(float(loss))
        iterates.append(np.asarray(z))
        jacobians.append(np.asarray(estimate.gradient).reshape(-1, len(names)) * theta)
        if np.all(np.isfinite(np.asarray(grad))):
            updates, state = optimizer.update(grad, state, z)
            z = jnp.clip(optax.apply_updates(z, updates), lo, hi)
        else:  # the statistic could not be computed here (too few events): keep theta
            skipped += 1
            history[-1]["skipped"] = True
        ensemble = ensemble.with_snapshot(estimate.snapshot)
        if callback is not None:
            callback(step, dict(zip(names, theta.tolist())), float(loss), estimate)
        bar.update(1, loss=f"{float(loss):.3g}",
                   **{n: f"{t:.4g}" for n, t in zip(names, np.exp(np.asarray(z)))})
    bar.close()

    if skipped > steps // 2:
        raise ValueError(
            f"{skipped} of {steps} gradient estimates were not finite (the statistic could not be "
            "computed: too few events in its window?); use more realizations or cycles, a wider "
            "window, or tighter bounds"
        )
    finite = [i for i, h in enumerate(history) if not h.get("skipped")]
    n_avg = max(1, round(average_last * len(finite)))
    iterates = [iterates[i] for i in finite]
    jacobians = [jacobians[i] for i in finite]
    z_avg = np.mean(np.asarray(iterates[-n_avg:]), axis=0)
    z_sd = (np.std(np.asarray(iterates[-n_avg:]), axis=0, ddof=1) / np.sqrt(n_avg)
            if n_avg >= 2 else np.full(len(names), np.nan))
    fitted = np.exp(z_avg)
    value, value_se, run = estimate_value(statistic, ensemble, names, fitted, seed=seed)
    variance = _residual_variance(target, np.asarray(value, float),
                                  np.asarray(value_se, float), len(names))
    cov, identifiable = _covariance(jacobians[-n_avg:], np.atleast_1d(variance))
    stderr_z = np.sqrt(np.diag(cov))  # Jacobians are in ln theta: errors in z, then theta
    notes = []
    if not identifiable:
        notes.append(f"the target does not determine {', '.join(names)} together (e.g. one b "
                     "for two parameters: the solutions form a curve); fix all but one")
    if skipped:
        notes.append(f"{skipped} step(s) skipped: their estimate was not finite")
    if np.mean(np.asarray(losses)[finite][-n_avg:]) > losses[finite[0]]:
        notes.append("the loss did not decrease: try a smaller learning rate or more steps")
    best = min(finite, key=lambda i: losses[i])
    return FitResult(
        names=names, params=dict(zip(names, fitted.tolist())),
        stderr=dict(zip(names, (fitted * stderr_z).tolist())),
        iterate_sd=dict(zip(names, (fitted * z_sd).tolist())),
        init=dict(zip(names, theta0.tolist())), bounds=box, loss_history=np.asarray(losses),
        history=history, fitted_value=np.asarray(value), fitted_value_stderr=np.asarray(value_se),
        fitted_mu=np.asarray(run.events.mu), initial_value=np.asarray(initial_value),
        best_step=int(best), best_params=dict(zip(names, history[best]["theta"])),
        target=target, estimator=estimator.description, optimizer=_optimizer_name(optimizer),
        steps=steps, notes="; ".join(notes), wall_time=time.perf_counter() - start_time,
    )


def _optimizer_name(optimizer) -> str:
    return getattr(optimizer, "__name__", None) or type(optimizer).__name__
