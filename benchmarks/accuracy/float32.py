"""float32 against float64 on the same realizations: the same statistics? (issue 31, item 4)

Sections (each writes `benchmarks/results/float32_<section>.json`):

- `statistics`: the paper's model, its standard and Fig. 2 sets, N = 50, several seeds of R
  realizations each. For every seed, three runs on the same potentials: float64, float32 (both
  from x_i = i), and a null pair, float64 started from offsets of +-1e-7 (`RandomOffsets(2e-7)`,
  the size of float32's rounding): it measures how far two float64 trajectories of one potential
  drift apart, the floor against which float32 is judged. Tests (`_float32_compare.py`, all
  over whole realizations, since events within one are correlated): the pooled KS and
  Anderson-Darling statistics with realization-level sign-flip permutation p-values; the
  per-realization KS distance against the null pair's (Wilcoxon signed-rank); b by maximum
  likelihood and least squares and mu_0, each difference against the statistics' bootstrap errors
  and against its paired bootstrap error. `--long` runs 100 + 1000 cycles (two realizations, no
  null pair; the paper's 2000 did not fit the shared machine) instead of 20 + 40, and compares the first and second halves of the collection apart (a drift
  with run length would show as a difference that grows).
- `breakdown`: where float32 loses the slip threshold. jaxslip's check (`_integration/
  _precision.py`) predicts rho = spacing32(U) / dx_min from the co-moving scale U; here float32
  runs against float64 where rho is 40x and 400x the paper's: a threshold factor c = 0.02 and
  0.005 (dx_min = c v dt, rho 0.03 and 0.12; the same dynamics, the threshold resolved ever more
  coarsely; the check is lifted in this process). `--more` runs instead a weak driver spring (s2 = 2:
  |u| about 10x larger) and a chunk 5x longer than the default (the driver's travel v tau inside
  a chunk enters the well force in float32).
- `carlson-langer`: the Carlson-Langer chain (jaxslip refuses float32 for it: its kernel keeps
  absolute positions U, which grow with the plate's travel). Measured with the independent numba
  reference `benchmarks/carlson_langer/carlson_langer_reference.py` run with U stored in float32 (its arithmetic
  stays float64: numba promotes), against float64, same initial states, short and long plate
  travels: what absolute float32 positions do to the statistics.
- `speed`: float32 against float64 with `jaxslip.simulate` in fresh processes, batches 1, 16
  and 64 chains of 50 blocks, natively (AVX2 here) and with XLA capped at SSE4.2
  (`XLA_FLAGS=--xla_cpu_max_isa=SSE4_2`, 128-bit vectors), configurations alternated in rounds.

Usage (from the repository root): `python -m benchmarks.accuracy.float32 SECTION [--quick]
[--long] [--sets standard fig2] [--seeds 1 2 3] [--more]`. The machine and the command are recorded in each results file.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

from benchmarks._common import machine, save_json

from ._float32_compare import b_window, by_realization, compare, event_keys, matching

SETS = {"standard": "standard", "fig2": "fig2"}
N_BLOCKS = 50
NULL_DELTA = 2e-7  # RandomOffsets width: offsets of +-1e-7, float32's rounding near 1


def _params(name: str, **changes):
    import jaxslip

    params = getattr(jaxslip.Params, name)()
    return params if not changes else type(params)(**{**_fields(params), **changes})


def _fields(params) -> dict:
    return {n: float(np.asarray(getattr(params, n))) for n in ("s1", "s2", "k", "d", "v", "gamma")}


def _run(
    params,
    dtype,
    seed,
    realizations,
    cycles,
    burn_cycles,
    potential=None,
    threshold_factor=2.0,
    **integ,
):
    """One `jaxslip.simulate`; `potential` given: the null run, from offsets of +-1e-7."""
    import jax.numpy as jnp

    import jaxslip

    initial = jaxslip.Uniform() if potential is None else jaxslip.RandomOffsets(NULL_DELTA)
    start = time.perf_counter()
    run = jaxslip.simulate(
        params,
        jaxslip.Chain(n_blocks=N_BLOCKS, initial=initial),
        cycles=cycles,
        burn_cycles=burn_cycles,
        seed=seed,
        realizations=realizations,
        potential=potential,
        events=jaxslip.EventOptions(threshold_factor=threshold_factor),
        integrator=jaxslip.Integrator(dtype={"64": jnp.float64, "32": jnp.float32}[dtype], **integ),
    )
    assert run.status == "ok", run.message
    return run, time.perf_counter() - start


def _triple(
    params, seed, realizations, cycles, burn_cycles, threshold_factor=2.0, with_null=True, **integ
):
    """float64, float32 and the null float64 run on the same potentials (None without)."""
    import jaxslip

    common = (seed, realizations, cycles, burn_cycles)
    double, wall64 = _run(params, "64", *common, None, threshold_factor, **integ)
    print(f"  float64: {wall64:.0f} s, {len(double.mu)} events", flush=True)
    single, wall32 = _run(params, "32", *common, None, threshold_factor, **integ)
    print(f"  float32: {wall32:.0f} s, {len(single.mu)} events", flush=True)
    null = None
    if with_null:
        potential = jaxslip.Potential(double.plan.depths)
        null, _ = _run(params, "64", *common, potential, threshold_factor, **integ)
    drift = np.abs(single.final_positions - double.final_positions).max()
    walls = {"float64": wall64, "float32": wall32}
    info = {"walls_s": walls, "max_final_position_difference": drift}
    info["same_events"] = _matching(single, double)
    info["same_events_null"] = None if null is None else _matching(null, double)
    return double, single, null, info


def _keys(run) -> list[np.ndarray]:
    e = run.events
    keys = event_keys(e.step_start, e.first_block, e.last_block, e.duration)
    return [keys[run.member == r] for r in range(run.plan.batch)]


def _matching(run_a, run_b) -> dict:
    return matching(_keys(run_a), by_realization(run_a), _keys(run_b), by_realization(run_b))


def _halves(run, cycles_steps):
    """Per-realization magnitudes of the events starting in the first and second half."""
    start = np.asarray(run.events.start_step)
    first = start < cycles_steps / 2
    out = []
    for part in (first, ~first):
        out.append([run.mu[(run.member == r) & part] for r in range(run.plan.batch)])
    return out


def _print_comparison(label: str, c: dict) -> None:
    s, sf, pr = c["statistics"], c["sign_flip"], c["per_realization"]
    same = ""
    if "same_events" in c:
        null = c["same_events_null"]
        same = (
            f"same events {c['same_events']['matched_fraction']:.3f} (null "
            f"{'-' if null is None else format(null['matched_fraction'], '.3f')}), "
        )
    print(
        f"{label}: {same}events {c['events']}, KS {sf['ks']:.4f} (p {sf['ks_p']:.3f}, null "
        f"{c['sign_flip_null']['ks']:.4f}), AD p {sf['ad_p']:.3f}, per-realization KS median "
        f"{pr['median_ks']:.3f} vs null {pr['median_ks_null']:.3f} (Wilcoxon p "
        f"{pr['wilcoxon_p']:.3f}); b_ml {s['a']['b_ml']:.4f} vs {s['b']['b_ml']:.4f} "
        f"(+-{s['b']['b_ml_stderr']:.4f}, delta/err {s['delta_b_ml_over_stderr']:+.2f}), "
        f"b_ls delta/err {s['delta_b_ls_over_stderr']:+.2f}, mu_0 {s['a']['mu_0']:.3f} vs "
        f"{s['b']['mu_0']:.3f} (+-{s['b']['mu_0_stderr']:.3f})",
        flush=True,
    )


def statistics(args) -> dict:
    long = args.long
    # The paper's 2000 cycles did not fit the shared machine's budget: 1000, two realizations.
    cycles, burn = (1000.0, 100.0) if long else (40.0, 20.0)
    seeds = [1] if long else [1, 2, 3]
    realizations = 2 if long else 8
    sets = ["standard"] if long else list(SETS)
    seeds = args.seeds or seeds
    sets = args.sets or sets
    if args.quick:
        cycles, burn, seeds, realizations = 8.0, 4.0, [1], 4
    out = {"cycles": cycles, "burn_cycles": burn, "seeds": seeds, "realizations": realizations}
    out["n_blocks"] = N_BLOCKS
    out["sets"] = {}
    for name in sets:
        params = _params(SETS[name])
        pooled = {"a": [], "b": [], "null": []}
        per_seed = {}
        halves = {"first": {"a": [], "b": []}, "second": {"a": [], "b": []}}
        for seed in seeds:
            double, single, null, info = _triple(
                params, seed, realizations, cycles, burn, with_null=not long
            )
            a, b = by_realization(single), by_realization(double)
            z = b if null is None else by_realization(null)  # long runs: no null pair
            pooled["a"] += a
            pooled["b"] += b
            pooled["null"] += z
            c = compare(a, b, z)
            c.update(info)
            per_seed[str(seed)] = c
            _print_comparison(f"{name} seed {seed}", c)
            out["sets"][name] = {"params": _fields(params), "per_seed": per_seed}
            save_json("float32_statistics_partial", out)
            if long:
                steps = double.plan.steps
                for key, parts in (("a", _halves(single, steps)), ("b", _halves(double, steps))):
                    halves["first"][key] += parts[0]
                    halves["second"][key] += parts[1]
        entry = {"params": _fields(params), "per_seed": per_seed}
        if len(seeds) > 1:
            entry["pooled"] = compare(pooled["a"], pooled["b"], pooled["null"])
            _print_comparison(f"{name} pooled", entry["pooled"])
        if long:
            window = b_window(np.concatenate(pooled["b"]))
            entry["halves"] = {}
            for part, ens in halves.items():
                # No null for the halves: the comparison is float32 against float64 per half.
                c = compare(ens["a"], ens["b"], ens["b"], window)
                entry["halves"][part] = c
                _print_comparison(f"{name} {part} half", c)
        out["sets"][name] = entry
    return out


def breakdown(args) -> dict:
    """float32 against float64 where float32's spacing grows against the slip threshold
    (module docstring): rho = spacing32(U) / dx_min, U the co-moving scale of jaxslip's float32
    check (`_integration/_precision.py`).

    - a smaller threshold factor c (dx_min = c v dt): the same dynamics, the threshold resolved
      ever more coarsely (rho from 3e-4 at c = 2 to 0.1 at c = 0.005);
    - a weaker driver spring s2: the chain lags the driver by about (pinning force) / s2 sites, so
      |u| and float32's spacing grow; a chain from x_i = i reaches that lag only after about as
      many cycles, hence the longer burn-in;
    - a chunk 5x longer than the default (the driver's travel v tau inside a chunk enters the
      well force in float32).
    """
    # jaxslip refuses these runs in float32 (rho > 1e-2): the check is lifted here, in this
    # process only, to measure what it guards against.
    from jaxslip._simulation import _plan

    _plan.check_float32 = lambda scale, threshold: None
    # Sized for a shared 2-core machine (2026-12-25: about 1% of a core per job): 2 realizations,
    # 2 cycles of burn-in, 5 collected.
    cycles, realizations, seed = (4.0, 2, 1) if args.quick else (5.0, 2, 1)
    burn = 2.0
    out = {"cycles": cycles, "burn_cycles": burn, "realizations": realizations, "seed": seed}
    out["threshold_factor"], out["s2"], out["chunk"] = {}, {}, {}
    # c = 2, s2 = 20, the default chunk: the `statistics` section.
    cases = [("threshold_factor", c, {"threshold_factor": c}) for c in (0.005, 0.02)]
    if args.more:  # instead of the threshold cases
        cases = [("s2", s2, {"s2": s2}) for s2 in (2.0,)]
        cases.append(("chunk", 100_000, {"chunk_samples": 100_000}))
    for kind, value, change in cases:
        params = _params("standard", **({"s2": change["s2"]} if "s2" in change else {}))
        c_factor = change.get("threshold_factor", 2.0)
        integ = {"chunk_samples": change["chunk_samples"]} if "chunk_samples" in change else {}
        burn_here = 30.0 if kind == "s2" else burn
        double, single, null, info = _triple(
            params, seed, realizations, cycles, burn_here, threshold_factor=c_factor, **integ
        )
        c = compare(by_realization(single), by_realization(double), by_realization(null))
        c.update(info)
        c["burn_cycles"] = burn_here
        c["mean_final_offset"] = float(_mean_offset(double))
        c["scale"], c["resolution"] = _scale(params, double, c_factor)
        out[kind][str(value)] = c
        _print_comparison(
            f"{kind} = {value} (|u| ~ {c['mean_final_offset']:.2f}, scale {c['scale']:.3g}, "
            f"rho {c['resolution']:.2g})",
            c,
        )
        save_json("float32_breakdown_partial", out)
    return out


def _scale(params, run, threshold_factor=2.0) -> tuple[float, float]:
    """jaxslip's float32 check: the co-moving scale U and rho = spacing32(U) / dx_min."""
    from jaxslip._integration import co_moving_scale, float32_resolution

    f = _fields(params)
    offsets = np.abs(run.plan.initial_offsets).max()
    scale = co_moving_scale(offsets, f["k"], f["d"], f["s2"], 1.0)
    return scale, float32_resolution(scale, threshold_factor * f["v"] * run.plan.dt)


