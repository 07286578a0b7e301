"""Clusters: runs linked to their neighbours (in block, and across the chunk boundary to the open
events), merged into connected components, and finished clusters turned into `Events`."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from ._bits import _block_span, _interval_bits
from ._events import Events
from ._runs import _expand, _Runs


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
    member: np.ndarray  # which member of the ensemble

    def __len__(self) -> int:
        return len(self.moment)

    @classmethod
    def empty(cls, n_words: int) -> _Clusters:
        none = np.zeros(0, np.int64)
        return cls(
            np.zeros(0), none, none, none, none, none, np.zeros((0, n_words), np.uint64), none
        )

    @classmethod
    def concatenate(cls, items: Sequence[_Clusters]) -> _Clusters:
        return cls(
            *(np.concatenate([getattr(c, f.name) for c in items]) for f in dataclasses.fields(cls))
        )

    def take(self, index: np.ndarray) -> _Clusters:
        return _Clusters(*(getattr(self, f.name)[index] for f in dataclasses.fields(self)))

    def reduce(self, labels: np.ndarray, n_labels: int) -> _Clusters:
        """Merge members with equal label; labels are 0..n_labels-1, all present, and the result
        is in label order. Within each label, members must be sorted by (start_row, start_col):
        a stable sort by label then puts first in each group the member holding the merged
        cluster's first point (and is ~10x faster than a lexsort)."""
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
            member=self.member[lead],
        )


def _neighbour_edges(
    runs: _Runs, n_rows: int, n_blocks: int, connectivity: int, periodic: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Pairs of touching runs of neighbouring blocks (indices into `runs`); every touching pair
    appears at least once. Runs of one block never touch: they are maximal."""
    reach = 0 if connectivity == 4 else 1
    # One line per (member, block), plus per member a copy of block 0 after block N - 1 (the
    # seam, periodic ends only) and an empty line that keeps members apart.
    lines = n_blocks + 2
    line = runs.member * lines + runs.block
    node = np.arange(line.size)
    first, last = runs.first, runs.last
    if periodic and n_blocks > 2:  # with 1 or 2 blocks the seam adds no new neighbours
        seam = np.flatnonzero(runs.block == 0)
        line = np.r_[line, runs.member[seam] * lines + n_blocks]
        node, first, last = np.r_[node, seam], np.r_[first, first[seam]], np.r_[last, last[seam]]
        order = np.argsort(line, kind="stable")
        line, node, first, last = line[order], node[order], first[order], last[order]
    # Encode (line, row) as one sorted key; width > T + 2 keeps widened intervals in their line.
    width = n_rows + 3
    base = (line + 1) * width + 1
    # Runs of a line are disjoint and sorted, so their first and last rows are both sorted and
    # the runs of line l + 1 touching a run of line l form a contiguous range [lo, hi).
    lo = np.searchsorted(base + last, base + width + first - reach, side="left")
    hi = np.searchsorted(base + first, base + width + last + reach, side="right")
    count = np.maximum(hi - lo, 0)
    return node[np.repeat(np.arange(line.size), count)], node[_expand(lo, count)]


def _carry_edges(
    runs: _Runs, carry: np.ndarray, connectivity: int, periodic: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Pairs (run, open event) linking the chunk's first row to the previous last row, whose
    slipping points `carry[member, block]` name their open event (-1: not slipping)."""
    n_blocks = carry.shape[1]
    at_top = np.flatnonzero(runs.first == 0)
    src, dst = [], []
    for shift in (0,) if connectivity == 4 else (-1, 0, 1):
        block = runs.block[at_top] + shift
        inside = np.ones(block.size, bool)
        if periodic:
            block %= n_blocks
        else:
            inside = (block >= 0) & (block < n_blocks)
        event = np.full(block.size, -1)
        event[inside] = carry[runs.member[at_top][inside], block[inside]]
        linked = event >= 0
        src.append(at_top[linked])
        dst.append(event[linked])
    return np.concatenate(src), np.concatenate(dst)


def _components(n_nodes: int, src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, int]:
    """Connected-component labels 0..n-1 of an undirected graph given by edge lists, numbered in
    the order of each component's lowest node (as `scipy.sparse.csgraph.connected_components`
    numbers them: the reference in the tests).

    Hooking and pointer jumping: every node points to a node of its component with an index no
    larger than its own; each round, the root of each edge's larger end is hooked under the
    other end's root, then every pointer jumps to its root. The roots only ever decrease, so the
    rounds end, with every node pointing at its component's lowest node. The event graphs (runs
    of neighbouring blocks) take a few rounds. Written with numpy rather than SciPy's csgraph
    because importing `scipy.sparse` costs 0.13-0.28 s of every run's time to a result (issue
    12). Per call it takes about what csgraph takes with its sparse matrix built: 0.6-1 ms
    against 0.6-0.7 ms for 30k runs in clusters of 1-20."""
    nodes = np.arange(n_nodes)
    if src.size == 0:
        return nodes, n_nodes
    root = nodes.copy()
    src, dst = np.asarray(src, np.int64), np.asarray(dst, np.int64)
    while True:
        a, b = root[src], root[dst]
        if np.array_equal(a, b):
            break
        low, high = np.minimum(a, b), np.maximum(a, b)
        np.minimum.at(root, high, low)  # high is a root: hook it under the lower root
        while True:  # pointer jumping: every node to its root
            jumped = root[root]
            if np.array_equal(jumped, root):
                break
            root = jumped
    is_root = root == nodes  # each component's lowest node, in node order
    return (np.cumsum(is_root) - 1)[root], int(np.count_nonzero(is_root))


def _event_order(
    member: np.ndarray, step: np.ndarray, first: np.ndarray, start_col: np.ndarray, n_blocks: int
) -> np.ndarray:
    """Permutation sorting by (member, step, first, start_col), first and start_col in [0, N)."""
    if step.size == 0:
        return np.zeros(0, np.int64)
    span = int(step.max()) - int(step.min()) + 1
    if (int(member.max()) + 1) * span * n_blocks * n_blocks < 2**62:  # one integer key: much
        key = ((member * span + step - step.min()) * n_blocks + first) * n_blocks + start_col
        return np.argsort(key, kind="stable")  # faster than a lexsort
    return np.lexsort((start_col, first, step, member))


def _to_events(
    clusters: _Clusters, n_blocks: int, periodic: bool
) -> tuple[Events, np.ndarray, np.ndarray]:
    """Finished clusters as `Events` sorted by member, then event order; their members; and the
    sorting permutation."""
    first, last, count = _block_span(clusters.bits, n_blocks, periodic)
    order = _event_order(clusters.member, clusters.start_step, first, clusters.start_col, n_blocks)
    events = Events(
        moment=clusters.moment[order],
        step_start=clusters.start_step[order],
        duration=(clusters.last_row - clusters.start_row + 1)[order],
        first_block=first[order],
        last_block=last[order],
        n_blocks=count[order],
        n_points=clusters.n_points[order],
    )
    return events, clusters.member[order], order


def _run_clusters(
    runs: _Runs, moment: np.ndarray, row0: int, step0: int, n_words: int
) -> _Clusters:
    """Each run as a one-block cluster; `row0`/`step0` are the chunk's first row and step."""
    return _Clusters(
        moment=moment,
        n_points=runs.length,
        start_row=row0 + runs.first,
        start_step=step0 + runs.first,
        start_col=runs.block,
        last_row=row0 + runs.last,
        bits=_interval_bits(runs.block, runs.block, n_words),
        member=runs.member,
    )
