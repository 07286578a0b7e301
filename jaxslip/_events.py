"""Streaming detection of slip events (host side, NumPy).

A lattice point `(n, i)` (sampled step `n`, block `i`) *slips* when its displacement
`dx[n, i] = x_i(t_{n+1}) - x_i(t_n)` exceeds the threshold `dx_min`. An *event* is a connected
cluster of slipping points in the (time, block) lattice: 4-connectivity links nearest neighbours
in time and in block index, 8-connectivity adds the diagonals. With periodic ends block `0` and
block `N - 1` are neighbours (for 8-connectivity also diagonally across the seam).

Runs are long (1e7 steps x 50 blocks), so `EventDetector` takes chunks of consecutive rows and
stitches clusters across chunk boundaries. An event that reaches the last row seen so far stays
open; it is emitted once a later row no longer touches it, or by `finish()`. The state kept
between chunks is O(open events): per open event its accumulators, plus the runs of the last row.

**Algorithm.** In each row the slipping points form *runs* (maximal intervals of blocks), found
from the flat indices of the slipping points (O(points) after one pass over the chunk). Runs of
consecutive rows are linked when their block intervals overlap (4-conn) or overlap once widened by
one block (8-conn), found by a vectorized `searchsorted` range join; the seam adds links between
runs at block 0 and block `N - 1`. The previous chunk's last row re-enters as a virtual row -1
whose runs stand for their open events; `scipy.sparse.csgraph.connected_components` then merges
runs and open events, and per-cluster sums and a block-occupancy bitset are reduced with
`reduceat`. Nothing loops over rows or points in Python.

**Speed** (measured on the development machine, 2 shared CPU cores, NumPy 2.4, SciPy 1.17, best
of 15): one `push` of a 50,000 x 50 chunk with 1 % slipping points takes about 12 ms, for 4-conn
free ends and 8-conn periodic ends alike (median 12 ms; ~24,000 events); 5 % slipping about
55 ms; every point slipping about 80 ms; a chunk in which one open event creeps on about 11 ms.
`label_points` on the 1 % chunk takes about 11 ms.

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

import dataclasses
import operator
from collections.abc import Sequence

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

_ALL_BITS = np.uint64(0xFFFF_FFFF_FFFF_FFFF)


@dataclasses.dataclass(frozen=True, eq=False)
class Events:
    """Slip events of one run (NumPy arrays, one entry per event, sorted by step_start then
    first_block; see the module docstring for the block-arc convention of periodic ends).

    `eq=False`: element-wise array fields make value equality ambiguous, so identity is kept.
    """

    moment: np.ndarray  # float64, sum of dx over the cluster
    step_start: np.ndarray  # int64, sampled step of the first row, global
    duration: np.ndarray  # int64 >= 1, number of rows
    first_block: np.ndarray  # int64, 0-based
    last_block: np.ndarray  # int64, 0-based; < first_block when a periodic arc wraps
    n_blocks: np.ndarray  # int64, distinct blocks
    n_points: np.ndarray  # int64, lattice points

    def __post_init__(self) -> None:
        length = len(np.asarray(self.moment))
        for field in dataclasses.fields(self):
            dtype = np.float64 if field.name == "moment" else np.int64
            value = np.asarray(getattr(self, field.name), dtype=dtype)
            if value.shape != (length,):
                raise ValueError(f"Events.{field.name}: shape {value.shape}, expected ({length},)")
            object.__setattr__(self, field.name, value)  # frozen: coerce once, here

    @property
    def mu(self) -> np.ndarray:
        """Log moment `ln M` per event."""
        return np.log(self.moment)

    def __len__(self) -> int:
        return len(self.moment)

    @classmethod
    def empty(cls) -> Events:
        """No events."""
        return cls(**{f.name: np.zeros(0) for f in dataclasses.fields(cls)})

    @classmethod
    def concatenate(cls, items: Sequence[Events]) -> Events:
        """Events of `items` one after the other, in the given order (no re-sorting)."""
        if not items:
            return cls.empty()
        return cls(**{f.name: np.concatenate([getattr(e, f.name) for e in items])
                      for f in dataclasses.fields(cls)})

    def select(self, index) -> Events:
        """The events picked by a boolean mask or integer index (a single integer keeps an
        `Events` of length 1)."""
        index = np.asarray(index)
        if index.ndim == 0:
            index = index[None]
        return Events(**{f.name: getattr(self, f.name)[index] for f in dataclasses.fields(self)})


@dataclasses.dataclass(frozen=True, eq=False)
class _Clusters:
    """Accumulators of complete or partial clusters; a single run is the smallest cluster."""

    moment: np.ndarray  # float64
    n_points: np.ndarray
    start_row: np.ndarray  # row index counted over all pushed rows, for durations
    start_step: np.ndarray  # reported step of the first row
    start_col: np.ndarray  # lowest block in the first row: final tie-breaker of the order
    last_row: np.ndarray
    bits: np.ndarray  # (n, n_words) uint64 block-occupancy bitset

    def __len__(self) -> int:
        return len(self.moment)

    @classmethod
    def empty(cls, n_words: int) -> _Clusters:
        none = np.zeros(0, np.int64)
        return cls(np.zeros(0), none, none, none, none, none, np.zeros((0, n_words), np.uint64))

    @classmethod
    def concatenate(cls, items: Sequence[_Clusters]) -> _Clusters:
        return cls(*(np.concatenate([getattr(c, f.name) for c in items])
                     for f in dataclasses.fields(cls)))

    def take(self, index: np.ndarray) -> _Clusters:
        return _Clusters(*(getattr(self, f.name)[index] for f in dataclasses.fields(self)))

    def reduce(self, labels: np.ndarray, n_labels: int) -> _Clusters:
        """Merge members with equal label; labels are 0..n_labels-1, all present, and the result
        is in label order. Members must be sorted by (start_row, start_col): a stable sort by
        label then puts first in each group the member holding the merged cluster's first point
        (and is ~10x faster than a lexsort)."""
        order = np.argsort(labels, kind="stable")
        if n_labels == len(self):
            return self.take(order)
        sorted_labels = labels[order]
        heads = np.flatnonzero(np.r_[True, sorted_labels[1:] != sorted_labels[:-1]])
        lead = order[heads]
        return _Clusters(
            moment=np.add.reduceat(self.moment[order], heads),
            n_points=np.add.reduceat(self.n_points[order], heads),
            start_row=self.start_row[lead],
            start_step=self.start_step[lead],
            start_col=self.start_col[lead],
            last_row=np.maximum.reduceat(self.last_row[order], heads),
            bits=np.bitwise_or.reduceat(self.bits[order], heads, axis=0),
        )


def _expand(starts: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """`concatenate([arange(s, s + l) for s, l in zip(starts, lengths)])`, without the loop."""
    offsets = np.cumsum(lengths) - lengths
    return np.arange(int(lengths.sum())) + np.repeat(starts - offsets, lengths)


def _find_runs(points: np.ndarray,
               n_blocks: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Maximal intervals of slipping blocks per row, sorted by row then block.

    **Arguments:** `points`: sorted flat indices of the slipping points of a (T, N) mask (working
    on them is O(points): cheap for sparse slip); `n_blocks`: N.

    **Returns:** `(row, lo, hi, run_of_point)`: per run its row and first and last block; per
    point the index of its run.
    """
    breaks = np.ones(points.size, bool)
    breaks[1:] = (np.diff(points) != 1) | (points[1:] % n_blocks == 0)
    heads = np.flatnonzero(breaks)
    begin = points[heads]
    end = points[np.r_[heads[1:] - 1, points.size - 1]] if points.size else begin
    row = begin // n_blocks
    return row, begin - row * n_blocks, end - row * n_blocks, np.cumsum(breaks) - 1