def _mean_offset(run) -> float:
    """Mean |x_i - i - v t| at the end of the run (the co-moving state's size)."""
    plan = run.plan
    t = (plan.burn_steps + plan.steps) * plan.dt
    v = float(np.asarray(plan.params.v))
    i = np.arange(1, plan.chain.n_blocks + 1)
    return float(np.mean(np.abs(run.final_positions - i - v * t)))


def carlson_langer(args) -> dict:
    """The numba reference with U stored in float32 against float64 (module docstring)."""
    from benchmarks.carlson_langer import carlson_langer_reference as ref

    n_blocks = 64 if args.quick else 128
    seeds = list(range(1, 5 if args.quick else 7))
    travels = {"short": (10.0, 20.0)}
    if not args.quick:
        travels["long"] = (10.0, 500.0)
    set_ = {"l": 6.0, "alpha": 3.0, "sigma": 0.01, "nu": 0.0, "dt": 0.02, "law": "1991"}
    out = {"n_blocks": n_blocks, "seeds": seeds, "set": set_, "travels": {}}
    for label, (burn, collect) in travels.items():
        runs = {}
        for name, dtype in (("float64", np.float64), ("float32", np.float32)):
            start = time.perf_counter()
            runs[name] = ref.simulate_batch(
                seeds,
                n_blocks,
                set_["l"],
                set_["alpha"],
                set_["sigma"],
                law=set_["law"],
                nu=set_["nu"],
                dt=set_["dt"],
                burn_travel=burn,
                collect_travel=collect,
                max_events=10_000_000,
                dtype=dtype,
            )
            print(f"  CL {label} {name}: {time.perf_counter() - start:.1f} s", flush=True)
        # The null: float64 from initial states 1e-9 away (u_scale 1e-3 -> 1e-3 (1 + 1e-6)).
        null = ref.simulate_batch(
            seeds,
            n_blocks,
            set_["l"],
            set_["alpha"],
            set_["sigma"],
            law=set_["law"],
            nu=set_["nu"],
            dt=set_["dt"],
            u_scale=1e-3 * (1 + 1e-6),
            burn_travel=burn,
            collect_travel=collect,
            max_events=10_000_000,
        )
        a = [r.events.mu for r in runs["float32"]]
        b = [r.events.mu for r in runs["float64"]]
        z = [r.events.mu for r in null]

        def keys(rs):
            return [
                event_keys(
                    r.events.start_step,
                    r.events.first_block,
                    r.events.last_block,
                    r.events.duration,
                )
                for r in rs
            ]

        mu_1 = _spike(np.concatenate(b))
        window = (mu_1 + 1.5, mu_1 + 6.5)  # the reference's window for the 1991 law, alpha = 3
        c = compare(a, b, z, window)
        c["same_events"] = matching(keys(runs["float32"]), a, keys(runs["float64"]), b)
        c["same_events_null"] = matching(keys(null), z, keys(runs["float64"]), b)
        c["plate_travel"] = [burn, collect]
        # U grows like the plate's travel (the batch runs keep no final U): its scale at the
        # end is the burn-in plus the collected travel.
        travel = burn + max(r.diagnostics.get("plate_travel", collect) for r in runs["float64"])
        c["plate_travel_end"] = float(travel)
        c["float32_spacing_at_end"] = float(np.spacing(np.float32(travel)))
        out["travels"][label] = c
        _print_comparison(f"CL {label} (travel {burn} + {collect})", c)
    return out


