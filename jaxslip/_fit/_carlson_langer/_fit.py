r"""`fit_carlson_langer`: the Carlson-Langer chain's parameters fitted to ln P(mu) curves, with
black-box estimators (its events have no useful derivative: a stuck block is exactly at rest and
an event starts at a threshold).

Every step runs one batched `jaxslip.simulate` of $1 + 2p$ parameter sets, $\theta$ and
$\theta e^{\pm h e_i}$ (central differences in $z = \ln\theta$), each on the same `realizations`
initial states (common random numbers: the only randomness of this model). The free magnitude
offset c is fitted exactly on the central run's events (as `jaxslip.fit` does). With residuals
$r = \ln P^{\rm model}(\theta, c) - \ln P^{\rm target}$, weights
$w = 1 / (\sigma^2 + s^2)$ and the Jacobian $J = [\partial r / \partial z, \partial r / \partial c]$
(the offset's column exact, `evaluate`'s slope), the step is damped Gauss-Newton,

$$\delta = -(J^T W J + \lambda\, \mathrm{diag}(J^T W J))^{-1} J^T W r ,$$

of which the z part is taken, clipped to `max_step` and kept inside the box. The result is the
mean of the last half of the iterates; a final run there (`final_cycles`) gives the fitted curve
and the errors, $(J^T W J)^{-1}$ with the mean of the averaged steps' Jacobians, beside the
iterates' spread.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..._model import CarlsonLangerParams, Chain, RandomOffsets
from ..._simulation import Progress, simulate
from .._comparison import OFFSET_NAME
from .._curve_statistic import EventGroups
from .._evaluation import check_overlap, evaluate, fit_offset, shared_offset_bounds
from .._result import FitResult, TargetFit
from .._targets import AbstractTarget, CurveTarget

CARLSON_LANGER_BOUNDS = {
    "alpha": (0.3, 6.0),
    "sigma": (0.001, 0.5),
    "l": (2.0, 20.0),
}


def _groups(run, n_sets: int, realizations: int, cycles: float) -> list[EventGroups]:
    mu, member = run.mu, run.member
    out = []
    for p in range(n_sets):
        rows = [mu[member == p * realizations + r] for r in range(realizations)]
        out.append(EventGroups.of_groups(rows, cycles))
    return out


def fit_carlson_langer(
    targets,
    names=("alpha", "sigma"),
    init: CarlsonLangerParams | None = None,
    *,
    chain: Chain | None = None,
    realizations: int = 8,
    cycles: float = 10.0,
    burn_cycles: float = 10.0,
    steps: int = 10,
    bounds: dict | None = None,
    relative_step: float = 0.1,
    max_step: float = 0.3,
    damping: float = 0.1,
    final_cycles: float | None = None,
    seed: int = 0,
    progress: bool = True,
) -> FitResult:
    r"""Fit the Carlson-Langer chain's named parameters to curve targets (module docstring).

    **Arguments:**

    - `targets`: `jaxslip.CurveTarget`s (a free offset `jaxslip.FreeOffset()` is fitted too).
    - `names`: the parameters to fit, from l, alpha, sigma.
    - `init`: the starting `jaxslip.CarlsonLangerParams` (default: the 1991 set, l = 6,
      alpha = 3, sigma = 0.01, nu -> 0); its other fields stay fixed.
    - `chain`: `jaxslip.Chain` (default: 50 blocks from small random displacements).
    - `realizations`, `cycles`, `burn_cycles`: of every run (plate travel).
    - `steps`: Gauss-Newton steps; `relative_step`: h of the differences in ln theta;
      `max_step`: the largest change of ln theta per step; `damping`: lambda.
    - `bounds`: `{name: (lo, hi)}` (default `CARLSON_LANGER_BOUNDS`).
    - `final_cycles`: collected plate travel of the final run (default: cycles x the averaged
      steps); `seed`: the initial states (the same at every step: common random numbers).

    **Returns:** a `jaxslip.FitResult` (its `estimator` says "central finite differences").

    **Example:**

    ```python
    import jaxslip
    target = jaxslip.CurveTarget(mu=[-6.0, -5.0, -4.0], log_density=[-1.0, -2.0, -3.0],
                                 sigma=[0.1, 0.1, 0.2])
    result = jaxslip.fit_carlson_langer(target, names=("alpha",), steps=2, realizations=2,
                                        cycles=2, burn_cycles=1,
                                        chain=jaxslip.Chain(n_blocks=16))
    ```
    """
    start_time = time.perf_counter()
    given = [targets] if isinstance(targets, AbstractTarget) else list(targets)
    if not given or not all(isinstance(t, CurveTarget) for t in given):
        raise TypeError("fit_carlson_langer fits curves: pass jaxslip.CurveTarget(s)")
    targets = [t for t in given if isinstance(t, CurveTarget)]
    names = tuple(names)
    unknown = [n for n in names if n not in CARLSON_LANGER_BOUNDS]
    if not names or unknown:
        raise ValueError(
            f"Carlson-Langer parameters to fit: choose from {', '.join(CARLSON_LANGER_BOUNDS)}"
            + (f" (not {', '.join(unknown)})" if unknown else "")
        )
    if any(t.settings for t in targets):
        raise ValueError("targets with their own settings (@name=value) are not supported here")
    if not (isinstance(steps, int) and steps >= 1):
        raise ValueError(f"steps={steps!r} must be a positive integer")
    base = CarlsonLangerParams() if init is None else init
    chain = Chain(initial=RandomOffsets(0.002)) if chain is None else chain
    box = {}
    for n in names:
        lo, hi = (bounds or {}).get(n, CARLSON_LANGER_BOUNDS[n])
        if not 0 < lo < hi:
            raise ValueError(f"bounds for {n} must satisfy 0 < lo < hi, got ({lo}, {hi})")
        box[n] = (float(lo), float(hi))
    lo = np.log([box[n][0] for n in names])
    hi = np.log([box[n][1] for n in names])
    theta0 = np.array([float(getattr(base, n)) for n in names])
    z = np.clip(np.log(theta0), lo, hi)
    p = len(names)
    offset_bounds = shared_offset_bounds(targets)
    free = any(t.free_offset for t in targets)

    def run_sets(zs: np.ndarray, collected: float):
        values = {n: np.exp(zs[:, i]) for i, n in enumerate(names)}
        params = CarlsonLangerParams(
            **{
                f: values.get(f, np.full(len(zs), float(getattr(base, f))))
                for f in ("l", "alpha", "sigma", "nu")
            },
            law=base.law,
        )
        run = simulate(
            params,
            chain,
            cycles=collected,
            burn_cycles=burn_cycles,
            realizations=realizations,
            seed=seed,
        )
        return _groups(run, len(zs), realizations, collected)

    history, iterates, jacobians, losses, offsets = [], [], [], [], []
    offset, start = None, None
    bar = Progress(total=steps, enabled=progress, unit="step")
    for step in range(steps):
        shifts = np.zeros((1 + 2 * p, p))
        for i in range(p):
            shifts[1 + 2 * i, i] = relative_step
            shifts[2 + 2 * i, i] = -relative_step
        groups = run_sets(z[None, :] + shifts, cycles)
        offset = fit_offset(targets, [groups[0]] * len(targets), offset_bounds, offset)
        centre = [evaluate(t, groups[0], offset) for t in targets]
        if start is None:
            check_overlap(targets, [groups[0]] * len(targets), offset, centre)
            start = centre
        residual = np.concatenate(
            [e.value - np.asarray(t.log_density, float) for e, t in zip(centre, targets)]
        )
        weight = np.concatenate(
            [1.0 / (np.asarray(t.sigmas, float) ** 2 + e.variance) for e, t in zip(centre, targets)]
        )
        columns = []
        for i in range(p):
            plus = np.concatenate([evaluate(t, groups[1 + 2 * i], offset).value for t in targets])
            minus = np.concatenate([evaluate(t, groups[2 + 2 * i], offset).value for t in targets])
            columns.append((plus - minus) / (2 * relative_step))
        if free:
            columns.append(np.concatenate([e.offset_slope for e in centre]))
        jac = np.column_stack(columns)
        loss = float(np.sum(weight * residual**2))
        history.append({"step": step, "theta": np.exp(z).tolist(), "offset": offset, "loss": loss})
        losses.append(loss)
        iterates.append(z.copy())
        offsets.append(offset)
        jacobians.append(jac)
        good = np.isfinite(jac).all() and np.isfinite(residual).all()
        if good:
            normal = jac.T @ (weight[:, None] * jac)
            normal = normal + damping * np.diag(np.diag(normal))
            try:
                delta = -np.linalg.solve(normal, jac.T @ (weight * residual))[:p]
            except np.linalg.LinAlgError:
                delta = np.zeros(p)
            largest = np.max(np.abs(delta)) if delta.size else 0.0
            if largest > max_step:
                delta = delta * (max_step / largest)
            z = np.clip(z + delta, lo, hi)
        else:
            history[-1]["skipped"] = True
        shown = {n: f"{t:.4g}" for n, t in zip(names, np.exp(z))}
        if offset is not None:
            shown["c"] = f"{offset:+.3g}"
        bar.update(1, loss=f"{loss:.3g}", **shown)
    bar.close()

    n_avg = max(1, round(0.5 * steps))
    z_fit = np.mean(iterates[-n_avg:], axis=0)
    final_cycles = cycles * n_avg if final_cycles is None else final_cycles
    final = run_sets(z_fit[None, :], final_cycles)[0]
    offset = fit_offset(targets, [final] * len(targets), offset_bounds, offset)
    evaluations = [evaluate(t, final, offset) for t in targets]
    jac = np.mean([j for j in jacobians[-n_avg:] if np.isfinite(j).all()] or [jacobians[-1]], 0)
    weight = np.concatenate(
        [
            1.0 / (np.asarray(t.sigmas, float) ** 2 + e.variance)
            for e, t in zip(evaluations, targets)
        ]
    )
    out_names = names + ((OFFSET_NAME,) if free else ())
    try:
        cov_z = np.linalg.inv(jac.T @ (weight[:, None] * jac))
    except np.linalg.LinAlgError:
        cov_z = np.full((len(out_names), len(out_names)), np.nan)
    theta = np.exp(z_fit)
    scale = np.concatenate([theta, [1.0] if free else []])  # d theta = theta d z
    cov = cov_z * np.outer(scale, scale)
    se = np.sqrt(np.where(np.diag(cov) > 0, np.diag(cov), np.nan))
    with np.errstate(invalid="ignore", divide="ignore"):
        correlations = cov / np.outer(se, se)
    params = dict(zip(names, theta.tolist()))
    stderr = dict(zip(names, se[:p].tolist()))
    averaged = np.asarray(iterates[-n_avg:])
    spread = np.exp(averaged) * 1.0
    iterate_sd = {
        n: float(np.std(spread[:, i], ddof=1) / math.sqrt(n_avg)) if n_avg > 1 else math.nan
        for i, n in enumerate(names)
    }
    if free and offset is not None:
        params[OFFSET_NAME] = float(offset)
        stderr[OFFSET_NAME] = float(se[p])
        iterate_sd[OFFSET_NAME] = (
            float(np.std(offsets[-n_avg:], ddof=1) / math.sqrt(n_avg)) if n_avg > 1 else math.nan
        )
    chi2 = float(sum(e.chi2(t) for e, t in zip(evaluations, targets)))
    n_points = sum(len(t.mu) for t in targets)
    dof = n_points - len(out_names)
    from scipy.stats import chi2 as chi2_distribution

    probability = float(chi2_distribution.sf(chi2, dof)) if dof > 0 else math.nan
    warnings = []
    for i, n in enumerate(names):
        if not math.isfinite(stderr[n]) or stderr[n] > 2 * params[n]:
            warnings.append(
                f"the curve does not determine {n} (its error {stderr[n]:.2g} is beyond twice "
                "its value): the loss is flat there; fix it, or fit fewer parameters"
            )
    if dof > 0 and probability < 0.001:
        warnings.append(
            f"chi2 = {chi2:.1f} for {dof} degrees of freedom (probability {probability:.2g}): "
            "the model does not describe the curve within its errors"
        )
    target_fits = tuple(
        TargetFit(
            target=t,
            settings={},
            offset=None if offset is None else float(offset),
            fitted_value=e.value,
            fitted_value_stderr=np.sqrt(e.variance),
            initial_value=s.value,
            fitted_mu=final.pooled(),
            chi2=e.chi2(t),
            n_points=len(t.mu),
            points_inside=e.points_inside,
        )
        for t, e, s in zip(targets, evaluations, start or evaluations)
    )
    best = int(np.argmin(losses))
    return FitResult(
        names=out_names,
        params=params,
        stderr=stderr,
        iterate_sd=iterate_sd,
        correlations=correlations,
        init={n: float(v) for n, v in zip(names, theta0)},
        bounds={**box, **({OFFSET_NAME: offset_bounds or (-math.inf, math.inf)} if free else {})},
        loss_history=np.asarray(losses),
        history=history,
        targets=target_fits,
        chi2=chi2,
        dof=dof,
        chi2_probability=probability,
        noise_share={n: math.nan for n in out_names},
        best_step=best,
        best_params=dict(zip(names, np.exp(iterates[best]).tolist())),
        estimator=(
            f"central finite differences in ln theta (h = {relative_step:g}) with common "
            f"random numbers ({realizations} initial states, the same at every step)"
        ),
        optimizer=f"Gauss-Newton (damping {damping:g}, max step {max_step:g} in ln theta)",
        steps=steps,
        warnings=tuple(warnings),
        notes="; ".join(warnings),
        wall_time=time.perf_counter() - start_time,
    )
