"""Names of boundaries and initial states, for results files and the CLI (strings map to objects
only here and in `_integration/_registry.py`)."""

from __future__ import annotations

import numpy as np

from .._model import (
    AbstractBoundary,
    AbstractInitialCondition,
    Free,
    FreeLiteral,
    Given,
    Periodic,
    RandomOffsets,
    Uniform,
)

BOUNDARIES = {"free": Free, "free-literal": FreeLiteral, "periodic": Periodic}
INITIAL_KINDS = ("uniform", "random", "given")


def boundary_from_name(name: str) -> AbstractBoundary:
    """`jaxslip.Free()` for "free", `jaxslip.FreeLiteral()` for "free-literal" (Eq. 5 read
    literally, x_0 = x_1), `jaxslip.Periodic()` for "periodic"."""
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
