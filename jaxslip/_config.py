"""The one place where jaxslip touches JAX's global configuration.

Two settings are needed before any JAX computation runs:

- **float64.** The default precision is float64 (DESIGN.md: float32 positions cannot resolve creep
  over a long run). JAX silently downcasts to float32 unless `jax_enable_x64` is on, which would
  quietly break the slip threshold, so importing jaxslip turns it on.
- **CPU devices.** XLA runs one computation per CPU device on one core; an ensemble uses every core
  only if the host platform exposes one device per core. Importing jaxslip therefore asks for
  `os.cpu_count()` CPU devices, if JAX's backends have not started yet. `JAXSLIP_CPU_DEVICES=n`
  overrides the count (validated here; 1 disables the split).
"""

from __future__ import annotations

import os
import warnings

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


def _backends_started() -> bool:
    try:
        from jax._src import xla_bridge

        return bool(xla_bridge._backends)
    except Exception:  # private API moved: assume started, change nothing
        return True


def configure() -> None:
    """Turn on float64 and one CPU device per core (see the module docstring)."""
    jax.config.update("jax_enable_x64", True)
    count = _requested_cpu_devices()
    if _backends_started():
        if count > 1 and jax.default_backend() == "cpu" and jax.local_device_count() < count:
            warnings.warn(
                "JAX started before jaxslip was imported, so ensembles run on "
                f"{jax.local_device_count()} CPU device(s) instead of {count}; import jaxslip "
                "first to use every core",
                stacklevel=3,
            )
        return
    jax.config.update("jax_num_cpu_devices", count)
