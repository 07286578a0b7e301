"""What a results file records of each model, and the names of the models and friction laws.

A file's `meta["model"]` names its model (`MODELS`; files written before the Carlson-Langer chain
have none and hold the random potential). The random potential's part is `_save.run_meta`'s body;
the Carlson-Langer chain records its parameters (`l`, `alpha`, `sigma`, `nu`), its law by name
(`meta["law"]`), its reading of events (`meta["event_reading"]`: "lattice" or "carlson-langer"),
its run targets (plate travel and rows of burn-in and collection), and its
per-member diagnostics as arrays `diagnostics_<name>` (`Run.diagnostics`). It has no potential:
its `depths` array has no sites.
"""

from __future__ import annotations

import math

import numpy as np

from .._events import EventOptions
from .._integration import Integrator, OnUnstableDt
from .._model import CARLSON_LANGER_NAMES, LAWS, CarlsonLangerParams, Chain
from .._simulation import CarlsonLangerPlan
from ._names import boundary_from_name, boundary_name, initial_from_dict, initial_to_dict

MODELS = ("random-potential", "carlson-langer")
DIAGNOSTICS_PREFIX = "diagnostics_"


def law_from_name(name: str):
    """`jaxslip.Law1991()` for "1991", `jaxslip.Law1989()` for "1989"."""
    try:
        return LAWS[str(name)]()
    except KeyError:
        raise ValueError(
            f"unknown friction law {name!r}; choose one of {', '.join(LAWS)}"
        ) from None


def model_of(meta: dict) -> str:
    """The model a results file holds (files without `model` hold the random potential)."""
    model = meta.get("model", "random-potential")
    if model not in MODELS:
        raise ValueError(
            f"the results file holds a model {model!r} this jaxslip does not know "
            f"(it knows {', '.join(MODELS)}); upgrade jaxslip to read it"
        )
    return model


def _numbers(params: CarlsonLangerParams) -> dict:
    out = params.as_dict()
    out.pop("law")
    return out


def carlson_langer_meta(run) -> dict:
    """The Carlson-Langer part of a results file's `meta`."""
    plan: CarlsonLangerPlan = run.plan
    integ = plan.integrator
    n = plan.n_param_sets
    d = run.diagnostics
    travel = float(np.mean(d["plate_travel"])) if len(d["plate_travel"]) else 0.0
    rows = float(np.mean(d["rows"])) if len(d["rows"]) else 0.0
    return {
        "model": "carlson-langer",
        "law": plan.params.law.name,
        "params": _numbers(plan.params),
        "param_sets": [_numbers(plan.params.broadcast(n).member(i)) for i in range(n)],
        "n_param_sets": n,
        "N": plan.chain.n_blocks,
        "boundary": boundary_name(plan.chain.boundary),
        "initial": initial_to_dict(plan.chain.initial),
        "seed": plan.seed,
        "realizations": plan.realizations,
        "solver": "rk4",
        "dt": float(plan.dt),
        "chunk_samples": integ.chunk_samples,
        "check_stability": bool(integ.check_stability),
        "on_unstable_dt": integ.on_unstable_dt.value,
        "connectivity": plan.event_options.connectivity,
        "event_reading": plan.event_options.reading,
        "threshold_factor": float(plan.event_options.threshold_factor),
        "burn_travel": plan.burn_travel,
        "burn_rows": plan.burn_rows,
        "collect_travel": plan.collect_travel,
        "collect_rows": plan.collect_rows,
        # a cycle is one unit of plate travel; rows per unit of travel, as collected
        "cycles": travel,
        "burn_cycles": plan.burn_travel,
        "steps": plan.collect_rows,
        "burn_steps": plan.burn_rows,
        "cycle_steps": rows / travel if travel > 0 else 1.0,
        "stable_dt": plan.stable_dt if math.isfinite(plan.stable_dt) else None,
    }


def carlson_langer_arrays(run) -> dict:
    """The Carlson-Langer arrays of a results file besides the shared ones: the diagnostics."""
    arrays = {}
    for name, value in run.diagnostics.items():
        arrays[DIAGNOSTICS_PREFIX + name] = np.asarray(value)
    return arrays


def carlson_langer_plan(meta: dict, initial_offsets: np.ndarray) -> CarlsonLangerPlan:
    """The `CarlsonLangerPlan` of a stored run (its parameters, options and initial state)."""
    params = CarlsonLangerParams(
        **{name: meta["params"][name] for name in CARLSON_LANGER_NAMES},
        law=law_from_name(meta["law"]),
    )
    chain = Chain(
        n_blocks=int(meta["N"]),
        boundary=boundary_from_name(meta["boundary"]),
        initial=initial_from_dict(meta["initial"]),
    )
    integrator = Integrator(
        dt=float(meta["dt"]),
        chunk_samples=meta["chunk_samples"],
        check_stability=bool(meta["check_stability"]),
        on_unstable_dt=OnUnstableDt(meta.get("on_unstable_dt", "refuse")),
    )
    # (files written before the Carlson-Langer reading hold the lattice reading)
    events = EventOptions(
        threshold_factor=float(meta["threshold_factor"]),
        connectivity=int(meta["connectivity"]),
        reading=str(meta.get("event_reading", "lattice")),
    )
    stable_dt = math.inf if meta["stable_dt"] is None else float(meta["stable_dt"])
    return CarlsonLangerPlan(
        params=params,
        chain=chain,
        integrator=integrator,
        event_options=events,
        dt=float(meta["dt"]),
        burn_travel=float(meta["burn_travel"]),
        burn_rows=int(meta["burn_rows"]),
        collect_travel=float(meta["collect_travel"]),
        collect_rows=int(meta["collect_rows"]),
        initial_offsets=np.array(initial_offsets),
        seed=meta["seed"],
        n_param_sets=int(meta["n_param_sets"]),
        stable_dt=stable_dt,
    )


def diagnostics_of(arrays: dict) -> dict | None:
    """The `Run.diagnostics` stored in a file's arrays (None when there are none)."""
    found = {
        name[len(DIAGNOSTICS_PREFIX) :]: value
        for name, value in arrays.items()
        if name.startswith(DIAGNOSTICS_PREFIX)
    }
    return found or None
