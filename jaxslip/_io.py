"""Results files: one `.npz` that holds a run's events and everything needed to repeat it.

A results file holds the per-event arrays of `Run.events` (`moment`, `mu`, `step_start`,
`duration`, `n_points`, `first_block`, `last_block`, `n_blocks`) with `member`, `realization` and
`param_index`; the potential realizations `depths` and the `initial_offsets` (so the file alone
repeats the run); `final_positions`, `final_velocities`, `n_solver_steps`; `positions` when the run
saved them; and `meta`, a JSON string with every parameter and option, the seed, the status and the
versions. `step_start` and `duration` count integration steps from the end of burn-in.

Files are written atomically (a temporary file in the same folder, then `os.replace`), so an
interrupted save leaves either the old file or none, never a truncated one.

Boundary and initial-condition names (`"free"`, `"periodic"`, `"uniform"`, `"random"`, `"given"`)
map to objects here, for results files and for the CLI; solver and controller names come from
`_registry`.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import uuid
import zipfile
import zlib
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from . import _jax_configuration
from ._events import EventOptions, Events
from ._integration import (
    Integrator,
    controller_from_dict,
    controller_to_dict,
    solver_from_name,
    solver_name,
)
from ._model import (
    AbstractBoundary,
    AbstractInitialCondition,
    Chain,
    Free,
    Given,
    Params,
    Periodic,
    RandomOffsets,
    Uniform,
)
from ._simulation import Plan, Run, execute_plan

FORMAT = "jaxslip.run"
FORMAT_VERSION = 1

_EVENT_FIELDS = tuple(f.name for f in dataclasses.fields(Events))
_REQUIRED = (*_EVENT_FIELDS, "mu", "member", "realization", "param_index", "depths",
             "initial_offsets", "final_positions", "final_velocities", "meta")

BOUNDARIES = {"free": Free, "periodic": Periodic}
INITIAL_KINDS = ("uniform", "random", "given")


def boundary_from_name(name: str) -> AbstractBoundary:
    """`jaxslip.Free()` for "free", `jaxslip.Periodic()` for "periodic"."""
    try:
        return BOUNDARIES[name.lower()]()
    except KeyError:
        raise ValueError(
            f"unknown boundary {name!r}; choose one of {', '.join(BOUNDARIES)}"
        ) from None


def boundary_name(boundary: AbstractBoundary) -> str:
    for name, cls in BOUNDARIES.items():
        if type(boundary) is cls:
            return name
    return type(boundary).__name__


def initial_to_dict(initial: AbstractInitialCondition) -> dict:
    if isinstance(initial, Uniform):
        return {"kind": "uniform"}
    if isinstance(initial, RandomOffsets):
        return {"kind": "random", "delta": float(initial.delta)}
    if isinstance(initial, Given):
        return {"kind": "given", "positions": np.asarray(initial.positions, float).tolist()}
    return {"kind": type(initial).__name__}


def initial_from_dict(spec: dict) -> AbstractInitialCondition:
    kind = spec.get("kind")
    if kind == "uniform":
        return Uniform()
    if kind == "random":
        return RandomOffsets(float(spec["delta"]))
    if kind == "given":
        return Given(np.asarray(spec["positions"], float))
    raise ValueError(f"cannot rebuild an initial condition of kind {kind!r} from a results file")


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


def run_meta(run: Run) -> dict:
    """Every parameter and option of a run, as plain JSON-able values."""
    plan = run.plan
    integ = plan.integrator
    v_max = float(np.max(np.asarray(plan.params.v)))
    cycle_steps = 1.0 / (v_max * plan.dt)
    param_sets = [plan.params.broadcast(plan.n_param_sets).member(i).as_dict()
                  for i in range(plan.n_param_sets)]
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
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
        "n_events": len(run.events),
        "saved_positions": run.positions is not None,
        "status": run.status,
        "message": run.message,
        "wall_time": float(run.wall_time),
        "versions": _versions(),
        # What sets the exact trajectory but not the statistics: the device count fixes how the
        # members are split and so each run's chunk length; compiling loops whole lets XLA
        # contract multiply-adds differently (last bits of positions; the same events, tested).
        "execution": {"cpu_devices": jax.local_device_count(),
                      "whole_loops": _jax_configuration.whole_loops()},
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
        depths=np.asarray(run.plan.depths, float),
        initial_offsets=np.asarray(run.plan.initial_offsets, float),
        final_positions=np.asarray(run.final_positions, float),
        final_velocities=np.asarray(run.final_velocities, float),
        n_solver_steps=np.asarray(run.n_solver_steps, np.int64),
        meta=np.asarray(meta),
    )
    if run.positions is not None:
        arrays["positions"] = np.asarray(run.positions, float)
    temporary = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        with open(temporary, "xb") as file:
            np.savez_compressed(file, **arrays)
            file.flush()
            os.fsync(file.fileno())
        os.replace(temporary, path)
    finally:
        if temporary.exists():
            temporary.unlink()
    return path


@dataclasses.dataclass(frozen=True, eq=False)
class SavedRun:
    """A results file, loaded (read-only arrays).

    **Fields:**

    - `path`, `meta` (the JSON metadata as a dict), `events` (a `jaxslip.Events`).
    - per event: `moment`, `mu`, `step_start`, `duration`, `n_points`, `first_block`, `last_block`,
      `n_blocks`, `member`, `realization`, `param_index`.
    - `depths` (realizations, L), `initial_offsets` (realizations, N), `final_positions`,
      `final_velocities` (batch, N), `n_solver_steps` (batch,), `positions` (or `None`).

    `plan()` rebuilds the `jaxslip.Plan` that repeats the run; `as_run()` gives a `jaxslip.Run` of
    the stored results (no integration), and `summary()` its statistics.
    """

    path: Path
    meta: dict
    events: Events
    mu: np.ndarray
    member: np.ndarray
    realization: np.ndarray
    param_index: np.ndarray
    depths: np.ndarray
    initial_offsets: np.ndarray
    final_positions: np.ndarray
    final_velocities: np.ndarray
    n_solver_steps: np.ndarray
    positions: np.ndarray | None

    @property
    def moment(self) -> np.ndarray:
        return self.events.moment

    @property
    def step_start(self) -> np.ndarray:
        return self.events.step_start

    @property
    def duration(self) -> np.ndarray:
        return self.events.duration

    @property
    def n_points(self) -> np.ndarray:
        return self.events.n_points

    @property
    def first_block(self) -> np.ndarray:
        return self.events.first_block

    @property
    def last_block(self) -> np.ndarray:
        return self.events.last_block

    @property
    def n_blocks(self) -> np.ndarray:
        return self.events.n_blocks

    @property
    def cycle_steps(self) -> float:
        """Integration steps per loading cycle 1/v."""
        return float(self.meta["cycle_steps"])

    def __len__(self) -> int:
        return len(self.events)

    def plan(self) -> Plan:
        """The `jaxslip.Plan` of the stored run: parameters and options from `meta`, the stored
        depths and initial offsets, the solver and controller rebuilt by name."""
        meta = self.meta
        try:
            params = Params(**meta["params"])
            chain = Chain(n_blocks=int(meta["N"]), boundary=boundary_from_name(meta["boundary"]),
                          initial=initial_from_dict(meta["initial"]))
            integrator = Integrator(
                solver=solver_from_name(meta["solver"]),
                stepsize_controller=controller_from_dict(meta["controller"]),
                dt=float(meta["dt"]), sample_every=int(meta["sample_every"]),
                dtype=jnp.dtype(meta["precision"]).type,
                potential_tolerance=float(meta["potential_tolerance"]),
                chunk_samples=meta["chunk_samples"],
                check_stability=bool(meta["check_stability"]),
                max_steps=int(meta["max_steps"]),
            )
            events = EventOptions(threshold_factor=float(meta["threshold_factor"]),
                                  connectivity=int(meta["connectivity"]))
            stable_dt = math.inf if meta["stable_dt"] is None else float(meta["stable_dt"])
            return Plan(params=params, chain=chain, integrator=integrator, event_options=events,
                        dt=float(meta["dt"]), steps=int(meta["steps"]),
                        burn_steps=int(meta["burn_steps"]), depths=np.array(self.depths),
                        initial_offsets=np.array(self.initial_offsets),
                        wells_per_side=int(meta["wells_per_side"]), seed=meta["seed"],
                        n_param_sets=int(meta["n_param_sets"]), stable_dt=stable_dt)
        except KeyError as missing:
            raise ValueError(f"{self.path}: the metadata lacks {missing}; the file is corrupt or "
                             "was not written by jaxslip.save_run") from None
        except (TypeError, ValueError) as error:
            raise ValueError(f"{self.path}: cannot rebuild the run from its metadata: {error}") \
                from None

    def as_run(self) -> Run:
        """The stored results as a `jaxslip.Run` (for `Run.summary`, `events_of`, ...)."""
        return Run(events=self.events, member=self.member, plan=self.plan(),
                   final_positions=self.final_positions, final_velocities=self.final_velocities,
                   positions=self.positions, status=self.meta["status"],
                   message=self.meta["message"], n_solver_steps=self.n_solver_steps,
                   wall_time=float(self.meta["wall_time"]))

    def summary(self, **kwargs):
        """`Run.summary` of the stored events (bootstrap over realizations or time blocks)."""
        return self.as_run().summary(**kwargs)


def _corrupt(path, why: str) -> ValueError:
    return ValueError(f"{path} is not a readable jaxslip results file ({why}); it may be truncated "
                      "or corrupt: write it again with jaxslip.save_run or `jaxslip run --out`")


def load_run(path: str | os.PathLike) -> SavedRun:
    """Read a results file written by `save_run`.

    **Arguments:**

    - `path`: the `.npz` file.

    **Returns:** a `SavedRun` (read-only arrays, `meta` dict, `events`, `plan()`).

    Raises `ValueError` for a missing, truncated or corrupt file, or one written by a newer
    jaxslip (a higher `format_version`).

    **Example:**

    ```python
    saved = jaxslip.load_run("run.npz")
    print(len(saved.events), saved.meta["params"], saved.summary())
    ```
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"no results file at {path}; check the path (`jaxslip run --out FILE.npz` "
                         "writes one)")
    arrays = None
    try:
        data = np.load(path, allow_pickle=False)
        if isinstance(data, np.lib.npyio.NpzFile):
            with data:
                arrays = {name: np.array(data[name]) for name in data.files}
    except (ValueError, OSError, EOFError, KeyError, NotImplementedError, zipfile.BadZipFile,
            zlib.error) as error:
        raise _corrupt(path, f"{type(error).__name__}: {error}") from None
    if arrays is None:
        raise _corrupt(path, "a single .npy array, not an .npz archive")
    missing = [name for name in _REQUIRED if name not in arrays]
    if missing:
        raise _corrupt(path, f"missing arrays {', '.join(missing)}")
    try:
        meta = json.loads(str(arrays.pop("meta")))
    except (json.JSONDecodeError, TypeError) as error:
        raise _corrupt(path, f"meta is not JSON: {error}") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise _corrupt(path, "meta does not describe a jaxslip run")
    file_version = meta.get("format_version")
    if not isinstance(file_version, int):
        raise _corrupt(path, "meta has no integer format_version")
    if file_version > FORMAT_VERSION:
        raise ValueError(
            f"{path} has results-file format version {file_version}, newer than this jaxslip "
            f"({meta.get('versions', {}).get('jaxslip', '?')} wrote it; this one reads up to "
            f"version {FORMAT_VERSION}); upgrade jaxslip to read it"
        )
    for array in arrays.values():
        array.setflags(write=False)
    try:
        events = Events(**{name: arrays[name] for name in _EVENT_FIELDS})
    except ValueError as error:
        raise _corrupt(path, str(error)) from None
    n_events = len(events)
    for name in ("mu", "member", "realization", "param_index"):
        if arrays[name].shape != (n_events,):
            raise _corrupt(path, f"{name} has shape {arrays[name].shape}, expected ({n_events},)")
    realizations, n_blocks = int(meta.get("realizations", -1)), int(meta.get("N", -1))
    batch = realizations * int(meta.get("n_param_sets", -1))
    expected = {"depths": (realizations, None), "initial_offsets": (realizations, n_blocks),
                "final_positions": (batch, n_blocks), "final_velocities": (batch, n_blocks)}
    for name, shape in expected.items():
        got = arrays[name].shape
        if len(got) != 2 or any(want is not None and g != want for g, want in zip(got, shape)):
            raise _corrupt(path, f"{name} has shape {got}, expected {shape}")
    n_solver_steps = arrays.get("n_solver_steps", np.zeros(batch, np.int64))
    return SavedRun(path=path, meta=meta, events=events, mu=arrays["mu"], member=arrays["member"],
                    realization=arrays["realization"], param_index=arrays["param_index"],
                    depths=arrays["depths"], initial_offsets=arrays["initial_offsets"],
                    final_positions=arrays["final_positions"],
                    final_velocities=arrays["final_velocities"], n_solver_steps=n_solver_steps,
                    positions=arrays.get("positions"))


def replay(path: str | os.PathLike, *, save_positions: bool | None = None,
           progress: bool = False, throw: bool = True) -> Run:
    """Repeat the run stored in a results file (same seed, same potential: same result).

    **Arguments:**

    - `path`: a results file from `save_run`.
    - `save_positions`: keep positions (default: as the stored run did).
    - `progress`, `throw`: as for `jaxslip.simulate`.

    **Returns:** a new `jaxslip.Run`.
    """
    saved = load_run(path)
    if save_positions is None:
        save_positions = saved.positions is not None
    return execute_plan(saved.plan(), save_positions=save_positions, progress=progress,
                        throw=throw)
