"""Economy of the model: float32 against float64, wells kept per block, coarser event sampling.

Each choice is measured for cost (same run, same machine, against the default as baseline) and,
where it can change the physics, for its event statistics against the reference ensemble of
`work_precision.py` (Dopri8 at Delta/2, same potentials; run that first): KS distance of mu and
|delta b| beside the realization-noise floor (the same reference solver on independent potentials).
A choice may become a default only if its statistics are within that noise AND it is faster.

- **Precision**: RK4 at Delta in float32 (co-moving coordinates keep the state O(1)) against
  float64: statistics of the ensemble, and throughput at batches of 1, 8 and 64.
- **Wells per side** m (2m wells per block; `potential_tolerance` picks m from the bound
  `truncation_bound`): the bound, the cost of the compiled chunk at m = 1..4 and the trajectory
  difference m = 2 against m = 1 over one cycle. (Measured on the compiled chunk, `advance`, with
  the chain relabelled 10 sites up the potential: `simulate` places block i at site i, so with
  m >= 2 the first block's lower wells fall below site 0 and the run stops with "left_potential".)
- **Sampling interval**: RK4 at dt = Delta sampled every m = 1, 2, 4 steps (the event lattice is
  then m Delta and dx_min = 2 v m Delta): statistics against the reference at Delta and cost.

Timings: each section times its own runs (median of 3); `--fair-costs` adds the timings that
decide the defaults, taken in turns (round robin over the configurations, 5 rounds, median).

Results: `benchmarks/results/economy.json`.
Usage: `python -m benchmarks.accuracy.economy [--quick] [--fair-costs]`
"""

from __future__ import annotations

import argparse
import time

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
from benchmarks.accuracy import work_precision as wp
from benchmarks._common import machine, median_time, save_json

import jaxslip
from jaxslip._integration import Carry, Stepping, advance
from jaxslip._model import truncation_bound, wells_per_side
from jaxslip._model import ChainField, Frame


def _statistics(label, result, reference_mu, window, spec):
    run = result["run"]
    entry = {
        "status": result["status"],
        "cost": result["cost"],
        "cost_walls": result["cost_walls"],
        "wall": result["wall"],
        "lattice": result["lattice"],
    }
    if result["status"] == "ok":
        entry.update(wp.compare(run.mu, reference_mu, window, groups=run.member))
    print(f"  {label:36s} {entry}", flush=True)
    return entry


def precision(spec, depths, reference_mu, window, quick) -> dict:
    rk4 = wp.Method("rk4", jaxslip.RK4(), 4, m=1)
    out = {"statistics": {}, "throughput": []}
    for name, dtype in (("float64", jnp.float64), ("float32", jnp.float32)):
        result = wp.run_ensemble(rk4, spec, depths, dtype=dtype)
        out["statistics"][name] = _statistics(
            f"rk4 Delta {name}", result, reference_mu, window, spec
        )
    steps = 2000 if quick else 10_000
    for batch in (1, 8) if quick else (1, 8, 64):
        potential = jaxslip.Potential.draw(jax.random.key(batch), 80, batch if batch > 1 else None)
        row = {"batch": batch, "steps": steps}
        for name, dtype in (("float64", jnp.float64), ("float32", jnp.float32)):
            integrator = jaxslip.Integrator(dtype=dtype)
            wall, walls = median_time(
                lambda: jaxslip.simulate(
                    steps=steps, burn_steps=0, potential=potential, integrator=integrator
                ),
                1 if quick else 3,
            )
            row[name] = {"wall_s": wall, "walls": walls, "rate": batch * wp.N * steps / wall}
        row["speedup_float32"] = row["float64"]["wall_s"] / row["float32"]["wall_s"]
        print(
            f"  throughput batch {batch}: float64 {row['float64']['rate'] / 1e6:.2f} M, "
            f"float32 {row['float32']['rate'] / 1e6:.2f} M block-steps/s "
            f"(x{row['speedup_float32']:.2f})",
            flush=True,
        )
        out["throughput"].append(row)
    return out


def wells(quick) -> dict:
    """Cost of the compiled chunk and trajectory change with m wells per side."""
    params = jaxslip.Params.standard()
    tolerances = {1: 1e-12, 2: 1e-30, 3: 1e-100, 4: 1e-200}
    n, shift, samples = wp.N, 10, wp.CYCLE
    depths = np.asarray(jaxslip.Potential.draw(jax.random.key(3), n + 2 * shift + 8).depths)
    frame = Frame(
        params=jax.tree.map(lambda a: jnp.asarray(a, jnp.float64), params),
        depths=jnp.asarray(depths),
        base=jnp.arange(1, n + 1, dtype=jnp.int32) + shift,
        frac=jnp.zeros(()),
    )
    frame = jax.tree.map(lambda a: a[None], frame)  # a batch of one
    carry = Carry(jnp.zeros((1, n)), jnp.full((1, n), -wp.V))
    stepping = Stepping(jaxslip.RK4(), diffrax.ConstantStepSize(), jnp.asarray(wp.DELTA), 1, 1000)
    rows, final = [], {}
    for m, tol in tolerances.items():
        assert wells_per_side(250.0, 50.0, 1.0, tol) == m
        field = ChainField(jaxslip.Free(), m)

        def go():
            return jax.block_until_ready(advance(field, stepping, carry, frame, samples, True, 1))

        wall, walls = median_time(go, 1 if quick else 5)
        final[m] = np.asarray(go().u_samples)
        rows.append(
            {
                "wells_per_side": m,
                "tolerance": tol,
                "bound": truncation_bound(250.0, 50.0, 1.0, m),
                "wall_s": wall,
                "walls": walls,
                "relative_cost": None,
                "max_trajectory_change_vs_m1": float(np.abs(final[m] - final[1]).max()),
            }
        )
    for row in rows:
        row["relative_cost"] = row["wall_s"] / rows[0]["wall_s"]
        print(
            f"  wells per side {row['wells_per_side']}: bound {row['bound']:.2e}, cost "
            f"x{row['relative_cost']:.2f}, trajectory change "
            f"{row['max_trajectory_change_vs_m1']:.1e}",
            flush=True,
        )
    return {"rows": rows, "samples": samples}


