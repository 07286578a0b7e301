"""Scaling of `jaxslip.simulate`: cost against N, steps and batch size; memory against steps.

All runs: the paper's standard parameters, RK4 at the paper's step, float64, free ends, end to end
(integration, streamed event detection). Each cost is the median of 3 timed runs after one
untimed run of the same shapes (so compilation is excluded), with an explicit potential sized
for the run. The exponent is the least-squares slope of log(wall) against log(size) over the
larger sizes (where fixed per-call costs no longer dominate), and over all sizes.

- N = 50 ... 2000 blocks, one chain, 5000 steps;
- steps = 1e4 ... 1e6, N = 50, one chain;
- batch = 1 ... 256 realizations, N = 50, 5000 steps;
- memory: peak resident set (VmHWM) of a fresh subprocess per step count (1e4 ... 3e6 steps,
  N = 50), and what the run adds to the resident set after imports: it must be flat, since runs
  stream chunk by chunk and keep only events. (`ru_maxrss` is no use here: Linux carries it across
  `exec` from the parent, so every subprocess reported this script's own 1.4 GB.) Measured twice:
  with glibc's default allocator settings, and with `MALLOC_MMAP_THRESHOLD_=4194304`, which stops
  glibc from raising its mmap threshold after the first freed chunk outputs (with the default, the
  ~20 MB chunk arrays are then served from the heap, which fragments and creeps).

Results: `benchmarks/results/scaling.json`. Usage: `python -m benchmarks.speed.scaling [--quick]`
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

import jax
import numpy as np
from benchmarks._common import ROOT, load_json, machine, median_time, save_json

import jaxslip

V = 0.015


def _potential(n_blocks: int, steps: int, realizations: int = 1) -> jaxslip.Potential:
    dt = 0.0002 / V
    sites = n_blocks + 16 + int(np.ceil(V * steps * dt))
    return jaxslip.Potential.draw(
        jax.random.key(n_blocks), sites, realizations if realizations > 1 else None
    )


def time_run(n_blocks: int, steps: int, realizations: int = 1, repeats: int = 3) -> dict:
    potential = _potential(n_blocks, steps, realizations)
    chain = jaxslip.Chain(n_blocks=n_blocks)

    def go():
        run = jaxslip.simulate(chain=chain, steps=steps, burn_steps=0, potential=potential)
        assert run.status == "ok", run.message

    wall, walls = median_time(go, repeats)
    return {
        "N": n_blocks,
        "steps": steps,
        "batch": realizations,
        "wall_s": wall,
        "walls": walls,
        "rate": n_blocks * steps * realizations / wall,
    }


def exponent(sizes, walls, tail: int | None = None) -> float:
    x, y = np.log(np.asarray(sizes, float)), np.log(np.asarray(walls, float))
    if tail is not None:
        x, y = x[-tail:], y[-tail:]
    return float(np.polyfit(x, y, 1)[0])


_MEMORY_SCRIPT = """
import json, time
import jaxslip
from benchmarks import _common
before = _common.current_rss_mb()
with _common.RssSampler() as rss:
    start = time.perf_counter()
    run = jaxslip.simulate(steps={steps}, burn_steps=0, seed=3)
    wall = time.perf_counter() - start
print(json.dumps({{"steps": {steps}, "events": len(run.events), "wall_s": wall,
                  "rss_before_run_MB": before, "added_MB": rss.added,
                  "peak_rss_MB": _common.high_water_rss_mb()}}))
"""


def memory(steps: int, mmap_threshold: int | None = None) -> dict:
    env = dict(os.environ)
    if mmap_threshold is not None:
        env["MALLOC_MMAP_THRESHOLD_"] = str(mmap_threshold)
    out = subprocess.run(
        [sys.executable, "-c", _MEMORY_SCRIPT.format(steps=steps)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=env,
    )
    if out.returncode != 0:
        return {"steps": steps, "error": out.stderr.strip().splitlines()[-1]}
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument(
        "--memory-only", action="store_true", help="redo only the memory rows of the saved results"
    )
    args = parser.parse_args(argv)
    info = machine()
    print(info, flush=True)
    repeats = 1 if args.quick else 3
    sizes_n = (50, 200) if args.quick else (50, 100, 200, 500, 1000, 2000)
    sizes_steps = (10_000, 30_000) if args.quick else (10_000, 30_000, 100_000, 300_000, 1_000_000)
    sizes_batch = (1, 4) if args.quick else (1, 4, 16, 64, 256)
    memory_steps = (10_000, 30_000) if args.quick else (10_000, 100_000, 1_000_000, 3_000_000)
    result = {"machine": info}
    saved = load_json("scaling_quick" if args.quick else "scaling") if args.memory_only else None
    if saved:
        result = saved | {"machine_memory": info}
    for axis, sizes, make in (
        ()
        if saved
        else (
            ("N", sizes_n, lambda n: time_run(n, 5000, 1, repeats)),
            ("steps", sizes_steps, lambda s: time_run(50, s, 1, repeats)),
            ("batch", sizes_batch, lambda b: time_run(50, 5000, b, repeats)),
        )
    ):
        rows = []
        for size in sizes:
            rows.append(make(size))
            print(
                f"{axis}={size}: {rows[-1]['wall_s']:.3f} s, "
                f"{rows[-1]['rate'] / 1e6:.2f} M block-steps/s",
                flush=True,
            )
        walls = [r["wall_s"] for r in rows]
        result[axis] = {
            "rows": rows,
            "exponent_all": exponent(sizes, walls),
            "exponent_tail": exponent(sizes, walls, tail=3),
        }
        print(
            f"  exponent of wall time in {axis}: {result[axis]['exponent_tail']:.2f} "
            f"(largest 3), {result[axis]['exponent_all']:.2f} (all)",
            flush=True,
        )
    for key, threshold in (("memory", None), ("memory_fixed_mmap_threshold", 4 * 2**20)):
        mem = [memory(s, threshold) for s in memory_steps]
        for row in mem:
            print(f"{key}: {row}", flush=True)
        good = [r for r in mem if "peak_rss_MB" in r]
        result[key] = {
            "rows": mem,
            "mmap_threshold": threshold,
            "exponent": exponent([r["steps"] for r in good], [r["peak_rss_MB"] for r in good])
            if len(good) > 1
            else None,
        }
    path = save_json("scaling_quick" if args.quick else "scaling", result)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
