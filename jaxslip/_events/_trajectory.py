"""Events of a whole trajectory at once: `detect_events` (from displacements) and `label_points`
(the cluster of every lattice point of a slip mask)."""

from __future__ import annotations

import operator

import numpy as np

from ._clusters import _Clusters, _components, _neighbour_edges, _run_clusters, _to_events
from ._detector import EnsembleEventDetector, EventDetector, _check_lattice
from ._events import Events
from ._runs import _time_runs


def detect_events(
    dx: np.ndarray,
    threshold: float,
    *,
    connectivity: int = 4,
    periodic: bool = False,
    chunk_size: int | None = None,
) -> Events:
    """Slip events of a whole trajectory of displacements `dx` (T, N).

    **Arguments:** `dx`, `threshold`, `connectivity`, `periodic`: as for `EventDetector`;
    `chunk_size`: feed the detector this many rows at a time (exercises stitching; same result).

    **Returns:** all events, sorted by step_start, first_block, then lowest block of the first row.
    """
    dx = np.asarray(dx, dtype=np.float64)
    if dx.ndim != 2:
        raise ValueError(f"dx must be 2-D (steps, blocks), got shape {dx.shape}")
    detector = EnsembleEventDetector(1, dx.shape[1], connectivity=connectivity, periodic=periodic)
    n_rows = dx.shape[0]
    size = max(n_rows, 1) if chunk_size is None else operator.index(chunk_size)
    if size < 1:
        raise ValueError(f"chunk_size must be >= 1, got {size}")
    threshold = EventDetector._scalar(threshold)
    parts = [
        detector._push(dx[None, a : a + size], threshold, None) for a in range(0, n_rows, size)
    ]
    parts.append(detector._close_all())
    return detector._emit(_Clusters.concatenate(parts))[0]


def label_points(
    mask: np.ndarray, *, connectivity: int = 4, periodic: bool = False
) -> tuple[np.ndarray, int]:
    """Cluster label of every lattice point.

    **Arguments:** `mask`: slipping points (T, N), bool; `connectivity`, `periodic`: as for
    `EventDetector`.

    **Returns:** `(labels, n_clusters)`: int64 labels (T, N), 0 where not slipping and 1..n_clusters
    in the order of the events `detect_events` returns for this mask (so `segment_sum(dx, labels)`
    gives their moments), and the number of clusters.
    """
    mask = np.asarray(mask, dtype=bool)
    if mask.ndim != 2:
        raise ValueError(f"mask must be 2-D (steps, blocks), got shape {mask.shape}")
    n_rows, n_blocks = mask.shape
    _check_lattice(n_blocks, connectivity)
    runs = _time_runs(mask[None])
    src, dst = _neighbour_edges(runs, n_rows, n_blocks, connectivity, bool(periodic))
    labels, n_labels = _components(runs.first.size, src, dst)
    order = np.argsort(runs.first * n_blocks + runs.block, kind="stable")
    clusters = _run_clusters(runs, np.zeros(order.size), 0, 0, (n_blocks + 63) // 64)
    _, _, event_order = _to_events(
        clusters.take(order).reduce(labels[order], n_labels), n_blocks, bool(periodic)
    )
    rank = np.empty(n_labels, np.int64)
    rank[event_order] = np.arange(1, n_labels + 1)
    out = np.zeros(mask.shape, np.int64)
    out.ravel()[runs.points(n_blocks)] = np.repeat(rank[labels], runs.length)
    return out, n_labels