def _low_bits(k: np.ndarray) -> np.ndarray:
    """uint64 words with the lowest `k` bits set, 0 <= k <= 64."""
    shift = np.minimum(k, 63).astype(np.uint64)
    return np.where(k >= 64, _ALL_BITS, (np.uint64(1) << shift) - np.uint64(1))


def _interval_bits(lo: np.ndarray, hi: np.ndarray, n_words: int) -> np.ndarray:
    """Occupancy bitsets (R, n_words) of the block intervals [lo, hi]."""
    bits = np.empty((lo.size, n_words), np.uint64)
    for word in range(n_words):  # ceil(N / 64) words: one for the usual 50 blocks
        below_lo = _low_bits(np.clip(lo - 64 * word, 0, 64))
        bits[:, word] = _low_bits(np.clip(hi + 1 - 64 * word, 0, 64)) & ~below_lo
    return bits


def _unpack(bits: np.ndarray, n_blocks: int) -> np.ndarray:
    """Boolean occupancy (E, N) from bitsets (E, n_words)."""
    as_bytes = np.ascontiguousarray(bits, dtype="<u8").view(np.uint8)
    return np.unpackbits(as_bytes, axis=1, count=n_blocks, bitorder="little").astype(bool)


def _lattice_edges(row: np.ndarray, lo: np.ndarray, hi: np.ndarray, n_blocks: int,
                   connectivity: int, periodic: bool) -> tuple[np.ndarray, np.ndarray]:
    """Pairs of touching runs; runs sorted by (row, lo), rows >= -1.

    **Arguments:** `row`, `lo`, `hi`: runs as from `_find_runs` (a virtual row -1 allowed);
    `n_blocks`, `connectivity`, `periodic`: the lattice.

    **Returns:** `(src, dst)` run indices; every touching pair appears at least once.
    """
    reach = 0 if connectivity == 4 else 1
    # Encode (row, block) as one sorted key; width > N + 2 keeps widened intervals in their row.
    width = n_blocks + 3
    base = (row + 1) * width + 1
    # Runs in a row are disjoint and sorted, so their first and last blocks are both sorted and
    # the runs of row r + 1 touching a run of row r form a contiguous range [first, stop).
    first = np.searchsorted(base + hi, base + width + lo - reach, side="left")
    stop = np.searchsorted(base + lo, base + width + hi + reach, side="right")
    count = np.maximum(stop - first, 0)
    src = [np.repeat(np.arange(row.size), count)]
    dst = [_expand(first, count)]
    if periodic and n_blocks > 2:  # with 1 or 2 blocks the seam adds no new neighbours
        at_lo, at_hi = np.flatnonzero(lo == 0), np.flatnonzero(hi == n_blocks - 1)
        seams = [(0, at_lo, at_hi)]
        if reach:
            seams += [(1, at_hi, at_lo), (1, at_lo, at_hi)]  # (r, N-1)-(r+1, 0), (r, 0)-(r+1, N-1)
        for shift, a, b in seams:
            _, ia, ib = np.intersect1d(row[a] + shift, row[b], assume_unique=True,
                                       return_indices=True)
            src.append(a[ia])
            dst.append(b[ib])
    return np.concatenate(src), np.concatenate(dst)


