"""Integration of one chunk of a run: the compiled heart of jaxslip.

`advance` integrates a batch of chains over `n_samples` sampling intervals of `sample_every`
constant steps (or, with an adaptive controller, lets `diffrax.diffeqsolve` choose the steps
between the sampling times) and returns the co-moving displacement `u` at every sampling time.
The batch is `jax.vmap`ped and, when several devices are present (one CPU device per core, see
`_config.py`), split over them with `jax.shard_map`.
"""

from __future__ import annotations

import functools

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, PartitionSpec
from jaxtyping import Array, Float, Int

from . import _batched_kernel
from ._solvers import has_tableau_fast_path, tableau_step, uses_constant_step
from ._vector_field import ChainField, Frame


class Carry(eqx.Module):
    """State carried from chunk to chunk (co-moving coordinates, see `_vector_field.py`)."""

    u: Float[Array, "*batch blocks"]
    w: Float[Array, "*batch blocks"]


class ChunkOutput(eqx.Module):
    carry: Carry
    u_samples: Float[Array, "*batch samples blocks"] | None
    # Displacement of every block over every sampling interval, x(t_n) - x(t_{n-1}) (the event
    # detector's input), computed here rather than by NumPy on the host (measured 0.2 s per
    # 4e7 lattice points on the host, the bottleneck of wide batches). Float64.
    dx_samples: Float[Array, "*batch samples blocks"] | None
    u_min: Float[Array, "*batch blocks"]
    u_max: Float[Array, "*batch blocks"]
    solver_ok: Int[Array, "*batch"]
    n_steps: Int[Array, "*batch"]  # solver steps taken (work measure)
    # 1 where every block stayed inside its depth window (`_batched_kernel.py`); always 1 on the
    # vmapped path, which gathers from the whole realization.
    window_ok: Int[Array, "*batch"] | None = None


class Stepping(eqx.Module):
    """Static description of how to step: solver, controller, step, sampling."""

    solver: diffrax.AbstractSolver
    controller: diffrax.AbstractStepSizeController
    # The step is an array leaf, not static: a run at a new dt reuses the compiled chunk (a
    # work-precision scan or a stability bisection would otherwise compile once per dt).
    dt: Float[Array, ""]
    sample_every: int = eqx.field(static=True)
    max_steps: int = eqx.field(static=True)


def _constant_steps(field: ChainField, stepping: Stepping, carry: Carry, frame: Frame,
                    n_samples: int, collect: bool) -> ChunkOutput:
    h = jnp.asarray(stepping.dt, carry.u.dtype)
    m = stepping.sample_every
    solver = stepping.solver
    fast = has_tableau_fast_path(solver)
    term = diffrax.ODETerm(field)
    y0 = jnp.stack([carry.u, carry.w])
    state0 = None if fast else solver.init(term, jnp.zeros((), h.dtype), h, y0, frame)
    ok0 = jnp.asarray(True)

    def one_step(s, y, state, ok):
        tau = s.astype(h.dtype) * h
        if fast:
            return tableau_step(solver.tableau, field, tau, y, frame, h), state, ok
        y1, _, _, state1, result = solver.step(term, tau, tau + h, y, frame, state, False)
        return y1, state1, ok & (result == diffrax.RESULTS.successful)

    drive = frame.params.v * h * m

    def sample(c, n):
        y, state, ok, lo, hi = c
        u_before = y[0]
        if m == 1:
            y, state, ok = one_step(n, y, state, ok)
        else:
            def inner(j, c2):
                return one_step(n * m + j, *c2)
            y, state, ok = jax.lax.fori_loop(0, m, inner, (y, state, ok))
        lo = jnp.minimum(lo, y[0])
        hi = jnp.maximum(hi, y[0])
        return (y, state, ok, lo, hi), _record(collect, u_before, y[0], drive)

    init = (y0, state0, ok0, carry.u, carry.u)
    (y, _, ok, lo, hi), (us, dx) = jax.lax.scan(sample, init, jnp.arange(n_samples))
    return ChunkOutput(Carry(y[0], y[1]), us, dx, lo, hi, ok.astype(jnp.int32),
                       jnp.asarray(n_samples * m, jnp.int32))


def displacement(u_before, u_after, drive):
    """`x(t_n) - x(t_{n-1})` of every block from two co-moving samples and the driver's travel
    per sampling interval, in float64 whatever the run's precision (the event detector's input)."""
    return (u_after.astype(jnp.float64) - u_before.astype(jnp.float64)) + jnp.asarray(
        drive, jnp.float64)


def _record(collect, u_before, u_after, drive):
    """What one sampling interval contributes to the chunk's output (see `advance`)."""
    if not collect:
        return None, None
    dx = displacement(u_before, u_after, drive)
    return (u_after if collect is True else None), dx


