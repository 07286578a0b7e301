"""Before and after: one kernel change timed against the code it replaces, in the same run.

Each side is a source tree of jaxslip: `--before REV` (a git revision, exported with `git
archive` into a temporary folder) and `--after` (default: this working tree). Every timing is
a fresh process that imports the side's jaxslip (`PYTHONPATH`), compiles one chunk of
`jaxslip._integration.advance` (N = 50, float64, RK4 at the paper's dt, recording the slip
summary, as `simulate` asks it; `--what chunk`) or runs `jaxslip.simulate` end to end (`--what
simulate`), then times `--repeats` calls and reports the best. The sides alternate, the order
swapped every round, so that the shared machine's drifts hit both alike; the figure of a round
is after / before (wall time, and the process's CPU time, which on a shared machine leaves
out the time a contender waited for a core), and the summary is the median over rounds with
its range. `--isa` holds
XLA to a vector width (`_common.ISA_CAPS`); each width is its own set of rounds.

The same run also checks that both sides compute the same thing: every process returns its
final state, and the summary says whether the two sides' states are identical bit for bit, or
their largest difference in units in the last place.

Usage (from the repository root): `python -m benchmarks.speed.kernel_ab --before REV
[--isa native,sse4.2] [--batches 1,16] [--rounds 5] [--what chunk|simulate] [--name NAME]`
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from benchmarks._common import capped_environment, describe_units, save_json, vector_units

ROOT = Path(__file__).resolve().parents[2]
N = 50

# One process: compile, time, print a JSON line with the rate and the final state.
_PROCESS = r"""
import json, sys, time
import numpy as np
batch, steps, devices, repeats, what = (int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]),
                                        int(sys.argv[4]), sys.argv[5])
import jax, jax.numpy as jnp, diffrax
import jaxslip
N = 50
if what == "chunk":
    from jaxslip._integration import Carry, Stepping, advance
    from jaxslip._model import ChainField, Frame
    params = jax.tree.map(lambda a: jnp.full((batch,), a), jaxslip.Params.standard())
    rng = np.random.default_rng(batch)
    sites = N + 16 + int(np.ceil(0.0002 * steps))
    frame = Frame(params=params, depths=jnp.asarray(rng.random((batch, sites))),
        base=jnp.asarray(np.tile(np.arange(1, N + 1), (batch, 1)) + 4, jnp.int32),
        frac=jnp.zeros(batch), threshold=jnp.full(batch, 2 * 0.0002))
    carry = Carry(jnp.asarray(rng.normal(0.0, 0.1, (batch, N))),
                  jnp.asarray(rng.normal(0.0, 0.05, (batch, N))))
    stepping = Stepping(jaxslip.RK4(), diffrax.ConstantStepSize(), jnp.asarray(0.0002 / 0.015),
                        1, 10**6)
    field = ChainField(jaxslip.Free(), 1)
    def go():
        out = advance(field, stepping, carry, frame, steps, "runs", devices)
        jax.block_until_ready(out)
        assert np.all(np.asarray(out.window_ok) == 1)
        return np.asarray(out.carry.u)
else:
    def go():
        run = jaxslip.simulate(steps=steps, burn_steps=0, realizations=batch, seed=batch)
        assert run.status == "ok"
        return np.sort(np.asarray(run.events.moment))
final = go()
times, cpu = [], []
for _ in range(repeats):
    start, start_cpu = time.perf_counter(), time.process_time()
    go()
    times.append(time.perf_counter() - start)
    cpu.append(time.process_time() - start_cpu)
print(json.dumps({"best_s": min(times), "times": times, "best_cpu_s": min(cpu), "cpu": cpu,
                  "final": final.ravel().tolist(), "module": jaxslip.__file__}))
