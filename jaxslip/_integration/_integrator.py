"""`Integrator`: the typed options of how the equations of motion are integrated."""

from __future__ import annotations

import math

import diffrax
import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._model import DEFAULT_TOLERANCE
from ._solvers import RK4, check_controller
from ._stability import OnUnstableDt


class Integrator(eqx.Module):
    """How the equations of motion are integrated.

    **Arguments:**

    - `solver`: any diffrax solver (default `jaxslip.RK4()`, the paper's classical Runge-Kutta).
    - `stepsize_controller`: `diffrax.ConstantStepSize()` (default) or an adaptive controller such
      as `diffrax.PIDController(rtol=1e-6, atol=1e-9)` (then `dt` is the first step and the
      sampling interval is `sample_every * dt`).
    - `dt`: the step; default `0.0002 / v` (5000 steps per loading cycle 1/v, paper Sec. III).
    - `sample_every`: integration steps per sampling interval of the event lattice (default 1, as in
      the paper; the slip threshold is `c v (sample_every dt)`).
    - `dtype`: `jnp.float64` (default) or `jnp.float32`. Positions are co-moving, so float32 stays
      O(1) and still resolves the slip threshold: at the paper's sets a float32 run gives the
      same events as float64 (docs/precision.md). `jaxslip.make_plan` refuses float32 where its
      spacing at the co-moving scale exceeds 1e-2 of dx_min (a tiny threshold or step, a weak
      driver spring, large initial offsets), and for the Carlson-Langer chain.
    - `potential_tolerance`: bound on the force neglected by truncating the sum over wells.
    - `chunk_samples`: sampling intervals per compiled chunk (default: sized to keep each chunk's
      output near 32 MB).
    - `check_stability`: compare a constant `dt` with the predicted linear-stability limit before
      the run (default True; False skips the check).
    - `on_unstable_dt`: what that check does when `dt` is above the limit:
      `jaxslip.OnUnstableDt.REFUSE` (default, raise `ValueError`) or `jaxslip.OnUnstableDt.WARN`
      (warn with `jaxslip.UnstableStepWarning` and run; a blow-up ends with status "unstable").
    - `max_steps`: step budget per chunk for adaptive controllers.
    """

    solver: diffrax.AbstractSolver = RK4()
    stepsize_controller: diffrax.AbstractStepSizeController = diffrax.ConstantStepSize()
    dt: float | None = eqx.field(static=True, default=None)
    sample_every: int = eqx.field(static=True, default=1)
    dtype: type = eqx.field(static=True, default=jnp.float64)
    potential_tolerance: float = eqx.field(static=True, default=DEFAULT_TOLERANCE)
    chunk_samples: int | None = eqx.field(static=True, default=None)
    check_stability: bool = eqx.field(static=True, default=True)
    on_unstable_dt: OnUnstableDt = eqx.field(static=True, default=OnUnstableDt.REFUSE)
    max_steps: int = eqx.field(static=True, default=1_000_000)

    def __check_init__(self):
        check_controller(self.solver, self.stepsize_controller)
        if self.dt is not None and not (np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"dt={self.dt} must be a positive finite time step (paper: 0.0002/v)")
        if (
            isinstance(self.sample_every, bool)
            or not isinstance(self.sample_every, int)
            or self.sample_every < 1
        ):
            raise ValueError(f"sample_every={self.sample_every!r} must be an integer >= 1")
        if jnp.dtype(self.dtype) not in (jnp.dtype(jnp.float64), jnp.dtype(jnp.float32)):
            raise ValueError(f"dtype={self.dtype!r} must be jnp.float64 or jnp.float32")
        if not (self.potential_tolerance > 0 and math.isfinite(self.potential_tolerance)):
            raise ValueError(f"potential_tolerance={self.potential_tolerance} must be positive")
        if not isinstance(self.on_unstable_dt, OnUnstableDt):
            raise ValueError(
                f"on_unstable_dt={self.on_unstable_dt!r} must be jaxslip.OnUnstableDt.REFUSE or "
                "jaxslip.OnUnstableDt.WARN (strings such as 'warn' are for the command line)"
            )
        if self.chunk_samples is not None and (
            not isinstance(self.chunk_samples, int) or self.chunk_samples < 1
        ):
            raise ValueError(f"chunk_samples={self.chunk_samples!r} must be a positive integer")
