"""Time to a result: what a user waits for, whole processes, beside the plain numba loop.

Every figure is the wall time of a separate process started from here (`subprocess`), so it holds
everything a user waits for: Python's start, imports, compilation (or loading it from a cache),
the run, the statistics and the results file. In the same run, for the same work:

- `jaxslip run --cycles 200 --burn-cycles 0` (one realization), against
  `python reference_loop.py run --cycles 200` (numba, streaming events, one process);
- `jaxslip run --realizations 16 --cycles 40 --burn-cycles 0`, against the same on two numba
  processes (`--processes 2`);
- the README's main job, `jaxslip run` on its defaults (16 realizations x 40 cycles after 100
  burn-in cycles, statistics and results file included; target: at most 30 s), against the same
  simulation on two numba processes;

each with a cold cache (a fresh, empty folder for jaxslip's compilation cache and for numba's
cache) and a warm one (the same folder again, as for a user's second command). Then, inside
one Python session: the extra time of a new run length and of a new batch count over a
repeated call, and `import jaxslip` against `import jax`.

Targets (issue 12, warm caches): one realization at most 1.0x numba; the 16-realization ensemble
at most 0.67x numba; a new run length at most 0.5 s more than a repeated call; `import jaxslip`
at most 0.5 s more than `import jax`.

Vector widths (issue 31): `--isa sse4.2` holds both contenders to 128-bit vectors without FMA
(XLA `--xla_cpu_max_isa=SSE4_2`, numba `NUMBA_CPU_NAME=x86-64-v2`), `--isa avx2` to 256-bit
(`AVX2`, `x86-64-v3`); the default `native` leaves both to the CPU. The CPU's model, vector
flags and the caps are recorded in the results file (`_common.vector_units`).

Usage: `python -m benchmarks.speed.time_to_result [--repeats 3] [--isa native|avx2|sse4.2]
[--cases 0,1,2] [--no-session] [--json FILE]`
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks._common import ISA_CAPS, RESULTS, apply_isa_cap, describe_units, vector_units

HERE = Path(__file__).resolve().parent
REFERENCE = HERE / "reference_loop.py"

# (label, jaxslip run flags, reference_loop run flags)
CASES = {
    "one realization, 200 cycles": (
        ["--realizations", "1", "--cycles", "200", "--burn-cycles", "0"],
        ["--cycles", "200"],
    ),
    "16 realizations x 40 cycles": (
        ["--realizations", "16", "--cycles", "40", "--burn-cycles", "0"],
        ["--realizations", "16", "--cycles", "40", "--processes", "2"],
    ),
    "the main job: jaxslip run (defaults)": (
        [],
        ["--realizations", "16", "--cycles", "40", "--burn-cycles", "100", "--processes", "2"],
    ),
}

SESSION = r"""
import json, sys, time
t0 = time.perf_counter()
import jaxslip
t1 = time.perf_counter()

def timed(**kwargs):
    start = time.perf_counter()
    jaxslip.simulate(seed=0, **kwargs)
    return time.perf_counter() - start

out = {"import_s": t1 - t0}

def first_and_repeated(**kwargs):
    # (first call, best of two repeats) for a call not made before in this session: the
    # difference is what being new costs (compilation, if any), the run's own length aside.
    first = timed(**kwargs)
    return first, min(timed(**kwargs) for _ in range(2))

timed(cycles=5, burn_cycles=0)               # compiles (or loads) the chunk programs
out["repeated_s"] = min(timed(cycles=5, burn_cycles=0) for _ in range(3))
timed(cycles=5, burn_cycles=1)               # the burn-in chunk program, once
out["new_length_s"] = {f"cycles={c}": first_and_repeated(cycles=c, burn_cycles=0)
                       for c in (10, 13, 7.5)}
out["new_length_s"]["burn_cycles=50"] = first_and_repeated(cycles=5, burn_cycles=50)
# Batch counts: 7 chains first (4 per device with 2 devices), then others in the same bucket
# (5, 6, 8) and in new buckets (2, 20), which compile
timed(cycles=5, burn_cycles=0, realizations=7)
out["new_batch_in_bucket_s"] = {f"realizations={r}": first_and_repeated(
    cycles=5, burn_cycles=0, realizations=r) for r in (5, 6, 8)}
