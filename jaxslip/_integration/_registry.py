"""Names of solvers and controllers, for the CLI and for results files (strings live only here)."""

from __future__ import annotations

import diffrax

from ._solvers import RK4
from ._verlet import SymplecticEuler, VelocityVerlet

SOLVERS = {
    "rk4": RK4,
    "euler": diffrax.Euler,
    "heun": diffrax.Heun,
    "midpoint": diffrax.Midpoint,
    "ralston": diffrax.Ralston,
    "bosh3": diffrax.Bosh3,
    "tsit5": diffrax.Tsit5,
    "dopri5": diffrax.Dopri5,
    "dopri8": diffrax.Dopri8,
    "kvaerno5": diffrax.Kvaerno5,
    "symplectic_euler": SymplecticEuler,
    "verlet": VelocityVerlet,
}


def solver_from_name(name: str):
    try:
        return SOLVERS[name.lower()]()
    except KeyError:
        raise ValueError(
            f"unknown solver {name!r}; choose one of {', '.join(sorted(SOLVERS))}"
        ) from None


def solver_name(solver) -> str:
    for name, cls in SOLVERS.items():
        if type(solver) is cls:
            return name
    return type(solver).__name__


def controller_to_dict(controller) -> dict:
    if isinstance(controller, diffrax.ConstantStepSize):
        return {"kind": "constant"}
    if isinstance(controller, diffrax.PIDController):
        return {
            "kind": "pid",
            "rtol": float(controller.rtol),
            "atol": float(controller.atol),
            "pcoeff": float(controller.pcoeff),
            "icoeff": float(controller.icoeff),
            "dcoeff": float(controller.dcoeff),
        }
    return {"kind": type(controller).__name__}


def controller_from_dict(spec: dict):
    kind = spec.get("kind", "constant")
    if kind == "constant":
        return diffrax.ConstantStepSize()
    if kind == "pid":
        return diffrax.PIDController(
            rtol=spec["rtol"],
            atol=spec["atol"],
            pcoeff=spec["pcoeff"],
            icoeff=spec["icoeff"],
            dcoeff=spec["dcoeff"],
        )
    raise ValueError(f"cannot rebuild step-size controller of kind {kind!r} from a results file")
