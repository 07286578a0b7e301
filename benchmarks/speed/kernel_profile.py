"""Where a step's time goes, per vector width: operations, compiled loops, rate, roofline.

For the blocks-major kernel at N = 50, float64, RK4 at the paper's dt, one well per side
(d = 50), recording the slip summary (what `simulate` runs), at each width of `--isa`:

1. **Operations per block-step**, counted on the jaxprs of the kernel's pieces (exact and
   independent of the machine's load): the arithmetic exponential, the depth lookup, the rest
   of the well force, the rest of the acceleration, the Runge-Kutta stage arithmetic, the
   recording of a sample. Each equation counts its output elements; floating-point adds,
   subtracts, multiplies, divides, negations, maxima and minima are the flops, compares and
   selects, floors and the bit operations of the exponential are counted apart.
2. **The compiled chunk** (XLA's dump of the `advance` program at that width, in a separate
   process): every loop of the whole compiled integration loop with its instructions, how many
   are packed (vector) and scalar, and the instructions per element of each loop (its
   instructions over the lanes of its widest registers).
3. **The rate** of the integration alone (`advance`, best of `--repeats` after a warm-up) for
   1 and 16 chains (1 and 2 devices), the achieved flop rate, and the roofline fraction: the
   flop rate over the peak of the cores used (this core's clock, measured by a chain of
   dependent adds, times the flops per cycle of the width: 16 for AVX2 with FMA, two 4-lane
   FMA pipes; 8 for SSE, two 2-lane multiply and two 2-lane add pipes, as on AMD Zen 2-4).

Usage (from the repository root): `python -m benchmarks.speed.kernel_profile [--isa
native,sse4.2] [--repeats 5] [--name NAME]`
"""

from __future__ import annotations

import argparse
import collections
import glob
import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

from benchmarks._common import capped_environment, describe_units, save_json, vector_units

ROOT = Path(__file__).resolve().parents[2]
N = 50

# Peak double-precision flops per cycle and core, per width (AMD Zen 2-4 and most x86 cores
# since Haswell have two FMA pipes; below AVX2 there is no FMA).
PEAK_FLOPS_PER_CYCLE = {"native": 16, "avx2": 16, "sse4.2": 8}

_FLOPS = {"add", "sub", "mul", "div", "neg", "max", "min", "integer_pow", "square"}
_SELECTS = {"select_n", "lt", "le", "gt", "ge", "eq", "ne", "and", "or", "not"}
_ROUNDING = {"floor", "ceil", "round"}
_BITS = {"shift_left", "shift_right_logical", "bitcast_convert_type", "convert_element_type"}


def count_operations(fn, *args) -> collections.Counter:
    """Operations of `fn(*args)` by class (flops, selects, rounding, bits), each equation of
    its jaxpr weighted by its output's element count, nested jaxprs included (a `while`'s body
    once: count loops by calling their body)."""
    import jax
    import numpy as np

    counts = collections.Counter()

    def walk(jaxpr):
        for eqn in jaxpr.eqns:
            name = eqn.primitive.name
            size = sum(int(np.prod(v.aval.shape)) for v in eqn.outvars)
            if name in _FLOPS:
                counts["flops"] += size
            elif name in _SELECTS:
                counts["selects"] += size
            elif name in _ROUNDING:
                counts["rounding"] += size
            elif name in _BITS:
                counts["bits"] += size
            for param in eqn.params.values():
                inner = getattr(param, "jaxpr", param)
                if hasattr(inner, "eqns"):
                    walk(inner)

    walk(jax.make_jaxpr(fn)(*args).jaxpr)
    return counts


