r"""The Carlson-Langer reading of events (host side, plain Python): `CarlsonLangerDetector`.

The lattice reading (`_detector.py`) makes an event of every connected cluster of slipping cells
of the (row, block) lattice. Carlson & Langer read events off the transitions instead, and so
does the numba reference (`benchmarks/carlson_langer/carlson_langer_reference.py`, `events_cl`), whose rules
these are:

- Each *slip segment* of a block, from its onset to the velocity zero where it sticks, belongs to
  one event (a restart or a reversal at a velocity zero continues the segment).
- A block that starts while a neighbour slips (slipping at that instant, counting a neighbour
  that stops, or starts, at the same commit point) joins that neighbour's event; when its two
  neighbours belong to different events, the events merge (a union-find over event ids). A block
  that starts with no slipping neighbour opens a new event.
- An event closes when its last slipping block sticks.
- Moment: the sum of its segments' slips (U at the stop - U at the onset); `step_start`: the row
  of its first onset; `duration`: the row of its last stop - `step_start` + 1; `n_points`: the
  sum over its segments of the rows each touches, a row shared by two consecutive segments of
  a block counted once when the second starts in the first one's event; first and last block,
  distinct blocks: as for the lattice reading (an arc of the ring with periodic ends).

The stepping records the transitions in order (`_integration/_stick_slip/_transitions.py`: per
instant, the onsets before the stops, each onset with whether its neighbours slip), chunk by
chunk, and the run hands them over as plain arrays (`_simulation/_carlson_langer_readings.py`); the detector's state between chunks is per member and block the open segment (its event,
U and row at the onset) and the last stop, and per open event its accumulators. It is plain
Python and picklable (checkpoints). With `nu -> 0` every onset but a loading's first is caused by
a slipping neighbour, and the two readings agree event for event.
"""

from __future__ import annotations

import operator

import numpy as np

from ._bits import _block_span
from ._clusters import _event_order
from ._events import Events

_WORD = (1 << 64) - 1


class _Event:
    """The accumulators of one open event (a root of the union-find)."""

    __slots__ = (
        "active",
        "bits",
        "last_row",
        "merged",
        "moment",
        "n_points",
        "start_col",
        "start_row",
    )

    def __init__(self, row: int, block: int):
        self.moment, self.n_points = 0.0, 0
        self.start_row, self.start_col, self.last_row = row, block, row
        self.bits, self.active, self.merged = 0, 0, []

    def absorb(self, other: _Event) -> None:
        """Take in the accumulators of `other` (merged into this one)."""
        self.moment += other.moment
        self.n_points += other.n_points
        self.start_row, self.start_col = min(
            (self.start_row, self.start_col), (other.start_row, other.start_col)
        )
        self.last_row = max(self.last_row, other.last_row)
        self.bits |= other.bits
        self.active += other.active
        self.merged.extend(other.merged)


class _Member:
    """One chain's state between transitions (see the module docstring)."""

    def __init__(self, n_blocks: int):
        self.segment = [-1] * n_blocks  # event id of the open segment, -1 if stuck
        self.u0 = [0.0] * n_blocks
        self.row0 = [0] * n_blocks
        self.overlap = [0] * n_blocks  # the onset row already counted by the previous segment
        self.last_row = [-1] * n_blocks  # row and event of the block's last stop
        self.last_event = [-1] * n_blocks


