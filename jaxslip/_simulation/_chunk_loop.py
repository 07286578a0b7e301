"""`execute_plan`: the chunk loop of a run, shared by every model.

The plan's model (`model_run`: `RandomPotentialRun` for a `Plan`, `CarlsonLangerRun` for a
`CarlsonLangerPlan`, both `AbstractModelRun`s, `_model_run.py`) fixes the members, the lanes and
the chunks; one lane per device (`_integration/_lanes.py`) integrates its slice of the members
chunk after chunk, ahead of this host loop, which takes the chunks of all lanes in order, checks
them (`AbstractModelRun.failure`), detects their events (`_events/`, with the model's detector,
`AbstractModelRun.make_detector`) and saves a checkpoint now and then (`_checkpoint.py`): event
detection overlaps integration and memory does not grow with the number of steps.
"""

from __future__ import annotations

import os
import time

import numpy as np

from .._events import Events, by_member
from .._integration import Lanes
from ._carlson_langer_plan import CarlsonLangerPlan
from ._carlson_langer_run import CarlsonLangerRun
from ._checkpoint import Checkpoint, LoopState
from ._model_run import AbstractModelRun
from ._plan import Plan, check_positions_fit
from ._progress import Progress
from ._random_potential_run import RandomPotentialRun
from ._run import Run, SimulationError


def model_run(plan, save_positions: bool = False) -> AbstractModelRun:
    """The `AbstractModelRun` of a plan: `RandomPotentialRun` for a `jaxslip.Plan`,
    `CarlsonLangerRun` for a `jaxslip.CarlsonLangerPlan`."""
    if isinstance(plan, Plan):
        return RandomPotentialRun(plan, save_positions)
    if isinstance(plan, CarlsonLangerPlan):
        return CarlsonLangerRun(plan, save_positions)
    raise ValueError(
        f"cannot run a {type(plan).__name__}; pass a jaxslip.Plan or a "
        "jaxslip.CarlsonLangerPlan (from jaxslip.make_plan)"
    )


def execute_plan(
    plan: Plan | CarlsonLangerPlan,
    *,
    save_positions: bool = False,
    progress: bool = False,
    throw: bool = True,
    checkpoint: str | os.PathLike | None = None,
    checkpoint_every: float = 600.0,
) -> Run:
    """Run a resolved plan (see `simulate`; `checkpoint`: `_checkpoint.py`)."""
    start_time = time.perf_counter()
    if save_positions and isinstance(plan, Plan):
        check_positions_fit(plan)
    model = model_run(plan, save_positions)
    detector = model.make_detector()
    found: list[tuple[Events, np.ndarray]] = []  # (events, member) per chunk
    n_found = 0
    status, message = "ok", ""
    bar = Progress(total=model.progress_total, enabled=progress, unit=model.progress_unit)
    saver, start, progressed = None, 0, 0.0
    if checkpoint is not None:  # resume from the loop state saved by an earlier, killed call
        saver = Checkpoint(checkpoint, model.fingerprint(), checkpoint_every)
        state = saver.load()
        if state is not None:
            start, detector, found = state.next_chunk, state.detector, state.found
            model.restore(state.model)
            n_found = sum(len(e) for e, _ in found)
            bar.update(state.progress)
            progressed = state.progress

    # One lane per device (`_integration/_lanes.py`): a contiguous slice of members, integrated
    # on its own thread and device; XLA releases the GIL, so the host loop below detects the
    # events of earlier chunks meanwhile (the CPU client executes synchronously, so a plain
    # asynchronous dispatch would not overlap them).
    chunks = model.chunks(start)
    with Lanes(model.integrate, model.lane_carries(), chunks) as lanes:
        for index, chunk in enumerate(chunks, start):
            out = model.merge(lanes.next())
            failure = model.failure(out, chunk)
            if failure is not None:
                status, message = failure
                break
            new = model.push(detector, out, chunk)
            if new is not None and len(new[0]):
                found.append(new)
                n_found += len(new[0])
            done = model.observe(out, chunk)
            progressed += done
            bar.update(done, events=n_found)
            if saver is not None and saver.due():
                saver.save(LoopState(index + 1, model.state(None), detector, found, progressed))
            if model.finished:
                break
    bar.close()
    if saver is not None:  # the run ended (ok or failed): its checkpoint is spent
        saver.remove()

    if status == "ok":
        found.append(model.finish(detector))
    events, member = by_member(found)
    run = model.make_run(events, member, status, message, time.perf_counter() - start_time)
    if status != "ok" and throw:
        raise SimulationError(message)
    return run