def _spike(mu: np.ndarray, bin_width: float = 0.25) -> float:
    counts, edges = np.histogram(mu, bins=np.arange(mu.min(), mu.max() + bin_width, bin_width))
    return float(0.5 * (edges[:-1] + edges[1:])[np.argmax(counts)])


SPEED_BATCHES = (1, 16, 64)
SPEED_ISAS = (None, "SSE4_2")


def speed_worker(args) -> None:
    """One configuration in this process: compile, then the median of 3 timed runs."""
    import jax
    import jax.numpy as jnp

    import jaxslip

    batch, steps = args.batch, args.steps
    potential = jaxslip.Potential.draw(jax.random.key(batch), 80, batch if batch > 1 else None)
    dtype = {"float64": jnp.float64, "float32": jnp.float32}[args.dtype]
    integrator = jaxslip.Integrator(dtype=dtype)

    def go():
        return jaxslip.simulate(
            steps=steps, burn_steps=0, potential=potential, integrator=integrator
        )

    go()
    walls = []
    for _ in range(3):
        start = time.perf_counter()
        go()
        walls.append(time.perf_counter() - start)
    wall = float(np.median(walls))
    print(json.dumps({"wall_s": wall, "walls": walls, "rate": batch * N_BLOCKS * steps / wall}))


