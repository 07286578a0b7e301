"""The two readings of a Carlson-Langer run's events, as `CarlsonLangerRun` uses them.

With `EventOptions(reading="carlson-langer")` a chunk records its onsets and stops
(`_integration/_stick_slip/_transitions.py`) in a buffer of `transition_capacity` entries per
member, and `TwoReadings` reads every chunk both ways: the Carlson-Langer reading
(`CarlsonLangerDetector`), which gives the run's events, and the lattice reading of the same rows
(`EnsembleEventDetector` on the slip summary, which the chunk makes anyway), kept in
`Run.diagnostics` under `lattice_*` (`lattice_diagnostics`; `lattice_reading` rebuilds its
`Events`). The second reading is what makes the two comparable event for event: the chunk that
records transitions is compiled apart from the lattice path's, and XLA:CPU's contraction of
multiplies and adds into FMAs differs between the two programs in the last bits, which the
chain's chaos amplifies, so two runs of one plan in the two readings share only their first few
hundred events.
"""

from __future__ import annotations

import numpy as np

from .._events import CarlsonLangerDetector, EnsembleEventDetector, Events, by_member
from .._integration import LEFT_SLIPS, ONSET, RIGHT_SLIPS

TRANSITION_FIELDS = ("row", "block", "u", "kind", "count")
_EVENT_FIELDS = (
    "moment",
    "step_start",
    "duration",
    "first_block",
    "last_block",
    "n_blocks",
    "n_points",
)
PREFIX = "lattice_"


def transition_capacity(rows: int, n_blocks: int, needed: int = 0) -> int:
    """Entries of a chunk's transitions buffer per member: a power of two holding `needed`, and
    at least 2 per row plus 4 per block (the 1989 law at alpha 2.5, N = 100 makes 0.77 per row
    on average, and a system-size event 2 per block and more within a few hundred rows)."""
    return 1 << (max(needed, 2 * rows + 4 * n_blocks) - 1).bit_length()


def _padded(part: np.ndarray, capacity: int) -> np.ndarray:
    """A (members, capacity') transitions field padded to (members, capacity)."""
    if part.ndim == 1 or part.shape[1] == capacity:
        return part
    return np.pad(part, ((0, 0), (0, capacity - part.shape[1])))


def merge_transitions(parts: list[dict]) -> dict:
    """The transitions of the lanes of one chunk as one (members in order; a lane that
    overflowed and ran again has a larger buffer, the others are padded to it)."""
    capacity = max(part["row"].shape[1] for part in parts)
    return {
        name: np.concatenate([_padded(part[name], capacity) for part in parts])
        for name in TRANSITION_FIELDS
    }


class TwoReadings:
    """The detectors of a run in the Carlson-Langer reading (see the module docstring): its own
    and the lattice reading's, and the lattice events found so far (picklable: checkpoints)."""

    def __init__(self, n_members: int, n_blocks: int, periodic: bool):
        self.carlson_langer = CarlsonLangerDetector(n_members, n_blocks, periodic=periodic)
        self.lattice = EnsembleEventDetector(n_members, n_blocks, connectivity=4, periodic=periodic)
        self.lattice_found: list[tuple[Events, np.ndarray]] = []

    def push(self, out: dict, n_members: int, row_offset: int) -> tuple[Events, np.ndarray]:
        """Read one chunk both ways; the Carlson-Langer reading's `(events, member)`."""
        found = self.lattice.push_summary(
            out["slip_words"][:n_members], out["run_sums"], row_offset
        )
        if len(found[0]):
            self.lattice_found.append(found)
        found = out["transitions"]
        kind = found["kind"]
        return self.carlson_langer.push_transitions(
            found["row"],
            found["block"],
            found["u"],
            (kind & ONSET) != 0,
            (kind & LEFT_SLIPS) != 0,
            (kind & RIGHT_SLIPS) != 0,
            found["count"],
            row_offset=row_offset,
        )

    def finish(self) -> tuple[Events, np.ndarray]:
        """The end of the stream: both detectors closed; the Carlson-Langer reading's last
        events (none: a run ends with every block stuck)."""
        self.lattice_found.append(self.lattice.finish())
        return self.carlson_langer.finish()

    def lattice_events(self) -> tuple[Events, np.ndarray]:
        """The lattice reading's `(events, member)` found so far, by member."""
        return by_member(self.lattice_found)


def lattice_diagnostics(events: Events, member: np.ndarray, plate: np.ndarray) -> dict:
    """The lattice reading of a Carlson-Langer-reading run as `Run.diagnostics` entries
    (`lattice_<field>` per event, with its `member` and `event_plate`)."""
    out = {PREFIX + name: np.asarray(getattr(events, name)) for name in _EVENT_FIELDS}
    out[PREFIX + "member"], out[PREFIX + "event_plate"] = np.asarray(member), plate
    return out


def lattice_reading(diagnostics: dict) -> tuple[Events, np.ndarray]:
    """`(events, member)` of the lattice reading kept in the diagnostics of a run in the
    Carlson-Langer reading (`Run.diagnostics`, also of a loaded results file)."""
    if PREFIX + "moment" not in diagnostics:
        raise ValueError(
            "these diagnostics hold no lattice reading: only a Carlson-Langer run "
            "in EventOptions(reading='carlson-langer') that ended ok keeps one"
        )
    events = Events(**{name: diagnostics[PREFIX + name] for name in _EVENT_FIELDS})
    return events, np.asarray(diagnostics[PREFIX + "member"], np.int64)