out["new_batch_new_bucket_s"] = {f"realizations={r}": first_and_repeated(
    cycles=5, burn_cycles=0, realizations=r) for r in (2, 20)}
print(json.dumps(out))
"""


LAST_OUTPUT = {}  # the stdout of the last run of each command, for the statistics it printed


def _wall(command: list[str], env: dict) -> float:
    start = time.perf_counter()
    done = subprocess.run(command, env=env, capture_output=True, text=True, check=False)
    elapsed = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} failed:\n{done.stderr[-2000:]}")
    LAST_OUTPUT[tuple(command)] = done.stdout
    return elapsed


# Python's bytecode: by default Python writes `__pycache__` the first time it imports a module
# and reads it afterwards. This VM's environment sets PYTHONDONTWRITEBYTECODE=1, so that every
# process compiled jaxslip's ~150 modules (an editable install) from source again: 0.7-1.0 s of
# each start (2026-12-17), a cost no user with Python's defaults pays after the first command.
# The contenders' processes run with Python's default (the variable removed), and a cold run
# starts without jaxslip's bytecode as well as without compiled programs; `--no-bytecode` keeps
# the variable for both (numba's script, one file run as `__main__`, is compiled every time
# either way).
KEEP_NO_BYTECODE = False


def _package_bytecode() -> list[Path]:
    """jaxslip's `__pycache__` folders (of the installed or editable package)."""
    spec = importlib.util.find_spec("jaxslip")
    return list(Path(spec.origin).parent.rglob("__pycache__"))


def _forget_bytecode() -> None:
    """A fresh install's state for a cold run: no bytecode of jaxslip's modules."""
    for folder in _package_bytecode():
        shutil.rmtree(folder, ignore_errors=True)


def _environments(root: Path) -> tuple[dict, dict]:
    """Environments of the two contenders, each with its own cache folder under `root`."""
    base = dict(os.environ)
    if not KEEP_NO_BYTECODE:
        base.pop("PYTHONDONTWRITEBYTECODE", None)
    jax_env = base | {"JAXSLIP_CACHE_DIR": str(root / "jaxslip")}
    numba_env = base | {"NUMBA_CACHE_DIR": str(root / "numba"), "REFERENCE_LOOP_CACHE": "1"}
    return jax_env, numba_env


def whole_processes(repeats: int, out_dir: Path, cases: list[int] | None = None) -> dict:
    results = {}
    for index, (label, (jax_flags, numba_flags)) in enumerate(CASES.items()):
        if cases is not None and index not in cases:
            continue
        jax_cmd = [
            sys.executable,
            "-m",
            "jaxslip",
            "run",
            *jax_flags,
            "--quiet",
            "--out",
            str(out_dir / "run.npz"),
        ]
        # What `jaxslip run` printed (its b and the error of b), for the main job's target.
        entry_output = lambda: LAST_OUTPUT.get(tuple(jax_cmd), "")  # noqa: E731
        numba_cmd = [sys.executable, str(REFERENCE), "run", *numba_flags]
        cold = {"jaxslip": [], "numba": []}
        warm = {"jaxslip": [], "numba": []}
        for _ in range(repeats):
            with tempfile.TemporaryDirectory() as root:
                jax_env, numba_env = _environments(Path(root))
                # Cold then warm, alternating contenders, so that drifts of a shared machine hit
                # both alike.
                _forget_bytecode()
                cold["jaxslip"].append(_wall(jax_cmd, jax_env))
                cold["numba"].append(_wall(numba_cmd, numba_env))
                warm["jaxslip"].append(_wall(jax_cmd, jax_env))
                warm["numba"].append(_wall(numba_cmd, numba_env))
        entry = {}
        for cache, times in (("cold", cold), ("warm", warm)):
            jax_s, numba_s = statistics.median(times["jaxslip"]), statistics.median(times["numba"])
            entry[cache] = {
                "jaxslip_s": jax_s,
                "numba_s": numba_s,
                "ratio": jax_s / numba_s,
                "jaxslip_all": times["jaxslip"],
                "numba_all": times["numba"],
            }
            print(
                f"{label:32s} {cache} cache: jaxslip {jax_s:6.2f} s, numba {numba_s:6.2f} s, "
                f"ratio {jax_s / numba_s:.2f}",
                flush=True,
            )
        ml = [
            line.strip()
            for line in entry_output().splitlines()
            if line.strip().startswith("maximum likelihood")
        ]
        if ml:
            entry["printed_b"] = ml[0]
            print(f"{'':32s} printed: {ml[0]}", flush=True)
        results[label] = entry
    return results


