"""Results files: one `.npz` that holds a run's events and everything needed to repeat it.

A results file holds the per-event arrays of `Run.events` (`moment`, `mu`, `step_start`,
`duration`, `n_points`, `first_block`, `last_block`, `n_blocks`) with `member`, `realization` and
`param_index`; the potential realizations `depths` and the `initial_offsets` (so the file alone
repeats the run); `final_positions`, `final_velocities`, `n_solver_steps`; `positions` when the run
saved them; and `meta`, a JSON string with every parameter and option, the seed, the status and the
versions. `step_start` and `duration` count integration steps from the end of burn-in.

Files are written atomically (a temporary file in the same folder, then `os.replace`), so an
interrupted save leaves either the old file or none, never a truncated one.

Boundary and initial-condition names (`"free"`, `"free-literal"`, `"periodic"`, `"uniform"`,
`"random"`, `"given"`) map to objects in `_names.py`, for results files and for the CLI; solver and
controller names come from `_integration/_registry.py`. Writing is `_save.py`, reading `_load.py`.
"""

from __future__ import annotations

import dataclasses

from .._events import Events

FORMAT = "jaxslip.run"
FORMAT_VERSION = 1

_EVENT_FIELDS = tuple(f.name for f in dataclasses.fields(Events))
_REQUIRED = (
    *_EVENT_FIELDS,
    "mu",
    "member",
    "realization",
    "param_index",
    "depths",
    "initial_offsets",
    "final_positions",
    "final_velocities",
    "meta",
)
