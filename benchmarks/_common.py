"""Helpers shared by the benchmarks (the machine, timing, memory, results files).

Run a benchmark from the repository root as a module of its group, for example `python -m
benchmarks.accuracy.work_precision`; the scripts import these helpers as `benchmarks._common`.
"""

from __future__ import annotations

import json
import os
import platform
import re
import statistics
import subprocess
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent  # the repository root: the working directory of `python -m benchmarks...`
RESULTS = HERE / "results"


def load_average() -> str:
    """`uptime`'s load averages (1, 5, 15 min): the machine is shared, so record them."""
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    except OSError:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())


# The vector widths a benchmark can be held to: (XLA's `xla_cpu_max_isa`, numba's
# `NUMBA_CPU_NAME`). "sse4.2" is 128-bit vectors without FMA (what XLA emits for an SSE4.2 CPU;
# numba's LLVM target x86-64-v2 is the same level), "avx2" 256-bit with FMA (x86-64-v3), "native"
# whatever the CPU has. A cap on a CPU without the capped level changes nothing.
ISA_CAPS = {
    "native": (None, None),
    "avx2": ("AVX2", "x86-64-v3"),
    "sse4.2": ("SSE4_2", "x86-64-v2"),
}

# /proc/cpuinfo flags worth recording beside a timing: the vector units and FMA.
_VECTOR_FLAGS = (
    "sse2",
    "sse4_1",
    "sse4_2",
    "avx",
    "avx2",
    "fma",
    "avx512f",
    "avx512dq",
    "avx512vl",
    "avx512ifma",
    "avx512vbmi",
)


def capped_environment(isa: str, env: dict | None = None) -> dict:
    """A copy of `env` (default `os.environ`) in which XLA and numba are held to the vector width
    `isa` (a key of `ISA_CAPS`): `--xla_cpu_max_isa` in `XLA_FLAGS` (any earlier one replaced,
    other flags kept) and `NUMBA_CPU_NAME`. Both take effect only in a process that has not yet
    started JAX's backends or compiled a numba function: set them before either."""
    if isa not in ISA_CAPS:
        raise SystemExit(f"--isa {isa!r}: choose one of {', '.join(ISA_CAPS)}")
    env = dict(os.environ if env is None else env)
    xla, numba_cpu = ISA_CAPS[isa]
    flags = re.sub(r"\s*--xla_cpu_max_isa=\S+", "", env.get("XLA_FLAGS", "")).strip()
    if xla is not None:
        flags = f"{flags} --xla_cpu_max_isa={xla}".strip()
    if flags:
        env["XLA_FLAGS"] = flags
    else:
        env.pop("XLA_FLAGS", None)
    if numba_cpu is not None:
        env["NUMBA_CPU_NAME"] = numba_cpu
    else:
        env.pop("NUMBA_CPU_NAME", None)
    return env


def apply_isa_cap(isa: str) -> None:
    """Hold this process to `isa` (`capped_environment` on `os.environ`); call it before JAX or
    numba are imported."""
    capped = capped_environment(isa)
    for name in ("XLA_FLAGS", "NUMBA_CPU_NAME"):
        if name in capped:
            os.environ[name] = capped[name]
        else:
            os.environ.pop(name, None)


def _cpuinfo() -> dict:
    """Model name, family, model and flags of the first CPU in /proc/cpuinfo (empty if none)."""
    info = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if ":" not in line:
                if info:
                    break
                continue
            key, value = (part.strip() for part in line.split(":", 1))
            info.setdefault(key, value)
    except OSError:
        pass
    return info


