"""Statistics of a `Run`: which events form the independent groups of the bootstrap."""

from __future__ import annotations

import numpy as np

from ._summary import EventSummary, summarize
from ._warnings import MIN_GROUPS


def bootstrap_groups(run, cycles_per_block: float | None = None) -> np.ndarray:
    """Independent groups for error bars: the realizations when there are at least 5, else each
    realization cut into time blocks of at least N loading cycles (N = the number of blocks).

    Why N cycles: the chain advances one well of the potential per loading cycle (1/v), so it
    stands on fresh wells only after about N cycles, and until then its events stay correlated
    through the wells under it. Measured at the standard set (N = 50, 16 realizations x 60
    cycles): the autocorrelation of the per-cycle count of small events is 0.79 at 1 cycle, 0.56
    at 10, 0.32 at 20 and about 0 from 37 on; blocks of 5 cycles gave a bootstrap error of b of
    0.006 against 0.011 over realizations, blocks of 20 cycles 0.011. Adjacent blocks of N cycles
    still correlate (about 0.25 for a correlation falling linearly to 0 at N cycles), so an error
    over blocks may be some 20% low. A run shorter than 2N cycles has one block per realization:
    with a single realization no bootstrap is possible, and the summary says so.

    **Arguments:**

    - `run`: a `Run` (or a `SavedRun`'s `as_run()`).
    - `cycles_per_block`: block length in loading cycles (of the slowest parameter set); given,
      every realization is cut into blocks of at least that many cycles, whatever the number of
      realizations.

    **Returns:** one integer group label per event of the run.
    """
    plan = run.plan
    if cycles_per_block is None:
        if plan.realizations >= MIN_GROUPS:
            return run.member.copy()
        cycles_per_block = float(plan.chain.n_blocks)
    if not cycles_per_block > 0:
        raise ValueError(f"cycles_per_block={cycles_per_block!r} must be > 0 (e.g. N cycles)")
    cycle = 1.0 / (float(np.min(np.asarray(plan.params.v))) * plan.dt)
    n_blocks = max(1, int(plan.steps // (cycles_per_block * cycle)))
    # Equal blocks, each at least cycles_per_block long; an event belongs to the block it starts in.
    block = np.minimum(
        np.asarray(run.events.step_start, np.int64) * n_blocks // max(plan.steps, 1), n_blocks - 1
    )
    return np.asarray(run.member, np.int64) * n_blocks + block


def summarize_run(run, *, param_index: int | None = None, **kwargs) -> EventSummary:
    """`summarize` the events of a run (of one parameter set, if the run has several), with the
    groups of `bootstrap_groups`.

    Keyword arguments go to `jaxslip.summarize` (window, bin_width, n_bootstrap, seed).
    """
    if run.plan.n_param_sets > 1 and param_index is None:
        raise ValueError(
            f"the run has {run.plan.n_param_sets} parameter sets; pass param_index=0.."
            f"{run.plan.n_param_sets - 1} to summarize one of them"
        )
    select = (
        np.ones(len(run.events), bool) if param_index is None else (run.param_index == param_index)
    )
    groups = bootstrap_groups(run)[select]
    return summarize(run.events.mu[select], groups=groups, **kwargs)
