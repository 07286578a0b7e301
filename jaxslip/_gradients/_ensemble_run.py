"""What an `Ensemble` starts from and what its runs return: the `Snapshot` of every realization
at one time, and the `EnsembleRun` of every (parameter set, realization)."""

from __future__ import annotations

import dataclasses

import numpy as np

from .._events import Events
from .._model import Params


@dataclasses.dataclass(frozen=True, eq=False)
class Snapshot:
    """The state of every realization at one time (co-moving coordinates).

    **Fields:**

    - `u`: `x_i - i - v t`, shape (realizations, N).
    - `w`: `x_i' - v`, shape (realizations, N).
    - `step`: integration steps since t = 0 (the same for every realization).
    """

    u: np.ndarray
    w: np.ndarray
    step: int

    @property
    def realizations(self) -> int:
        return self.u.shape[0]


@dataclasses.dataclass(frozen=True, eq=False)
class EnsembleRun:
    """Events of every (parameter set, realization) of one `Ensemble.run`.

    **Fields:**

    - `params`: the parameter sets, broadcast to shape (n_param_sets,).
    - `events`, `member`: all events and the member that produced each (member = param_index *
      realizations + realization); `step_start` counts steps from the start of collection.
    - `realizations`, `start_step`, `relax_steps`, `steps`: the layout of the run.
    - `final_u`, `final_w`: the state at the end, shape (n_param_sets, realizations, N).
    - `window_starts`: with `window_steps`, the state at the start of each window of the collected
      part, shape (n_param_sets, realizations, n_windows, 2, N), else `None`.
    - `window_steps`, `wall_time`.
    """

    params: Params
    events: Events
    member: np.ndarray
    realizations: int
    start_step: int
    relax_steps: int
    steps: int
    final_u: np.ndarray
    final_w: np.ndarray
    window_starts: np.ndarray | None
    window_steps: int | None
    wall_time: float

    @property
    def n_param_sets(self) -> int:
        return self.final_u.shape[0]

    @property
    def param_index(self) -> np.ndarray:
        return self.member // self.realizations

    @property
    def realization(self) -> np.ndarray:
        return self.member % self.realizations

    def mu_of(self, param_index: int, realization: int) -> np.ndarray:
        """Magnitudes of the events of one member."""
        return self.events.mu[self.member == param_index * self.realizations + realization]

    def snapshot_of(self, param_index: int) -> Snapshot:
        """The final state of one parameter set: a warm start for the next run."""
        step = self.start_step + self.relax_steps + self.steps
        return Snapshot(self.final_u[param_index], self.final_w[param_index], step)
