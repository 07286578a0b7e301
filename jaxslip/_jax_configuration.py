"""The global JAX configuration done when jaxslip is imported: the one place that touches it.

`jaxslip/__init__.py` calls `configure()` before anything else, because two of the settings
take effect only before JAX's backends start. Process-wide JAX settings belong here, and only
here.

Two settings are needed before any JAX computation runs:

- **float64.** The default precision is float64 (docs/conventions.md: float32 positions cannot resolve creep
  over a long run). JAX silently downcasts to float32 unless `jax_enable_x64` is on, which would
  quietly break the slip threshold, so importing jaxslip turns it on.
- **CPU devices.** XLA runs one computation per CPU device on one core; an ensemble uses every core
  only if the host platform exposes one device per core. Importing jaxslip therefore asks for
  `os.cpu_count()` CPU devices, if JAX's backends have not started yet. `JAXSLIP_CPU_DEVICES=n`
  overrides the count (validated here; 1 disables the split).

One more, for speed: **whole compiled loops.** XLA:CPU runs a compiled program as a sequence of
kernels ("thunks"), at a fixed cost of order 0.1 us each; one Runge-Kutta step of a chain is a
dozen or more of them, and at the scale of one chain (50 blocks) that fixed cost is most of the
step. XLA's small-while-loop hoisting compiles a loop whose body touches fewer bytes than a
threshold into one function instead (`SmallWhileLoopHoistingPass`, a backend option). Importing
jaxslip raises that threshold (`xla_cpu_small_while_loop_byte_threshold`, through `XLA_FLAGS`)
so that its integration loops are compiled whole: measured 2x faster for one chain and 1.2-1.4x
for wide batches on two devices (benchmarks/HISTORY.md, "Whole compiled loops and lanes"). It
applies to every XLA:CPU computation of the process, and, through the environment, of the
processes it starts. `JAXSLIP_WHOLE_LOOPS=0` leaves XLA's default; a
threshold the user already set in `XLA_FLAGS` is kept. `whole_loops()` says which is in effect.

`vector_bits()` says how wide the vectors are that XLA compiles for (a cap in `XLA_FLAGS`, or
the CPU's): the blocks-major kernel picks its form by it (issue 31).

And one for the time to a first result: **a persistent compilation cache.** Building a compiled
chunk takes 1-2 s; JAX's own persistent cache keeps it on disk, so that a second process (a second
`jaxslip run`, a scan worker, a restarted notebook) loads it instead (benchmarks/HISTORY.md,
"Time to a result"). jaxslip points JAX's cache at a per-user folder, `$XDG_CACHE_HOME/jaxslip/xla`
(`~/.cache/jaxslip/xla` by default; never the working directory), caches every compilation (JAX's
default skips those under a second, most of ours) and caps the folder at `CACHE_BYTES` (JAX then
evicts the least recently used entries). `JAXSLIP_CACHE_DIR=/some/folder` moves it,
`JAXSLIP_CACHE_DIR=off` (or `0`, or empty) turns it off; a cache folder the user gave JAX itself
(`JAX_COMPILATION_CACHE_DIR` or `jax.config`) is left alone. `cache_dir()` says which folder is in
use. The folder can be deleted at any time.
"""

from __future__ import annotations

import functools
import os
import platform
import re
import warnings
from pathlib import Path

import jax


def _requested_cpu_devices() -> int:
    raw = os.environ.get("JAXSLIP_CPU_DEVICES")
    if raw is None:
        return max(1, os.cpu_count() or 1)
    try:
        count = int(raw)
    except ValueError:
        raise ValueError(
            f"JAXSLIP_CPU_DEVICES={raw!r} is not an integer; set it to the number of CPU devices "
            "(cores) jaxslip should use, e.g. JAXSLIP_CPU_DEVICES=2"
        ) from None
    if count < 1:
        raise ValueError(f"JAXSLIP_CPU_DEVICES={count} must be at least 1")
    return count


LOOP_OPTION = "xla_cpu_small_while_loop_byte_threshold"
LOOP_BYTES = 10**12  # every loop: the bytes one iteration touches, far above any chain batch
_EXTRA = "--xla_backend_extra_options="


def _requested_whole_loops() -> bool:
    raw = os.environ.get("JAXSLIP_WHOLE_LOOPS", "1")
    if raw not in ("0", "1"):
        raise ValueError(
            f"JAXSLIP_WHOLE_LOOPS={raw!r} must be 1 (compile integration loops whole, the "
            "default) or 0 (XLA's default loop compilation)"
        )
    return raw == "1"


def with_whole_loops(flags: str) -> str:
    """`XLA_FLAGS` with the loop threshold added to the backend's extra options (kept as it is
    if the threshold is already set there)."""
    if LOOP_OPTION in flags:
        return flags
    option = f"{LOOP_OPTION}={LOOP_BYTES}"
    match = re.search(re.escape(_EXTRA) + r"(\S*)", flags)
    if match is None:
        return f"{flags} {_EXTRA}{option}".strip()
    value = f"{match.group(1)},{option}" if match.group(1) else option
    return flags[: match.start(1)] + value + flags[match.end(1) :]


