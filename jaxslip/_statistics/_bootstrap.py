"""The bootstrap over independent groups of events (realizations or time blocks), which gives the
statistics their standard errors."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
from jaxtyping import Float, Int


@dataclasses.dataclass(frozen=True)
class _Bootstrap:
    stderr: Float[np.ndarray, " statistics"]
    n_ok: int
    n_failed: int
    n_groups: int | None
    notes: str


def _bootstrap(
    statistic: Callable[[np.ndarray], np.ndarray],
    mu: np.ndarray,
    groups: np.ndarray | None,
    n_bootstrap: int,
    seed: int,
    n_statistics: int,
) -> _Bootstrap:
    """Standard deviation of `statistic` over resamples of whole groups, drawn with replacement.

    `statistic` returns an array with nan where a resample cannot be fitted; such resamples are
    dropped and counted.
    """
    nothing = np.full(n_statistics, np.nan)
    if groups is None:
        n_units, n_groups = mu.size, None
        kind = (
            "bootstrap over individual events (no groups given): events are correlated in time, "
            "so this underestimates the error; pass groups (realizations or "
            "bootstrap_groups_from_time)"
        )
    else:
        _, codes = np.unique(groups, return_inverse=True)
        sizes = np.bincount(codes)
        n_units = n_groups = int(sizes.size)
        order = np.argsort(codes, kind="stable")
        starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        kind = f"bootstrap over {n_groups} groups"
        if n_groups < 2:
            return _Bootstrap(nothing, 0, 0, n_groups, "one group only: no bootstrap possible")
    if n_bootstrap == 0:
        return _Bootstrap(nothing, 0, 0, n_groups, "bootstrap switched off (n_bootstrap=0)")
    rng = np.random.default_rng(seed)
    replicates = []
    for _ in range(n_bootstrap):
        pick = rng.integers(0, n_units, size=n_units)
        if groups is None:
            sample = mu[pick]
        else:
            # Concatenate the members of each drawn group without a Python loop over groups.
            lengths = sizes[pick]
            within = np.arange(lengths.sum()) - np.repeat(np.cumsum(lengths) - lengths, lengths)
            sample = mu[order[np.repeat(starts[pick], lengths) + within]]
        replicates.append(statistic(sample))
    replicates = np.asarray(replicates, dtype=float).reshape(n_bootstrap, n_statistics)
    ok = np.isfinite(replicates).all(axis=1)
    n_ok = int(ok.sum())
    stderr = replicates[ok].std(axis=0, ddof=1) if n_ok >= 2 else nothing
    notes = f"{kind}; {n_bootstrap - n_ok} of {n_bootstrap} resamples failed and were dropped"
    return _Bootstrap(stderr, n_ok, n_bootstrap - n_ok, n_groups, notes)


def bootstrap_groups_from_time(step_start, block_steps) -> Int[np.ndarray, " events"]:
    """Bootstrap group of each event from its start step: the index of its time block.

    `group = floor(step_start / block_steps)`. An event belongs to the block in which it starts.
    Blocks must be long against the correlation time of the events for the bootstrap to be honest:
    events cluster within a loading cycle (`1 / (v dt)` steps, 5000 by default), so use blocks of
    several cycles.

    **Arguments:**

    - `step_start`: 1-D array, the step at which each event starts.
    - `block_steps`: block length in steps, > 0.

    **Returns:**

    Integer array of block indices, one per event.

    **Example:**

    ```python
    import jaxslip._statistics as st

    print(st.bootstrap_groups_from_time([0, 4999, 5000, 12000], 5000))  # [0 0 1 2]
    ```
    """
    steps = np.asarray(step_start, dtype=float)
    if steps.ndim != 1 or not np.isfinite(steps).all():
        raise ValueError("step_start must be a 1-D array of finite step numbers")
    block = float(block_steps)
    if not (math.isfinite(block) and block > 0):
        raise ValueError(
            f"block_steps={block_steps!r} must be > 0 (e.g. 10 loading cycles of steps)"
        )
    return np.floor(steps / block).astype(np.int64)
