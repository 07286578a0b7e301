"""Runs: maximal intervals of rows in which one block slips, found in one vectorized pass over a
chunk (from its displacements or from its slip words); the detector works on runs only."""

from __future__ import annotations

import dataclasses

import numpy as np

from ._bits import _set_bits


def _expand(starts: np.ndarray, lengths: np.ndarray, stride: int = 1) -> np.ndarray:
    """`concatenate([starts[k] + stride * arange(lengths[k]) for k ...])`, without the loop."""
    offsets = np.cumsum(lengths) - lengths
    steps = np.arange(int(lengths.sum())) - np.repeat(offsets, lengths)
    return np.repeat(starts, lengths) + stride * steps


@dataclasses.dataclass(frozen=True)
class _Runs:
    """Maximal runs in time of slipping points, one per (member, block, interval of rows),
    sorted by member, then block, then first row."""

    member: np.ndarray
    block: np.ndarray
    first: np.ndarray  # first row, within the chunk
    last: np.ndarray  # last row, within the chunk
    flat_first: np.ndarray  # flat index of the first point in the (B, T, N) chunk
    flat_last: np.ndarray  # and of the last

    @property
    def length(self) -> np.ndarray:
        return self.last - self.first + 1

    def points(self, n_blocks: int) -> np.ndarray:
        """Flat indices of every point, run after run (rows of one block are N apart)."""
        return _expand(self.flat_first, self.length, n_blocks)


def _pair_runs(begin: np.ndarray, end: np.ndarray, n_rows: int, n_blocks: int) -> _Runs:
    """Runs from the flat indices (into a (B, T, N) chunk, ascending) of their first and last
    points. Flat order is (member, row, block); a stable sort by (member, block) orders both
    lists by (member, block, row), and the k-th begin then pairs with the k-th end."""
    member_row, block = np.divmod(begin, n_blocks)
    member, first = np.divmod(member_row, n_rows)
    by_line = np.argsort(member * n_blocks + block, kind="stable")
    end_line = (end // (n_rows * n_blocks)) * n_blocks + end % n_blocks
    end = end[np.argsort(end_line, kind="stable")]
    begin, member, block, first = begin[by_line], member[by_line], block[by_line], first[by_line]
    return _Runs(member, block, first, (end // n_blocks) % n_rows, begin, end)


def _time_runs(mask: np.ndarray) -> _Runs:
    """The runs of a (B, T, N) mask. Runs along time are few (an event is typically narrow and
    long: ~70 points per run in a paper-parameter chunk), so everything after this one pass over
    the mask costs O(runs)."""
    begins, ends = np.empty_like(mask), np.empty_like(mask)
    begins[:, 0], ends[:, -1] = mask[:, 0], mask[:, -1]
    np.greater(mask[:, 1:], mask[:, :-1], out=begins[:, 1:])  # a > b is a & ~b for booleans
    np.greater(mask[:, :-1], mask[:, 1:], out=ends[:, :-1])
    return _pair_runs(np.flatnonzero(begins), np.flatnonzero(ends), *mask.shape[1:])


def _word_runs(words: np.ndarray, n_blocks: int) -> _Runs:
    """`_time_runs` of the mask that slip words (B, T, n_words) encode: O(B T n_words + runs)."""
    begins, ends = words.copy(), words.copy()
    begins[:, 1:] &= ~words[:, :-1]
    ends[:, :-1] &= ~words[:, 1:]
    return _pair_runs(
        _set_bits(begins, n_blocks), _set_bits(ends, n_blocks), words.shape[1], n_blocks
    )


@dataclasses.dataclass(frozen=True)
class SlotSums:
    """Run sums of a chunk as the slots of each row (the active-set stepping's form): the dense
    (B, T, N) array is zero except at `sums[b, t, k]`, placed at block `index[b, t, k]` (N: an
    empty slot; a block holds one slot of a row at most). The detector reads one value per run,
    so the dense array (33 MB a chunk of 512 rows x 2 chains at N = 4096) is never made."""

    index: np.ndarray  # (B, T, C) int
    sums: np.ndarray  # (B, T, C) float64
    n_blocks: int

    @property
    def shape(self) -> tuple[int, int, int]:
        return self.index.shape[:2] + (self.n_blocks,)

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    def take(self, flat: np.ndarray) -> np.ndarray:
        """`dense.ravel()[flat]`."""
        row, block = np.divmod(flat, self.n_blocks)
        capacity = self.index.shape[2]
        slots = self.index.reshape(-1, capacity)[row]
        hit = slots == block[:, None]
        k = np.argmax(hit, axis=1)
        value = self.sums.reshape(-1, capacity)[row, k]
        return np.where(hit[np.arange(k.size), k], value, 0.0)


def _flat_values(part, flat: np.ndarray) -> np.ndarray:
    return part.take(flat) if isinstance(part, SlotSums) else part.reshape(-1)[flat]


def _take_flat(groups: list, flat: np.ndarray) -> np.ndarray:
    """`np.concatenate(groups).ravel()[flat]` without the concatenation (dense arrays or
    `SlotSums`)."""
    if len(groups) == 1:
        return _flat_values(groups[0], flat)
    sizes = np.array([part.size for part in groups])
    starts = np.concatenate([[0], np.cumsum(sizes)])
    which = np.searchsorted(starts, flat, side="right") - 1
    taken = np.empty(flat.size, np.float64)
    for index, part in enumerate(groups):
        chosen = which == index
        taken[chosen] = _flat_values(part, flat[chosen] - starts[index])
    return taken