"""


def _export(rev: str, into: Path) -> Path:
    """The source tree of git revision `rev`, exported into `into`."""
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", rev], capture_output=True, check=True
    ).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into


def _one(tree: Path, env: dict, batch: int, steps: int, repeats: int, what: str) -> dict:
    devices = min(2, batch)
    done = subprocess.run(
        [sys.executable, "-c", _PROCESS, str(batch), str(steps), str(devices), str(repeats), what],
        env=env | {"PYTHONPATH": str(tree)},
        cwd=tree,  # `python -c` puts the working folder first on sys.path: the tree's own
        capture_output=True,
        text=True,
        check=False,
    )
    if done.returncode != 0:
        raise RuntimeError(f"{tree}: {done.stderr[-3000:]}")
    out = json.loads(done.stdout.strip().splitlines()[-1])
    if not Path(out["module"]).resolve().is_relative_to(tree.resolve()):
        raise RuntimeError(f"{tree}: imported jaxslip from {out['module']}, not from the tree")
    return out


def _ulps(a: np.ndarray, b: np.ndarray) -> float:
    """Largest difference of two arrays in units in the last place of the first."""
    if a.shape != b.shape:
        return float("inf")
    spacing = np.spacing(np.maximum(np.abs(a), np.finfo(np.float64).tiny))
    return float(np.max(np.abs(a - b) / spacing)) if a.size else 0.0


def compare(
    before: Path, after: Path, isa: str, batch: int, rounds: int, repeats: int, what: str
) -> dict:
    budget = 20_000_000 if what == "chunk" else 40_000_000  # block-steps per call
    steps = max(2000, budget // (batch * N))
    if what == "chunk":
        # The samples per chunk `simulate` runs at N = 50 (`_simulation/_layout.chunk_samples`):
        # 8192 for one chain, 5242 for 16 chains (a depth window of 8 rows either way).
        steps = 8192 if batch == 1 else min(steps, 5242)
    with tempfile.TemporaryDirectory() as caches:
        env = capped_environment(isa)
        envs = {
            side: env | {"JAXSLIP_CACHE_DIR": str(Path(caches) / side)}
            for side in ("before", "after")
        }
        trees = {"before": before, "after": after}
        best = {"before": [], "after": []}
        best_cpu = {"before": [], "after": []}
        finals = {}
        for i in range(rounds):
            order = ("before", "after") if i % 2 == 0 else ("after", "before")
            for side in order:
                out = _one(trees[side], envs[side], batch, steps, repeats, what)
                best[side].append(out["best_s"])
                best_cpu[side].append(out["best_cpu_s"])
                finals[side] = np.asarray(out["final"])
        ratios = [a / b for a, b in zip(best["after"], best["before"])]
        cpu_ratios = [a / b for a, b in zip(best_cpu["after"], best_cpu["before"])]
    rate = {side: batch * N * steps / statistics.median(t) for side, t in best.items()}
    identical = bool(np.array_equal(finals["before"], finals["after"]))
    return {
        "isa": isa,
        "batch": batch,
        "steps": steps,
        "what": what,
        "before_s": best["before"],
        "after_s": best["after"],
        "ratio_after_over_before": ratios,
        "median_ratio": statistics.median(ratios),
        "min_ratio": min(ratios),
        "max_ratio": max(ratios),
        # Process CPU time (all threads): on a machine shared with other jobs, the time a
        # contender was not scheduled drops out of it.
        "before_cpu_s": best_cpu["before"],
        "after_cpu_s": best_cpu["after"],
        "cpu_ratio_after_over_before": cpu_ratios,
        "median_cpu_ratio": statistics.median(cpu_ratios),
        "min_cpu_ratio": min(cpu_ratios),
        "max_cpu_ratio": max(cpu_ratios),
        "before_Mblock_steps_per_s": rate["before"] / 1e6,
        "after_Mblock_steps_per_s": rate["after"] / 1e6,
        "identical_final_state": identical,
        "final_state_max_ulps": 0.0 if identical else _ulps(finals["before"], finals["after"]),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", required=True, help="git revision of the code before")
    parser.add_argument("--after", type=Path, default=ROOT, help="source tree after (default ./)")
    parser.add_argument("--isa", default="native,sse4.2")
    parser.add_argument("--batches", default="1,16")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--what", choices=("chunk", "simulate"), default="chunk")
    parser.add_argument("--name", help="results file benchmarks/results/NAME.json")
    args = parser.parse_args(argv)
    units = vector_units()
    print(f"machine: {describe_units(units)}", flush=True)
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        before = _export(args.before, Path(folder))
        for isa in args.isa.split(","):
            for batch in (int(b) for b in args.batches.split(",")):
                row = compare(before, args.after, isa, batch, args.rounds, args.repeats, args.what)
                rows.append(row)
                same = (
                    "identical final state"
                    if row["identical_final_state"]
                    else f"final state differs by up to {row['final_state_max_ulps']:.3g} ulp"
                )
                print(
                    f"{isa:7s} batch {batch:3d} ({row['what']}, {row['steps']} steps): before "
                    f"{row['before_Mblock_steps_per_s']:6.2f} M, after "
                    f"{row['after_Mblock_steps_per_s']:6.2f} M block-steps/s; after/before "
                    f"median {row['median_ratio']:.3f} (range {row['min_ratio']:.3f}-"
                    f"{row['max_ratio']:.3f}, {args.rounds} rounds); CPU time after/before "
                    f"median {row['median_cpu_ratio']:.3f} (range {row['min_cpu_ratio']:.3f}-"
                    f"{row['max_cpu_ratio']:.3f}); {same}",
                    flush=True,
                )
    if args.name:
        head = subprocess.run(
            ["git", "-C", str(ROOT), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            check=False,
        ).stdout.strip()
        path = save_json(
            args.name,
            {
                "command": " ".join(["python -m benchmarks.speed.kernel_ab", *sys.argv[1:]]),
                "before": args.before,
                "after": str(args.after),
                "after_head": head,
                "dirty_after": bool(
                    subprocess.run(
                        ["git", "-C", str(ROOT), "status", "--porcelain", "jaxslip"],
                        capture_output=True,
                        text=True,
                        check=False,
                    ).stdout.strip()
                ),
                "machine": {"cores": os.cpu_count(), **units},
                "rows": rows,
            },
        )
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
