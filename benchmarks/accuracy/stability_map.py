"""Stability map: the largest stable constant step of each explicit solver, measured by bisection
over a grid of (k, s1, gamma), against the linear-stability prediction.

Each trial is an actual run, `jaxslip.simulate(..., throw=False)` with the check switched off
(`check_stability=False`), N = 16 free blocks starting 1e-3 from the bottoms of their wells (so the
stiffest modes are seeded), for a fixed physical time of 200 (three sites of drive), so that a
weak instability has as long to grow at any dt. A trial is unstable when the run's status is not
"ok" (it is "unstable": non-finite, or blocks flung out of the potential).

Two predictions are drawn:

- the library's, `predict_stable_dt(solver, omega_max, gamma)` with the bound
  `omega_max = sqrt(4 s1 + s2 + k max R)` that `simulate` uses to refuse or warn;
- the same formula fed the actual highest frequency of the linearized chain at the start
  (largest eigenvalue of s1 (-Laplacian) + s2 + diag(k R_i)), which the bound majorizes;
- and fed the highest frequency of the springs alone (the same without the wells' k R_i).

What a blow-up measures: a mode made unstable by the wells' curvature grows only until its
blocks leave the harmonic bottoms of their wells (|x - l| ~ 1/sqrt(2d) = 0.1), where the curvature
falls; the run then stays bounded, with wrong dynamics, and nothing flags it. Runs blow up only
above the limit of the springs alone. (The quick check at v = 1e-5, a chain left at the bottoms,
gave the same thresholds as v = 0.015.)

Results: `benchmarks/results/stability_map.json`, chart `benchmarks/results/stability_map.png` (drawn by `notebooks/speed_vs_accuracy.ipynb`).
Usage: `python -m benchmarks.accuracy.stability_map [--quick]`
"""

from __future__ import annotations

import argparse
import itertools
import math
import time

import diffrax
import jax
import numpy as np
from benchmarks._common import machine, save_json

import jaxslip
from jaxslip._integration import SymplecticEuler, VelocityVerlet
from jaxslip._integration import predict_stable_dt

N = 16
HORIZON = 200.0
CHUNK = 1000
SOLVERS = {
    "euler": diffrax.Euler(),
    "heun": diffrax.Heun(),
    "midpoint": diffrax.Midpoint(),
    "ralston": diffrax.Ralston(),
    "rk4": jaxslip.RK4(),
    "bosh3": diffrax.Bosh3(),
    "tsit5": diffrax.Tsit5(),
    "dopri5": diffrax.Dopri5(),
    "dopri8": diffrax.Dopri8(),
    "symplectic_euler": SymplecticEuler(),
    "verlet": VelocityVerlet(),
}


def grid(quick: bool):
    if quick:
        return [dict(k=250.0, s1=60.0, gamma=3.0, v=v) for v in (0.015, 1e-5)]
    return [
        dict(k=k, s1=s1, gamma=g)
        for k, s1, g in itertools.product((0.0, 250.0, 1000.0), (30.0, 120.0), (1.0, 4.0))
    ]


def linearized_omega_max(params: jaxslip.Params, depths: np.ndarray, wells: bool = True) -> float:
    """Highest frequency of the free chain linearized at the well bottoms x_i = i (with the
    wells' curvature k R_i, or the springs alone)."""
    s1, s2, k = float(params.s1), float(params.s2), float(params.k) if wells else 0.0
    lap = np.diag(np.full(N, 2.0)) - np.diag(np.ones(N - 1), 1) - np.diag(np.ones(N - 1), -1)
    lap[0, 0] = lap[-1, -1] = 1.0  # free ends
    hessian = s1 * lap + s2 * np.eye(N) + k * np.diag(depths[1 : N + 1])
    return math.sqrt(float(np.linalg.eigvalsh(hessian).max()))


def stable(solver, params, chain, potential, dt) -> tuple[bool, str]:
    steps = CHUNK * max(1, math.ceil(HORIZON / dt / CHUNK))
    run = jaxslip.simulate(
        params,
        chain,
        steps=steps,
        burn_steps=0,
        seed=0,
        potential=potential,
        integrator=jaxslip.Integrator(
            solver=solver, dt=dt, check_stability=False, chunk_samples=CHUNK
        ),
        throw=False,
    )
    return run.status == "ok", run.status


def measure(solver, params, chain, potential, guess, iterations) -> dict:
    lo, hi = 0.5 * guess, 3.0 * guess
    trials = []
    while not stable(solver, params, chain, potential, lo)[0]:
        hi, lo = lo, lo / 2
    while stable(solver, params, chain, potential, hi)[0]:
        lo, hi = hi, hi * 2
    statuses = set()
    for _ in range(iterations):
        mid = math.sqrt(lo * hi)
        ok, status = stable(solver, params, chain, potential, mid)
        trials.append((mid, status))
        statuses.add(status)
        lo, hi = (mid, hi) if ok else (lo, mid)
    return {
        "measured": math.sqrt(lo * hi),
        "bracket": [lo, hi],
        "trials": trials,
        "failure_statuses": sorted(statuses - {"ok"}),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    info = machine()
    print(info, flush=True)
    iterations = 4 if args.quick else 7
    depths = np.asarray(jaxslip.Potential.draw(jax.random.key(5), 48).depths)
    potential = jaxslip.Potential(depths)
    noise = np.random.default_rng(5).uniform(-1e-3, 1e-3, N)
    chain = jaxslip.Chain(n_blocks=N, initial=jaxslip.Given(np.arange(1, N + 1) + noise))
    rows = []
    solvers = {"rk4": SOLVERS["rk4"], "euler": SOLVERS["euler"]} if args.quick else SOLVERS
    for name, solver in solvers.items():
        start = time.perf_counter()
        for point in grid(args.quick):
            params = jaxslip.Params(**point)
            omega_bound = params.highest_frequency(float(depths.max()))
            omega_start = linearized_omega_max(params, depths)
            gamma = point["gamma"]
            library = predict_stable_dt(solver, omega_bound, gamma)
            at_start = predict_stable_dt(solver, omega_start, gamma)
            omega_springs = linearized_omega_max(params, depths, wells=False)
            springs = predict_stable_dt(solver, omega_springs, gamma)
            result = measure(solver, params, chain, potential, at_start, iterations)
            row = {
                "solver": name,
                **point,
                "omega_bound": omega_bound,
                "omega_start": omega_start,
                "omega_springs": omega_springs,
                "predicted_library": library,
                "predicted_start": at_start,
                "predicted_springs": springs,
                **result,
            }
            rows.append(row)
            print(
                f"{name:17s} v={point.get('v', 0.015):6g} k={point['k']:6g} s1={point['s1']:5g} "
                f"gamma={gamma:4g}  "
                f"library {library:.4g}  start {at_start:.4g}  measured {row['measured']:.4g} "
                f"(x{row['measured'] / at_start:.3f} of start, x{row['measured'] / library:.3f}"
                f" of library, x{row['measured'] / springs:.3f} of springs) "
                f"{row['failure_statuses']}",
                flush=True,
            )
        print(f"  {name}: {time.perf_counter() - start:.0f} s", flush=True)
    path = save_json(
        "stability_map_quick" if args.quick else "stability_map",
        {"machine": info, "N": N, "horizon": HORIZON, "iterations": iterations, "rows": rows},
    )
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
