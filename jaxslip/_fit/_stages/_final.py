"""The fitted parameters and the final run: the average of the iterates over the last
`average_last` fraction of the finite steps (in z), and one run per ensemble there, as long as
the averaged steps together (default), whose events give the fitted curves, the offset and the
model's sampling variance in the errors."""

from __future__ import annotations

import dataclasses

import numpy as np

from .._ensembles import FitEnsembles
from .._evaluation import check_overlap, evaluate, fit_offset
from ._loop import FitPath
from ._prepare import FitProblem


@dataclasses.dataclass(frozen=True, eq=False)
class FinalRun:
    """The fit's result before its errors.

    **Fields:** `z` (the fitted ln theta); `averaged` (the steps averaged into it); `groups_of`
    (per target, the final run's events); `offset` (fitted on them, or None); `evaluations` (per
    target, at the final run); `notes` (curves only partly inside the model's range there).
    """

    z: np.ndarray
    averaged: list[int]
    groups_of: list
    offset: float | None
    evaluations: list
    notes: list[str]


def final_run(problem: FitProblem, ensembles: FitEnsembles, path: FitPath) -> FinalRun:
    """Average the last finite iterates and run every ensemble there (when only the offset is
    fitted, the start's run is the fit's)."""
    finite = path.finite
    n_avg = max(1, round(problem.average_last * len(finite))) if finite else 0
    averaged = finite[-n_avg:] if n_avg else []
    offset = path.offset
    if averaged:
        z = np.mean(np.asarray([path.iterates[i] for i in averaged]), axis=0)
        final_cycles = problem.final_cycles
        if final_cycles is None:  # as much model data as the averaged iterates saw
            first = ensembles.ensembles[0]
            final_cycles = len(averaged) * first.steps / first.cycle_steps
        groups_of = ensembles.run(problem.names, np.exp(z), final_cycles)
        offset = fit_offset(problem.targets, groups_of, problem.offset_bounds, offset)
    else:
        z, groups_of = path.z, path.start.groups_of
        assert groups_of is not None  # the loop's first step settles the start
    evaluations = [evaluate(t, groups_of[i], offset) for i, t in enumerate(problem.targets)]
    notes = check_overlap(problem.targets, groups_of, offset, evaluations)
    return FinalRun(z, averaged, groups_of, offset, evaluations, notes)
