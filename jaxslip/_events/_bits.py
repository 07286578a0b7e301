"""Bitsets of blocks (uint64 words, bit b of word j is block 64 j + b): the block occupancy of a
cluster, its span on a line or a ring of blocks, and the set bits of slip words."""

from __future__ import annotations

import numpy as np

_ALL_BITS = np.uint64(0xFFFF_FFFF_FFFF_FFFF)


def _set_bits(words: np.ndarray, n_blocks: int) -> np.ndarray:
    """Flat (B, T, N) indices of the set bits of slip words (B, T, n_words), ascending."""
    flat = np.flatnonzero(words)  # (member * T + row) * n_words + word
    as_bytes = np.ascontiguousarray(words.ravel()[flat], dtype="<u8").view(np.uint8)
    which, bit = np.nonzero(np.unpackbits(as_bytes.reshape(-1, 8), axis=1, bitorder="little"))
    member_row, word = np.divmod(flat[which], words.shape[2])
    return member_row * n_blocks + 64 * word + bit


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


def _popcount(words: np.ndarray) -> np.ndarray:
    """Number of set bits of each uint64 word (`np.bitwise_count`: jaxslip needs NumPy >= 2.0)."""
    return np.bitwise_count(words).astype(np.int64)


def _block_span(
    bits: np.ndarray, n_blocks: int, periodic: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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