def whole_loops() -> bool:
    """Whether XLA compiles loops whole in this process (the threshold in `XLA_FLAGS` is at
    least `LOOP_BYTES`); the integrator picks its kernels accordingly
    (`_integration/_blocks_major.py`)."""
    match = re.search(LOOP_OPTION + r"=(\d+)", os.environ.get("XLA_FLAGS", ""))
    return match is not None and int(match.group(1)) >= LOOP_BYTES


# XLA's `xla_cpu_max_isa` values and the vector width each allows (bits).
_ISA_BITS = {"SSE4_2": 128, "AVX": 256, "AVX2": 256}


def vector_bits() -> int:
    """The width of the vectors XLA:CPU compiles for in this process, in bits: 128 (SSE4.2, or
    an ARM CPU's NEON), 256 (AVX, AVX2) or 512 (AVX-512), from the cap `--xla_cpu_max_isa`
    in `XLA_FLAGS` if one is set, else from the CPU (`/proc/cpuinfo`; 256 where it cannot be
    read on x86). The blocks-major kernel picks its form by it (measured per width, issue 31:
    `_integration/_blocks_major.py`)."""
    return _vector_bits(os.environ.get("XLA_FLAGS", ""))


@functools.lru_cache(maxsize=4)
def _vector_bits(xla_flags: str) -> int:
    cap = re.search(r"xla_cpu_max_isa=(\S+)", xla_flags)
    if cap is not None:
        name = cap.group(1).upper()
        return _ISA_BITS.get(name, 512 if name.startswith(("AVX512", "AMX")) else 256)
    machine = platform.machine().lower()
    if machine.startswith(("arm", "aarch64")):
        return 128
    try:
        flags = next(
            line.split(":", 1)[1].split()
            for line in Path("/proc/cpuinfo").read_text().splitlines()
            if line.startswith("flags")
        )
    except (OSError, StopIteration):
        return 256
    return 512 if "avx512f" in flags else 256 if "avx" in flags else 128


CACHE_BYTES = 2**30  # 1 GiB; one compiled chunk program is 50-500 kB on disk
_CACHE_OFF = ("off", "0", "none", "false", "no", "")


def _requested_cache_dir() -> str | None:
    raw = os.environ.get("JAXSLIP_CACHE_DIR")
    if raw is not None:
        if raw.strip().lower() in _CACHE_OFF:
            return None
        return os.path.abspath(os.path.expanduser(raw.strip()))
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(os.path.abspath(base), "jaxslip", "xla")


def cache_dir() -> str | None:
    """The folder of JAX's persistent compilation cache in this process (None: no cache)."""
    # jax.config declares its options at run time, unseen by pyright (equinox and diffrax read
    # them the same way)
    return jax.config.jax_compilation_cache_dir  # pyright: ignore[reportAttributeAccessIssue]


def _configure_cache() -> None:
    if jax.config.jax_compilation_cache_dir is not None:  # pyright: ignore[reportAttributeAccessIssue]
        return  # the user configured JAX's cache: theirs to run
    path = _requested_cache_dir()
    if path is None:
        return
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as error:
        warnings.warn(
            f"jaxslip's compilation cache {path} cannot be created ({error}); every "
            "process compiles afresh. Set JAXSLIP_CACHE_DIR to a writable folder, or "
            "JAXSLIP_CACHE_DIR=off",
            stacklevel=3,
        )
        return
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    jax.config.update("jax_compilation_cache_max_size", CACHE_BYTES)


def _backends_started() -> bool:
    try:
        from jax._src import xla_bridge

        return bool(xla_bridge._backends)
    except Exception:  # noqa: BLE001 (private API moved: assume started, change nothing
        return True


def configure() -> None:
    """Turn on float64, one CPU device per core, whole loops and the compilation cache (see the
    module docstring)."""
    jax.config.update("jax_enable_x64", True)
    _configure_cache()
    count = _requested_cpu_devices()
    whole = _requested_whole_loops()
    if _backends_started():
        if jax.default_backend() != "cpu":
            return
        missed = []
        if count > 1 and jax.local_device_count() < count:
            missed.append(
                f"ensembles run on {jax.local_device_count()} CPU device(s) instead of {count}"
            )
        if whole and not whole_loops():
            missed.append("integration loops are not compiled whole (slower)")
        if missed:
            warnings.warn(
                f"JAX started before jaxslip was imported, so {' and '.join(missed)}; import "
                "jaxslip first to use every core at full speed",
                stacklevel=3,
            )
        return
    jax.config.update("jax_num_cpu_devices", count)
    if whole:
        os.environ["XLA_FLAGS"] = with_whole_loops(os.environ.get("XLA_FLAGS", ""))
