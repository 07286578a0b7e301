"""Checkpoints of a long single run: the state of `execute_plan`'s chunk loop, saved every so often
and restored by the same call after a kill.

The loop state between two chunks is small and complete: the model's host state (for the random
potential: the integrator's carry, co-moving positions and velocities of every member, the last
sampled positions, the solver-step counters and the saved positions, if any; for the
Carlson-Langer chain: its stick-slip carry and per-member diagnostics), the event detector (its
open events and the runs of the last row), the events found so far and the index of the next
chunk. Restoring it and running the remaining chunks repeats exactly what the uninterrupted run
computes (the same compiled chunks on the same inputs), so the result is the same, bit for bit, on
the same machine and device count.

A checkpoint file belongs to one run: it holds a fingerprint of the plan (parameters, options,
potentials, initial offsets, seed) and of the chunk layout (devices, chunk length). A file with
another fingerprint is refused with a message; a run that ends (successfully or with a failure
status) deletes its checkpoint. Files are written atomically (`_atomic.py`): a kill while writing
leaves the previous checkpoint intact, and so does a full disk: the run stops with
`DiskFullError`, which says which checkpoint is left to resume from. The file is a pickle: load
only checkpoints you wrote.
The pickle names jaxslip's classes by module path (`jaxslip._simulation._checkpoint.LoopState`,
`jaxslip._events._detector.EnsembleEventDetector`, ...), so a checkpoint written by a jaxslip
whose modules sat elsewhere (before the subpackages) is refused as unreadable: finish that run
with the jaxslip that started it, or delete the checkpoint.

**Example:**

```python
import jaxslip
run = jaxslip.simulate(cycles=2000, checkpoint="long.ckpt", checkpoint_every=600)
# killed? the same line again continues from the last checkpoint (at most 10 minutes lost)
```
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
import pickle
import time
from pathlib import Path

import numpy as np

from .._atomic import DiskFullError, remove_temporaries, write_atomically

FORMAT = "jaxslip.checkpoint"
# 2: one EnsembleEventDetector for all members (was one detector each); 3: the model's state
# as a dict (the Carlson-Langer chain beside the random potential)
FORMAT_VERSION = 3


class CheckpointError(ValueError):
    """A checkpoint that cannot be used for this run (another run's, or unreadable)."""


@dataclasses.dataclass
class LoopState:
    """The chunk loop's state after `next_chunk - 1` chunks (see the module docstring): the
    model's host state (`AbstractModelRun.state`: its carry, last positions, counters, ...), the
    event detector, the events found and the progress made."""

    next_chunk: int
    model: dict
    detector: object  # _events.EnsembleEventDetector
    found: list  # (Events, member) per push
    progress: float


def _fingerprint(parts: list) -> str:
    """A digest of the strings and arrays that identify a run (`AbstractModelRun.fingerprint`)."""
    digest = hashlib.sha256()
    for part in parts:
        if isinstance(part, np.ndarray):
            array = np.ascontiguousarray(part, dtype=np.float64)
            digest.update(repr(array.shape).encode())
            digest.update(array.tobytes())
        else:
            digest.update(str(part).encode())
    return digest.hexdigest()[:32]


class Checkpoint:
    """Saves and restores the loop state of one run.

    **Arguments:**

    - `path`: the checkpoint file (its folder must exist).
    - `fingerprint`: the strings and arrays that identify the run and its chunks
      (`AbstractModelRun.fingerprint`: parameters, options, potentials or initial state, seed,
      devices, chunk length).
    - `every`: seconds of wall time between checkpoints (0: after every chunk). Positive and finite
      or zero.
    """

    def __init__(self, path: str | os.PathLike, fingerprint: list, every: float):
        every = float(every)
        if not (math.isfinite(every) and every >= 0):
            raise ValueError(
                f"checkpoint_every={every!r} must be a number of seconds >= 0 "
                "(0 saves after every chunk)"
            )
        self.path = Path(path)
        if self.path.is_dir():
            raise ValueError(f"checkpoint={self.path} is a folder; name a file, e.g. run.ckpt")
        if not self.path.parent.is_dir():
            raise ValueError(
                f"the folder {self.path.parent} of checkpoint={self.path} does not "
                "exist; create it first"
            )
        self.every = every
        self.fingerprint = _fingerprint(fingerprint)
        self._last_save = time.monotonic()
        self._saved_chunk = None  # next_chunk of the checkpoint on disk, if known
        self.saves = 0

    def load(self) -> LoopState | None:
        """The saved state of this run, or None when there is no checkpoint yet."""
        remove_temporaries(self.path.parent, self.path.name)
        if not self.path.exists():
            return None
        try:
            with open(self.path, "rb") as file:
                saved = pickle.load(file)
            header, state = saved["header"], saved["state"]
        except Exception as error:  # noqa: BLE001 - any unreadable file is refused the same way
            raise CheckpointError(
                f"the checkpoint {self.path} is unreadable ({type(error).__name__}: {error}); "
                "delete it to start the run from the beginning"
            ) from None
        if header.get("format") != FORMAT or header.get("format_version", 0) != FORMAT_VERSION:
            raise CheckpointError(
                f"{self.path} is not a jaxslip checkpoint this version reads; "
                "delete it or choose another checkpoint path"
            )
        if header.get("fingerprint") != self.fingerprint:
            raise CheckpointError(
                f"the checkpoint {self.path} belongs to another run (other parameters, options, "
                "seed, potentials, or another number of devices or chunk length); delete it, or "
                "pass another checkpoint path, or repeat the original call to finish that run"
            )
        self._saved_chunk = header.get("next_chunk")
        return state

    def due(self) -> bool:
        return time.monotonic() - self._last_save >= self.every

    def save(self, state: LoopState) -> None:
        header = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "fingerprint": self.fingerprint,
            "next_chunk": state.next_chunk,
        }
        payload = pickle.dumps({"header": header, "state": state}, protocol=pickle.HIGHEST_PROTOCOL)
        try:
            write_atomically(self.path, lambda file: file.write(payload))
        except DiskFullError as error:
            previous = (
                f"the checkpoint of its first {self._saved_chunk} chunk(s) is intact: "
                "free some space and make the same call again to resume from it"
                if self._saved_chunk is not None and self.path.exists()
                else "no checkpoint was saved before: free some space and start again"
            )
            raise DiskFullError(
                error.errno,
                f"{error.strerror}; the run stopped after {state.next_chunk} chunk(s); {previous}",
            ) from error
        self._last_save = time.monotonic()
        self._saved_chunk = state.next_chunk
        self.saves += 1

    def remove(self) -> None:
        self.path.unlink(missing_ok=True)
