"""Writing a results file: `run_meta` (every parameter and option as JSON) and `save_run`."""

from __future__ import annotations

import json
import math
import os
import zipfile
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from .. import _jax_configuration
from .._atomic import replacing
from .._integration import controller_to_dict, solver_name
from .._simulation import CarlsonLangerPlan, Run
from ._format import _EVENT_FIELDS, FORMAT, FORMAT_VERSION
from ._models import carlson_langer_arrays, carlson_langer_meta
from ._names import boundary_name, initial_to_dict


def _versions() -> dict[str, str]:
    out = {}
    for package in ("jaxslip", "jax", "jaxlib", "diffrax", "equinox", "numpy"):
        try:
            out[package] = version(package)
        except PackageNotFoundError:
            out[package] = "unknown"
    return out


def _finite_or_none(x: float) -> float | None:
    """JSON has no inf/nan: store them as null (e.g. the stable dt of an A-stable solver)."""
    x = float(x)
    return x if math.isfinite(x) else None


_HEAD = {"format": FORMAT, "format_version": FORMAT_VERSION}


def _shared_meta(run: Run) -> dict:
    """What every model's metadata ends with: the outcome, the versions."""
    return {
        "n_events": len(run.events),
        "saved_positions": run.positions is not None,
        "status": run.status,
        "message": run.message,
        "wall_time": float(run.wall_time),
        "versions": _versions(),
        # What sets the exact trajectory but not the statistics: the device count fixes how the
        # members are split and so each run's chunk length; compiling loops whole lets XLA
        # contract multiply-adds differently (last bits of positions; the same events, tested),
        # and so does the vector width, by which the blocks-major kernel picks its form.
        "execution": {
            "cpu_devices": jax.local_device_count(),
            "whole_loops": _jax_configuration.whole_loops(),
            "vector_bits": _jax_configuration.vector_bits(),
        },
    }


def run_meta(run: Run) -> dict:
    """Every parameter and option of a run, as plain JSON-able values (the model's own, see
    `_models.py`, and what every model records)."""
    plan = run.plan
    if isinstance(plan, CarlsonLangerPlan):
        return {**_HEAD, **carlson_langer_meta(run), **_shared_meta(run)}
    integ = plan.integrator
    v_max = float(np.max(np.asarray(plan.params.v)))
    cycle_steps = 1.0 / (v_max * plan.dt)
    param_sets = [
        plan.params.broadcast(plan.n_param_sets).member(i).as_dict()
        for i in range(plan.n_param_sets)
    ]
    return {
        **_HEAD,
        "params": plan.params.as_dict(),
        "param_sets": param_sets,
        "n_param_sets": plan.n_param_sets,
        "N": plan.chain.n_blocks,
        "boundary": boundary_name(plan.chain.boundary),
        "initial": initial_to_dict(plan.chain.initial),
        "seed": plan.seed,
        "realizations": plan.realizations,
        "solver": solver_name(integ.solver),
        "controller": controller_to_dict(integ.stepsize_controller),
        "dt": float(plan.dt),
        "sample_every": integ.sample_every,
        "precision": jnp.dtype(integ.dtype).name,
        "potential_tolerance": float(integ.potential_tolerance),
        "chunk_samples": integ.chunk_samples,
        "check_stability": bool(integ.check_stability),
        "on_unstable_dt": integ.on_unstable_dt.value,
        "max_steps": integ.max_steps,
        "wells_per_side": plan.wells_per_side,
        "threshold_factor": float(plan.event_options.threshold_factor),
        "connectivity": plan.event_options.connectivity,
        "steps": plan.steps,
        "burn_steps": plan.burn_steps,
        "cycle_steps": cycle_steps,
        "cycles": plan.steps / cycle_steps,
        "burn_cycles": plan.burn_steps / cycle_steps,
        "stable_dt": _finite_or_none(plan.stable_dt),
        **_shared_meta(run),
    }


def save_run(run: Run, path: str | os.PathLike) -> Path:
    """Write a `Run` to a results file (`.npz`), atomically.

    **Arguments:**

    - `run`: a `jaxslip.Run` (from `simulate`, `execute_plan` or `replay`).
    - `path`: the file to write (written exactly there; `.npz` is the usual suffix). Its folder
      must exist. An existing file is replaced only once the new one is complete.

    **Returns:** the path written, as a `pathlib.Path`.

    **Example:**

    ```python
    import jaxslip
    run = jaxslip.simulate(jaxslip.Params(), jaxslip.Chain(n_blocks=8), steps=2000, burn_steps=0)
    jaxslip.save_run(run, "run.npz")
    again = jaxslip.replay("run.npz")  # same seed, same result
    ```
    """
    if not isinstance(run, Run):
        raise ValueError(f"save_run needs a jaxslip.Run, got {type(run).__name__}")
    path = Path(path)
    meta = json.dumps(run_meta(run), allow_nan=False)
    events = run.events
    arrays = {name: getattr(events, name) for name in _EVENT_FIELDS}
    arrays.update(
        mu=events.mu,
        member=run.member,
        realization=run.realization,
        param_index=run.param_index,
        depths=(
            np.zeros((run.plan.realizations, 0))
            if isinstance(run.plan, CarlsonLangerPlan)
            else np.asarray(run.plan.depths, float)
        ),
        initial_offsets=np.asarray(run.plan.initial_offsets, float),
        final_positions=np.asarray(run.final_positions, float),
        final_velocities=np.asarray(run.final_velocities, float),
        n_solver_steps=np.asarray(run.n_solver_steps, np.int64),
        meta=np.asarray(meta),
    )
    if isinstance(run.plan, CarlsonLangerPlan):
        arrays.update(carlson_langer_arrays(run))
    if run.positions is not None:
        arrays["positions"] = np.asarray(run.positions, float)
    # Written beside `path` and moved over it once complete; on a full disk a `DiskFullError`
    # says so and the file that was there stays as it was.
    with replacing(path) as temporary, open(temporary, "xb") as file:
        _write_npz(file, arrays)
        file.flush()
    return path


def _write_npz(file, arrays: dict) -> None:
    """`np.savez_compressed` at zlib's fastest level: the same `.npz` for `np.load`, measured
    2.8x less CPU for 7 % more bytes on 180,000 events (its default level is 6)."""
    with zipfile.ZipFile(file, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as archive:
        for name, value in arrays.items():
            with archive.open(f"{name}.npy", "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.asanyarray(value), allow_pickle=False)