def operations_per_block_step() -> dict:
    """Per block-step (one block, one RK4 step of 4 stages, one sample recorded), by piece."""
    import diffrax  # noqa: F401
    import jax
    import jax.numpy as jnp

    import jaxslip
    from jaxslip._integration import _recording, _solvers
    from jaxslip._model import ChainField, DepthWindow, Frame, _fastexp
    from jaxslip._model._random_potential import _potential

    n, rows, m = 64, 8, 1
    x = jnp.linspace(-50.0, 0.0, n)
    q = jnp.linspace(0.0, 3.0, n)[:, None]
    window = DepthWindow(depths=jnp.ones((rows, n, 1)), offset=jnp.zeros((n, 1), jnp.int32))
    params = jax.tree.map(lambda a: jnp.full((1,), a), jaxslip.Params.standard())
    frame = Frame(
        params=params,
        depths=jnp.ones((1, 80)),
        base=jnp.zeros((n, 1), jnp.int32),
        frac=jnp.zeros(1),
        window=window,
        threshold=jnp.full(1, 4e-4),
    )
    field = ChainField(jaxslip.Free(), m)
    u, w = jnp.zeros((n, 1)), jnp.zeros((n, 1))
    h = 0.0002 / 0.015
    lists = [[window.depths[min(max(i + j, 0), rows - 1)] for i in range(rows)] for j in (0, 1)]

    def per(counts, elements):
        return {k: v / elements for k, v in counts.items()}

    exp = per(count_operations(_fastexp.exp, x), n)
    lookup = per(count_operations(lambda i: _potential._select_rows(lists, i, 0, rows), q), n)
    force = per(
        count_operations(lambda q: _potential.window_force(q, window, 250.0, 50.0, m), q), n
    )
    accel = per(
        count_operations(
            lambda g, w: field.acceleration_with_ghost_rows(0.1, g, w, frame),
            field.boundary.with_ghost_rows(u),
            w,
        ),
        n,
    )
    step = per(
        count_operations(
            lambda y: _solvers.tableau_step(jaxslip.RK4().tableau, field, 0.1, y, frame, h),
            jnp.stack([u, w]),
        ),
        n,
    )
    record = per(
        count_operations(
            lambda a, b, s: _recording.record_sample("runs", a, b, 1e-4, s, frame.threshold),
            u,
            w,
            jnp.zeros((n, 1)),
        ),
        n,
    )
    # The extremes the kernel tracks: per step u + v tau and its min and max (window check),
    # per sample the min and max of u.
    extremes = collections.Counter({"flops": 2 + 2 + 2})
    stages = 4
    keys = ("flops", "selects", "rounding", "bits")

    def combine(*terms):
        """sum of coefficient * counts over (coefficient, counts) terms."""
        return {k: sum(c * t.get(k, 0) for c, t in terms) for k in keys}

    pieces = {
        "exponential (2 per stage)": combine((2 * stages, exp)),
        "depth lookup (one search for both wells)": combine((stages, lookup)),
        "rest of the well force": combine((stages, force), (-stages, lookup), (-2 * stages, exp)),
        "rest of the acceleration (springs, damping)": combine((stages, accel), (-stages, force)),
        "Runge-Kutta stage arithmetic": combine((1, step), (-stages, accel)),
        "recording (dx, slip bits, run sums) and extremes": combine((1, record), (1, extremes)),
    }
    total = {k: sum(p[k] for p in pieces.values()) for k in keys}
    return {"pieces": pieces, "total": total, "exp_call": exp, "m": m, "window_rows": rows}


_PROCESS = r"""
import json, sys, time
import numpy as np
batch, steps, devices, repeats = (int(a) for a in sys.argv[1:5])
import jax, jax.numpy as jnp, diffrax
import jaxslip
from jaxslip._integration import Carry, Stepping, advance
from jaxslip._model import ChainField, Frame
N = 50
params = jax.tree.map(lambda a: jnp.full((batch,), a), jaxslip.Params.standard())
rng = np.random.default_rng(batch)
frame = Frame(params=params, depths=jnp.asarray(rng.random((batch, N + 16 + steps // 4000))),
    base=jnp.asarray(np.tile(np.arange(1, N + 1), (batch, 1)) + 4, jnp.int32),
    frac=jnp.zeros(batch), threshold=jnp.full(batch, 2 * 0.0002))
carry = Carry(jnp.asarray(rng.normal(0.0, 0.1, (batch, N))),
              jnp.asarray(rng.normal(0.0, 0.05, (batch, N))))
stepping = Stepping(jaxslip.RK4(), diffrax.ConstantStepSize(), jnp.asarray(0.0002 / 0.015), 1,
                    10**6)
field = ChainField(jaxslip.Free(), 1)
def go():
    out = advance(field, stepping, carry, frame, steps, "runs", devices)
    jax.block_until_ready(out)
    assert np.all(np.asarray(out.window_ok) == 1)
go()
times = []
for _ in range(repeats):
    start = time.perf_counter()
    go()
    times.append(time.perf_counter() - start)
print(json.dumps({"best_s": min(times), "times": times}))
"""

