r"""The fit's loop: a plain optimizer loop over `z = ln theta` (so parameters stay positive).

Each step runs the gradient estimator once per ensemble (one ensemble per fixed setting; all
targets of an ensemble in one run, `_measure`), fits the free offset exactly on the step's events,
sums the targets' chi^2 and chains its gradient through the estimator's Jacobian of the
statistics, then moves z (`_next_z`: a `GaussNewton` step on the last steps' events pooled, or an
optax update) and projects it onto the box `[ln lo, ln hi]`.

**Magnitude offset.** A free offset c (`jaxslip.FreeOffset`) is fitted jointly, at no simulation
cost: at every step the loss is minimized over c exactly on the events of the step's runs
(`_offset.py`), so the optimizer moves theta along the profile `min_c chi^2(theta, c)` (whose
gradient in theta is the partial one at the best c). The estimator's statistic at a step holds the
previous step's c, which the best c approaches as the fit settles.

**Warm starts.** Every estimate starts from its ensemble's snapshot; after each step the snapshot
becomes the final state of the run at the current theta. The realizations stay the same
throughout, the estimator's directions change with every step (`seed + step`) and are the same for
every ensemble of a step (common random numbers across the settings too).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..._simulation import Progress
from .._curve_statistic import EventGroups
from .._ensembles import FitEnsembles
from .._evaluation import evaluate, fit_offset
from .._gauss_newton import GaussNewton
from ._prepare import FitProblem
from ._start import Start, check_start


@dataclasses.dataclass(frozen=True, eq=False)
class FitPath:
    """The fit's iterates.

    **Fields**, one entry per step: `history` (what `FitResult.history` shows: theta, offset,
    loss, values and their errors, the gradient in z, `skipped`), `iterates` (z before the step's
    update), `offsets`, `losses`, `jacobians` and `jacobian_vars` (per target, d statistic /
    d ln theta and its variance); and `skipped` (steps whose estimate was not finite), `z` and
    `offset` (where the loop ended), `start` (settled: the first step's runs where it was
    pending).
    """

    history: list[dict]
    iterates: list[np.ndarray]
    offsets: list
    losses: list[float]
    jacobians: list[list]
    jacobian_vars: list[list]
    skipped: int
    z: np.ndarray
    offset: float | None
    start: Start

    @property
    def finite(self) -> list[int]:
        """The steps whose estimate was finite."""
        return [i for i, h in enumerate(self.history) if not h.get("skipped")]


@dataclasses.dataclass(frozen=True, eq=False)
class _Measurement:
    """One step's estimates: per ensemble the `GradientEstimate`; per target its events, its
    Jacobian in ln theta and that Jacobian's variance."""

    estimates: list
    groups_of: list
    jacobians: list
    jacobian_vars: list