def in_session() -> dict:
    with tempfile.TemporaryDirectory() as root:
        env = _environments(Path(root))[0]
        done = subprocess.run(
            [sys.executable, "-c", SESSION], env=env, capture_output=True, text=True, check=True
        )
    out = json.loads(done.stdout.strip().splitlines()[-1])

    def extra(entries):
        return ", ".join(
            f"{k} +{first - again:.3f} s (run {again:.3f} s)"
            for k, (first, again) in entries.items()
        )

    print(
        f"in one session (first call minus a repeat of the same call): new run lengths: "
        f"{extra(out['new_length_s'])}",
        flush=True,
    )
    print(
        f"  batch counts in an earlier bucket: {extra(out['new_batch_in_bucket_s'])}; in a new "
        f"bucket (compiles): {extra(out['new_batch_new_bucket_s'])}",
        flush=True,
    )
    return out


def import_times(repeats: int) -> dict:
    times = {}
    for module in ("jax", "jaxslip"):
        code = (
            f"import time; t = time.perf_counter(); import {module}; print(time.perf_counter() - t)"
        )
        env = _environments(Path(tempfile.gettempdir()))[0]
        runs = [
            float(
                subprocess.run(
                    [sys.executable, "-c", code],
                    capture_output=True,
                    env=env,
                    text=True,
                    check=True,
                ).stdout
            )
            for _ in range(repeats)
        ]
        times[module] = statistics.median(runs)
    extra = times["jaxslip"] - times["jax"]
    print(
        f"import jax {times['jax']:.2f} s, import jaxslip {times['jaxslip']:.2f} s "
        f"(+{extra:.2f} s)",
        flush=True,
    )
    return times | {"extra_s": extra}


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", type=Path, default=RESULTS / "time_to_result.json")
    parser.add_argument(
        "--no-bytecode",
        action="store_true",
        help="keep PYTHONDONTWRITEBYTECODE from this environment for both "
        "contenders (every process compiles jaxslip's sources again)",
    )
    parser.add_argument(
        "--isa",
        choices=list(ISA_CAPS),
        default="native",
        help="hold both contenders to this vector width (see the module docstring)",
    )
    parser.add_argument(
        "--cases",
        help="comma-separated indices of the whole-process cases to run (default all: "
        + "; ".join(f"{i} {label}" for i, label in enumerate(CASES))
        + ")",
    )
    parser.add_argument(
        "--no-session",
        action="store_true",
        help="skip the in-session and import timings",
    )
    args = parser.parse_args()
    apply_isa_cap(args.isa)  # before any contender starts: they inherit this environment
    print(f"machine: {describe_units(vector_units())}", flush=True)
    cases = None if args.cases is None else [int(c) for c in args.cases.split(",")]
    global KEEP_NO_BYTECODE
    KEEP_NO_BYTECODE = args.no_bytecode
    bytecode = (
        "not written (PYTHONDONTWRITEBYTECODE kept)"
        if args.no_bytecode
        else "Python's default (written on first import, then read)"
    )
    print(
        f"bytecode: {bytecode}; this environment has PYTHONDONTWRITEBYTECODE="
        f"{os.environ.get('PYTHONDONTWRITEBYTECODE', '(unset)')}",
        flush=True,
    )
    started = time.strftime("%Y-%m-%d %H:%M:%S")
    load = os.getloadavg()
    with tempfile.TemporaryDirectory() as out_dir:
        results = {"whole_process": whole_processes(args.repeats, Path(out_dir), cases)}
    if not args.no_session:
        results["session"] = in_session()
        results["import"] = import_times(max(args.repeats, 5))
    results["command"] = " ".join([Path(sys.executable).name, *sys.argv])
    results["machine"] = {
        "cores": os.cpu_count(),
        "started": started,
        "bytecode": bytecode,
        "cpu": _cpu_name(),
        **vector_units(),
        "load_start": load,
        "load_end": os.getloadavg(),
    }
    args.json.parent.mkdir(exist_ok=True)
    args.json.write_text(json.dumps(results, indent=1))
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
