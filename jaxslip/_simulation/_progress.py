"""A progress bar for long runs (tqdm), off unless asked for."""

from __future__ import annotations

import time


class Progress:
    """Steps done, events found, and tqdm's time remaining."""

    def __init__(self, total: float, enabled: bool, unit: str = "step"):
        from tqdm import tqdm  # here: not loaded by `import jaxslip`

        self._bar = tqdm(
            total=total,
            unit=unit,
            unit_scale=True,
            disable=not enabled,
            dynamic_ncols=True,
            smoothing=0.1,
        )
        self._start = time.perf_counter()

    def update(self, n: float, **postfix):
        self._bar.update(n)
        if postfix:
            self._bar.set_postfix(postfix, refresh=False)

    def close(self):
        self._bar.close()
