"""`Run`: the outcome of `simulate` (events, final state, status), and `SimulationError`."""

from __future__ import annotations

import dataclasses

import numpy as np

from .._events import Events
from .._statistics import summarize_run
from ._carlson_langer_plan import CarlsonLangerPlan
from ._carlson_langer_statistics import summarize_carlson_langer
from ._plan import Plan


class SimulationError(RuntimeError):
    """A run that could not be completed (numerical instability, potential too short, ...)."""


@dataclasses.dataclass(frozen=True)
class Run:
    """The outcome of `simulate`.

    **Fields:**

    - `events`: `jaxslip.Events` of every member, ordered by member then time; `step_start` and
      `duration` in integration steps counted from the end of burn-in.
    - `member`, `realization`, `param_index`: per event, which batch member (member =
      param_index * realizations + realization) produced it.
    - `plan`: the resolved run (parameters, options, potential depths, initial offsets, seed).
    - `final_positions`, `final_velocities`: absolute `x_i`, `x_i'` at the end, shape (batch, N).
    - `positions`: with `save_positions=True`, shape (collected samples + 1, N), starting at the
      end of burn-in.
    - `status`: "ok", or why the run stopped ("unstable", "left_potential", "solver_failed");
      `message` says more.
    - `n_solver_steps`: solver steps per member (adaptive controllers vary; RK4 trials of the
      collection for the Carlson-Langer chain), `wall_time` seconds.
    - `diagnostics`: what a model measures besides events, per member (None for the random
      potential). The Carlson-Langer chain: `plate_work`, `dissipation`, `energy_start`,
      `energy_end` (springs and kinetic energy), `plate_travel`, `block_travel` (members, N),
      over the collection; `final_mode` (0 stuck), `event_plate` (the plate at each event's
      first row), the counters `rows`, `quiet_rows`, `cells`, `trials`, `onsets`, `stops`,
      `restarts`, `reversals`, `locate_failures`, `max_substeps`, and `iterations`,
      `chunk_rows` (see `_simulation/_carlson_langer_run.py`); in the Carlson-Langer reading of
      events (`EventOptions(reading="carlson-langer")`), the lattice reading of the same
      trajectory as `lattice_<Events field>`, `lattice_member` and `lattice_event_plate` (per
      lattice event; `_simulation/_carlson_langer_readings.py`).
    """

    events: Events
    member: np.ndarray
    plan: Plan | CarlsonLangerPlan
    final_positions: np.ndarray
    final_velocities: np.ndarray
    positions: np.ndarray | None
    status: str
    message: str
    n_solver_steps: np.ndarray
    wall_time: float
    diagnostics: dict | None = None

    @property
    def realization(self) -> np.ndarray:
        return self.member % self.plan.realizations

    @property
    def param_index(self) -> np.ndarray:
        return self.member // self.plan.realizations

    @property
    def mu(self) -> np.ndarray:
        return self.events.mu

    def events_of(self, member: int) -> Events:
        return self.events.select(self.member == member)

    def summary(self, **kwargs):
        """`jaxslip.summarize` of all events, bootstrapped over realizations (or, with fewer than
        5, realizations x time blocks of >= N cycles: `jaxslip.bootstrap_groups`); for the
        Carlson-Langer chain in its default window above the single-block spike
        (`_carlson_langer_statistics.py`) unless `window=` is given."""
        if isinstance(self.plan, CarlsonLangerPlan):
            return summarize_carlson_langer(self, **kwargs)
        return summarize_run(self, **kwargs)
