"""Typed options of a parameter scan: the statistics per point, the regime criteria of the phase
diagram, and how points are batched into compiled calls."""

from __future__ import annotations

import dataclasses
import math


def _positive_int(value, name: str, *, minimum: int = 1) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ValueError(f"{name}={value!r} must be an integer >= {minimum}")


@dataclasses.dataclass(frozen=True)
class ScanStatistics:
    """How each point's events are summarized (`jaxslip.summarize` options).

    **Arguments:**

    - `bin_width`: histogram bin width in mu (default 0.25).
    - `window`: `(lo, hi)` of the b fits, or `None` for the automatic window (most populated bin
      to -1, the paper's mu_0), chosen per point.
    - `n_bootstrap`: bootstrap resamples for the errors (default 200; 0 switches them off).
      Groups are the realizations when there are >= 5, else realizations x time blocks of at
      least N loading cycles (`jaxslip.bootstrap_groups`).
    - `seed`: seed of the bootstrap's generator (the same for every point).
    """

    bin_width: float = 0.25
    window: tuple[float, float] | None = None
    n_bootstrap: int = 200
    seed: int = 0

    def __post_init__(self):
        if not (math.isfinite(self.bin_width) and self.bin_width > 0):
            raise ValueError(f"bin_width={self.bin_width!r} must be a positive number (e.g. 0.25)")
        if self.window is not None:
            lo, hi = (float(x) for x in self.window)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ValueError(f"window={self.window!r} must be (lo, hi) with lo < hi, finite")
            object.__setattr__(self, "window", (lo, hi))
        _positive_int(self.n_bootstrap, "n_bootstrap", minimum=0)
        _positive_int(self.seed, "seed", minimum=0)

    def summarize_kwargs(self) -> dict:
        return {
            "bin_width": self.bin_width,
            "window": self.window,
            "n_bootstrap": self.n_bootstrap,
            "seed": self.seed,
        }


@dataclasses.dataclass(frozen=True)
class ScanRegimes:
    """Criteria for the regimes of paper Sec. IV C, marked on the phase diagram.

    - **Small events vanish** (large k or gamma, Fig. 8): fewer than `min_small_events` events
      below the crossover (mu < mu_0; the paper's mu_0 = -1 where no mu_0 could be fitted), or no
      measurable b (the maximum-likelihood fit failed).
    - **Instability lost** (large s2, Fig. 7): at most a fraction `max_large_fraction` of the
      events has mu > 0 (default 0: no event with mu > 0 at all).

    **Arguments:** `min_small_events` (default 50), `max_large_fraction` (default 0.0),
    `fallback_mu_0` (default -1.0).
    """

    min_small_events: int = 50
    max_large_fraction: float = 0.0
    fallback_mu_0: float = -1.0

    def __post_init__(self):
        _positive_int(self.min_small_events, "min_small_events", minimum=0)
        if not 0.0 <= self.max_large_fraction < 1.0:
            raise ValueError(f"max_large_fraction={self.max_large_fraction!r} must lie in [0, 1)")
        if not math.isfinite(self.fallback_mu_0):
            raise ValueError("fallback_mu_0 must be finite (the paper's mu_0 is about -1)")


@dataclasses.dataclass(frozen=True)
class ScanBatching:
    """How the points of a scan become compiled, vmapped and sharded `simulate` calls (tasks).

    Points that share the shape-defining settings (N, v and dt, the threshold factor, the wells
    kept per side) form a group; a group is cut into tasks of at most `members_per_task` chains
    (points x realizations), and fewer where the estimated memory of a task exceeds
    `memory_bytes`. One task is one `simulate` call, one file of the resumable store, and one unit
    of work for an executor.

    **Arguments:**

    - `members_per_task`: chains per task; default 64 per local CPU device (the blocks-major
      kernel's throughput per core grows up to about 64 chains: 20 M block-steps/s at 16, 37 M at
      64, benchmarks/HISTORY.md; a grid of a few hundred points still leaves several tasks for
      progress, resuming and distributed workers), 8192 on GPUs.
    - `memory_bytes`: memory one task may use for its chunk buffers and state; default a quarter
      of the physical memory, at most 8 GiB (on GPUs: a half of the device memory).

    The layout is fixed when a scan starts and kept in its store, so a resumed scan runs the same
    tasks (and gives the same numbers) whatever these options say later.
    """

    members_per_task: int | None = None
    memory_bytes: int | None = None

    def __post_init__(self):
        if self.members_per_task is not None:
            _positive_int(self.members_per_task, "members_per_task")
        if self.memory_bytes is not None:
            _positive_int(self.memory_bytes, "memory_bytes", minimum=2**20)