def optimize(
    problem: FitProblem, ensembles: FitEnsembles, start: Start, *, seed, progress, callback
) -> FitPath:
    """Run the optimizer's steps from `problem.z0` (see the module docstring); raises ValueError
    when more than half of the estimates were not finite."""
    targets, names = problem.targets, problem.names
    z, offset = problem.z0, start.offset
    history, iterates, offsets, jacobians, jacobian_vars, losses = [], [], [], [], [], []
    recent = []  # Gauss-Newton: (z, events of each target) of the finite steps
    skipped = 0
    optimizer = problem.optimizer
    state = optimizer.init(z) if names and not isinstance(optimizer, GaussNewton) else None
    bar = Progress(total=problem.steps, enabled=progress and bool(names), unit="step")
    for step in range(problem.steps):
        theta = np.exp(z)
        measured = _measure(problem, ensembles, theta, offset, seed + step)
        offset = fit_offset(targets, measured.groups_of, problem.offset_bounds, offset)
        evaluations = [evaluate(t, measured.groups_of[i], offset) for i, t in enumerate(targets)]
        if start.pending:  # the first step's runs are the start: check them now
            check_start(problem, measured.groups_of, offset, evaluations)
            start = Start(measured.groups_of, start.offset, evaluations)
        loss = sum(e.chi2(t) for e, t in zip(evaluations, targets))
        grad = sum(
            e.chi2_gradient(t) @ measured.jacobians[i]
            for i, (e, t) in enumerate(zip(evaluations, targets))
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
        jacobians.append(measured.jacobians)
        jacobian_vars.append(measured.jacobian_vars)
        if np.all(np.isfinite(grad)) and math.isfinite(loss):
            if problem.newton:
                recent.append((z.copy(), measured.groups_of))
                finite_jacobians = [j for j, h in zip(jacobians, history) if not h.get("skipped")]
                delta = _newton_step(problem, recent, finite_jacobians, z, offset)
                z = problem.clip(z + delta)
            else:
                z, state = _optax_step(problem, z, grad, state)
        else:  # the statistic could not be computed here (too few events): keep theta
            skipped += 1
            history[-1]["skipped"] = True
        if callback is not None:
            estimates = measured.estimates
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
    if names and skipped > problem.steps // 2:
        raise ValueError(
            f"{skipped} of {problem.steps} gradient estimates were not finite (the statistic could "
            "not be computed: too few events in its window?); use more realizations or cycles, a "
            "wider window, or tighter bounds"
        )
    return FitPath(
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


def _measure(problem: FitProblem, ensembles: FitEnsembles, theta, offset, seed) -> _Measurement:
    """One gradient estimate per ensemble at theta (its targets' statistics stacked, free offsets
    at `offset`); each ensemble is warm-started from its run's end at theta."""
    n_targets, n_names = len(problem.targets), len(problem.names)
    estimates = []
    groups_of: list[EventGroups | None] = [None] * n_targets  # each set by its ensemble below
    jac_of, jac_var_of = [None] * n_targets, [None] * n_targets
    for g, ensemble in enumerate(ensembles.ensembles):
        statistic = ensembles.statistic(g, offset)
        estimate = problem.estimator.estimate(statistic, ensemble, problem.names, theta, seed=seed)
        estimates.append(estimate)
        ensembles.warm_start(g, estimate.snapshot)
        rows = statistic.split(np.asarray(estimate.gradient).reshape(-1, n_names))
        rows_se = statistic.split(np.asarray(estimate.stderr).reshape(-1, n_names))
        assert estimate.run is not None  # an estimate at theta runs the ensemble there
        events = EventGroups.of_run(estimate.run, ensemble)
        for k, i in enumerate(ensembles.members[g]):
            groups_of[i] = events
            jac_of[i] = rows[k] * theta  # d statistic / d ln theta
            jac_var_of[i] = (rows_se[k] * theta) ** 2
    return _Measurement(estimates, groups_of, jac_of, jac_var_of)


def _newton_step(problem: FitProblem, recent, jacobian_history, z, offset) -> np.ndarray:
    """A Gauss-Newton step from the events of the `recent` steps pooled (`_gauss_newton.py`)."""
    optimizer = problem.optimizer
    assert isinstance(optimizer, GaussNewton)  # called when problem.newton
    targets = problem.targets
    recent = recent[-optimizer.window :]
    pooled = [EventGroups.pool([groups[i] for _, groups in recent]) for i in range(len(targets))]
    if offset is not None:
        offset = fit_offset(targets, pooled, problem.offset_bounds, offset)
    evaluations = [evaluate(t, pooled[i], offset) for i, t in enumerate(targets)]
    squares = [e.least_squares(t) for e, t in zip(evaluations, targets)]
    slopes = [e.offset_slope for e in evaluations] if offset is not None else None
    shift = z - np.mean([past for past, _ in recent], axis=0)
    return optimizer.step(
        [r for r, _ in squares], [w for _, w in squares], jacobian_history, slopes, shift
    )


def _optax_step(problem: FitProblem, z, grad, state):
    """An optax update of z, projected onto the box."""
    import optax  # here: importing optax costs about a second, and `import jaxslip` skips it

    optimizer = problem.optimizer
    assert not isinstance(optimizer, GaussNewton)  # called when not problem.newton
    updates, state = optimizer.update(np.asarray(grad), state, z)
    return problem.clip(np.asarray(optax.apply_updates(z, updates))), state
