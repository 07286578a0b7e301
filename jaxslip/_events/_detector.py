"""Streaming detection of slip events (host side, NumPy): the detectors.

A lattice point `(n, i)` (sampled step `n`, block `i`) *slips* when its displacement
`dx[n, i] = x_i(t_{n+1}) - x_i(t_n)` exceeds the threshold `dx_min`. An *event* is a connected
cluster of slipping points in the (time, block) lattice: 4-connectivity links nearest neighbours
in time and in block index, 8-connectivity adds the diagonals. With periodic ends block `0` and
block `N - 1` are neighbours (for 8-connectivity also diagonally across the seam).

Runs are long (1e7 steps x 50 blocks), so `EventDetector` takes chunks of consecutive rows and
stitches clusters across chunk boundaries. An event that reaches the last row seen so far stays
open; it is emitted once a later row no longer touches it, or by `finish()`. The state kept
between chunks is O(open events + N): per open event its accumulators, plus per block the open
event its point in the last row belongs to.

**Algorithm.** Slipping points come in *runs*: maximal intervals of rows in which one block
slips. Runs along time are few (an event is narrow and long: in a chunk of the paper's standard
run there are ~70 slipping points per run, against ~6 per run along the blocks), so the detector
finds them with one vectorized pass over the chunk and then works on runs only. Runs of
neighbouring blocks are linked when their row intervals overlap (4-conn) or overlap once widened
by one row (8-conn), by a `searchsorted` range join; with periodic ends block N - 1 is joined to a
copy of block 0. A run that starts in the chunk's first row is linked to the open event of the
point it touches in the previous chunk's last row (per member and block, the carry).
Connected components (`_clusters._components`, hooking and pointer jumping in numpy; the labels
are SciPy's csgraph ones, a test checks) then merge runs and open events, and per-cluster
sums and a block-occupancy bitset are reduced with `reduceat`. Nothing loops over rows or points
in Python. The pieces: runs in `_runs.py`, links and components in `_clusters.py`, bitsets in
`_bits.py`; `_trajectory.py` applies the same steps to a whole trajectory at once.

`EnsembleEventDetector` does this for B chains in one call (their lines of blocks kept apart, so
members never share an event); `EventDetector` is the one-chain case.

**Speed** (development machine, 2 shared CPU cores, NumPy 2.4, SciPy 1.17): one push of a chunk
of 64 members x 1310 rows x 50 blocks from a standard-parameter run (15 % of the points slipping,
9,614 runs) takes ~23 ms, ~5 ns per lattice point, most of it the dense passes (threshold,
run starts and ends, gathering the slipping displacements). The previous row-run detector, one
call per member, took ~44 ms on the same chunk.

**Conventions.**
- `step_start` is the sampled step of the first row; rows of a chunk are at `step_offset + row`.
  Chunks are always taken as consecutive in time: `step_offset` only sets the reported steps, and
  `duration` counts rows actually pushed.
- `first_block`/`last_block`: for free ends the minimum and maximum block of the cluster. For
  periodic ends, the arc of the ring that covers the cluster's blocks while leaving out the largest
  circular gap; `first_block > last_block` means the arc wraps across the seam (blocks
  {48, 49, 0, 1} of 50 give first 48, last 1), and a cluster covering every block gives first 0,
  last `N - 1`. A connected cluster always covers one contiguous arc, so that gap is unique.
- Events are sorted by `step_start`, then `first_block`, then the lowest block in the first row
  (which makes the order total and independent of chunking). Each `push` returns its events in
  this order; an event that lasts long is emitted after shorter ones that start later, so
  `Events.concatenate` of successive pushes is not sorted as a whole (`detect_events` is).
"""

from __future__ import annotations

import operator

import numpy as np

from ._clusters import (
    _carry_edges,
    _Clusters,
    _components,
    _neighbour_edges,
    _run_clusters,
    _to_events,
)
from ._events import Events
from ._runs import SlotSums, _Runs, _take_flat, _time_runs, _word_runs


def _check_lattice(n_blocks: int, connectivity: int) -> None:
    if n_blocks < 1:
        raise ValueError(f"n_blocks must be >= 1, got {n_blocks}")
    if connectivity not in (4, 8):
        raise ValueError(f"connectivity must be 4 or 8, got {connectivity!r}")


def _check_finite(dx: np.ndarray, row0: int, step0: int, ensemble: bool) -> None:
    """ValueError naming the first row (B, T, N) with a NaN or infinite displacement."""
    if np.isfinite(dx.sum()):  # one cheap reduction in the usual case
        return
    finite_rows = np.isfinite(dx).all(axis=2)
    if not finite_rows.all():  # else the sum merely overflowed
        member, bad = np.argwhere(~finite_rows)[0]
        where = f"member {member}, " if ensemble else ""
        raise ValueError(
            "the trajectory contains non-finite displacements, at "
            f"{where}row {row0 + bad} (row {bad} of this chunk, step {step0 + bad})"
        )


