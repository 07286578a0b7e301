"""The scan behind the model's reach: the magnitudes of the paper's model over a box of
parameters and ends, kept as per-realization histograms (`ModelReach`, `_reach.py`).

One batched `jaxslip.simulate` per chain end and group of points (every point on the same
`realizations` potentials, common random numbers), each member's event magnitudes counted in
bins of `HISTOGRAM_WIDTH` over `HISTOGRAM_RANGE`: enough to recompute, for any catalog window,
the slope a fit of the model's curve sees (`_reach.py`), without the events themselves.
"""

from __future__ import annotations

import math
import time

import numpy as np

HISTOGRAM_WIDTH = 0.05
HISTOGRAM_RANGE = (-14.0, 10.0)
SCANNED = ("s1", "s2", "k", "gamma")


def histogram_edges() -> np.ndarray:
    lo, hi = HISTOGRAM_RANGE
    return lo + HISTOGRAM_WIDTH * np.arange(round((hi - lo) / HISTOGRAM_WIDTH) + 1)


def scan_histograms(
    points: dict,
    boundary_name: str,
    *,
    n_blocks: int = 50,
    realizations: int = 4,
    cycles: float = 10.0,
    burn_cycles: float = 10.0,
    seed: int = 0,
    group: int = 24,
    progress=print,
) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Per-realization magnitude histograms at every point of `points` (`{name: values}` over
    `SCANNED`, one value per point) with the named ends.

    **Returns:** `(counts (points, realizations, bins), n_events (points, realizations), status
    per point)`; a point whose run failed (unstable, left its potential) has zero counts and its
    status.
    """
    from .._io import boundary_from_name
    from .._model import Chain, Params
    from .._simulation import simulate

    n = len(points[SCANNED[0]])
    edges = histogram_edges()
    counts = np.zeros((n, realizations, edges.size - 1), np.int64)
    totals = np.zeros((n, realizations), np.int64)
    status = ["ok"] * n
    chain = Chain(n_blocks=n_blocks, boundary=boundary_from_name(boundary_name))
    start = time.perf_counter()

    def run(indices):
        params = Params(**{name: np.asarray(points[name], float)[indices] for name in SCANNED})
        result = simulate(
            params,
            chain,
            cycles=cycles,
            burn_cycles=burn_cycles,
            realizations=realizations,
            seed=seed,
            throw=False,
        )
        return result

    for first in range(0, n, group):
        indices = np.arange(first, min(n, first + group))
        result = run(indices)
        if result.status != "ok":  # find the failing points one by one
            for i in indices:
                alone = run(np.array([i]))
                if alone.status != "ok":
                    status[i] = alone.status
                    continue
                _count(alone, [i], realizations, edges, counts, totals)
        else:
            _count(result, indices, realizations, edges, counts, totals)
        if progress:
            progress(
                f"{boundary_name}: {indices[-1] + 1}/{n} points, "
                f"{time.perf_counter() - start:.0f} s"
            )
    return counts, totals, status


def _count(run, indices, realizations, edges, counts, totals) -> None:
    mu = run.mu
    for j, i in enumerate(indices):
        for r in range(realizations):
            member = j * realizations + r
            values = mu[run.member == member]
            counts[i, r] = np.histogram(values, bins=edges)[0]
            totals[i, r] = values.size


def box_design(n_random: int, seed: int, bounds: dict) -> dict:
    """`n_random` points log-uniform over the box (`{name: (lo, hi)}` of `SCANNED`), seeded."""
    rng = np.random.default_rng(seed)
    return {
        name: np.exp(rng.uniform(math.log(bounds[name][0]), math.log(bounds[name][1]), n_random))
        for name in SCANNED
    }
