"""Is the speed flat in the run length? One long run against many short ones, interleaved.

Issue 12 (item 6) found long runs slower per step than short ones: one realization of 400
cycles at 20.3 M block-steps/s, the paper-scale run (100 + 2000 cycles) at 15.6 M. Those two
figures came from different benchmarks and different moments: the short one the best of 5
repeats (`throughput.py`), the long one a single run, on a VM whose speed drifts by 15-30 %
within minutes. This benchmark compares like with like, in one process, on one realization
(N = 50, the standard set, RK4 at the default dt):

- **short**: `repeats_short` calls of `jaxslip.simulate` with `short_steps` steps each;
- **long**: one call with `repeats_short * short_steps` steps (the same work);

alternating short, long, short, long, ... (`--rounds`), so that the machine's drift falls on both
alike. For every call it records the wall time and the time of each chunk's integration (the
lane's `integrate`, device time and the copy to the host), so that it can tell where time goes:
into the chunks (device) or around them (the host loop: event detection, results). Inside each
long run it prints the median chunk time of each quarter: a run that slows down as it goes shows
rising quarters.

With `--processes` it then runs the paper-scale run (500,000 + 10,000,000 steps) as whole
processes, alternating `jaxslip run --realizations 1 ...` (the CLI: progress bar, results file)
and the same `jaxslip.simulate` call in `python -c`, twice each.

Usage: `python -m benchmarks.speed.run_length [--rounds 3] [--short-steps 400000] [--repeats-short 5]
[--processes] [--json FILE]`
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

N = 50


def _timed_chunks():
    """Patch the random-potential run's per-chunk integration with a timer; returns the list
    the chunk times are appended to."""
    from jaxslip._simulation import _random_potential_run as module

    original = module.RandomPotentialRun.integrate
    log: list[float] = []

    def integrate(self, lane, chunk, carry):
        start = time.perf_counter()
        result = original(self, lane, chunk, carry)
        log.append(time.perf_counter() - start)
        return result

    module.RandomPotentialRun.integrate = integrate
    return log


def _call(steps: int, log: list[float]) -> dict:
    import jaxslip

    log.clear()
    start = time.perf_counter()
    run = jaxslip.simulate(steps=steps, burn_steps=0, seed=7, progress=False)
    wall = time.perf_counter() - start
    assert run.status == "ok"
    return {"wall": wall, "chunks": list(log), "events": len(run.events)}


def in_process(rounds: int, short_steps: int, repeats_short: int) -> dict:
    log = _timed_chunks()
    long_steps = short_steps * repeats_short
    _call(short_steps, log)  # compile, warm up
    _call(2 * short_steps, log)
    rows = []
    for index in range(rounds):
        shorts = [_call(short_steps, log) for _ in range(repeats_short)]
        long = _call(long_steps, log)
        short_wall = sum(s["wall"] for s in shorts)
        short_chunks = [t for s in shorts for t in s["chunks"]]
        q = np.array_split(np.array(long["chunks"]), 4)
        row = {
            "round": index,
            "short_rate": N * long_steps / short_wall,
            "long_rate": N * long_steps / long["wall"],
            "short_chunk_median_ms": 1e3 * float(np.median(short_chunks)),
            "long_chunk_median_ms": 1e3 * float(np.median(long["chunks"])),
            "short_host_s": short_wall - sum(short_chunks),
            "long_host_s": long["wall"] - sum(long["chunks"]),
            "long_quarters_ms": [1e3 * float(np.median(part)) for part in q],
        }
        rows.append(row)
        print(
            f"round {index}: {repeats_short} x {short_steps} steps "
            f"{row['short_rate'] / 1e6:5.1f} M"
            f" block-steps/s, 1 x {long_steps} steps {row['long_rate'] / 1e6:5.1f} M  "
            f"(long / short {row['long_rate'] / row['short_rate']:.2f}); median chunk "
            f"{row['short_chunk_median_ms']:.1f} vs {row['long_chunk_median_ms']:.1f} ms; "
            f"outside the chunks {row['short_host_s']:.2f} vs {row['long_host_s']:.2f} s; "
            f"long run's quarters " + " ".join(f"{t:.1f}" for t in row["long_quarters_ms"]) + " ms",
            flush=True,
        )
    return {"short_steps": short_steps, "long_steps": long_steps, "rounds": rows}


_API = """
import time, jaxslip
start = time.perf_counter()
run = jaxslip.simulate(steps={steps}, burn_steps={burn}, seed=7, progress=False)
print(len(run.events), time.perf_counter() - start)
"""


def processes(steps: int, burn: int, repeats: int) -> list[dict]:
    rows = []
    jaxslip_cli = [
        sys.executable,
        "-m",
        "jaxslip",
        "run",
        "--realizations",
        "1",
        "--steps",
        str(steps),
        "--burn-steps",
        str(burn),
        "--seed",
        "7",
        "--quiet",
    ]
    with tempfile.TemporaryDirectory() as folder:
        for index in range(repeats):
            for kind in ("cli", "api"):
                if kind == "cli":
                    command = jaxslip_cli + ["--out", os.path.join(folder, "run.npz")]
                else:
                    command = [sys.executable, "-c", _API.format(steps=steps, burn=burn)]
                start = time.perf_counter()
                out = subprocess.run(command, capture_output=True, text=True, check=True)
                wall = time.perf_counter() - start
                row = {
                    "kind": kind,
                    "repeat": index,
                    "process_wall_s": wall,
                    "rate": N * (steps + burn) / wall,
                }
                if kind == "api":
                    events, inside = out.stdout.split()
                    row["simulate_s"], row["events"] = float(inside), int(events)
                rows.append(row)
                extra = (
                    f" (simulate {row['simulate_s']:.1f} s, {row['events']} events)"
                    if kind == "api"
                    else ""
                )
                print(
                    f"paper scale, {'jaxslip run' if kind == 'cli' else 'simulate  '}: "
                    f"{wall:5.1f} s whole process, {row['rate'] / 1e6:5.1f} M block-steps/s"
                    f"{extra}",
                    flush=True,
                )
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--short-steps", type=int, default=400_000)
    parser.add_argument("--repeats-short", type=int, default=5)
    parser.add_argument(
        "--processes",
        action="store_true",
        help="also the paper-scale run as whole processes, CLI against API",
    )
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    import jax

    import jaxslip

    load = os.getloadavg()[0]
    print(
        f"jaxslip {jaxslip.__version__}, jax {jax.__version__}, {os.cpu_count()} cores, "
        f"load average {load:.2f}",
        flush=True,
    )
    result = {
        "load_average_start": load,
        "in_process": in_process(args.rounds, args.short_steps, args.repeats_short),
    }
    ratios = [r["long_rate"] / r["short_rate"] for r in result["in_process"]["rounds"]]
    quarters = np.array([r["long_quarters_ms"] for r in result["in_process"]["rounds"]])
    drift = float(np.median(quarters[:, -1] / quarters[:, 0]))
    print(
        f"long / short rate: median {np.median(ratios):.2f} over {len(ratios)} rounds "
        f"(range {min(ratios):.2f}-{max(ratios):.2f}); last / first quarter of a long run's "
        f"chunks: median {drift:.2f}"
    )
    flat = np.median(ratios) >= 0.9 and drift <= 1.1
    print(
        f"  [{'met' if flat else 'MISSED'}] speed flat in the run length (long run within "
        "10 % of short runs of the same work, and its last quarter within 10 % of its first)"
    )
    if args.processes:
        result["processes"] = processes(10_000_000, 500_000, 2)
    result["load_average_end"] = os.getloadavg()[0]
    print(f"load average at the end {result['load_average_end']:.2f}")
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
