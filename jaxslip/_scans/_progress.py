"""Progress of a scan (tqdm): points done, events found per second, time remaining."""

from __future__ import annotations

import time


class ScanProgress:
    """A bar over the points of a scan; resumed points count as done from the start (they do not
    enter the rate, so the time remaining is that of the points still to run)."""

    def __init__(self, total: int, done: int, enabled: bool):
        from tqdm import tqdm  # here: not loaded by `import jaxslip`

        self._bar = tqdm(
            total=total,
            initial=done,
            unit="point",
            disable=not enabled,
            dynamic_ncols=True,
            smoothing=0.0,
            desc="scan",
        )
        self._start = time.perf_counter()
        self._events = 0

    def update(self, points: int, events: int) -> None:
        self._events += events
        elapsed = max(time.perf_counter() - self._start, 1e-9)
        self._bar.set_postfix({"events/s": f"{self._events / elapsed:.0f}"}, refresh=False)
        self._bar.update(points)

    @property
    def events(self) -> int:
        return self._events

    def close(self) -> None:
        self._bar.close()