class EnsembleEventDetector:
    """Streaming slip-event detector for B chains at once, over chunks of rows `dx` (B, T, N).

    One call handles every member, so that its fixed costs (a few hundred microseconds) are paid
    once per chunk rather than once per member. Members never share an event.

    **Arguments:** `n_members`: B; `n_blocks`: N; `connectivity`: 4 or 8; `periodic`: block 0
    neighbours N - 1.
    """

    def __init__(
        self, n_members: int, n_blocks: int, *, connectivity: int = 4, periodic: bool = False
    ):
        self.n_members = operator.index(n_members)
        if self.n_members < 1:
            raise ValueError(f"n_members must be >= 1, got {self.n_members}")
        self.n_blocks = operator.index(n_blocks)
        _check_lattice(self.n_blocks, connectivity)
        self.connectivity = connectivity
        self.periodic = bool(periodic)
        self._n_words = (self.n_blocks + 63) // 64
        self._rows = 0  # rows pushed so far
        self._open = _Clusters.empty(self._n_words)
        self._close_all()

    @property
    def n_open(self) -> int:
        """Number of events still open (touching the last row pushed)."""
        return len(self._open)

    def _close_all(self) -> _Clusters:
        """Forget the open events and return them."""
        closed = self._open
        self._open = _Clusters.empty(self._n_words)
        # Per member and block: the open event its point in the last row pushed belongs to, or -1.
        self._carry = np.full((self.n_members, self.n_blocks), -1, np.int64)
        return closed

    def push(
        self,
        dx: np.ndarray,
        threshold,
        step_offset: int | None = None,
        *,
        check_finite: bool = True,
    ) -> tuple[Events, np.ndarray]:
        """Add the next chunk of rows.

        **Arguments:** `dx`: displacements (B, T, N), T may be 0; `threshold`: a point of member b
        slips when `dx[b] > threshold[b]` (a scalar applies to all); `step_offset`: step of the
        chunk's first row (default: rows pushed so far); `check_finite`: refuse NaN or infinite
        displacements (False for a caller that has checked them already).

        **Returns:** `(events, member)`: the events completed by this chunk (possibly none),
        sorted by member and then as `Events` are, and the member of each.
        """
        return self._emit(self._push(dx, threshold, step_offset, check_finite=check_finite))

    def finish(self) -> tuple[Events, np.ndarray]:
        """Close and return the events still open, as `push` does; the detector can then start
        a new stream."""
        return self._emit(self._close_all())

    def _emit(self, clusters: _Clusters) -> tuple[Events, np.ndarray]:
        events, member, _ = _to_events(clusters, self.n_blocks, self.periodic)
        return events, member

    def _thresholds(self, threshold) -> np.ndarray:
        threshold = np.broadcast_to(np.asarray(threshold, np.float64), (self.n_members,))
        if not np.isfinite(threshold).all():
            raise ValueError(f"threshold must be finite, got {threshold}")
        return threshold

    def push_summary(
        self, words: np.ndarray, run_sums: np.ndarray, step_offset: int | None = None
    ) -> tuple[Events, np.ndarray]:
        """`push` for a chunk given by its slip summary (`_integration.slip_summary`, computed
        with the chunk on the device) instead of its displacements: the same events.

        **Arguments:** `words`: (B, T, ceil(N / 64)) uint64 slip bits; `run_sums`: (B, T, N) float64
        sums of dx along each run so far in the chunk (or their `SlotSums`), or a list of such
        for consecutive groups of members (read in place: the lanes of `_integration/_lanes.py`
        hand over their outputs without a copy), whose members beyond the first B are ignored;
        `step_offset`: as for `push`.
        """
        words = np.ascontiguousarray(words, dtype=np.uint64)
        groups = [
            part if isinstance(part, SlotSums) else np.asarray(part, dtype=np.float64)
            for part in (run_sums if isinstance(run_sums, (list, tuple)) else [run_sums])
        ]
        n_rows = words.shape[1] if words.ndim == 3 else -1
        if (
            words.shape != (self.n_members, n_rows, self._n_words)
            or any(part.shape[1:] != (n_rows, self.n_blocks) for part in groups)
            or sum(part.shape[0] for part in groups) < self.n_members
        ):
            raise ValueError(
                f"slip summary of shapes {words.shape} and "
                f"{[part.shape for part in groups]}, expected "
                f"({self.n_members}, T, {self._n_words}) and "
                f"({self.n_members}, T, {self.n_blocks})"
            )
        offset = self._offset(step_offset)
        if n_rows == 0:
            return self._emit(_Clusters.empty(self._n_words))
        runs = _word_runs(words, self.n_blocks)
        return self._emit(self._add_runs(runs, _take_flat(groups, runs.flat_last), n_rows, offset))

    def _offset(self, step_offset: int | None) -> int:
        return self._rows if step_offset is None else operator.index(step_offset)

    def _push(
        self, dx: np.ndarray, threshold, step_offset: int | None, *, check_finite: bool = True
    ) -> _Clusters:
        dx = np.ascontiguousarray(dx, dtype=np.float64)
        if dx.ndim != 3 or dx.shape[0] != self.n_members or dx.shape[2] != self.n_blocks:
            raise ValueError(
                f"dx must have shape ({self.n_members}, T, {self.n_blocks}), got {dx.shape}"
            )
        threshold = self._thresholds(threshold)
        offset = self._offset(step_offset)
        n_rows = dx.shape[1]
        if n_rows == 0:
            return _Clusters.empty(self._n_words)
        if check_finite:
            _check_finite(dx, self._rows, offset, ensemble=self.n_members > 1)

        runs = _time_runs(dx > threshold[:, None, None])
        # Direct sums per run: no cancellation, as cumulative sums over the chunk would have.
        lengths = runs.length
        moment = (
            np.add.reduceat(dx.ravel()[runs.points(self.n_blocks)], np.cumsum(lengths) - lengths)
            if lengths.size
            else np.zeros(0)
        )
        return self._add_runs(runs, moment, n_rows, offset)

    def _add_runs(self, runs: _Runs, moment: np.ndarray, n_rows: int, offset: int) -> _Clusters:
        """Merge a chunk's runs (with their moments) into the open events; return the events
        this chunk completed. `offset`: the step of the chunk's first row."""
        n_open = len(self._open)
        src, dst = _neighbour_edges(runs, n_rows, self.n_blocks, self.connectivity, self.periodic)
        top_src, top_dst = _carry_edges(runs, self._carry, self.connectivity, self.periodic)
        # Nodes: the open events (sorted by where they start), then the runs sorted by first row
        # and block, the order `reduce` needs.
        order = np.argsort(runs.first * self.n_blocks + runs.block, kind="stable")
        node = np.empty(order.size, np.int64)
        node[order] = n_open + np.arange(order.size)
        labels, n_labels = _components(
            n_open + order.size, np.r_[node[src], node[top_src]], np.r_[node[dst], top_dst]
        )
        clusters = _run_clusters(runs, moment, self._rows, offset, self._n_words).take(order)
        merged = _Clusters.concatenate([self._open, clusters]).reduce(labels, n_labels)

        is_open = merged.last_row == self._rows + n_rows - 1
        # Keep open events sorted by where they start: followed by the runs of the next chunk,
        # the nodes are then in the order `reduce` needs.
        keep = np.flatnonzero(is_open)
        keep = keep[np.lexsort((merged.start_col[keep], merged.start_row[keep]))]
        position = np.empty(n_labels, np.int64)
        position[keep] = np.arange(keep.size)
        touching = np.flatnonzero(runs.last == n_rows - 1)
        self._carry = np.full((self.n_members, self.n_blocks), -1, np.int64)
        self._carry[runs.member[touching], runs.block[touching]] = position[labels[node[touching]]]
        self._open = merged.take(keep)
        self._rows += n_rows
        return merged.take(~is_open)


