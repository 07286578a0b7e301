r"""Fitting model parameters to one or several targets (b values, ln P(mu) curves) with any optax
optimizer.

The loop is a plain optax loop over `z = ln theta` (so parameters stay positive). Each step runs
the gradient estimator once per ensemble (one ensemble per fixed setting, `_ensembles.py`; all
targets of an ensemble in one run), sums the targets' chi^2 and chains its gradient through the
estimator's Jacobian of the statistics. After each update, z is projected onto the bounds
`[ln lo, ln hi]` (default bounds keep the parameters physical and RK4 stable).

**Magnitude offset.** A free offset c (`jaxslip.FreeOffset`) is fitted jointly, at no simulation
cost: at every step the loss is minimized over c exactly on the events of the step's runs
(`_offset.py`), so the optimizer moves theta along the profile `min_c chi^2(theta, c)` (whose
gradient in theta is the partial one at the best c). The estimator's statistic at a step holds the
previous step's c, which the best c approaches as the fit settles.

**Warm starts.** Every estimate starts from its ensemble's snapshot; after each step the snapshot
becomes the final state of the run at the current theta. The realizations stay the same
throughout, the estimator's directions change with every step (`seed + step`) and are the same for
every ensemble of a step (common random numbers across the settings too).

**Result.** The fitted parameters are the average of the iterates over the last `average_last`
fraction of the steps (in z); a final run per ensemble at that average, as long as the averaged
steps together, gives the model's curves, the offset and the model's sampling variance. Standard
errors and correlations come from the curvature of the loss (`_uncertainty.py`), beside the
spread of the averaged iterates.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import optax

from .._gradients import (
    AbstractGradientEstimator,
    check_names,
    default_estimator,
    parameter_sets,
    resolve_theta,
)
from .._simulation import Progress
from ._comparison import OFFSET_NAME
from ._curve_statistic import EventGroups
from ._ensembles import as_targets, match_ensembles, stack
from ._evaluation import check_overlap, evaluate, fit_offset, shared_offset_bounds
from ._gauss_newton import GaussNewton
from ._result import FitResult
from ._summary import summarize_fit
from ._targets import BTarget, CurveTarget

DEFAULT_BOUNDS = {
    "s1": (1.0, 400.0),
    "s2": (1.0, 200.0),
    "k": (10.0, 2000.0),
    "gamma": (0.2, 20.0),
    "d": (5.0, 500.0),
}


def _bounds(names, bounds) -> dict:
    extra = set(bounds or {}) - set(names)
    if extra:
        raise ValueError(f"bounds name {sorted(extra)}, which are not fitted ({', '.join(names)})")
    out = {}
    for n in names:
        lo, hi = (bounds or {}).get(n, DEFAULT_BOUNDS[n])
        if not (0 < lo < hi and math.isfinite(hi)):
            raise ValueError(f"bounds for {n} must satisfy 0 < lo < hi, got ({lo}, {hi})")
        out[n] = (float(lo), float(hi))
    return out


class _Groups:
    """The distinct ensembles of a fit, each with the targets it serves."""

    def __init__(self, targets, ensembles):
        self.targets = targets
        self.ensembles, self.members = [], []
        for i, ensemble in enumerate(ensembles):
            for g, known in enumerate(self.ensembles):
                if known is ensemble:
                    self.members[g].append(i)
                    break
            else:
                self.ensembles.append(ensemble)
                self.members.append([i])

    def statistic(self, g: int, offset):
        parts = []
        for i in self.members[g]:
            target = self.targets[i]
            parts.append(
                target.statistic_at(offset if target.free_offset else target.magnitude_offset)
                if isinstance(target, CurveTarget)
                else target.statistic
            )
        return stack(parts)

    def run(self, names, theta, cycles: float | None = None) -> list[EventGroups]:
        """One run per ensemble at theta (warm-starting each from its end; `cycles` collected,
        default the ensemble's); the events of each target."""
        groups_of = [None] * len(self.targets)
        for g, ensemble in enumerate(self.ensembles):
            sized = ensemble if cycles is None else ensemble.with_lengths(cycles=cycles)
            run = sized.run(parameter_sets(ensemble, names, np.asarray(theta)[None]))
            self.ensembles[g] = ensemble.with_snapshot(run.snapshot_of(0))
            events = EventGroups.of_run(run, ensemble)
            for i in self.members[g]:
                groups_of[i] = events
        return groups_of

    def per_target(self, ensembles_list):
        return tuple(ensembles_list[self.group_of(i)] for i in range(len(self.targets)))

    def group_of(self, i: int) -> int:
        return next(g for g, members in enumerate(self.members) if i in members)


def fit(
    targets,
    ensembles,
    names=("k", "gamma"),
    init: dict | None = None,
    *,
    optimizer: optax.GradientTransformation | GaussNewton | None = None,
    estimator: AbstractGradientEstimator | None = None,
    steps: int = 30,
    bounds: dict | None = None,
    average_last: float = 0.5,
    final_cycles: float | None = None,
    seed: int = 0,
    progress: bool = True,
    callback=None,
) -> FitResult:
    r"""Fit the named parameters so that the ensembles' statistics match the targets.

    **Arguments:**

    - `targets`: a target or a list of them: `jaxslip.BTarget(b=...)`, `jaxslip.CurveTarget(...)`
      (`load_target_curve`), each with its fixed `settings`. The loss is the sum of their chi^2.
    - `ensembles`: one `jaxslip.Ensemble` (for targets without settings), or one per target,
      prepared at its settings (`jaxslip.prepare_ensembles`), best at `init`.
    - `names`: the model parameters to fit, shared by every target (others stay at each
      ensemble's base values). May be empty when a curve's offset is free: then only the offset
      is fitted, at the ensembles' parameters, from one run each.
    - `init`: starting values `{name: value}` (default: the first ensemble's base parameters).
    - `optimizer`: `jaxslip.GaussNewton()` (the default: damped Gauss-Newton steps on a median
      of the recent Jacobians, `_gauss_newton.py`), or any optax optimizer acting on
      z = ln theta (`optax.adam(0.05)`: steps of about 5 % of theta whatever the gradient).
    - `estimator`: the gradient estimator (default: the validated one, `jaxslip.Smoothed()`).
    - `steps`: optimizer steps (each one gradient estimate per ensemble).
    - `bounds`: `{name: (lo, hi)}` (default `DEFAULT_BOUNDS`: physical and RK4-stable).
    - `average_last`: fraction of the last steps whose iterates are averaged into the result.
    - `final_cycles`: collected cycles of the final run at the averaged parameters (its events
      give the fitted curves, the offset and the model's sampling variance in the errors);
      default: as many as the averaged steps saw together.
    - `seed`: the estimator's randomness (step i uses seed + i).
    - `progress`: a progress bar with the loss and the parameters.
    - `callback`: called as `callback(step, theta_dict, loss, estimate)` after every step
      (`estimate`: the `GradientEstimate`, a list of them with several ensembles).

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
    targets = as_targets(targets)
    optimizer = GaussNewton() if optimizer is None else optimizer
    newton = isinstance(optimizer, GaussNewton)
    if newton:
        bad = [t for t in targets if not isinstance(t, (CurveTarget, BTarget))]
        if bad:
            raise TypeError(
                f"GaussNewton needs least-squares targets (b values, curves); "
                f"{type(bad[0]).__name__} is not one: pass an optax optimizer"
            )
    else:
        import optax  # here: importing optax costs about a second, and `import jaxslip` skips it
    names = tuple(names)
    free = any(isinstance(t, CurveTarget) and t.free_offset for t in targets)
    if OFFSET_NAME in names:
        raise ValueError(
            f"{OFFSET_NAME} is not a model parameter: it is fitted when a curve's "
            "magnitude_offset is jaxslip.FreeOffset()"
        )
    if names or not free:
        names = check_names(names)
    ensembles = match_ensembles(targets, ensembles, names)
    if not (isinstance(steps, int) and steps >= 1):
        raise ValueError(f"steps={steps!r} must be a positive integer")
    if not 0 < average_last <= 1:
        raise ValueError(f"average_last={average_last} must lie in (0, 1]")
    if final_cycles is not None and not (math.isfinite(final_cycles) and final_cycles > 0):
        raise ValueError(f"final_cycles={final_cycles} must be a positive number of cycles")
    estimator = default_estimator() if estimator is None else estimator
    if not isinstance(estimator, AbstractGradientEstimator):
        raise TypeError(f"estimator must be a jaxslip gradient estimator, got {estimator!r}")
    box = _bounds(names, bounds)
    offset_bounds = shared_offset_bounds(targets)
    theta0 = resolve_theta(ensembles[0], names, init) if names else np.zeros(0)
    lo = np.log([box[n][0] for n in names])
    hi = np.log([box[n][1] for n in names])
    z = np.clip(np.log(theta0), lo, hi) if names else np.zeros(0)
    groups = _Groups(targets, ensembles)

    # The start: with a free offset (or nothing else to fit), one run per ensemble at theta0
    # gives the first offset; otherwise the first step's runs are the start.
    start = start_groups = None
    offset = start_offset = None
    if free or not names:
        start_groups = groups.run(names, np.exp(z))
        offset = start_offset = fit_offset(targets, start_groups, offset_bounds, None)
        start = [evaluate(t, start_groups[i], offset) for i, t in enumerate(targets)]
        check_overlap(targets, start_groups, offset, start)

    history, iterates, offsets, jacobians, jacobian_vars, losses = [], [], [], [], [], []
    recent = []  # Gauss-Newton: (z, events of each target) of the finite steps
    skipped = 0
    state = optimizer.init(z) if names and not newton else None
    bar = Progress(total=steps if names else 0, enabled=progress and bool(names), unit="step")
    for step in range(steps if names else 0):
        theta = np.exp(z)
        estimates, groups_of = [], [None] * len(targets)
        jac_of, jac_var_of = [None] * len(targets), [None] * len(targets)
        for g, ensemble in enumerate(groups.ensembles):
            statistic = groups.statistic(g, offset)
            estimate = estimator.estimate(statistic, ensemble, names, theta, seed=seed + step)
            estimates.append(estimate)
            groups.ensembles[g] = ensemble.with_snapshot(estimate.snapshot)
            rows = statistic.split(np.asarray(estimate.gradient).reshape(-1, len(names)))
            rows_se = statistic.split(np.asarray(estimate.stderr).reshape(-1, len(names)))
            events = EventGroups.of_run(estimate.run, ensemble)
            for k, i in enumerate(groups.members[g]):
                groups_of[i] = events
                jac_of[i] = rows[k] * theta  # d statistic / d ln theta
                jac_var_of[i] = (rows_se[k] * theta) ** 2
        offset = fit_offset(targets, groups_of, offset_bounds, offset)
        evaluations = [evaluate(t, groups_of[i], offset) for i, t in enumerate(targets)]
        if start is None:  # the first step: refuse a curve outside the model's range now
            check_overlap(targets, groups_of, offset, evaluations)
            start, start_groups = evaluations, groups_of
        loss = sum(e.chi2(t) for e, t in zip(evaluations, targets))
        grad = sum(
            e.chi2_gradient(t) @ jac_of[i] for i, (e, t) in enumerate(zip(evaluations, targets))
        )
        history.append(
            {
                "step": step,
                "theta": theta.tolist(),
                "offset": offset,
                "loss": loss,
                "values": [e.value.tolist() for e in evaluations],
                "value_stderr": [np.sqrt(e.variance).tolist() for e in evaluations],
                "gradient_z": np.asarray(grad).tolist(),
            }
        )
        losses.append(loss)
        iterates.append(z.copy())
        offsets.append(offset)
        jacobians.append(jac_of)
        jacobian_vars.append(jac_var_of)
        if np.all(np.isfinite(grad)) and math.isfinite(loss):
            if newton:
                recent.append((z.copy(), groups_of))
                delta = _newton_step(
                    optimizer,
                    targets,
                    recent[-optimizer.window :],
                    [j for j, h in zip(jacobians, history) if not h.get("skipped")],
                    z,
                    offset_bounds,
                    offset,
                )
                z = np.clip(z + delta, lo, hi)
            else:
                updates, state = optimizer.update(np.asarray(grad), state, z)
                z = np.clip(np.asarray(optax.apply_updates(z, updates)), lo, hi)
        else:  # the statistic could not be computed here (too few events): keep theta
            skipped += 1
            history[-1]["skipped"] = True
        if callback is not None:
            callback(
                step,
                dict(zip(names, theta.tolist())),
                loss,
                estimates[0] if len(estimates) == 1 else estimates,
            )
        shown = {n: f"{t:.4g}" for n, t in zip(names, np.exp(z))}
        if offset is not None:
            shown["c"] = f"{offset:+.3g}"
        bar.update(1, loss=f"{loss:.3g}", **shown)
    bar.close()

    if names and skipped > steps // 2:
        raise ValueError(
            f"{skipped} of {steps} gradient estimates were not finite (the statistic could not be "
            "computed: too few events in its window?); use more realizations or cycles, a wider "
            "window, or tighter bounds"
        )
    finite = [i for i, h in enumerate(history) if not h.get("skipped")]
    n_avg = max(1, round(average_last * len(finite))) if finite else 0
    averaged = finite[-n_avg:] if n_avg else []
    if averaged:
        z_fit = np.mean(np.asarray([iterates[i] for i in averaged]), axis=0)
        first = groups.ensembles[0]
        if final_cycles is None:  # as much model data as the averaged iterates saw
            final_cycles = len(averaged) * first.steps / first.cycle_steps
        final_groups = groups.run(names, np.exp(z_fit), final_cycles)
        offset = fit_offset(targets, final_groups, offset_bounds, offset)
    else:  # only the offset is fitted: the start's run is the fit's
        z_fit, final_groups = z, start_groups
    return summarize_fit(
        targets=targets,
        names=names,
        z_fit=z_fit,
        theta0=theta0,
        box=box,
        offset=offset,
        offset_bounds=offset_bounds,
        final_groups=final_groups,
        start=start,
        start_offset=start_offset,
        history=history,
        losses=losses,
        iterates=[iterates[i] for i in averaged],
        offsets=[offsets[i] for i in averaged],
        jacobians=[jacobians[i] for i in averaged],
        jacobian_vars=[jacobian_vars[i] for i in averaged],
        finite=finite,
        skipped=skipped,
        estimator=estimator.description if names else "none (only the offset is fitted)",
        optimizer=(optimizer.description if newton else _optimizer_name(optimizer))
        if names
        else "none",
        steps=steps if names else 0,
        ensembles=groups.per_target(groups.ensembles),
        start_time=start_time,
        correlated_steps=optimizer.window if newton else 1,
    )


def _newton_step(
    optimizer: GaussNewton, targets, recent, jacobian_history, z, offset_bounds, offset
) -> np.ndarray:
    """A Gauss-Newton step from the events of the `recent` steps pooled (`_gauss_newton.py`)."""
    pooled = [EventGroups.pool([groups[i] for _, groups in recent]) for i in range(len(targets))]
    if offset is not None:
        offset = fit_offset(targets, pooled, offset_bounds, offset)
    evaluations = [evaluate(t, pooled[i], offset) for i, t in enumerate(targets)]
    squares = [e.least_squares(t) for e, t in zip(evaluations, targets)]
    slopes = [e.offset_slope for e in evaluations] if offset is not None else None
    shift = z - np.mean([past for past, _ in recent], axis=0)
    return optimizer.step(
        [r for r, _ in squares], [w for _, w in squares], jacobian_history, slopes, shift
    )


def _optimizer_name(optimizer) -> str:
    return getattr(optimizer, "__name__", None) or type(optimizer).__name__
