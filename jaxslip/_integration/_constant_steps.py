"""One chain over one chunk at a constant step: an explicit tableau unrolled (`tableau_step`), or
any other diffrax solver stepped through `solver.step`, in a `lax.scan` over the samples."""

from __future__ import annotations

import diffrax
import jax
import jax.numpy as jnp

from .._model import ChainField, Frame
from ._recording import initial_sums, only_valid, record_sample, steps_taken
from ._solvers import explicit_tableau, tableau_step
from ._types import Carry, ChunkOutput, Collect, Stepping


def constant_steps(
    field: ChainField,
    stepping: Stepping,
    carry: Carry,
    frame: Frame,
    n_samples: int,
    collect: Collect,
    n_valid=None,
) -> ChunkOutput:
    h = jnp.asarray(stepping.dt, carry.u.dtype)
    m = stepping.sample_every
    solver = stepping.solver
    tableau = explicit_tableau(solver)
    fast = tableau is not None
    term = diffrax.ODETerm(field)
    y0 = jnp.stack([carry.u, carry.w])
    state0 = None if fast else solver.init(term, jnp.zeros((), h.dtype), h, y0, frame)
    ok0 = jnp.asarray(True)

    def one_step(s, y, state, ok):
        tau = s.astype(h.dtype) * h
        if tableau is not None:
            return tableau_step(tableau, field, tau, y, frame, h), state, ok
        y1, _, _, state1, result = solver.step(term, tau, tau + h, y, frame, state, False)
        return y1, state1, ok & (result == diffrax.RESULTS.successful)

    drive = frame.params.v * h * m

    def sample(c, n):
        y, state, ok, lo, hi, sums = c
        u_before = y[0]
        if m == 1:
            y, state, ok = one_step(n, y, state, ok)
        else:

            def inner(j, c2):
                return one_step(n * m + j, *c2)

            y, state, ok = jax.lax.fori_loop(0, m, inner, (y, state, ok))
        lo = jnp.minimum(lo, y[0])
        hi = jnp.maximum(hi, y[0])
        recorded, sums = record_sample(collect, u_before, y[0], drive, sums, frame.threshold)
        return (y, state, ok, lo, hi, sums), recorded

    init = (y0, state0, ok0, carry.u, carry.u, initial_sums(collect, carry.u))
    (y, _, ok, lo, hi, _), (us, dx, words, sums) = jax.lax.scan(
        only_valid(sample, n_valid), init, jnp.arange(n_samples)
    )
    return ChunkOutput(
        Carry(y[0], y[1]),
        us,
        dx,
        lo,
        hi,
        ok.astype(jnp.int32),
        steps_taken(n_samples, m, n_valid),
        slip_words=words,
        run_sums=sums,
    )