# Clock: a chain of dependent float64 adds, 3 cycles each on AMD Zen 2-4 and Intel since Skylake
# (4 on Haswell/Broadwell: the clock would read 25 % low there).
_CLOCK = r"""
import json, time, numba
@numba.njit(fastmath=False)
def chain(n, x):
    y = 0.0
    for _ in range(n):
        y = y + x
    return y
chain(10, 1.0)
best = 1e9
for _ in range(5):
    start = time.perf_counter()
    chain(200_000_000, 1e-9)
    best = min(best, time.perf_counter() - start)
print(json.dumps({"ghz": 3 * 200_000_000 / best / 1e9}))
"""


def _run(code: str, args: list[str], env: dict) -> dict:
    done = subprocess.run(
        [sys.executable, "-c", code, *args],
        env=env,
        capture_output=True,
        text=True,
        cwd=ROOT,
        check=False,
    )
    if done.returncode != 0:
        raise RuntimeError(done.stderr[-3000:])
    return json.loads(done.stdout.strip().splitlines()[-1])


def compiled_loops(isa: str, batch: int, steps: int) -> list[dict]:
    """The loops of the chunk program's largest function, from XLA's dump at this width."""
    with tempfile.TemporaryDirectory() as dump:
        env = capped_environment(isa)
        env["XLA_FLAGS"] = f"{env.get('XLA_FLAGS', '')} --xla_dump_to={dump}".strip()
        env["JAXSLIP_CACHE_DIR"] = "off"  # compile, so that the dump has the program
        _run(_PROCESS, [str(batch), str(steps), str(min(2, batch)), "1"], env)
        objects = glob.glob(f"{dump}/*advance_blocks_major*.o")
        largest = max(objects, key=os.path.getsize)
        text = subprocess.run(
            ["objdump", "-d", "--no-show-raw-insn", largest],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
    instructions = []
    for line in text.splitlines():
        match = re.match(r"\s+([0-9a-f]+):\s+(\S+)\s*(.*)", line)
        if match:
            instructions.append((int(match.group(1), 16), match.group(2), match.group(3)))
    loops, seen = [], set()
    for address, op, operand in instructions:
        target = re.match(r"([0-9a-f]+)", operand) if op.startswith("j") else None
        if target is None or int(target.group(1), 16) >= address:
            continue
        start = int(target.group(1), 16)
        if start in seen:
            continue  # a second latch of the same loop
        seen.add(start)
        body = [x for x in instructions if start <= x[0] <= address]
        if len(body) < 40:
            continue
        packed = sum(1 for x in body if re.search(r"(pd|ps)$|^vp|^p[a-z]+q$", x[1]))
        scalar = sum(1 for x in body if x[1].endswith("sd"))
        lanes = 4 if any("ymm" in x[2] for x in body) else 2 if packed > scalar else 1
        loops.append(
            {
                "start": hex(start),
                "instructions": len(body),
                "packed": packed,
                "scalar": scalar,
                "fma": sum(1 for x in body if re.match(r"vf(n)?m(add|sub)", x[1])),
                "selects": sum(1 for x in body if "blend" in x[1]),
                "lanes": lanes,
                "per_element": len(body) / lanes,
            }
        )
    return loops


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--isa", default="native,sse4.2")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--name", help="results file benchmarks/results/NAME.json")
    args = parser.parse_args(argv)
    units = vector_units()
    print(f"machine: {describe_units(units)}", flush=True)
    ops = operations_per_block_step()
    flops = ops["total"]["flops"]
    print("operations per block-step (RK4, one well per side, slip summary recorded):")
    for piece, counts in ops["pieces"].items():
        print(
            f"  {piece:50s} flops {counts['flops']:6.1f}  compares/selects "
            f"{counts['selects']:5.1f}  floors {counts['rounding']:4.1f}  bit ops "
            f"{counts['bits']:4.1f}"
        )
    print(
        f"  {'total':50s} flops {flops:6.1f}  "
        + "  ".join(f"{k} {v:.1f}" for k, v in ops["total"].items() if k != "flops")
    )
    clock = _run(_CLOCK, [], capped_environment("native"))["ghz"]
    print(f"clock (dependent adds): {clock:.2f} GHz", flush=True)
    rows = []
    for isa in args.isa.split(","):
        env = capped_environment(isa) | {"JAXSLIP_CACHE_DIR": tempfile.mkdtemp()}
        for batch, steps in ((1, 8192), (16, 5242)):
            loops = compiled_loops(isa, batch, steps)
            timing = _run(
                _PROCESS, [str(batch), str(steps), str(min(2, batch)), str(args.repeats)], env
            )
            cores = min(2, batch)
            rate = batch * N * steps / timing["best_s"]
            achieved = rate * flops
            peak = cores * clock * 1e9 * PEAK_FLOPS_PER_CYCLE[isa]
            row = {
                "isa": isa,
                "batch": batch,
                "steps": steps,
                "cores": cores,
                "block_steps_per_s": rate,
                "ns_per_block_step_and_core": cores / rate * 1e9,
                "cycles_per_block_step_and_core": cores * clock * 1e9 / rate,
                "gflops": achieved / 1e9,
                "peak_gflops": peak / 1e9,
                "roofline_fraction": achieved / peak,
                "loops": loops,
                "times": timing["times"],
            }
            rows.append(row)
            # The stage loops: an acceleration per element (the depth search's blends and the
            # exponentials' arithmetic), told from the loops of the recording, the window and
            # the step's bookkeeping by their size and blends; the time loop (the largest) holds
            # them all.
            stage = [lp for lp in loops if lp["selects"] >= 6 and 150 <= lp["instructions"] < 700]
            vector = [lp for lp in stage if lp["lanes"] > 1]
            scalar = [lp for lp in stage if lp["lanes"] == 1]
            row["stage_loops"] = {
                "vector": len(vector),
                "scalar": len(scalar),
                "vector_instructions_per_element": [lp["per_element"] for lp in vector],
                "scalar_instructions_per_element": [lp["per_element"] for lp in scalar],
            }
            print(
                f"{isa:7s} batch {batch:2d}: {rate / 1e6:6.2f} M block-steps/s "
                f"({row['cycles_per_block_step_and_core']:.0f} cycles per block-step and core), "
                f"{achieved / 1e9:5.2f} GFLOP/s of {peak / 1e9:5.1f} peak on {cores} core(s): "
                f"{100 * row['roofline_fraction']:.1f} %",
                flush=True,
            )
            print(
                f"    stage loops (an acceleration per element): {len(vector)} vectorized "
                f"({', '.join(f'{lp:.0f}' for lp in row['stage_loops']['vector_instructions_per_element'])}"
                f" instructions per element), {len(scalar)} scalar ("
                f"{', '.join(f'{lp:.0f}' for lp in row['stage_loops']['scalar_instructions_per_element'])})"
            )
    if args.name:
        path = save_json(
            args.name,
            {
                "command": " ".join(["python -m benchmarks.speed.kernel_profile", *sys.argv[1:]]),
                "machine": {"cores": os.cpu_count(), "clock_ghz": clock, **units},
                "operations_per_block_step": ops,
                "rows": rows,
            },
        )
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
