"""Throughput of jaxslip against a plain compiled loop, in the same run.

Block-steps per second (N = 50, float64, RK4, the paper's dt) for batches of 1, 16, 64 and 256
realizations, end to end (`jaxslip.simulate`: integration, streaming event detection, results)
and for the integration alone (one chunk of `jaxslip._integration.advance`, no event detection),
beside the numba reference loop of `reference_loop.py` on one core and on both cores (each the
best of 5 timed repeats after a warm-up, every contender by the same rule), and the wall
time and peak resident memory of a paper-scale run (5e5 burn-in + 1e7 collected steps).

Targets (issue 2): one realization no slower than the reference loop on one core; ensembles of 64
or more at least 1.5x the reference loop given both cores; the paper-scale run under 2 GB.

Vector widths (issue 31): `--isa sse4.2` holds both contenders to 128-bit vectors without FMA
(XLA `--xla_cpu_max_isa=SSE4_2`, numba `NUMBA_CPU_NAME=x86-64-v2`), `--isa avx2` to 256-bit;
the default `native` leaves both to the CPU (`_common.ISA_CAPS`). The cap is set in this
process before JAX or numba start, and recorded with the CPU's vector flags.

Usage: `python -m benchmarks.speed.throughput [--quick] [--no-paper-scale] [--isa ISA] [--batches
1,16,64,256] [--pairs 10] [--json FILE]`
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from benchmarks._common import ISA_CAPS, apply_isa_cap, describe_units, machine, vector_units

HERE = Path(__file__).resolve().parent
N = 50


def _reference():
    spec = importlib.util.spec_from_file_location("reference_loop", HERE / "reference_loop.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _best_time(fn, repeats: int) -> float:
    """Shortest of `repeats` timed calls after a warm-up call. The VM's speed drifts by 15-30%
    within minutes (other guests), which only ever slows a call down: the best of several repeats
    is the figure least disturbed, and every contender is timed by the same rule."""
    fn()  # compile / warm up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def _jaxslip_call(batch: int, steps: int):
    """One `jaxslip.simulate` of `batch` realizations over `steps` steps, end to end."""
    import jaxslip

    def go():
        run = jaxslip.simulate(steps=steps, burn_steps=0, realizations=batch, seed=batch)
        assert run.status == "ok"

    return go


def jaxslip_rate(batch: int, steps: int, repeats: int) -> float:
    return batch * N * steps / _best_time(_jaxslip_call(batch, steps), repeats)


def simulate_chunk(batch: int, steps: int) -> int:
    """The chunk length `simulate` uses for this batch (`jaxslip._simulation.chunk_layout`)."""
    from jaxslip._simulation import chunk_layout, make_plan

    plan = make_plan(steps=steps, burn_steps=0, realizations=batch, seed=batch)
    return min(steps, chunk_layout(plan).chunk_samples)


def integration_rate(batch: int, steps: int, repeats: int) -> float:
    """Block-steps/s of the integration alone: `jaxslip._integration.advance` on one chunk of
    `steps` steps recording the slip summary (what `simulate` asks of it), no event detection."""
    import diffrax
    import jax
    import jax.numpy as jnp

    import jaxslip
    from jaxslip._integration import Carry, Stepping, advance
    from jaxslip._model import ChainField, Frame

    devices = min(jax.local_device_count(), batch)
    params = jax.tree.map(lambda a: jnp.full((batch,), a), jaxslip.Params.standard())
    rng = np.random.default_rng(batch)
    sites = N + 16 + int(np.ceil(0.0002 * steps))
    frame = Frame(
        params=params,
        depths=jnp.asarray(rng.random((batch, sites))),
        base=jnp.asarray(np.tile(np.arange(1, N + 1), (batch, 1)) + 4, jnp.int32),
        frac=jnp.zeros(batch),
        threshold=jnp.full(batch, 2 * 0.0002),
    )
    carry = Carry(jnp.zeros((batch, N)), jnp.full((batch, N), -0.015))
    stepping = Stepping(
        jaxslip.RK4(), diffrax.ConstantStepSize(), jnp.asarray(0.0002 / 0.015), 1, 10**6
    )
    field = ChainField(jaxslip.Free(), 1)

    def go():
        jax.block_until_ready(advance(field, stepping, carry, frame, steps, "runs", devices))

    return batch * N * steps / _best_time(go, repeats)


def _reference_call(batch: int, steps: int, threads: int = 2):
    """The reference's run of the same work as `_jaxslip_call(batch, steps)`: `rk4_run` on one
    core for one chain, `rk4_batch` (`numba.prange`) over `threads` threads for a batch."""
    import numba

    ref = _reference()
    p = dict(s1=60.0, s2=20.0, k=250.0, d=50.0, v=0.015, gamma=3.0)
    dt = ref.default_dt(p["v"])
    sites = N + 16 + int(np.ceil(p["v"] * steps * dt))
    rng = np.random.default_rng(0)
    x0s = np.tile(np.arange(1, N + 1, dtype=float), (batch, 1))
    rs = rng.random((batch, sites))
    zeros = np.zeros_like(x0s)
    args = (p["s1"], p["s2"], p["k"], p["d"], p["v"], p["gamma"], dt, steps)
    if batch == 1:
        return lambda: ref.rk4_run(x0s[0], zeros[0], rs[0], *args)

    def go():
        numba.set_num_threads(threads)
        ref.rk4_batch(x0s, zeros, rs, *args)

    return go


def reference_rates(batch: int, steps: int, repeats: int) -> dict[str, float]:
    import numba

    if batch == 1:
        return {"1 core": N * steps / _best_time(_reference_call(1, steps), repeats)}
    out = {}
    for threads in (1, 2):
        out[f"{threads} core{'s' if threads > 1 else ''}"] = (
            batch * N * steps / _best_time(_reference_call(batch, steps, threads), repeats)
        )
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    return out


def paired_ratios(batch: int, steps: int, pairs: int) -> dict:
    """jaxslip end to end against the reference, timed in alternating pairs (the order swapped
    every pair): the ratio of each pair's two times, so that the VM's drifts over minutes, which
    moved single contenders by 30-50 % between the blocks of the table above, hit both alike."""
    ours, theirs = _jaxslip_call(batch, steps), _reference_call(batch, steps)
    ours(), theirs()  # warm up
    ratios = []
    for i in range(pairs):
        order = (ours, theirs) if i % 2 == 0 else (theirs, ours)
        times = {}
        for fn in order:
            start = time.perf_counter()
            fn()
            times[fn] = time.perf_counter() - start
        ratios.append(times[theirs] / times[ours])
    q = np.percentile(ratios, [0, 25, 50, 75, 100])
    return {
        "batch": batch,
        "steps": steps,
        "pairs": pairs,
        "ratios": ratios,
        "min": q[0],
        "q1": q[1],
        "median": q[2],
        "q3": q[3],
        "max": q[4],
    }


_PAPER_SCRIPT = """
import re, time, jaxslip
start = time.perf_counter()
run = jaxslip.simulate(steps={steps}, burn_steps={burn}, seed=7, progress=False)
wall = time.perf_counter() - start
# VmHWM, not ru_maxrss: after fork+exec ru_maxrss can carry the parent's peak.
hwm_kb = int(re.search(r"VmHWM:\\s+(\\d+)", open("/proc/self/status").read()).group(1))
print(len(run.events), wall, hwm_kb)
"""


def paper_scale(steps: int, burn: int) -> dict:
    code = _PAPER_SCRIPT.format(steps=steps, burn=burn)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    events, wall, rss_kb = out.stdout.split()
    return {
        "steps": steps,
        "burn_steps": burn,
        "events": int(events),
        "wall_s": float(wall),
        "peak_rss_MB": int(rss_kb) / 1024,
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps and repeats")
    parser.add_argument("--no-paper-scale", action="store_true")
    parser.add_argument("--json", type=Path, help="also write the figures here")
    parser.add_argument(
        "--pairs",
        type=int,
        default=10,
        help="alternating pairs for the ratios of 1 and 16 chains (0: none)",
    )
    parser.add_argument(
        "--isa",
        choices=list(ISA_CAPS),
        default="native",
        help="hold XLA and numba to this vector width (see the module docstring)",
    )
    parser.add_argument(
        "--batches",
        default="1,16,64,256",
        help="comma-separated batch sizes of the best-of table (empty: none)",
    )
    args = parser.parse_args(argv)
    apply_isa_cap(args.isa)  # before JAX and numba start (both are imported below)
    repeats = 1 if args.quick else 5
    budget = 2_000_000 if args.quick else 20_000_000  # block-steps... per batch size
    import jax

    import jaxslip

    print(
        f"jaxslip {jaxslip.__version__}, jax {jax.__version__}, {jax.local_device_count()} CPU "
        f"device(s), {os.cpu_count()} cores, {platform.processor() or platform.machine()}"
    )
    print(f"machine: {describe_units(vector_units())}", flush=True)
    rows = []
    batches = [int(b) for b in args.batches.split(",") if b.strip()]
    for batch in batches:
        steps = max(2000, budget // (batch * N))
        jax_rate = jaxslip_rate(batch, steps, repeats)
        chunk = simulate_chunk(batch, steps)
        integration = integration_rate(batch, chunk, repeats)
        ref = reference_rates(batch, steps, repeats)
        rows.append(
            {
                "batch": batch,
                "steps": steps,
                "jaxslip": jax_rate,
                "jaxslip integration only": integration,
                **{f"reference {k}": v for k, v in ref.items()},
            }
        )
        ref_text = "  ".join(f"reference {k}: {v / 1e6:6.2f} M" for k, v in ref.items())
        best = max(ref.values())
        print(
            f"batch {batch:4d} ({steps} steps): jaxslip {jax_rate / 1e6:6.2f} M block-steps/s"
            f" (integration alone {integration / 1e6:6.2f} M)   {ref_text}   "
            f"ratio to best reference {jax_rate / best:.2f}",
            flush=True,
        )
    # The reference integrates and nothing else; jaxslip end to end also records every
    # displacement and detects the events. Both readings are judged.
    single = next((row for row in rows if row["batch"] == 1), None)
    verdicts = []
    for what, key in (("end to end", "jaxslip"), ("integration alone", "jaxslip integration only")):
        if single is not None:
            verdicts.append(
                (
                    f"one realization >= reference on one core ({what}: "
                    f"{single[key] / single['reference 1 core']:.2f}x)",
                    single[key] >= single["reference 1 core"],
                )
            )
        for row in rows:
            if row["batch"] >= 64:
                ratio = row[key] / row["reference 2 cores"]
                verdicts.append(
                    (
                        f"batch {row['batch']} >= 1.5x reference on 2 cores ({what}: {ratio:.2f}x)",
                        ratio >= 1.5,
                    )
                )
    result = {
        "rows": rows,
        "machine": machine(),
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
    }
    if args.pairs:
        result["paired"] = []
        for batch, target in ((1, 1.3), (16, 1.5)):
            steps = max(2000, budget // (batch * N))
            paired = paired_ratios(batch, steps, args.pairs)
            result["paired"].append(paired)
            print(
                f"batch {batch:4d}, {args.pairs} alternating pairs: jaxslip end to end / "
                f"reference {'1 core' if batch == 1 else '2 cores'}: median "
                f"{paired['median']:.2f} (quartiles {paired['q1']:.2f}-{paired['q3']:.2f}, "
                f"range {paired['min']:.2f}-{paired['max']:.2f})",
                flush=True,
            )
            verdicts.append(
                (
                    f"batch {batch}: median paired ratio {paired['median']:.2f} >= "
                    f"{target} (issue 12)",
                    paired["median"] >= target,
                )
            )
    if not args.no_paper_scale:
        steps, burn = (1_000_000, 50_000) if args.quick else (10_000_000, 500_000)
        paper = paper_scale(steps, burn)
        result["paper_scale"] = paper
        print(
            f"paper-scale run ({burn} burn + {steps} steps, N=50, one realization): "
            f"{paper['wall_s']:.1f} s, peak RSS {paper['peak_rss_MB']:.0f} MB, "
            f"{paper['events']} events",
            flush=True,
        )
        verdicts.append(("paper-scale peak memory < 2 GB", paper["peak_rss_MB"] < 2048))
    for text, ok in verdicts:
        print(f"  [{'met' if ok else 'MISSED'}] {text}")
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
