"""The `Events` of a run: one entry per slip event (NumPy arrays), and their grouping by member."""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Sequence

import numpy as np


@dataclasses.dataclass(frozen=True, eq=False)
class Events:
    """Slip events of one run (NumPy arrays, one entry per event, sorted by step_start then
    first_block; see `_detector.py`'s docstring for the block-arc convention of periodic ends).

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
        moment = np.asarray(self.moment)
        if moment.ndim != 1:
            raise ValueError(f"Events.moment: shape {moment.shape}, expected one value per event")
        length = len(moment)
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
        return cls(
            **{
                f.name: np.concatenate([getattr(e, f.name) for e in items])
                for f in dataclasses.fields(cls)
            }
        )

    def select(self, index) -> Events:
        """The events picked by a boolean mask or integer index (a single integer keeps an
        `Events` of length 1)."""
        index = np.asarray(index)
        if index.ndim == 0:
            index = index[None]
        return Events(**{f.name: getattr(self, f.name)[index] for f in dataclasses.fields(self)})


def by_member(found: Sequence[tuple[Events, np.ndarray]]) -> tuple[Events, np.ndarray]:
    """The `(events, member)` pairs of successive `EnsembleEventDetector` calls as one
    `(events, member)`: member after member, each member's events in the order they were found."""
    events = Events.concatenate([e for e, _ in found])
    member = np.concatenate([np.zeros(0, np.int64)] + [b for _, b in found])
    order = np.argsort(member, kind="stable")
    return events.select(order), member[order]


def split_by_member(events: Events, member: np.ndarray, n_members: int) -> list[Events]:
    """`events` (sorted by member, as `EnsembleEventDetector` returns them) as one `Events`
    per member."""
    bounds = np.searchsorted(member, np.arange(n_members + 1))
    return [
        events.select(np.arange(a, b)) if b > a else Events.empty()
        for a, b in itertools.pairwise(bounds)
    ]