def vector_units() -> dict:
    """The CPU's widest vector instructions, and any cap put on them (XLA's `xla_cpu_max_isa`
    in `XLA_FLAGS`, numba's `NUMBA_CPU_NAME`), with the CPU's model, family and vector flags.
    jaxslip's batched kernels vectorize over chains and gain from wide vectors where the numba
    loop barely does, so the ratios depend on it (benchmarks/HISTORY.md, 2026-12-24; issue 31).
    Imports nothing heavy (`time_to_result.py` times imports)."""
    info = _cpuinfo()
    flags = set(info.get("flags", "").split())
    widest = (
        "AVX-512"
        if "avx512f" in flags
        else "AVX2"
        if "avx2" in flags
        else "unknown"
        if not flags
        else "SSE"
    )
    capped = re.search(r"xla_cpu_max_isa=(\S+)", os.environ.get("XLA_FLAGS", ""))
    return {
        "vector_isa": widest,
        "xla_max_isa": capped.group(1) if capped else None,
        "numba_cpu_name": os.environ.get("NUMBA_CPU_NAME"),
        "cpu_model": info.get("model name"),
        "cpu_family": info.get("cpu family"),
        "cpu_model_number": info.get("model"),
        "vector_flags": [flag for flag in _VECTOR_FLAGS if flag in flags],
    }


def describe_units(units: dict) -> str:
    """One line for a run's log: the CPU, its vector flags and the caps in effect."""
    caps = []
    if units["xla_max_isa"]:
        caps.append(f"XLA capped at {units['xla_max_isa']}")
    if units["numba_cpu_name"]:
        caps.append(f"numba built for {units['numba_cpu_name']}")
    return (
        f"{units['cpu_model']} (family {units['cpu_family']}, model {units['cpu_model_number']}), "
        f"{units['vector_isa']} [{' '.join(units['vector_flags'])}]"
        + (f"; {', '.join(caps)}" if caps else "; no cap")
    )


def machine() -> dict:
    """What the figures were measured on."""
    import jax

    import jaxslip

    cpu = platform.processor() or platform.machine()
    try:
        for line in subprocess.run(["lscpu"], capture_output=True, text=True).stdout.splitlines():
            if line.startswith("Model name"):
                cpu = line.split(":", 1)[1].strip()
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "jax_devices": jax.local_device_count(),
        "jax": jax.__version__,
        "jaxslip": jaxslip.__version__,
        "python": platform.python_version(),
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "load_start": load_average(),
        **vector_units(),
    }


def median_time(fn, repeats: int, warmup: bool = True) -> tuple[float, list[float]]:
    """Median wall time of `fn()` over `repeats` calls (after one untimed call)."""
    if warmup:
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), times


def _plain(obj):
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        value = float(obj)
        return value if np.isfinite(value) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def save_json(name: str, data: dict) -> Path:
    """Write `benchmarks/results/<name>.json` (non-finite numbers become null)."""
    RESULTS.mkdir(exist_ok=True)
    path = RESULTS / f"{name}.json"
    data = dict(data)
    data.setdefault("machine", {})["load_end"] = load_average()
    path.write_text(json.dumps(_plain(data), indent=1))
    return path


def load_json(name: str) -> dict | None:
    path = RESULTS / f"{name}.json"
    return json.loads(path.read_text()) if path.exists() else None


def peak_rss_mb() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def high_water_rss_mb() -> float:
    """This process's peak resident set (VmHWM). Unlike `ru_maxrss`, which Linux carries across
    `exec` from the forking parent (so a subprocess reports at least its parent's size), VmHWM
    belongs to the process's own address space."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return peak_rss_mb()


def current_rss_mb() -> float:
    """Resident set size now (Linux /proc; falls back to the peak elsewhere)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except OSError:
        return peak_rss_mb()


class RssSampler:
    """Highest resident set size while the `with` block runs (sampled every 5 ms), so that a
    peak reached before the block (imports, compilation) does not mask it."""

    def __enter__(self):
        import threading

        self.before = current_rss_mb()
        self.peak = self.before
        self._stop = threading.Event()

        def sample():
            while not self._stop.is_set():
                self.peak = max(self.peak, current_rss_mb())
                self._stop.wait(0.005)

        self._thread = threading.Thread(target=sample, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()
        self.peak = max(self.peak, current_rss_mb())
        self.added = self.peak - self.before
        return False
