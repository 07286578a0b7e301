"""Reading a results file: `load_run` (a `SavedRun`, which rebuilds the run's `Plan`) and
`replay`, which repeats the run from its file alone."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import zipfile
import zlib
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from .._events import EventOptions, Events
from .._integration import Integrator, OnUnstableDt, controller_from_dict, solver_from_name
from .._model import Chain, Params
from .._simulation import CarlsonLangerPlan, Plan, Run, execute_plan
from ._format import _EVENT_FIELDS, _REQUIRED, FORMAT, FORMAT_VERSION
from ._meta import meta_problem
from ._models import carlson_langer_plan, diagnostics_of, model_of
from ._names import boundary_from_name, initial_from_dict


@dataclasses.dataclass(frozen=True, eq=False)
class SavedRun:
    """A results file, loaded (read-only arrays).

    **Fields:**

    - `path`, `meta` (the JSON metadata as a dict), `events` (a `jaxslip.Events`).
    - per event: `moment`, `mu`, `step_start`, `duration`, `n_points`, `first_block`, `last_block`,
      `n_blocks`, `member`, `realization`, `param_index`.
    - `depths` (realizations, L; no sites for the Carlson-Langer chain), `initial_offsets`
      (realizations, N), `final_positions`, `final_velocities` (batch, N), `n_solver_steps`
      (batch,), `positions` (or `None`), `diagnostics` (the Carlson-Langer chain's
      `Run.diagnostics`, or `None`); `model`, from the metadata.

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
    diagnostics: dict | None = None

    @property
    def model(self) -> str:
        """The model of the stored run: "random-potential" or "carlson-langer"."""
        return model_of(self.meta)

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

    def plan(self) -> Plan | CarlsonLangerPlan:
        """The `jaxslip.Plan` (or `jaxslip.CarlsonLangerPlan`) of the stored run: parameters and
        options from `meta`, the stored depths and initial offsets, the solver and controller
        rebuilt by name."""
        meta = self.meta
        try:
            if self.model == "carlson-langer":
                return carlson_langer_plan(meta, self.initial_offsets)
            params = Params(**meta["params"])
            chain = Chain(
                n_blocks=int(meta["N"]),
                boundary=boundary_from_name(meta["boundary"]),
                initial=initial_from_dict(meta["initial"]),
            )
            integrator = Integrator(
                solver=solver_from_name(meta["solver"]),
                stepsize_controller=controller_from_dict(meta["controller"]),
                dt=float(meta["dt"]),
                sample_every=int(meta["sample_every"]),
                dtype=jnp.dtype(meta["precision"]).type,
                potential_tolerance=float(meta["potential_tolerance"]),
                chunk_samples=meta["chunk_samples"],
                check_stability=bool(meta["check_stability"]),
                # files before it was recorded ran with the default policy
                on_unstable_dt=OnUnstableDt(meta.get("on_unstable_dt", "refuse")),
                max_steps=int(meta["max_steps"]),
            )
            events = EventOptions(
                threshold_factor=float(meta["threshold_factor"]),
                connectivity=int(meta["connectivity"]),
            )
            stable_dt = math.inf if meta["stable_dt"] is None else float(meta["stable_dt"])
            return Plan(
                params=params,
                chain=chain,
                integrator=integrator,
                event_options=events,
                dt=float(meta["dt"]),
                steps=int(meta["steps"]),
                burn_steps=int(meta["burn_steps"]),
                depths=np.array(self.depths),
                initial_offsets=np.array(self.initial_offsets),
                wells_per_side=int(meta["wells_per_side"]),
                seed=meta["seed"],
                n_param_sets=int(meta["n_param_sets"]),
                stable_dt=stable_dt,
            )
        except KeyError as missing:
            raise ValueError(
                f"{self.path}: the metadata lacks {missing}; the file is corrupt or "
                "was not written by jaxslip.save_run"
            ) from None
        except (TypeError, ValueError) as error:
            raise ValueError(
                f"{self.path}: cannot rebuild the run from its metadata: {error}"
            ) from None

    def as_run(self) -> Run:
        """The stored results as a `jaxslip.Run` (for `Run.summary`, `events_of`, ...)."""
        return Run(
            events=self.events,
            member=self.member,
            plan=self.plan(),
            final_positions=self.final_positions,
            final_velocities=self.final_velocities,
            positions=self.positions,
            status=self.meta["status"],
            message=self.meta["message"],
            n_solver_steps=self.n_solver_steps,
            wall_time=float(self.meta["wall_time"]),
            diagnostics=self.diagnostics,
        )

    def summary(self, **kwargs):
        """`Run.summary` of the stored events (bootstrap over realizations or time blocks)."""
        return self.as_run().summary(**kwargs)


