"""Speed of the Carlson-Langer chain (issue 17, item 6): jaxslip's vmapped ensemble against the
event-driven numba reference (`carlson_langer_reference.py`) on two cores, in the same run, and
the peak memory of a paper-size chain.

    python -m benchmarks.carlson_langer.carlson_langer_speed [--N 256] [--chains 8] [--travel 4] [--burn 2]
        [--memory-N 4000] [--repeats 2] [--compare-dense] [--active-from N] [--first-call]
        [--isa native|avx2|sse4.2] [--json FILE]

The work: `--chains` chains of the 1991 law (l = 6, alpha = 3, sigma = 0.01, nu -> 0, dt = 0.02),
each from small random displacements, `--burn` plate units of burn-in and `--travel` collected.
- numba: two processes (one per core, one numba thread each), each running half of the chains
  one after another; timed from a barrier after their JIT warm-up to the last one's end.
- jaxslip: one `jaxslip.simulate` call with `realizations=chains` (the chains vmapped, split
  over the two CPU devices), after a warm-up call of the same shapes (its time, compilation
  included, is printed: what a new process waits for before the first result). From
  `ACTIVE_MIN_BLOCKS` (512) blocks jaxslip steps the active set of slipping blocks and their
  margins; a set that outgrows its capacity reruns its chunk with twice the slots (a new
  compilation, which the first repeat may include). `--compare-dense` also runs the stepping of
  every block at the same N, interleaved, for the gain of the active set; `--first-call` times
  a new process's first call (import and compilation with an empty cache included) with each.
Both count their slipping block-steps (the cells of the event lattice, burn-in included) and
events; the figure of merit is plate units x chains per second, the ratio jaxslip / numba
(target: >= 1.5). Each contender runs `--repeats` times; the best is kept (the shared machine
only ever slows a call). The load average is printed beside.

Memory: a subprocess with an empty compilation cache runs jaxslip on one paper-size chain per
device (`--memory-N` blocks, one plate unit after one of burn-in) and reports its peak RSS,
compilation included (target: within 2 GB).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]  # the working directory of `python -m benchmarks...`
PHYSICS = {"l": 6.0, "alpha": 3.0, "sigma": 0.01, "dt": 0.02}


def _numba_worker(seeds, n_blocks, burn, travel, barrier, results):
    import numba

    from benchmarks.carlson_langer import carlson_langer_reference as ref

    numba.set_num_threads(1)
    ref.simulate(16, max_events=20, burn_travel=0.5, **PHYSICS)  # JIT warm-up
    barrier.wait()
    start = time.perf_counter()
    cells = events = 0
    for seed in seeds:
        run = ref.simulate(
            n_blocks,
            seed=seed,
            burn_travel=burn,
            collect_travel=travel,
            max_events=10**8,
            **PHYSICS,
        )
        cells += run.counts["cells_total"]
        events += len(run.events)
    results.put((time.perf_counter() - start, cells, events))


def run_numba(n_blocks, chains, burn, travel) -> dict:
    ctx = mp.get_context("spawn")
    barrier, results = ctx.Barrier(3), ctx.Queue()
    seeds = list(range(1, chains + 1))
    procs = [
        ctx.Process(
            target=_numba_worker, args=(seeds[i::2], n_blocks, burn, travel, barrier, results)
        )
        for i in range(2)
    ]
    for p in procs:
        p.start()
    barrier.wait()
    start = time.perf_counter()
    parts = [results.get() for _ in procs]
    wall = time.perf_counter() - start
    for p in procs:
        p.join()
    return {
        "wall": wall,
        "cells": sum(p[1] for p in parts),
        "events": sum(p[2] for p in parts),
        "process_walls": [p[0] for p in parts],
    }


def run_jaxslip(
    n_blocks, chains, burn, travel, repeats, dense=False, active_from=None
) -> list[dict]:
    import jax

    import jaxslip
    import jaxslip._simulation._carlson_langer_run as carlson_langer_run
    from jaxslip._integration import ACTIVE_MIN_BLOCKS

    # the stepping of the whole chain at any N (the design choice the active set is measured
    # against), or the active set from `active_from` (default ACTIVE_MIN_BLOCKS) blocks
    carlson_langer_run.ACTIVE_MIN_BLOCKS = 10**9 if dense else (active_from or ACTIVE_MIN_BLOCKS)

    params = jaxslip.CarlsonLangerParams(
        l=PHYSICS["l"], alpha=PHYSICS["alpha"], sigma=PHYSICS["sigma"], nu=0.0
    )
    chain = jaxslip.Chain(n_blocks=n_blocks, initial=jaxslip.RandomOffsets(0.002))
    common = {
        "realizations": chains,
        "integrator": jaxslip.Integrator(dt=PHYSICS["dt"]),
        "progress": False,
    }
    start = time.perf_counter()
    jaxslip.simulate(params, chain, cycles=0.2, burn_cycles=0.2, seed=99, **common)  # compile
    first = time.perf_counter() - start
    out = []
    for r in range(repeats):
        start = time.perf_counter()
        run = jaxslip.simulate(params, chain, cycles=travel, burn_cycles=burn, seed=1 + r, **common)
        wall = time.perf_counter() - start
        d = run.diagnostics
        out.append(
            {
                "wall": wall,
                "events": len(run.events),
                "collected_cells": int(sum(d["cells"])),
                "collected_rows": int(sum(d["rows"])),
                "collected_trials": int(sum(d["trials"])),
                "iterations": int(d["iterations"]),
                "devices": jax.device_count(),
                "first_call": first,
                "dense": dense,
                "active_capacity": [int(c) for c in d["active_capacity"]],
            }
        )
    return out


def _memory_child(n_blocks):
    import resource

    import jaxslip

    params = jaxslip.CarlsonLangerParams(l=6.0, alpha=3.0, sigma=0.01, nu=0.0)
    chain = jaxslip.Chain(n_blocks=n_blocks, initial=jaxslip.RandomOffsets(0.002))
    start = time.perf_counter()
    run = jaxslip.simulate(
        params,
        chain,
        cycles=1.0,
        burn_cycles=1.0,
        realizations=2,
        integrator=jaxslip.Integrator(dt=0.02),
        progress=False,
    )
    print(
        json.dumps(
            {
                "wall": time.perf_counter() - start,
                "events": len(run.events),
                "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            }
        )
    )


def _first_call_child(spec):
    """A new user's first call: N, chains, stepping; 0.5 + 1 plate units, timed from before
    `import jaxslip` to the result."""
    start = time.perf_counter()
    import jaxslip
    import jaxslip._simulation._carlson_langer_run as carlson_langer_run

    n_blocks, chains, stepping = spec.split(",")
    if stepping == "dense":
        carlson_langer_run.ACTIVE_MIN_BLOCKS = 10**9
    params = jaxslip.CarlsonLangerParams(l=6.0, alpha=3.0, sigma=0.01, nu=0.0)
    chain = jaxslip.Chain(n_blocks=int(n_blocks), initial=jaxslip.RandomOffsets(0.002))
    run = jaxslip.simulate(
        params,
        chain,
        cycles=1.0,
        burn_cycles=0.5,
        realizations=int(chains),
        integrator=jaxslip.Integrator(dt=0.02),
        progress=False,
    )
    print(
        json.dumps(
            {
                "wall": time.perf_counter() - start,
                "events": len(run.events),
                "active_capacity": [int(c) for c in run.diagnostics["active_capacity"]],
            }
        )
    )


def run_child(flag, spec) -> dict:
    """A child process with an empty compilation cache, as a new user meets it."""
    import tempfile

    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, JAXSLIP_CACHE_DIR=cache)
        result = subprocess.run(
            [sys.executable, "-m", "benchmarks.carlson_langer.carlson_langer_speed", flag, spec],
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=True,
            env=env,
        )
    return json.loads(result.stdout.strip().splitlines()[-1])


def run_memory(n_blocks) -> dict:
    """The child with an empty compilation cache: the peak includes XLA's compilation (700 MB
    more than a warm cache's at N = 4000), as a new user meets it."""
    return run_child("--memory-child", str(n_blocks))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--N", type=int, default=256)
    parser.add_argument("--chains", type=int, default=8)
    parser.add_argument("--travel", type=float, default=4.0)
    parser.add_argument("--burn", type=float, default=2.0)
    parser.add_argument("--memory-N", type=int, default=4000)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument(
        "--compare-dense",
        action="store_true",
        help="also run jaxslip with the dense stepping of every block (where "
        "the default steps the active set)",
    )
    parser.add_argument("--json", default=None)
    parser.add_argument(
        "--active-from",
        type=int,
        default=None,
        help="step the active set from this many blocks (default: jaxslip's "
        "ACTIVE_MIN_BLOCKS, 512), to measure the threshold",
    )
    parser.add_argument(
        "--first-call",
        action="store_true",
        help="also time a new process's first call (import, compilation with an "
        "empty cache, 0.5 + 1 plate units) with the default and the dense "
        "stepping",
    )
    parser.add_argument(
        "--isa",
        default="native",
        help="hold XLA and numba to a vector width, native, avx2 or sse4.2 "
        "(`_common.ISA_CAPS`, issue 31); set before either starts, inherited by the "
        "numba processes and jaxslip's subprocesses, and recorded",
    )
    parser.add_argument("--memory-child", type=int, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--first-call-child", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    from benchmarks import _common

    _common.apply_isa_cap(args.isa)  # before JAX or numba start, here or in a child
    if args.memory_child is not None:
        return _memory_child(args.memory_child)
    if args.first_call_child is not None:
        return _first_call_child(args.first_call_child)
    if args.chains < 2 or args.chains % 2:
        parser.error("--chains must be even (half per numba process)")
    load = os.getloadavg()[0]
    print(
        f"1991 law, l = 6, alpha = 3, sigma = 0.01, nu -> 0, dt = 0.02; N = {args.N}, "
        f"{args.chains} chains x ({args.burn:g} + {args.travel:g}) plate units; load average "
        f"{load:.2f} at the start",
        flush=True,
    )
    numba_runs, jax_runs, dense_runs = [], [], []
    for r in range(args.repeats):  # interleaved, so that both see the same machine
        numba_runs.append(run_numba(args.N, args.chains, args.burn, args.travel))
        print(
            f"  numba, 2 processes: {numba_runs[-1]['wall']:.2f} s, "
            f"{numba_runs[-1]['events']} events, {numba_runs[-1]['cells']} slipping "
            f"block-steps",
            flush=True,
        )
        for dense, runs in [(False, jax_runs)] + [(True, dense_runs)] * args.compare_dense:
            runs += run_jaxslip(
                args.N, args.chains, args.burn, args.travel, 1, dense, args.active_from
            )
            stepping = (
                "dense stepping"
                if dense
                else (
                    f"active set, capacity {runs[-1]['active_capacity']} per device"
                    if max(runs[-1]["active_capacity"])
                    else "dense stepping (the default here)"
                )
            )
            print(
                f"  jaxslip, vmapped on {runs[-1]['devices']} devices, {stepping}: "
                f"{runs[-1]['wall']:.2f} s, {runs[-1]['events']} events (first call in "
                f"this process, 0.2 + 0.2 plate units with compilation: "
                f"{runs[-1]['first_call']:.1f} s)",
                flush=True,
            )
    j = min(jax_runs, key=lambda r: r["wall"])
    print(
        f"  jaxslip's work (collection): {j['collected_rows']} rows, {j['collected_trials']} "
        f"RK4 trials of whole chains, {j['collected_cells']} slipping block-steps "
        f"({j['collected_cells'] / max(j['collected_rows'], 1):.2f} per row of {args.N} "
        f"blocks); {j['iterations']} loop iterations in all (each one trial of every chain of "
        f"a device), {j['wall'] / max(j['iterations'], 1) * 1e6:.0f} us each",
        flush=True,
    )
    best_numba = min(r["wall"] for r in numba_runs)
    best_jax = min(r["wall"] for r in jax_runs)
    units = args.chains * (args.burn + args.travel)
    ratio = best_numba / best_jax
    print(
        f"best: numba {units / best_numba:.2f}, jaxslip {units / best_jax:.2f} chain plate "
        f"units/s; jaxslip / numba = {ratio:.2f} (target >= 1.5: "
        f"{'met' if ratio >= 1.5 else f'missed by {1.5 / ratio:.2f}x'}); load average "
        f"{os.getloadavg()[0]:.2f} at the end",
        flush=True,
    )
    if dense_runs:
        best_dense = min(r["wall"] for r in dense_runs)
        print(
            f"jaxslip's dense stepping: {units / best_dense:.2f} chain plate units/s; the "
            f"default {best_dense / best_jax:.2f}x as fast",
            flush=True,
        )
    first_calls = {}
    for stepping in ("default", "dense") if args.first_call else ():
        first_calls[stepping] = run_child(
            "--first-call-child", f"{args.N},{args.chains},{stepping}"
        )
        print(
            f"first call of a new process, {stepping} stepping (import, compilation with an "
            f"empty cache, 0.5 + 1 plate units): {first_calls[stepping]['wall']:.1f} s, "
            f"capacity {first_calls[stepping]['active_capacity']}",
            flush=True,
        )
    memory = run_memory(args.memory_N) if args.memory_N else None
    if memory:
        print(
            f"memory: N = {args.memory_N}, 2 chains, 1 + 1 plate units, empty compilation "
            f"cache: peak RSS "
            f"{memory['peak_rss_mb']:.0f} MB (target < 2048: "
            f"{'met' if memory['peak_rss_mb'] < 2048 else 'missed'}), {memory['wall']:.1f} s, "
            f"{memory['events']} events",
            flush=True,
        )
    if args.json:
        from benchmarks import _common

        Path(args.json).write_text(
            json.dumps(
                {
                    "machine": _common.machine(),
                    "args": vars(args),
                    "numba": numba_runs,
                    "jaxslip": jax_runs,
                    "jaxslip_dense": dense_runs,
                    "first_calls": first_calls,
                    "ratio": ratio,
                    "memory": memory,
                    "load_start": load,
                },
                indent=1,
            )
        )


if __name__ == "__main__":
    main()
