"""Typed options of the event detection: threshold factor, connectivity and the reading."""

from __future__ import annotations

import equinox as eqx
import numpy as np

# How a run's slip becomes events (`EventOptions.reading`).
READINGS = ("lattice", "carlson-langer")


class EventOptions(eqx.Module):
    """How slip events are detected (paper Sec. III).

    **Arguments:**

    - `threshold_factor`: c in `dx_min = c v dt` (paper: 2; also 1.5 and 2.5). Positive.
    - `connectivity`: 4 (nearest neighbours in block and time, default) or 8 (diagonals too).
      With periodic ends blocks 1 and N are neighbours.
    - `reading`: "lattice" (default): an event is a connected cluster of slipping cells of the
      (row, block) lattice; "carlson-langer" (the Carlson-Langer chain only): the reading of
      Carlson & Langer, from the transitions themselves: each slip segment of a block (onset to
      the velocity zero where it sticks) belongs to one event, a block that starts while a
      neighbour slips joins that neighbour's event (two events merge when it has one on each
      side), a block starting with no slipping neighbour opens a new event, and an event closes
      when its last block sticks (`_events/_carlson_langer.py`). Its links are its own, so it
      takes connectivity 4 only.
    """

    threshold_factor: float = eqx.field(static=True, default=2.0)
    connectivity: int = eqx.field(static=True, default=4)
    reading: str = eqx.field(static=True, default="lattice")

    def __check_init__(self):
        if not (np.isfinite(self.threshold_factor) and self.threshold_factor > 0):
            raise ValueError(
                f"threshold_factor={self.threshold_factor} must be positive (paper: 2, so "
                "dx_min = 2 v dt)"
            )
        if self.connectivity not in (4, 8):
            raise ValueError(f"connectivity={self.connectivity!r} must be 4 or 8")
        if self.reading not in READINGS:
            raise ValueError(
                f"reading={self.reading!r} must be one of {', '.join(repr(r) for r in READINGS)}"
            )
        if self.reading == "carlson-langer" and self.connectivity != 4:
            raise ValueError(
                "connectivity=8 applies to the lattice reading; the Carlson-Langer "
                "reading links blocks through slipping neighbours only (drop "
                "connectivity=8)"
            )