def speed(args) -> dict:
    steps = 2000 if args.quick else 10_000
    rounds = 1 if args.quick else 2
    rows = {}
    for r in range(rounds):
        if r:
            save_json("float32_speed_partial", {"rows": rows, "steps": steps, "machine": machine()})
        for isa in SPEED_ISAS:
            for batch in SPEED_BATCHES:
                for dtype in ("float64", "float32"):
                    env = dict(os.environ)
                    if isa:
                        env["XLA_FLAGS"] = f"{env.get('XLA_FLAGS', '')} --xla_cpu_max_isa={isa}"
                    command = [sys.executable, "-m", "benchmarks.accuracy.float32", "speed-worker"]
                    command += ["--batch", str(batch), "--steps", str(steps), "--dtype", dtype]
                    done = subprocess.run(
                        command, check=False, env=env, capture_output=True, text=True
                    )
                    if done.returncode:
                        raise RuntimeError(done.stderr[-2000:])
                    result = json.loads(done.stdout.strip().splitlines()[-1])
                    key = f"{isa or 'native'} batch {batch} {dtype}"
                    rows.setdefault(key, []).append(result)
                    print(
                        f"  round {r} {key}: {result['rate'] / 1e6:.2f} M block-steps/s", flush=True
                    )
    table = []
    for isa in SPEED_ISAS:
        for batch in SPEED_BATCHES:
            rate = {
                d: float(
                    np.median([x["rate"] for x in rows[f"{isa or 'native'} batch {batch} {d}"]])
                )
                for d in ("float64", "float32")
            }
            table.append(
                {
                    "isa": isa or "native",
                    "batch": batch,
                    "steps": steps,
                    "rate_float64": rate["float64"],
                    "rate_float32": rate["float32"],
                    "speedup_float32": rate["float32"] / rate["float64"],
                }
            )
            print(
                f"{isa or 'native':7s} batch {batch:3d}: float64 {rate['float64'] / 1e6:6.2f} M, "
                f"float32 {rate['float32'] / 1e6:6.2f} M block-steps/s, x{table[-1]['speedup_float32']:.2f}",
                flush=True,
            )
    return {"rounds": rounds, "rows": rows, "table": table}


