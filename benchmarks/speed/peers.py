"""jaxslip against its peers on the same problem, in the same run: throughput ratios and memory.

Problem: the paper's standard parameters, N = 50 free blocks from x_i = i at rest, classical RK4
(or, for solve_ivp, its RK45 at rtol 1e-8 / atol 1e-10, evaluated every Delta), the paper's step
Delta = 0.0002 / v, float64, and the slip events of the run (each peer's positions at every step
fed to `jaxslip.detect_events`, with dx_min = 2 v Delta).

Peers:

- `jaxslip`: `jaxslip.simulate` end to end (integration streamed chunk by chunk, event detection
  overlapped), one realization; and a batch of 64 realizations (per block-step).
- `numba loop`: `reference_loop.rk4_trajectory` (a plain compiled loop saving every step), one core;
  and `rk4_run` (no output at all: the integration alone, an upper bound on any loop).
- `numpy loop`: `reference_loop.numpy_rk4_run` (vectorized over blocks, Python loop over steps),
  stepped in slices to collect the positions.
- `solve_ivp`: `scipy.integrate.solve_ivp(RK45, t_eval=every Delta)` on a vectorized NumPy field.
- `naive diffrax`: `diffrax.diffeqsolve` with jaxslip's RK4 tableau, a constant step and
  `SaveAt(steps=True)`: the whole trajectory in memory, absolute coordinates, jitted once.

Throughput is block-steps per second, median of 3 after a warm-up; the slow peers run fewer steps
and their rate is scaled. Memory is what a fresh subprocess adds to its resident set (sampled every
5 ms) while it runs one peer for `--memory-steps` steps (default 200,000, 40 cycles; a tenth of
that for the two slow peers), after imports and a 10-step warm-up; for jaxslip and naive diffrax
it includes compiling the run's own shapes.

Results: `benchmarks/results/peers.json`. Usage: `python -m benchmarks.speed.peers [--quick]`
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from benchmarks._common import ROOT, machine, median_time, peak_rss_mb, save_json

N = 50
P = dict(s1=60.0, s2=20.0, k=250.0, d=50.0, v=0.015, gamma=3.0)
DT = 0.0002 / P["v"]
REFERENCE = Path(__file__).resolve().parent / "reference_loop.py"


_MODULES = {}


def _reference():
    if "reference_loop" not in _MODULES:  # load (and numba-compile) once
        spec = importlib.util.spec_from_file_location("reference_loop", REFERENCE)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        _MODULES["reference_loop"] = module
    return _MODULES["reference_loop"]


def _depths(steps: int, realizations: int = 1) -> np.ndarray:
    sites = N + 16 + int(np.ceil(P["v"] * steps * DT))
    return np.random.default_rng(0).random((realizations, sites))


def _events(positions: np.ndarray):
    import jaxslip

    dx = np.diff(positions, axis=0)
    return jaxslip.detect_events(dx, 2 * P["v"] * DT)


def run_jaxslip(steps: int, realizations: int = 1):
    import jaxslip

    run = jaxslip.simulate(
        jaxslip.Params(**P),
        jaxslip.Chain(n_blocks=N),
        steps=steps,
        burn_steps=0,
        potential=jaxslip.Potential(_depths(steps, realizations)),
    )
    assert run.status == "ok", run.message
    return len(run.events)


def run_numba(steps: int):
    ref = _reference()
    x0 = np.arange(1, N + 1, dtype=float)
    positions = ref.rk4_trajectory(x0, np.zeros(N), _depths(steps)[0], *P.values(), DT, steps)
    return len(_events(positions))


def run_numba_bare(steps: int):
    ref = _reference()
    x0 = np.arange(1, N + 1, dtype=float)
    ref.rk4_run(x0, np.zeros(N), _depths(steps)[0], *P.values(), DT, steps)
    return None


def run_numpy(steps: int):
    ref = _reference()
    x, vel = np.arange(1, N + 1, dtype=float), np.zeros(N)
    depths = _depths(steps)[0]
    positions = np.empty((steps + 1, N))
    positions[0] = x
    for n in range(steps):
        x, vel = ref.numpy_rk4_run(x, vel, depths, *P.values(), DT, 1, t0=n * DT)
        positions[n + 1] = x
    return len(_events(positions))


def _numpy_field(depths):
    s1, s2, k, d, v, gamma = P.values()
    i = np.arange(1, N + 1)

    def f(t, y):
        x, u = y[:N], y[N:]
        dev = x - i
        lap = np.concatenate([dev[1:], dev[-1:]]) + np.concatenate([dev[:1], dev[:-1]]) - 2 * dev
        site = np.floor(x).astype(int)
        force = np.zeros(N)
        for j in (0, 1):
            z = x - (site + j)
            force -= k * depths[site + j] * z * np.exp(-d * z * z)
        acc = s1 * lap + s2 * (v * t - dev) + force - gamma * u
        return np.concatenate([u, acc])

    return f


def run_solve_ivp(steps: int):
    from scipy.integrate import solve_ivp

    depths = _depths(steps)[0]
    y0 = np.concatenate([np.arange(1, N + 1, dtype=float), np.zeros(N)])
    t_eval = np.arange(steps + 1) * DT
    sol = solve_ivp(
        _numpy_field(depths),
        (0.0, steps * DT),
        y0,
        method="RK45",
        t_eval=t_eval,
        rtol=1e-8,
        atol=1e-10,
    )
    return len(_events(sol.y[:N].T))


_NAIVE = {}


def run_naive_diffrax(steps: int):
    import diffrax
    import jax
    import jax.numpy as jnp

    import jaxslip

    s1, s2, k, d, v, gamma = P.values()
    depths = jnp.asarray(_depths(steps)[0])
    i = jnp.arange(1, N + 1, dtype=float)

    def field(t, y, args):
        x, u = y[0], y[1]
        dev = x - i
        lap = jnp.concatenate([dev[1:], dev[-1:]]) + jnp.concatenate([dev[:1], dev[:-1]]) - 2 * dev
        site = jnp.floor(x).astype(int)
        z0, z1 = x - site, x - site - 1
        force = -k * (
            args[site] * z0 * jnp.exp(-d * z0**2) + args[site + 1] * z1 * jnp.exp(-d * z1**2)
        )
        return jnp.stack([u, s1 * lap + s2 * (v * t - dev) + force - gamma * u])

    if steps not in _NAIVE:

        @jax.jit
        def solve(y0, depths):
            return diffrax.diffeqsolve(
                diffrax.ODETerm(field),
                jaxslip.RK4(),
                0.0,
                steps * DT,
                DT,
                y0,
                depths,
                saveat=diffrax.SaveAt(steps=True),
                max_steps=steps,
            ).ys

        _NAIVE[steps] = solve
    y0 = jnp.stack([i, jnp.zeros(N)])
    ys = np.asarray(_NAIVE[steps](y0, depths))
    positions = np.concatenate([np.asarray(y0[:1]), ys[:, 0]])
    return len(_events(positions))


PEERS = {
    "jaxslip": (run_jaxslip, False),
    "numba loop": (run_numba, False),
    "numba loop, integration only": (run_numba_bare, False),
    "naive diffrax": (run_naive_diffrax, False),
    "numpy loop": (run_numpy, True),
    "solve_ivp RK45": (run_solve_ivp, True),
}


_MEMORY_SCRIPT = """
import json, time
from benchmarks import _common
from benchmarks.speed import peers
fn, _ = peers.PEERS[{name!r}]
fn(10)  # imports and compilation of the step (numba, XLA) before the baseline
with _common.RssSampler() as rss:
    start = time.perf_counter()
    fn({steps})
    wall = time.perf_counter() - start
