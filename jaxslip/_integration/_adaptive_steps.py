"""One chain over one chunk with an adaptive step-size controller: `diffrax.diffeqsolve` chooses
the steps between the sampling times."""

from __future__ import annotations

import diffrax
import jax.numpy as jnp

from .._model import ChainField, Frame
from ._recording import displacement, slip_summary
from ._types import Carry, ChunkOutput, Collect, Stepping


def adaptive_steps(
    field: ChainField,
    stepping: Stepping,
    carry: Carry,
    frame: Frame,
    n_samples: int,
    collect: Collect,
    n_valid=None,
) -> ChunkOutput:
    dtype = carry.u.dtype
    interval = stepping.dt * stepping.sample_every
    ts = (jnp.arange(1, n_samples + 1, dtype=dtype)) * interval
    if n_valid is not None:
        # A shorter chunk than compiled (`only_valid`): the solve ends at the last valid sample,
        # which the later sampling times repeat (no displacement, no slip).
        ts = jnp.minimum(ts, jnp.maximum(n_valid, 1).astype(dtype) * interval)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        stepping.solver,
        t0=jnp.zeros((), dtype),
        t1=ts[-1],
        dt0=jnp.asarray(stepping.dt, dtype),
        y0=jnp.stack([carry.u, carry.w]),
        args=frame,
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=stepping.controller,
        max_steps=stepping.max_steps,
        throw=False,
    )
    assert sol.ys is not None  # saved at ts
    us, ws = sol.ys[:, 0], sol.ys[:, 1]
    ok = sol.result == diffrax.RESULTS.successful
    lo = jnp.minimum(carry.u, jnp.min(us, axis=0))
    hi = jnp.maximum(carry.u, jnp.max(us, axis=0))
    u_before = jnp.concatenate([carry.u[None], us[:-1]])
    dx = displacement(u_before, us, frame.params.v * interval) if collect else None
    if dx is not None and n_valid is not None:
        # The repeated final samples do not move; the driver's travel must not count either.
        dx = jnp.where((jnp.arange(n_samples) < n_valid)[:, None], dx, 0.0)
    words = sums = None
    if collect == "runs":
        assert dx is not None  # (collected)
        (words, sums), dx = slip_summary(dx, frame.threshold), None
    return ChunkOutput(
        Carry(us[-1], ws[-1]),
        us if collect is True else None,
        dx,
        lo,
        hi,
        ok.astype(jnp.int32),
        sol.stats["num_steps"].astype(jnp.int32),
        slip_words=words,
        run_sums=sums,
    )
