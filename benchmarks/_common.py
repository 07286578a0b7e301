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


def vector_units() -> dict:
    """The CPU's widest vector instructions, and any cap put on them (XLA's `xla_cpu_max_isa`
    in `XLA_FLAGS`, numba's `NUMBA_CPU_NAME`). jaxslip's batched kernels vectorize over chains
    and gain from AVX-512 where the numba loop barely does, so the ratios depend on it
    (benchmarks/README.md, 2026-12-24). Imports nothing heavy (`time_to_result.py` times
    imports)."""
    flags = set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                flags = set(line.split(":", 1)[1].split())
                break
    except OSError:
        pass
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
    }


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