def sampling(spec, depths, reference_mu, window) -> dict:
    rk4 = wp.Method("rk4", jaxslip.RK4(), 4, m=1)
    out = {}
    for every in (1, 2, 4):
        result = wp.run_ensemble(rk4, spec, depths, sample_every=every, dt=wp.DELTA)
        out[str(every)] = _statistics(
            f"rk4 dt=Delta, sample_every={every}", result, reference_mu, window, spec
        )
    return out


def fair_costs(spec, depths, rounds: int) -> dict:
    """Float32 against float64 (batches 1, 8, 64) and sample_every 1, 2, 4 (batch of the ensemble),
    timed in turns: every round runs each configuration once (compiled beforehand), the figure is
    the median over rounds, so the shared machine's load falls on all of them alike."""
    configs = {}
    steps = 10_000
    for batch in (1, 8, 64):
        potential = jaxslip.Potential.draw(jax.random.key(batch), 80, batch if batch > 1 else None)
        for name, dtype in (("float64", jnp.float64), ("float32", jnp.float32)):
            integrator = jaxslip.Integrator(dtype=dtype)

            def go(potential=potential, integrator=integrator):
                jaxslip.simulate(
                    steps=steps, burn_steps=0, potential=potential, integrator=integrator
                )

            configs[f"{name} batch {batch}"] = (go, batch * steps * wp.N)
    for every in (1, 2, 4):
        integrator = jaxslip.Integrator(
            dt=wp.DELTA, sample_every=every, chunk_samples=spec.chunk // every
        )

        def go(integrator=integrator):
            jaxslip.simulate(
                wp.PARAMS,
                jaxslip.Chain(n_blocks=wp.N),
                steps=2 * spec.chunk,
                burn_steps=0,
                seed=wp.SEED,
                potential=jaxslip.Potential(depths),
                integrator=integrator,
            )

        configs[f"sample_every {every}"] = (go, spec.realizations * 2 * spec.chunk * wp.N)
    for go, _ in configs.values():
        go()  # compile
    walls = {key: [] for key in configs}
    for _ in range(rounds):
        for key, (go, _) in configs.items():
            start = time.perf_counter()
            go()
            walls[key].append(time.perf_counter() - start)
    out = {
        key: {
            "median_s": float(np.median(w)),
            "min_s": float(np.min(w)),
            "all": w,
            "rate": configs[key][1] / float(np.median(w)),
        }
        for key, w in walls.items()
    }
    for key, entry in out.items():
        print(
            f"  {key:22s} median {entry['median_s']:.3f} s  {entry['rate'] / 1e6:.2f} M "
            "block-steps/s",
            flush=True,
        )
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument(
        "--fair-costs", action="store_true", help="only the interleaved (round-robin) timings"
    )
    args = parser.parse_args(argv)
    info = machine()
    print(info, flush=True)
    saved = wp.load_json("work_precision")
    if not saved or "window" not in saved.get("statistics", {}):
        raise SystemExit(
            "run benchmarks/accuracy/work_precision.py first (it saves the reference ensemble)"
        )
    spec = wp.EnsembleSpec(
        **{k: saved["spec"][k] for k in ("realizations", "burn_cycles", "cycles", "chunk")}
    )
    if args.quick:  # a smoke test: a small ensemble against the saved reference
        spec = wp.EnsembleSpec(realizations=2, burn_cycles=1, cycles=2, chunk=2500)
    reference_mu = np.load(wp._mu_path("reference"))
    window = tuple(saved["statistics"]["window"])
    depths = wp.ensemble_depths(spec, wp.SEED)
    start = time.perf_counter()
    result = {
        "machine": info,
        "spec": saved["spec"],
        "window": list(window),
        "noise_floor": saved["statistics"].get("noise_floor"),
    }
    if args.fair_costs:  # only the interleaved timings, added to the saved results
        saved_economy = wp.load_json("economy_quick" if args.quick else "economy") or {}
        saved_economy["fair_costs"] = fair_costs(spec, depths, 2 if args.quick else 5)
        saved_economy["machine_fair_costs"] = info
        save_json("economy_quick" if args.quick else "economy", saved_economy)
        return 0
    print("precision", flush=True)
    result["precision"] = precision(spec, depths, reference_mu, window, args.quick)
    print("wells", flush=True)
    result["wells"] = wells(args.quick)
    print("sampling", flush=True)
    result["sampling"] = sampling(spec, depths, reference_mu, window)
    result["elapsed_s"] = time.perf_counter() - start
    path = save_json("economy_quick" if args.quick else "economy", result)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