SECTIONS = {
    "statistics": statistics,
    "breakdown": breakdown,
    "carlson-langer": carlson_langer,
    "speed": speed,
}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("section", choices=[*SECTIONS, "speed-worker"])
    parser.add_argument("--quick", action="store_true", help="a smoke test: short runs")
    parser.add_argument("--long", action="store_true", help="statistics: the paper's lengths")
    parser.add_argument("--batch", type=int, default=1)
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--dtype", default="float64")
    parser.add_argument("--seeds", type=int, nargs="+", help="statistics: these seeds only")
    parser.add_argument(
        "--more", action="store_true", help="breakdown: s2 = 2 and a long chunk instead"
    )
    parser.add_argument("--sets", nargs="+", choices=list(SETS), help="statistics: these sets")
    args = parser.parse_args(argv)
    if args.section == "speed-worker":
        speed_worker(args)
        return
    start = time.perf_counter()
    result = SECTIONS[args.section](args)
    result["wall_s"] = time.perf_counter() - start
    result["command"] = "python -m benchmarks.accuracy.float32 " + " ".join(sys.argv[1:])
    result["machine"] = machine()
    suffix = ("_long" if args.long else "") + ("_more" if args.more else "")
    suffix += "_quick" if args.quick else ""
    name = f"float32_{args.section.replace('-', '_')}{suffix}"
    print(f"wrote {save_json(name, result)}")


if __name__ == "__main__":
    main()