def _corrupt(path, why: str) -> ValueError:
    return ValueError(
        f"{path} is not a readable jaxslip results file ({why}); it may be truncated "
        "or corrupt: write it again with jaxslip.save_run or `jaxslip run --out`"
    )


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
        raise ValueError(
            f"no results file at {path}; check the path (`jaxslip run --out FILE.npz` writes one)"
        )
    arrays = None
    try:
        data = np.load(path, allow_pickle=False)
        if isinstance(data, np.lib.npyio.NpzFile):
            with data:
                arrays = {name: np.array(data[name]) for name in data.files}
    except (
        ValueError,
        OSError,
        EOFError,
        KeyError,
        NotImplementedError,
        zipfile.BadZipFile,
        zlib.error,
    ) as error:
        raise _corrupt(path, f"{type(error).__name__}: {error}") from None
    if arrays is None:
        raise _corrupt(path, "a single .npy array, not an .npz archive")
    missing = [name for name in _REQUIRED if name not in arrays]
    if missing:
        raise _corrupt(path, f"missing arrays {', '.join(missing)}")
    not_numbers = [
        f"{name} ({array.dtype})"
        for name, array in arrays.items()
        if name != "meta" and array.dtype.kind not in "biuf"
    ]
    if not_numbers:
        raise _corrupt(path, f"arrays of no numbers: {', '.join(not_numbers)}")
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
    try:
        model = model_of(meta)
    except ValueError as error:
        raise ValueError(f"{path}: {error}") from None
    problem = meta_problem(meta, model)
    if problem is not None:
        raise _corrupt(path, problem)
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
    expected = {
        "depths": (realizations, None),
        "initial_offsets": (realizations, n_blocks),
        "final_positions": (batch, n_blocks),
        "final_velocities": (batch, n_blocks),
    }
    for name, shape in expected.items():
        got = arrays[name].shape
        if len(got) != 2 or any(want is not None and g != want for g, want in zip(got, shape)):
            raise _corrupt(path, f"{name} has shape {got}, expected {shape}")
    n_solver_steps = arrays.get("n_solver_steps", np.zeros(batch, np.int64))
    if n_solver_steps.shape != (batch,):
        raise _corrupt(
            path, f"n_solver_steps has shape {n_solver_steps.shape}, expected ({batch},)"
        )
    positions = arrays.get("positions")
    if positions is not None and (positions.ndim != 2 or positions.shape[1] != n_blocks):
        raise _corrupt(
            path, f"positions has shape {positions.shape}, expected (samples, {n_blocks})"
        )
    return SavedRun(
        path=path,
        meta=meta,
        events=events,
        mu=arrays["mu"],
        member=arrays["member"],
        realization=arrays["realization"],
        param_index=arrays["param_index"],
        depths=arrays["depths"],
        initial_offsets=arrays["initial_offsets"],
        final_positions=arrays["final_positions"],
        final_velocities=arrays["final_velocities"],
        n_solver_steps=n_solver_steps,
        positions=positions,
        diagnostics=diagnostics_of(arrays),
    )


def replay(
    path: str | os.PathLike,
    *,
    save_positions: bool | None = None,
    progress: bool = False,
    throw: bool = True,
) -> Run:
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
    return execute_plan(saved.plan(), save_positions=save_positions, progress=progress, throw=throw)