print(json.dumps({{"before_MB": rss.before, "peak_MB": rss.peak, "added_MB": rss.added,
                  "wall_s": wall}}))
"""


def _memory(name: str, steps: int) -> dict:
    """Resident memory a fresh process adds while running one peer for `steps` steps."""
    code = _MEMORY_SCRIPT.format(name=name, steps=steps)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    if out.returncode != 0:
        return {"error": out.stderr.strip().splitlines()[-1] if out.stderr else "failed"}
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--memory-steps", type=int, default=200_000)
    args = parser.parse_args(argv)
    info = machine()
    print(info, flush=True)
    fast_steps, slow_steps = (5000, 500) if args.quick else (20_000, 2_000)
    repeats = 1 if args.quick else 3
    rows = {}
    for name, (fn, slow) in PEERS.items():
        steps = slow_steps if slow else fast_steps
        wall, walls = median_time(lambda: fn(steps), repeats)
        rows[name] = {
            "steps": steps,
            "wall_s": wall,
            "walls": walls,
            "rate": N * steps / wall,
            "events": fn(steps) if name != "numba loop, integration only" else None,
        }
        print(
            f"{name:30s} {steps:6d} steps  {N * steps / wall / 1e6:8.3f} M block-steps/s",
            flush=True,
        )
    batch = 1 if args.quick else 64
    wall, walls = median_time(lambda: run_jaxslip(fast_steps // 4, batch), repeats)
    rows[f"jaxslip, batch {batch}"] = {
        "steps": fast_steps // 4,
        "wall_s": wall,
        "walls": walls,
        "rate": batch * N * (fast_steps // 4) / wall,
        "batch": batch,
    }
    print(
        f"jaxslip batch {batch}: {rows[f'jaxslip, batch {batch}']['rate'] / 1e6:.3f} M", flush=True
    )
    base = rows["numba loop"]["rate"]
    for row in rows.values():
        row["ratio_to_numba_loop"] = row["rate"] / base
    memory_steps = 20_000 if args.quick else args.memory_steps
    for name, (_, slow) in PEERS.items():
        steps = memory_steps // 10 if slow else memory_steps
        rows[name]["memory"] = dict(_memory(name, steps), steps=steps)
        print(f"memory {name:30s} {rows[name]['memory']}", flush=True)
    path = save_json(
        "peers_quick" if args.quick else "peers",
        {"machine": info, "N": N, "dt": DT, "rows": rows, "rss_here_MB": peak_rss_mb()},
    )
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    start = time.perf_counter()
    raise SystemExit(main())