class EventDetector:
    """Streaming slip-event detector over chunks of rows `dx` (T, N) of one chain.

    **Arguments:** `n_blocks`: N; `connectivity`: 4 or 8; `periodic`: block 0 neighbours N - 1.
    """

    def __init__(self, n_blocks: int, *, connectivity: int = 4, periodic: bool = False):
        self._ensemble = EnsembleEventDetector(
            1, n_blocks, connectivity=connectivity, periodic=periodic
        )
        self.n_blocks = self._ensemble.n_blocks
        self.connectivity = connectivity
        self.periodic = self._ensemble.periodic

    @property
    def n_open(self) -> int:
        """Number of events still open (touching the last row pushed)."""
        return self._ensemble.n_open

    def push(self, dx: np.ndarray, threshold: float, step_offset: int | None = None) -> Events:
        """Add the next chunk of rows.

        **Arguments:** `dx`: displacements (T, N), T may be 0; `threshold`: a point slips when
        `dx > threshold`; `step_offset`: step of the chunk's first row (default: rows pushed so
        far).

        **Returns:** the events completed by this chunk (possibly none), sorted.
        """
        return self._ensemble.push(self._one(dx), self._scalar(threshold), step_offset)[0]

    def finish(self) -> Events:
        """Close and return the events still open; the detector can then start a new stream."""
        return self._ensemble.finish()[0]

    def _one(self, dx: np.ndarray) -> np.ndarray:
        dx = np.asarray(dx, dtype=np.float64)
        if dx.ndim != 2 or dx.shape[1] != self.n_blocks:
            raise ValueError(f"dx must have shape (T, {self.n_blocks}), got {dx.shape}")
        return dx[None]

    @staticmethod
    def _scalar(threshold) -> float:
        threshold = float(threshold)
        if not np.isfinite(threshold):
            raise ValueError(f"threshold must be finite, got {threshold}")
        return threshold
