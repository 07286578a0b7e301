"""Typed options of the event detection: threshold factor and connectivity."""

from __future__ import annotations

import equinox as eqx
import numpy as np


class EventOptions(eqx.Module):
    """How slip events are detected (paper Sec. III).

    **Arguments:**

    - `threshold_factor`: c in `dx_min = c v dt` (paper: 2; also 1.5 and 2.5). Positive.
    - `connectivity`: 4 (nearest neighbours in block and time, default) or 8 (diagonals too).
      With periodic ends blocks 1 and N are neighbours.
    """

    threshold_factor: float = eqx.field(static=True, default=2.0)
    connectivity: int = eqx.field(static=True, default=4)

    def __check_init__(self):
        if not (np.isfinite(self.threshold_factor) and self.threshold_factor > 0):
            raise ValueError(
                f"threshold_factor={self.threshold_factor} must be positive (paper: 2, so "
                "dx_min = 2 v dt)"
            )
        if self.connectivity not in (4, 8):
            raise ValueError(f"connectivity={self.connectivity!r} must be 4 or 8")
