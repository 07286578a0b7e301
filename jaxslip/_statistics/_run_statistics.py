"""Statistics of a `Run`: which events form the independent groups of the bootstrap."""

from __future__ import annotations

import numpy as np

from ._bootstrap import bootstrap_groups_from_time
from ._summary import EventSummary, summarize


def bootstrap_groups(run, cycles_per_block: float | None = None) -> np.ndarray:
    """Independent groups for error bars: realizations when there are several, else time blocks
    of the single run.

    Events cluster within a loading cycle (big events repeat with period 1/v), so a block is never
    shorter than one cycle; by default the run is cut into 10 blocks of at least one cycle each
    (`cycles_per_block` overrides).
    """
    plan = run.plan
    if plan.realizations >= 2:
        return run.member.copy()
    cycle = 1.0 / (float(np.max(np.asarray(plan.params.v))) * plan.dt)
    if cycles_per_block is None:
        cycles_per_block = max(1.0, plan.steps / cycle / 10.0)
    return bootstrap_groups_from_time(run.events.step_start, max(1, int(cycles_per_block * cycle)))


def summarize_run(run, *, param_index: int | None = None, **kwargs) -> EventSummary:
    """`summarize` the events of a run (of one parameter set, if the run has several).

    Keyword arguments go to `jaxslip.summarize` (window, bin_width, n_bootstrap, seed).
    """
    if run.plan.n_param_sets > 1 and param_index is None:
        raise ValueError(
            f"the run has {run.plan.n_param_sets} parameter sets; pass param_index=0.."
            f"{run.plan.n_param_sets - 1} to summarize one of them"
        )
    select = np.ones(len(run.events), bool) if param_index is None else (
        run.param_index == param_index)
    groups = bootstrap_groups(run)[select]
    return summarize(run.events.mu[select], groups=groups, **kwargs)
