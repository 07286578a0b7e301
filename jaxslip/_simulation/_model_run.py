"""What the chunk loop (`execute_plan`, `_chunk_loop.py`) needs from a model: the interface every
model implements for one resolved run, `AbstractModelRun`, and `model_run`, which picks the
implementation from the plan's type.

The chunk loop owns what every model shares: the lanes (one thread per device integrating ahead
of the host loop, `_integration/_lanes.py`), the streaming event detector (every chunk's slip
summary, `slip_words` and `run_sums` as `_integration/_recording.py` makes them, goes to
`EnsembleEventDetector.push_summary`; a model may bring its own detector, as the Carlson-Langer
chain does for its reading of events), checkpoints, the progress bar, and the failure policy
(`throw`). A model supplies the rest: the members and their inputs per lane, the initial carry,
one chunk's integration, the per-chunk failure check, what it keeps of each chunk on the host
(final state, positions, per-member diagnostics), when the run is over, and the `Run` it
returns. Implementations: `RandomPotentialRun` (`_random_potential_run.py`, the paper's model)
and `CarlsonLangerRun` (`_carlson_langer_run.py`), picked from the plan's type by `model_run`
(`_chunk_loop.py`). A third model is a parameters class in `_model/`, a plan (`make_plan`
dispatches on the parameters' type) and one subclass here.
"""

from __future__ import annotations

import abc
from collections.abc import Sequence
from typing import Any

import numpy as np

from .._events import EnsembleEventDetector
from ._run import Run


class AbstractModelRun(abc.ABC):
    """One resolved run of one model, as `execute_plan` drives it.

    **Attributes** every implementation sets: `plan`, `n_members` (real members, the detector's
    batch), `n_blocks`, `periodic`, `connectivity`, `devices` (one per lane), `progress_total`
    and `progress_unit` (of the progress bar).
    """

    plan: Any
    n_members: int
    n_blocks: int
    periodic: bool
    connectivity: int
    devices: list
    progress_total: float
    progress_unit: str

    @abc.abstractmethod
    def chunks(self, start: int) -> Sequence:
        """The chunks from number `start` on (re-iterable; every lane iterates it). A chunk is
        whatever `integrate` and the other methods read; it may be unbounded (`finished`)."""

    @abc.abstractmethod
    def lane_carries(self) -> list:
        """Each lane's carry before its first chunk (after `restore`, the restored one)."""

    @abc.abstractmethod
    def integrate(self, lane: int, chunk, carry) -> tuple[Any, Any]:
        """`(host output, carry)` of one chunk of one lane (runs on the lane's thread)."""

    @abc.abstractmethod
    def merge(self, outputs: list):
        """The lanes' host outputs of one chunk as one, members in order."""

    @abc.abstractmethod
    def failure(self, output, chunk) -> tuple[str, str] | None:
        """`(status, message)` if the chunk went wrong for a member, else None."""

    def make_detector(self):
        """The streaming event detector of the run: the lattice reading's
        `EnsembleEventDetector` (a model with another reading returns its own, with the same
        `finish`)."""
        return EnsembleEventDetector(
            self.n_members, self.n_blocks, connectivity=self.connectivity, periodic=self.periodic
        )

    def finish(self, detector) -> tuple:
        """The detector's last `(events, member)` at the end of a run that went well."""
        return detector.finish()

    @abc.abstractmethod
    def push(self, detector, output, chunk) -> tuple | None:
        """Hand the chunk's slip summary to the detector; its `(events, member)`, or None."""

    @abc.abstractmethod
    def observe(self, output, chunk) -> float:
        """Keep what the run needs of a checked chunk; returns the progress it made."""

    @property
    def finished(self) -> bool:
        """Whether the run is over before its chunks are (models with unbounded chunks)."""
        return False

    @abc.abstractmethod
    def state(self, carry_of_lanes: list | None) -> dict:
        """The host state to checkpoint (picklable), with the lanes' carries after the chunk."""

    @abc.abstractmethod
    def restore(self, state: dict) -> None:
        """Continue from a checkpointed `state`."""

    @abc.abstractmethod
    def fingerprint(self) -> list:
        """Strings and arrays that identify the run (and its chunk layout) for checkpoints."""

    @abc.abstractmethod
    def make_run(
        self, events, member: np.ndarray, status: str, message: str, wall_time: float
    ) -> Run:
        """The `Run` of the finished loop."""
