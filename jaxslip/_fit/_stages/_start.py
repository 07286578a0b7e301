"""Where a fit starts: the targets against the model's events at theta0, and the one place where
the targets are checked against what the model reaches before the fit moves.

With a free magnitude offset (or nothing else to fit) the start is one run per ensemble at
theta0, whose events give the first offset; otherwise the first step's runs are the start
(`Start.pending` until the loop's first step settles it), so no run is spent on it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .._ensembles import FitEnsembles
from .._evaluation import check_overlap, evaluate, fit_offset
from ._prepare import FitProblem


@dataclasses.dataclass(frozen=True, eq=False)
class Start:
    """The targets at the start.

    **Fields:** `groups_of` (per target, the model's events it was compared with), `offset`
    (the first free offset, or None), `evaluations` (per target, `_evaluation.Evaluation`); all
    None while the start is pending (the first step's runs will be the start).
    """

    groups_of: list | None
    offset: float | None
    evaluations: list | None

    @property
    def pending(self) -> bool:
        return self.evaluations is None


def start(problem: FitProblem, ensembles: FitEnsembles) -> Start:
    """The start of a fit: one run per ensemble at theta0 when a free offset needs its first
    value (or only the offset is fitted); else pending (the first step's runs)."""
    if not (problem.free or not problem.names):
        return Start(None, None, None)
    groups_of = ensembles.run(problem.names, np.exp(problem.z0))
    offset = fit_offset(problem.targets, groups_of, problem.offset_bounds, None)
    evaluations = [evaluate(t, groups_of[i], offset) for i, t in enumerate(problem.targets)]
    check_start(problem, groups_of, offset, evaluations)
    return Start(groups_of, offset, evaluations)


def check_start(problem: FitProblem, groups_of, offset, evaluations) -> None:
    """The checks of the targets against the model's events at the start, before the fit takes
    a step: a curve with fewer than two points inside the model's range after the offset is
    refused here (`check_overlap`). A check of what the model can reach belongs here too."""
    check_overlap(problem.targets, groups_of, offset, evaluations)