def _components(n_nodes: int, src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, int]:
    """Connected-component labels 0..n-1 of an undirected graph given by edge lists."""
    if src.size == 0:
        return np.arange(n_nodes), n_nodes
    graph = coo_matrix((np.ones(src.size, np.int32), (src, dst)), shape=(n_nodes, n_nodes))
    n_labels, labels = connected_components(graph, directed=False)
    return labels.astype(np.int64), int(n_labels)


def _popcount(words: np.ndarray) -> np.ndarray:
    """Number of set bits of each uint64 word."""
    if hasattr(np, "bitwise_count"):  # NumPy >= 2.0
        return np.bitwise_count(words).astype(np.int64)
    as_bytes = np.ascontiguousarray(words[..., None], dtype="<u8").view(np.uint8)
    return np.unpackbits(as_bytes, axis=-1).sum(axis=-1, dtype=np.int64)


def _block_span(bits: np.ndarray, n_blocks: int,
                periodic: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(first_block, last_block, n_blocks) per cluster from its (non-empty) occupancy bitset."""
    count = _popcount(bits).sum(axis=1)
    used = bits != 0
    lo_word = used.argmax(axis=1)
    hi_word = bits.shape[1] - 1 - used[:, ::-1].argmax(axis=1)
    low = np.take_along_axis(bits, lo_word[:, None], axis=1)[:, 0]
    high = np.take_along_axis(bits, hi_word[:, None], axis=1)[:, 0]
    # low & -low isolates the lowest set bit; minus one sets exactly the bits below it.
    first = 64 * lo_word + _popcount((low & (~low + np.uint64(1))) - np.uint64(1))
    for shift in (1, 2, 4, 8, 16, 32):  # smear the highest set bit downwards
        high = high | (high >> np.uint64(shift))
    last = 64 * hi_word + _popcount(high) - 1
    if periodic:
        # A connected cluster projects onto a connected set of blocks, i.e. one arc of the ring,
        # so its free blocks form one gap; the arc wraps when it holds blocks 0 and N - 1 but not
        # every block, and then runs from just after the gap to just before it.
        wraps = np.flatnonzero((first == 0) & (last == n_blocks - 1) & (count < n_blocks))
        free = ~_unpack(bits[wraps], n_blocks)
        first[wraps] = n_blocks - free[:, ::-1].argmax(axis=1)
        last[wraps] = free.argmax(axis=1) - 1
    return first, last, count


def _event_order(step: np.ndarray, first: np.ndarray, start_col: np.ndarray,
                 n_blocks: int) -> np.ndarray:
    """Permutation sorting by (step, first, start_col), where first and start_col lie in [0, N)."""
    if step.size == 0:
        return np.zeros(0, np.int64)
    span = int(step.max()) - int(step.min())
    if (span + 1) * n_blocks * n_blocks < 2**62:  # one integer key: much faster than lexsort
        key = ((step - step.min()) * n_blocks + first) * n_blocks + start_col
        return np.argsort(key, kind="stable")
    return np.lexsort((start_col, first, step))


def _to_events(clusters: _Clusters, n_blocks: int, periodic: bool) -> tuple[Events, np.ndarray]:
    """Finished clusters as sorted `Events`, plus the sorting permutation."""
    first, last, count = _block_span(clusters.bits, n_blocks, periodic)
    order = _event_order(clusters.start_step, first, clusters.start_col, n_blocks)
    events = Events(moment=clusters.moment[order], step_start=clusters.start_step[order],
                    duration=(clusters.last_row - clusters.start_row + 1)[order],
                    first_block=first[order], last_block=last[order], n_blocks=count[order],
                    n_points=clusters.n_points[order])
    return events, order


def _run_clusters(row: np.ndarray, lo: np.ndarray, hi: np.ndarray, moment: np.ndarray,
                  row0: int, step0: int, n_words: int) -> _Clusters:
    """Each run as a one-row cluster; `row0`/`step0` are the chunk's first row and step."""
    return _Clusters(moment=moment, n_points=hi - lo + 1, start_row=row0 + row,
                     start_step=step0 + row, start_col=lo, last_row=row0 + row,
                     bits=_interval_bits(lo, hi, n_words))


def _check_lattice(n_blocks: int, connectivity: int) -> None:
    if n_blocks < 1:
        raise ValueError(f"n_blocks must be >= 1, got {n_blocks}")
    if connectivity not in (4, 8):
        raise ValueError(f"connectivity must be 4 or 8, got {connectivity!r}")


def _check_finite(dx: np.ndarray, row0: int, step0: int) -> None:
    """ValueError naming the first row with a NaN or infinite displacement."""
    if np.isfinite(dx.sum()):  # one cheap reduction in the usual case
        return
    finite_rows = np.isfinite(dx).all(axis=1)
    if not finite_rows.all():  # else the sum merely overflowed
        bad = int(np.argmin(finite_rows))
        raise ValueError("the trajectory contains non-finite displacements, at row "
                         f"{row0 + bad} (row {bad} of this chunk, step {step0 + bad})")


class EventDetector:
    """Streaming slip-event detector over chunks of rows `dx` (T, N).

    **Arguments:** `n_blocks`: N; `connectivity`: 4 or 8; `periodic`: block 0 neighbours N - 1.
    """

    def __init__(self, n_blocks: int, *, connectivity: int = 4, periodic: bool = False):
        self.n_blocks = operator.index(n_blocks)
        _check_lattice(self.n_blocks, connectivity)
        self.connectivity = connectivity
        self.periodic = bool(periodic)
        self._n_words = (self.n_blocks + 63) // 64
        self._rows = 0  # rows pushed so far
        self._close_all()

    @property
    def n_open(self) -> int:
        """Number of events still open (touching the last row pushed)."""
        return len(self._open)

    def _close_all(self) -> _Clusters:
        """Forget the open events and return them."""
        closed = getattr(self, "_open", None)
        self._open = _Clusters.empty(self._n_words)
        # Runs of the last row pushed, with the index of the open event each belongs to.
        self._carry_lo = self._carry_hi = self._carry_event = np.zeros(0, np.int64)
        return closed

    def push(self, dx: np.ndarray, threshold: float, step_offset: int | None = None) -> Events:
        """Add the next chunk of rows.

        **Arguments:** `dx`: displacements (T, N), T may be 0; `threshold`: a point slips when
        `dx > threshold`; `step_offset`: step of the chunk's first row (default: rows pushed so
        far).

        **Returns:** the events completed by this chunk (possibly none), sorted.
        """
        return _to_events(self._push(dx, threshold, step_offset), self.n_blocks, self.periodic)[0]

    def finish(self) -> Events:
        """Close and return the events still open; the detector can then start a new stream."""
        return _to_events(self._close_all(), self.n_blocks, self.periodic)[0]

    def _push(self, dx: np.ndarray, threshold: float, step_offset: int | None) -> _Clusters:
        dx = np.ascontiguousarray(dx, dtype=np.float64)
        if dx.ndim != 2 or dx.shape[1] != self.n_blocks:
            raise ValueError(f"dx must have shape (T, {self.n_blocks}), got {dx.shape}")
        threshold = float(threshold)
        if not np.isfinite(threshold):
            raise ValueError(f"threshold must be finite, got {threshold}")
        offset = self._rows if step_offset is None else operator.index(step_offset)
        n_rows = dx.shape[0]
        if n_rows == 0:
            return _Clusters.empty(self._n_words)
        _check_finite(dx, self._rows, offset)

        points = np.flatnonzero(dx > threshold)
        row, lo, hi, run_of_point = _find_runs(points, self.n_blocks)
        # Direct sums per run: no cancellation, as cumulative sums over the chunk would have.
        moment = np.bincount(run_of_point, weights=dx.ravel()[points], minlength=row.size)
        runs = _run_clusters(row, lo, hi, moment, self._rows, offset, self._n_words)
        n_open, n_carry = len(self._open), self._carry_lo.size
        # The previous last row re-enters as row -1; its runs stand for their open events.
        src, dst = _lattice_edges(np.r_[np.full(n_carry, -1), row], np.r_[self._carry_lo, lo],
                                  np.r_[self._carry_hi, hi], self.n_blocks, self.connectivity,
                                  self.periodic)
        node = np.r_[self._carry_event, n_open + np.arange(row.size)]
        labels, n_labels = _components(n_open + row.size, node[src], node[dst])
        merged = _Clusters.concatenate([self._open, runs]).reduce(labels, n_labels)

        is_open = merged.last_row == self._rows + n_rows - 1
        # Keep open events sorted by where they start: followed by the runs of the next chunk,
        # the nodes are then in the order `reduce` needs.
        keep = np.flatnonzero(is_open)
        keep = keep[np.lexsort((merged.start_col[keep], merged.start_row[keep]))]
        position = np.empty(n_labels, np.int64)
        position[keep] = np.arange(keep.size)
        tail = np.searchsorted(row, n_rows - 1)  # first run in the chunk's last row
        self._carry_lo, self._carry_hi = lo[tail:], hi[tail:]
        self._carry_event = position[labels[n_open + tail:]]
        self._open = merged.take(keep)
        self._rows += n_rows
        return merged.take(~is_open)


def detect_events(dx: np.ndarray, threshold: float, *, connectivity: int = 4,
                  periodic: bool = False, chunk_size: int | None = None) -> Events:
    """Slip events of a whole trajectory of displacements `dx` (T, N).

    **Arguments:** `dx`, `threshold`, `connectivity`, `periodic`: as for `EventDetector`;
    `chunk_size`: feed the detector this many rows at a time (exercises stitching; same result).

    **Returns:** all events, sorted by step_start, first_block, then lowest block of the first row.
    """
    dx = np.asarray(dx, dtype=np.float64)
    if dx.ndim != 2:
        raise ValueError(f"dx must be 2-D (steps, blocks), got shape {dx.shape}")
    detector = EventDetector(dx.shape[1], connectivity=connectivity, periodic=periodic)
    n_rows = dx.shape[0]
    size = max(n_rows, 1) if chunk_size is None else operator.index(chunk_size)
    if size < 1:
        raise ValueError(f"chunk_size must be >= 1, got {size}")
    parts = [detector._push(dx[a:a + size], threshold, None) for a in range(0, n_rows, size)]
    parts.append(detector._close_all())
    return _to_events(_Clusters.concatenate(parts), detector.n_blocks, periodic)[0]


def label_points(mask: np.ndarray, *, connectivity: int = 4,
                 periodic: bool = False) -> tuple[np.ndarray, int]:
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
    n_blocks = mask.shape[1]
    _check_lattice(n_blocks, connectivity)
    points = np.flatnonzero(mask)
    row, lo, hi, run_of_point = _find_runs(points, n_blocks)
    src, dst = _lattice_edges(row, lo, hi, n_blocks, connectivity, bool(periodic))
    labels, n_labels = _components(row.size, src, dst)
    runs = _run_clusters(row, lo, hi, np.zeros(row.size), 0, 0, (n_blocks + 63) // 64)
    _, order = _to_events(runs.reduce(labels, n_labels), n_blocks, bool(periodic))
    rank = np.empty(n_labels, np.int64)
    rank[order] = np.arange(1, n_labels + 1)
    out = np.zeros(mask.shape, np.int64)
    out.ravel()[points] = rank[labels][run_of_point]
    return out, n_labels