def _adaptive_steps(field: ChainField, stepping: Stepping, carry: Carry, frame: Frame,
                    n_samples: int, collect: bool) -> ChunkOutput:
    dtype = carry.u.dtype
    interval = stepping.dt * stepping.sample_every
    ts = (jnp.arange(1, n_samples + 1, dtype=dtype)) * interval
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(field), stepping.solver, t0=jnp.zeros((), dtype), t1=ts[-1],
        dt0=jnp.asarray(stepping.dt, dtype), y0=jnp.stack([carry.u, carry.w]), args=frame,
        saveat=diffrax.SaveAt(ts=ts), stepsize_controller=stepping.controller,
        max_steps=stepping.max_steps, throw=False,
    )
    us, ws = sol.ys[:, 0], sol.ys[:, 1]
    ok = sol.result == diffrax.RESULTS.successful
    lo = jnp.minimum(carry.u, jnp.min(us, axis=0))
    hi = jnp.maximum(carry.u, jnp.max(us, axis=0))
    u_before = jnp.concatenate([carry.u[None], us[:-1]])
    _, dx = _record(collect, u_before, us, frame.params.v * interval)
    return ChunkOutput(Carry(us[-1], ws[-1]), us if collect is True else None, dx, lo, hi,
                       ok.astype(jnp.int32), sol.stats["num_steps"].astype(jnp.int32))


def _advance_one(field, stepping, carry, frame, n_samples, collect):
    if uses_constant_step(stepping.controller):
        return _constant_steps(field, stepping, carry, frame, n_samples, collect)
    return _adaptive_steps(field, stepping, carry, frame, n_samples, collect)


@functools.cache
def _mesh(n_devices: int) -> Mesh:
    return Mesh(np.asarray(jax.local_devices()[:n_devices]), ("batch",))


def advance(field: ChainField, stepping: Stepping, carry: Carry, frame: Frame,
            n_samples: int, collect: bool, n_devices: int) -> ChunkOutput:
    """Integrate a batch (leading axis of `carry` and `frame`) over one chunk.

    `n_samples`, `collect` and `n_devices` are static (Python ints/bools). The batch size must be
    a multiple of `n_devices`. `collect`: False (only the final state and extremes), `"dx"`
    (also the displacement of every block over every sampling interval, `dx_samples`) or True
    (also the co-moving positions `u_samples`).

    A wide batch stepped by an explicit tableau at a constant step runs on the blocks-major kernel
    (`_batched_kernel.py`, the same arithmetic, vectorized over chains); a chunk in which a block
    left its depth window is rerun here on the vmapped path. Under a JAX transformation (tracer
    inputs) the vmapped path is used directly.
    """
    leaves = jax.tree.leaves((carry, frame, stepping.dt))
    concrete = not any(isinstance(leaf, jax.core.Tracer) for leaf in leaves)
    if concrete and _batched_kernel.applies(stepping, carry.u.shape[0], n_devices,
                                            carry.u.shape[1]):
        rows = _batched_kernel.rows_for(field, stepping, frame, n_samples)
        if rows is not None:
            out = _batched_kernel.advance_blocks_major(field, stepping, carry, frame, n_samples,
                                                       collect, n_devices, rows)
            if bool(np.all(np.asarray(out.window_ok))):
                return out
            WINDOW_RERUNS.append(int(np.sum(np.asarray(out.window_ok) == 0)))
    return _advance_vmapped(field, stepping, carry, frame, n_samples, collect, n_devices)


# Chunks rerun on the vmapped path because a block left its depth window (number of chains
# concerned, one entry per rerun): read by the tests and the throughput benchmark.
WINDOW_RERUNS: list[int] = []


@eqx.filter_jit
def _advance_vmapped(field: ChainField, stepping: Stepping, carry: Carry, frame: Frame,
                     n_samples: int, collect: bool, n_devices: int) -> ChunkOutput:
    """`advance` by `jax.vmap` of the one-chain integration (any solver and controller)."""
    def batch_fn(carry, frame):
        return jax.vmap(lambda c, f: _advance_one(field, stepping, c, f, n_samples, collect))(
            carry, frame
        )

    return over_devices(batch_fn, n_devices)(carry, frame)


def over_devices(batch_fn, n_devices: int):
    """`batch_fn(carry, frame)` with the leading (batch) axis split over `n_devices` devices."""
    if n_devices == 1:
        return batch_fn
    spec = PartitionSpec("batch")
    return jax.shard_map(batch_fn, mesh=_mesh(n_devices), in_specs=(spec, spec),
                         out_specs=spec, check_vma=False)