class CarlsonLangerDetector:
    """Streaming Carlson-Langer reading of the transitions of B chains (see the module
    docstring); the counterpart of `EnsembleEventDetector` for `CarlsonLangerRun`.

    **Arguments:** `n_members`: B; `n_blocks`: N; `periodic`: block 0 neighbours N - 1.
    """

    def __init__(self, n_members: int, n_blocks: int, *, periodic: bool = False):
        self.n_members, self.n_blocks = operator.index(n_members), operator.index(n_blocks)
        if self.n_members < 1 or self.n_blocks < 1:
            raise ValueError(
                f"n_members and n_blocks must be >= 1, got {self.n_members} and {self.n_blocks}"
            )
        self.periodic = bool(periodic)
        self._members = [_Member(self.n_blocks) for _ in range(self.n_members)]
        self._parent: dict[int, int] = {}  # union-find over the ids of open events
        self._open: dict[int, _Event] = {}  # root id -> accumulators
        self._next_id = 0  # ids are never reused: a stale `last_event` cannot alias

    @property
    def n_open(self) -> int:
        """Number of events still open (with a slipping block)."""
        return len(self._open)

    def push_transitions(
        self, row, block, u, onset, left, right, count, row_offset: int = 0
    ) -> tuple[Events, np.ndarray]:
        """Add the transitions of the next chunk, in order: `row`, `block`, `u` (the
        displacement at the transition), `onset` (else a stop), `left` and `right` (an onset's
        neighbours slip), each (B, capacity), the first `count` (B,) of each member valid
        (members beyond B ignored); rows counted from `row_offset`. **Returns:**
        `(events, member)`: the events closed in this chunk, sorted by member, then
        `step_start`, first block and the lowest block of their first row."""
        count = np.asarray(count)[: self.n_members]
        if np.any(count > np.shape(row)[1]):
            bad = int(np.flatnonzero(count > np.shape(row)[1])[0])
            raise ValueError(
                f"member {bad} has {int(count[bad])} transitions in a buffer of "
                f"{np.shape(row)[1]}: the chunk overflowed; rerun it with a larger "
                "buffer"
            )
        closed = []
        for b in range(self.n_members):
            n = int(count[b])
            columns = (
                np.asarray(row[b, :n], np.int64) + row_offset,
                block[b, :n],
                u[b, :n],
                onset[b, :n],
                left[b, :n],
                right[b, :n],
            )
            self._member_transitions(b, *(c.tolist() for c in columns), closed=closed)
        return self._events(closed)

    def finish(self) -> tuple[Events, np.ndarray]:
        """The end of the stream: a run ends with every block stuck, so every event has closed
        and there are none left to emit (an open one is a stepping error, refused)."""
        if self._open:
            raise RuntimeError(
                f"{len(self._open)} Carlson-Langer event(s) still open at the end "
                "of the run (a block slipping when collection ended); this is a "
                "bug of the stepping, please report it"
            )
        return self._events([])

    def _neighbours(self, j: int) -> tuple[int, int]:
        n = self.n_blocks
        if self.periodic:
            return (j - 1) % n, (j + 1) % n
        return j - 1, (j + 1 if j + 1 < n else -1)

    def _find(self, i: int) -> int:
        parent = self._parent
        root = i
        while parent[root] != root:
            root = parent[root]
        while parent[i] != root:
            parent[i], i = root, parent[i]
        return root

    def _merge(self, a: int, b: int) -> int:
        """Merge the events of roots `a` and `b`; the surviving root."""
        if len(self._open[a].merged) < len(self._open[b].merged):
            a, b = b, a
        self._parent[b] = a
        kept = self._open[a]
        kept.absorb(self._open.pop(b))
        kept.merged.append(b)
        return a

    def _onset(self, m: _Member, j: int, row: int, u: float, slipping: tuple) -> None:
        root = -1
        for side, slips in zip(self._neighbours(j), slipping):
            if side < 0 or not slips or m.segment[side] < 0:
                continue  # (a neighbour starting later at this instant links on its own onset)
            other = self._find(m.segment[side])
            root = other if root < 0 else root if other == root else self._merge(root, other)
        if root < 0:
            root, self._next_id = self._next_id, self._next_id + 1
            self._parent[root] = root
            self._open[root] = _Event(row, j)
        event = self._open[root]
        event.active += 1
        event.bits |= 1 << j
        if row == event.start_row:  # the lowest block of the first row: the order's tie-breaker
            event.start_col = min(event.start_col, j)
        last = m.last_event[j]
        m.overlap[j] = int(
            m.last_row[j] == row and last in self._parent and self._find(last) == root
        )
        m.segment[j], m.u0[j], m.row0[j] = root, u, row

    def _stop(self, m: _Member, b: int, j: int, row: int, u: float, closed: list) -> None:
        if m.segment[j] < 0:
            raise RuntimeError(
                f"member {b}, block {j}: a stop in row {row} without its onset; "
                "this is a bug of the stepping, please report it"
            )
        root = self._find(m.segment[j])
        event = self._open[root]
        event.moment += u - m.u0[j]
        event.n_points += row - m.row0[j] + 1 - m.overlap[j]
        event.last_row = max(event.last_row, row)
        event.active -= 1
        m.last_row[j], m.last_event[j], m.segment[j] = row, root, -1
        if event.active == 0:  # closed: forget its ids (never reused, see `_next_id`)
            for i in (root, *event.merged):
                del self._parent[i]
            closed.append((b, self._open.pop(root)))

    def _member_transitions(
        self, b: int, rows, blocks, us, onsets, lefts, rights, closed: list
    ) -> None:
        m = self._members[b]
        for row, j, u, onset, left, right in zip(rows, blocks, us, onsets, lefts, rights):
            if onset:
                self._onset(m, j, row, u, (left, right))
            else:
                self._stop(m, b, j, row, u, closed)

    def _events(self, closed: list) -> tuple[Events, np.ndarray]:
        """The closed events as `Events` in the detector's order, and their members."""
        n_words = (self.n_blocks + 63) // 64
        bits = np.array(
            [[(e.bits >> (64 * w)) & _WORD for w in range(n_words)] for _, e in closed], np.uint64
        ).reshape(len(closed), n_words)
        member = np.array([b for b, _ in closed], np.int64)
        start = np.array([e.start_row for _, e in closed], np.int64)
        start_col = np.array([e.start_col for _, e in closed], np.int64)
        if not closed:
            return Events.empty(), member
        first, last, n_blocks = _block_span(bits, self.n_blocks, self.periodic)
        order = _event_order(member, start, first, start_col, self.n_blocks)
        events = Events(
            moment=np.array([e.moment for _, e in closed]),
            step_start=start,
            duration=np.array([e.last_row for _, e in closed]) - start + 1,
            first_block=first,
            last_block=last,
            n_blocks=n_blocks,
            n_points=np.array([e.n_points for _, e in closed], np.int64),
        )
        return events.select(order), member[order]
