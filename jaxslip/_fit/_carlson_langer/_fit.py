r"""`fit_carlson_langer`: the Carlson-Langer chain's parameters fitted to ln P(mu) curves, with
black-box estimators (its events have no useful derivative: a stuck block is exactly at rest and
an event starts at a threshold).

Every step k runs one batched `jaxslip.simulate` of $1 + 2p$ parameter sets, $\theta$ and
$\theta e^{\pm h e_i}$ (central differences in $z = \ln\theta$), all on the same `realizations`
initial states, **drawn anew at every step** (seed + k): common random numbers between the sets
of a step, new data at every step, as `jaxslip.fit`'s warm starts give it new cycles. The free
magnitude offset c is fitted exactly on the centre's events. With residuals
$r = \ln P^{\rm model}(\theta, c) - \ln P^{\rm target}$, weights $w = 1 / (\sigma^2 + s^2)$ and
the Jacobian $J = [\partial r / \partial z, \partial r / \partial c]$ (the offset's column
exact), the step is `jaxslip.GaussNewton`'s,

$$\delta = -(J^T W J + \lambda\, \mathrm{diag}(J^T W J))^{-1} J^T W r ,$$

on the residuals of the last `window` steps' events pooled (moved to the current z with the
Jacobian) and the elementwise median of their Jacobians, clipped to `max_step` and kept inside
the box. The result is the mean of the last `average_last` of the iterates; a final run there
(realizations x averaged steps initial states of `cycles` each: as much model data as the
averaged steps' centres) gives the fitted curve, the offset and the model's variance; the
errors are `jaxslip.fit`'s (`_stages.path_errors`): the curvature from the averaged steps'
median Jacobian, its noise subtracted, the sandwich for the points' correlated errors, beside
the spread of the iterates.

Why new initial states at every step: on one set of them the loss is a rough function of the
parameters (the chaotic chain decorrelates between parameter values a few per cent apart), and
a fit that keeps them converges to one local minimum of one noisy sample of the loss, whose
spread is wider than its curvature says (`benchmarks/fits/carlson_langer_recovery.py`,
docs/catalog-study.md).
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
from .._gauss_newton import GaussNewton
from .._result import FitResult
from .._stages import FinalRun, FitPath, Start, fit_warnings, path_errors, target_fits
from .._targets import AbstractTarget, CurveTarget

CARLSON_LANGER_BOUNDS = {
    "alpha": (0.3, 6.0),
    "sigma": (0.001, 0.5),
    "l": (2.0, 20.0),
}
# the default optimizer: steps of at most 0.3 in ln theta (the chain's b changes slowly with
# alpha), the median Jacobian and pooled residuals of the last 4 steps
CARLSON_LANGER_OPTIMIZER = GaussNewton(max_step=0.3, damping=0.1, window=4)


def _groups(run, n_sets: int, realizations: int, cycles: float) -> list[EventGroups]:
    mu, member = run.mu, run.member
    out = []
    for p in range(n_sets):
        rows = [mu[member == p * realizations + r] for r in range(realizations)]
        out.append(EventGroups.of_groups(rows, cycles))
    return out


def _without(groups: EventGroups, row: int) -> EventGroups:
    """The events of every realization but `row` (a jackknife sample)."""
    keep = np.arange(groups.mu.shape[0]) != row
    return EventGroups(groups.mu[keep], groups.weights[keep], groups.cycles, groups.floor)


def _differences(targets, sets: list[EventGroups], offset, h: float, p: int):
    """Per target, the central differences d ln P / d z (n_i, p) at the offset, and their
    variance from a jackknife over the realizations (paired: a realization leaves every set)."""
    jacobians, variances = [], []
    rows = sets[0].mu.shape[0]
    for t in targets:

        def column(plus: EventGroups, minus: EventGroups, t=t) -> np.ndarray:
            return (evaluate(t, plus, offset).value - evaluate(t, minus, offset).value) / (2 * h)

        jac = np.column_stack([column(sets[1 + 2 * i], sets[2 + 2 * i]) for i in range(p)])
        if rows >= 2:
            samples = np.stack(
                [
                    np.column_stack(
                        [
                            column(_without(sets[1 + 2 * i], r), _without(sets[2 + 2 * i], r))
                            for i in range(p)
                        ]
                    )
                    for r in range(rows)
                ]
            )
            variance = (rows - 1) / rows * np.sum((samples - samples.mean(axis=0)) ** 2, axis=0)
        else:
            variance = np.full_like(jac, np.inf)
        jacobians.append(jac)
        variances.append(variance)
    return jacobians, variances


def fit_carlson_langer(
    targets,
    names=("alpha", "sigma"),
    init: CarlsonLangerParams | None = None,
    *,
    chain: Chain | None = None,
    realizations: int = 8,
    cycles: float = 10.0,
    burn_cycles: float = 10.0,
    steps: int = 12,
    bounds: dict | None = None,
    relative_step: float = 0.2,
    optimizer: GaussNewton | None = None,
    average_last: float = 0.5,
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
    - `realizations`, `cycles`, `burn_cycles`: of every step's runs (initial states, plate
      travel collected and burnt in).
    - `steps`: Gauss-Newton steps; `relative_step`: h of the differences in ln theta.
    - `optimizer`: a `jaxslip.GaussNewton` (default `GaussNewton(max_step=0.3, window=4)`).
    - `bounds`: `{name: (lo, hi)}` (default `CARLSON_LANGER_BOUNDS`).
    - `average_last`: the fraction of the last steps whose iterates are averaged.
    - `seed`: the initial states of step k are drawn from seed + k (those of the final run
      from seed + steps).

    **Returns:** a `jaxslip.FitResult` (its `estimator` says "central differences").

    **Example:**

    ```python
    import jaxslip
    target = jaxslip.CurveTarget(mu=[-6.0, -5.0, -4.0], log_density=[-1.0, -2.0, -3.0],
                                 sigma=[0.1, 0.1, 0.2])
    chain = jaxslip.Chain(n_blocks=16, initial=jaxslip.RandomOffsets(0.002))
    result = jaxslip.fit_carlson_langer(target, names=("alpha",), steps=2, realizations=2,
                                        cycles=2, burn_cycles=1, chain=chain)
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
    if not (isinstance(realizations, int) and realizations >= 2):
        raise ValueError(
            f"realizations={realizations!r}: the errors need the scatter of at least 2"
        )
    if not (math.isfinite(relative_step) and 0 < relative_step < 1):
        raise ValueError(f"relative_step={relative_step} must lie in (0, 1), e.g. 0.2")
    if not 0 < average_last <= 1:
        raise ValueError(f"average_last={average_last} must lie in (0, 1]")
    optimizer = CARLSON_LANGER_OPTIMIZER if optimizer is None else optimizer
    if not isinstance(optimizer, GaussNewton):
        raise TypeError(f"optimizer must be a jaxslip.GaussNewton, got {optimizer!r}")
    base = CarlsonLangerParams() if init is None else init
    chain = Chain(initial=RandomOffsets(0.002)) if chain is None else chain
    box = {}
    for n in names:
        lo, hi = (bounds or {}).get(n, CARLSON_LANGER_BOUNDS[n])
        if not 0 < lo < hi:
            raise ValueError(f"bounds for {n} must satisfy 0 < lo < hi, got ({lo}, {hi})")
        box[n] = (float(lo), float(hi))
    lower = np.log([box[n][0] for n in names])
    upper = np.log([box[n][1] for n in names])
    theta0 = np.array([float(getattr(base, n)) for n in names])
    z = np.clip(np.log(theta0), lower, upper)
    p = len(names)
    offset_bounds = shared_offset_bounds(targets)
    free = any(t.free_offset for t in targets)

    def run_sets(zs: np.ndarray, run_seed: int, members: int) -> list[EventGroups]:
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
            cycles=cycles,
            burn_cycles=burn_cycles,
            realizations=members,
            seed=run_seed,
            progress=False,
        )
        return _groups(run, len(zs), members, cycles)

    shifts = np.zeros((1 + 2 * p, p))
    for i in range(p):
        shifts[1 + 2 * i, i] = relative_step
        shifts[2 + 2 * i, i] = -relative_step
    history, iterates, offsets, losses, jacobians, jacobian_vars = [], [], [], [], [], []
    recent, skipped, offset, start = [], 0, None, None
    bar = Progress(total=steps, enabled=progress, unit="step")
    for step in range(steps):
        sets = run_sets(z[None, :] + shifts, seed + step, realizations)
        centre = [sets[0]] * len(targets)
        offset = fit_offset(targets, centre, offset_bounds, offset)
        evaluations = [evaluate(t, sets[0], offset) for t in targets]
        if start is None:
            check_overlap(targets, centre, offset, evaluations)
            start = Start(centre, offset, evaluations)
        jac, jac_var = _differences(targets, sets, offset, relative_step, p)
        loss = float(sum(e.chi2(t) for e, t in zip(evaluations, targets)))
        gradient = sum(e.chi2_gradient(t) @ j for e, t, j in zip(evaluations, targets, jac))
        history.append(
            {
                "step": step,
                "theta": np.exp(z).tolist(),
                "offset": offset,
                "loss": loss,
                "values": [e.value.tolist() for e in evaluations],
                "value_stderr": [np.sqrt(e.variance).tolist() for e in evaluations],
                "gradient_z": np.asarray(gradient).tolist(),
            }
        )
        losses.append(loss)
        iterates.append(z.copy())
        offsets.append(offset)
        jacobians.append(jac)
        jacobian_vars.append(jac_var)
        if math.isfinite(loss) and all(np.isfinite(j).all() for j in jac):
            recent.append((z.copy(), centre))
            finite_jacobians = [j for j, h in zip(jacobians, history) if not h.get("skipped")]
            delta = optimizer.pooled_step(
                targets, offset_bounds, recent, finite_jacobians, z, offset
            )
            z = np.clip(z + delta, lower, upper)
        else:  # no statistic here (too few events): keep theta
            skipped += 1
            history[-1]["skipped"] = True
        shown = {n: f"{t:.4g}" for n, t in zip(names, np.exp(z))}
        if offset is not None:
            shown["c"] = f"{offset:+.3g}"
        bar.update(1, loss=f"{loss:.3g}", **shown)
    bar.close()
    if start is None:  # pragma: no cover - steps >= 1 sets it
        raise RuntimeError("no step was taken")
    if skipped > steps // 2:
        raise ValueError(
            f"{skipped} of {steps} steps had no finite statistic (too few events in the curve's "
            "range?); use more realizations or cycles, or tighter bounds"
        )
    path = FitPath(
        history=history,
        iterates=iterates,
        offsets=offsets,
        losses=losses,
        jacobians=jacobians,
        jacobian_vars=jacobian_vars,
        skipped=skipped,
        z=z,
        offset=offset,
        start=start,
    )
    finite = path.finite
    n_avg = max(1, round(average_last * len(finite)))
    averaged = finite[-n_avg:]
    z_fit = np.mean([iterates[i] for i in averaged], axis=0)
    final_groups = run_sets(z_fit[None, :], seed + steps, realizations * n_avg)[0]
    groups_of = [final_groups] * len(targets)
    offset = fit_offset(targets, groups_of, offset_bounds, offset)
    evaluations = [evaluate(t, final_groups, offset) for t in targets]
    final = FinalRun(
        z_fit,
        averaged,
        groups_of,
        offset,
        evaluations,
        check_overlap(targets, groups_of, offset, evaluations),
    )
    errors = path_errors(targets, names, optimizer.window, path, final)
    params = dict(zip(names, np.exp(z_fit).tolist()))
    init_values = dict(zip(names, theta0.tolist()))
    if free and offset is not None:
        params[OFFSET_NAME] = float(offset)
        init_values[OFFSET_NAME] = float(start.offset) if start.offset is not None else math.nan
        box[OFFSET_NAME] = offset_bounds or (-math.inf, math.inf)
    warnings = fit_warnings(errors, params)
    notes = list(final.notes)
    if skipped:
        notes.append(f"{skipped} step(s) skipped: their statistic was not finite")
    best = min(finite, key=lambda i: losses[i])
    best_params = dict(zip(names, history[best]["theta"]))
    return FitResult(
        names=errors.names,
        params=params,
        stderr=errors.stderr,
        iterate_sd=errors.iterate_sd,
        correlations=errors.curvature.correlations,
        init=init_values,
        bounds=box,
        loss_history=np.asarray(losses),
        history=history,
        targets=target_fits(targets, start, final, errors),
        chi2=errors.chi2,
        dof=errors.dof,
        chi2_probability=errors.probability,
        noise_share=dict(zip(errors.names, errors.curvature.noise_share.tolist())),
        best_step=int(best),
        best_params=best_params,
        estimator=(
            f"central differences in ln theta (h = {relative_step:g}) with common random "
            f"numbers within each step ({realizations} initial states, new at every step)"
        ),
        optimizer=optimizer.description,
        steps=steps,
        warnings=tuple(warnings),
        notes="; ".join(warnings + notes),
        wall_time=time.perf_counter() - start_time,
    )
