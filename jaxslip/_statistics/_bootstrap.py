"""The bootstrap over independent groups of events (realizations or time blocks), which gives the
statistics their standard errors.

A resample draws `G` of the `G` groups with replacement, so it is fully described by how often it
draws each group: a row of counts `w_g`. Every statistic here is a function of a few sums over the
events of a resample (its histogram, and the count and sum of mu inside a window), and such a sum
is `sum_g w_g s_g` over the same sums `s_g` of each group. So the groups are summed once, and all
resamples are one matrix product `W @ S` (`_Resamples.tally`) instead of one concatenation and one
refit per resample. The draws are the ones of a plain loop over resamples
(`rng.integers(0, G, size=G)` each, from `numpy.random.default_rng(seed)`), so the resamples are
those the loop would make.

**The groups' order.** Draw `g` of a resample picks the `g`-th group in a canonical order that
depends on the groups' contents only (`_canonical_codes`: by their number of events, then by their
sorted magnitudes relative to the smallest), not on their labels. So relabelling the realizations (or numbering the time
blocks differently, or listing the events in another order) leaves every bootstrap error as it
was, for the same seed; ordered by label, the same data would give another draw of the errors.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
from jaxtyping import Float, Int

# Without groups, each event is its own unit: its resamples are tallied from their picks, in
# chunks of at most this many picked events (memory), instead of through a (resamples, events)
# matrix.
_PICKS_PER_CHUNK = 2**22


@dataclasses.dataclass(frozen=True, eq=False)
class _Resamples:
    """The bootstrap resamples of `n_events` events: which units (groups, or single events) each
    resample draws. `usable` is False when no bootstrap is possible (`notes` says why)."""

    n_events: int
    n_bootstrap: int
    seed: int
    n_groups: int | None  # None: the units are single events
    codes: Int[np.ndarray, " events"] | None  # group index of each event, 0 .. n_groups - 1
    counts: Float[np.ndarray, "resamples groups"] | None  # how often each group is drawn
    usable: bool
    notes: str

    def tally(
        self,
        labels: Int[np.ndarray, " events"],
        n_labels: int,
        values: Float[np.ndarray, "events columns"] | None = None,
    ):
        """Per resample: how many of its events carry each label (a histogram, when the labels
        are bins) and the sums of each column of `values` over its events.

        **Returns:** `(histograms (resamples, n_labels), sums (resamples, columns))`, float64
        (whole numbers for the histograms, exact below 2**53 events).
        """
        labels = np.asarray(labels, np.int64)
        values = np.zeros((self.n_events, 0)) if values is None else np.asarray(values, float)
        if self.counts is not None:
            groups, codes = self.n_groups, self.codes
            assert groups is not None and codes is not None  # set with the counts (_resamples)
            per_group = np.bincount(codes * n_labels + labels, minlength=groups * n_labels).reshape(
                groups, n_labels
            )
            sums = (
                np.stack(
                    [np.bincount(codes, weights=column, minlength=groups) for column in values.T],
                    axis=1,
                )
                if values.shape[1]
                else np.zeros((groups, 0))
            )
            return self.counts @ per_group.astype(float), self.counts @ sums
        histograms = np.empty((self.n_bootstrap, n_labels))
        sums = np.empty((self.n_bootstrap, values.shape[1]))
        rng = np.random.default_rng(self.seed)
        n = self.n_events
        rows_per_chunk = max(1, _PICKS_PER_CHUNK // max(n, 1))
        for start in range(0, self.n_bootstrap, rows_per_chunk):
            rows = min(rows_per_chunk, self.n_bootstrap - start)
            picks = np.stack([rng.integers(0, n, size=n) for _ in range(rows)])
            offsets = np.arange(rows)[:, None]
            histograms[start : start + rows] = np.bincount(
                (offsets * n_labels + labels[picks]).ravel(), minlength=rows * n_labels
            ).reshape(rows, n_labels)
            if values.shape[1]:  # how often each event is drawn, times its values
                drawn = np.bincount((offsets * n + picks).ravel(), minlength=rows * n)
                sums[start : start + rows] = drawn.reshape(rows, n).astype(float) @ values
        return histograms, sums


def _canonical_codes(groups: np.ndarray, values: np.ndarray | None) -> np.ndarray:
    """Group index 0 .. G - 1 of each event, the groups ordered by their contents: their number
    of events, then their sorted `values` less the smallest value of all, compared as numbers
    (any fixed total order would serve; groups of equal contents are interchangeable; magnitudes shifted by a
    constant, a change of the moment's unit, keep their order where the shift is exact). Without
    `values`, the order of the sorted labels."""
    _, codes = np.unique(groups, return_inverse=True)
    codes = codes.reshape(-1).astype(np.int64)
    if values is None or codes.size == 0:
        return codes
    shifted = np.asarray(values, np.float64)
    shifted = shifted - shifted.min()  # the same order for magnitudes shifted by a constant
    by_group = np.lexsort((shifted, codes))
    bounds = np.searchsorted(codes[by_group], np.arange(int(codes.max()) + 2))
    sorted_values = shifted[by_group]
    # Big-endian bytes of non-negative floats sort as the numbers do: the key is the sorted
    # magnitudes, compared as numbers, at the cost of a byte comparison.
    sorted_values = sorted_values.astype(">f8")
    keys = [(int(b - a), sorted_values[a:b].tobytes()) for a, b in itertools.pairwise(bounds)]
    rank = np.empty(len(keys), np.int64)
    rank[sorted(range(len(keys)), key=keys.__getitem__)] = np.arange(len(keys))
    return rank[codes]


def _resamples(
    groups: np.ndarray | None,
    n_events: int,
    n_bootstrap: int,
    seed: int,
    values: np.ndarray | None = None,
) -> _Resamples:
    """The resamples of a bootstrap over whole groups (or over single events without groups).
    `values` (the magnitudes) put the groups in their canonical order (module docstring); the
    public statistics always pass them."""
    if groups is None:
        return _Resamples(
            n_events,
            n_bootstrap,
            seed,
            None,
            None,
            None,
            n_bootstrap > 0 and n_events > 0,
            "bootstrap over individual events (no groups given): events are correlated in time, "
            "so this underestimates the error; pass groups (realizations or "
            "bootstrap_groups_from_time)"
            if n_bootstrap
            else "bootstrap switched off (n_bootstrap=0)",
        )
    codes = _canonical_codes(groups, values)
    n_groups = int(codes.max()) + 1 if codes.size else 0
    if n_groups < 2:
        return _Resamples(
            n_events,
            n_bootstrap,
            seed,
            n_groups,
            codes,
            None,
            False,
            "one group only: no bootstrap possible",
        )
    if n_bootstrap == 0:
        return _Resamples(
            n_events,
            0,
            seed,
            n_groups,
            codes,
            None,
            False,
            "bootstrap switched off (n_bootstrap=0)",
        )
    rng = np.random.default_rng(seed)
    counts = np.stack(
        [
            np.bincount(rng.integers(0, n_groups, size=n_groups), minlength=n_groups)
            for _ in range(n_bootstrap)
        ]
    )
    return _Resamples(
        n_events,
        n_bootstrap,
        seed,
        n_groups,
        codes,
        counts.astype(float),
        True,
        f"bootstrap over {n_groups} groups",
    )


@dataclasses.dataclass(frozen=True)
class _Spread:
    """What the resampled values of some statistics say about their errors."""

    stderr: Float[np.ndarray, " statistics"]  # nan where unavailable (see `constant`)
    constant: np.ndarray  # bool per statistic: every resample gave the same value
    ok: np.ndarray  # bool per resample: every statistic could be fitted
    n_ok: int
    n_failed: int
    notes: str


def _spread(
    replicates: Float[np.ndarray, "resamples statistics"],
    resamples: _Resamples,
    tolerance: Float[np.ndarray, " statistics"],
) -> _Spread:
    """Standard deviations over the resamples that could be fitted (a resample with nan in any
    statistic is dropped and counted), nan for a statistic whose resamples all lie within
    `tolerance` of each other: a zero spread is no error bar (one group holds all the events of
    a fit, a breakpoint locked to one value, ...)."""
    n_statistics = replicates.shape[1]
    nothing = np.full(n_statistics, np.nan)
    if not resamples.usable:
        return _Spread(
            nothing, np.zeros(n_statistics, bool), np.zeros(0, bool), 0, 0, resamples.notes
        )
    ok = np.asarray(np.isfinite(replicates).all(axis=1))  # (an array: one per resample)
    n_ok = int(ok.sum())
    n_failed = resamples.n_bootstrap - n_ok
    notes = (
        f"{resamples.notes}; {n_failed} of {resamples.n_bootstrap} resamples failed and "
        "were dropped"
    )
    if n_ok < 2:
        return _Spread(nothing, np.zeros(n_statistics, bool), ok, n_ok, n_failed, notes)
    kept = replicates[ok]
    stderr = kept.std(axis=0, ddof=1)
    constant = np.ptp(kept, axis=0) <= tolerance
    return _Spread(np.where(constant, np.nan, stderr), constant, ok, n_ok, n_failed, notes)


def bootstrap_groups_from_time(step_start, block_steps) -> Int[np.ndarray, " events"]:
    """Bootstrap group of each event from its start step: the index of its time block.

    `group = floor(step_start / block_steps)`. An event belongs to the block in which it starts.
    Blocks must be long against the correlation time of the events for the bootstrap to be honest.
    In this model that time is set by the potential under the chain, not by the loading cycle
    alone: the chain advances one well per loading cycle (`1 / (v dt)` steps, 5000 by default), so
    it takes about N cycles to stand on fresh wells, and per-cycle event counts stay correlated
    over about that many cycles (measured at the standard set, N = 50: autocorrelation 0.6 at 10
    cycles, 0 near 40). Blocks of a few cycles underestimate the error (by 2x for blocks of 5
    cycles there); use blocks of at least N cycles (`jaxslip.bootstrap_groups` does).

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
            f"block_steps={block_steps!r} must be > 0 (e.g. N loading cycles of steps)"
        )
    return np.floor(steps / block).astype(np.int64)
