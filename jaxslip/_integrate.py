"""Integration of one chunk of a run: the compiled heart of jaxslip.

`advance` integrates a batch of chains over `n_samples` sampling intervals of `sample_every`
constant steps (or, with an adaptive controller, lets `diffrax.diffeqsolve` choose the steps
between the sampling times) and returns the co-moving displacement `u` at every sampling time.
The batch is `jax.vmap`ped and, when several devices are present (one CPU device per core, see
`_jax_configuration.py`), split over them with `jax.shard_map`.
"""

from __future__ import annotations

import functools

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, PartitionSpec
from jaxtyping import Array, Bool, Float, Int

from . import _batched_kernel
from ._model import ChainField, Frame
from ._solvers import has_tableau_fast_path, tableau_step, uses_constant_step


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
    # With collect="runs", the slip summary of `slip_summary` instead of `dx_samples`.
    slip_words: Int[Array, "*batch samples words"] | None = None
    run_sums: Float[Array, "*batch samples blocks"] | None = None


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
        recorded, sums = _record(collect, u_before, y[0], drive, sums, frame.threshold)
        return (y, state, ok, lo, hi, sums), recorded

    init = (y0, state0, ok0, carry.u, carry.u, initial_sums(collect, carry.u))
    (y, _, ok, lo, hi, _), (us, dx, words, sums) = jax.lax.scan(sample, init,
                                                              jnp.arange(n_samples))
    return ChunkOutput(Carry(y[0], y[1]), us, dx, lo, hi, ok.astype(jnp.int32),
                       jnp.asarray(n_samples * m, jnp.int32), slip_words=words, run_sums=sums)


def displacement(u_before, u_after, drive):
    """`x(t_n) - x(t_{n-1})` of every block from two co-moving samples and the driver's travel
    per sampling interval, in float64 whatever the run's precision (the event detector's input)."""
    return (u_after.astype(jnp.float64) - u_before.astype(jnp.float64)) + jnp.asarray(
        drive, jnp.float64)


def pack_bits(mask: Bool[Array, " blocks *batch"]) -> Int[Array, " words *batch"]:
    """uint64 words whose bit `b` of word `j` is `mask[64 j + b]` (blocks on the leading axis)."""
    n_blocks, batch = mask.shape[0], mask.shape[1:]
    n_words = -(-n_blocks // 64)
    padded = jnp.zeros((64 * n_words,) + batch, jnp.uint64).at[:n_blocks].set(
        mask.astype(jnp.uint64))
    shifts = jnp.arange(64, dtype=jnp.uint64).reshape((1, 64) + (1,) * len(batch))
    # Distinct bits: their sum is their bitwise or.
    return jnp.sum(padded.reshape((n_words, 64) + batch) << shifts, axis=1, dtype=jnp.uint64)


def slip_summary(dx: Float[Array, "samples blocks *batch"], threshold
                 ) -> tuple[Int[Array, "samples words *batch"], Float[Array, "samples blocks *batch"]]:
    """What the event detector needs of a chunk, computed where the displacements are.

    **Arguments:** `dx`: displacements with time leading (float64); `threshold`: dx_min, one per
    chain (broadcast against the trailing batch axes).

    **Returns:** `(words, sums)`. `words[t]`: the slipping blocks at sample t as bits
    (`pack_bits`). `sums[t, i]`: at a slipping point, the sum of `dx` over the points of block i
    slipping without a break from the chunk's first row or the last quiet point before t, up to
    t (a direct sum in time order, no cancellation); 0 elsewhere. At the last point of a run it
    is the run's moment.

    The host detector (`EnsembleEventDetector.push_summary`) then reads O(samples) words and one
    sum per run instead of every displacement: the threshold, run and moment passes over all
    lattice points move into the compiled chunk. The constant-step kernels compute the same
    thing sample by sample (`_record`); this whole-chunk form serves the adaptive path.
    """
    def step(total, d):
        outputs, total = _runs_record(d, threshold, total)
        return total, outputs

    _, (words, sums) = jax.lax.scan(step, jnp.zeros_like(dx[0]), dx)
    return words, sums


def _runs_record(dx, threshold, total):
    """One sample of `slip_summary`: `((words, sums), sums)`."""
    slipping = dx > threshold
    total = jnp.where(slipping, total + dx, 0.0)
    return (pack_bits(slipping), total), total


def initial_sums(collect, u):
    """The run sums a chunk starts from (`slip_summary`), or None when it does not record them."""
    return jnp.zeros(u.shape, jnp.float64) if collect == "runs" else None


def _record(collect, u_before, u_after, drive, sums, threshold):
    """What one sampling interval contributes to the chunk's output (see `advance`):
    `((u_samples, dx_samples, slip_words, run_sums), sums)`, None for what is not collected."""
    if not collect:
        return (None, None, None, None), sums
    dx = displacement(u_before, u_after, drive)
    if collect == "runs":
        (words, sums), _ = _runs_record(dx, threshold, sums)
        return (None, None, words, sums), sums
    return ((u_after if collect is True else None), dx, None, None), sums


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
    dx = displacement(u_before, us, frame.params.v * interval) if collect else None
    words = sums = None
    if collect == "runs":
        (words, sums), dx = slip_summary(dx, frame.threshold), None
    return ChunkOutput(Carry(us[-1], ws[-1]), us if collect is True else None, dx, lo, hi,
                       ok.astype(jnp.int32), sol.stats["num_steps"].astype(jnp.int32),
                       slip_words=words, run_sums=sums)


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
    (also the displacement of every block over every sampling interval, `dx_samples`), `"runs"`
    (instead of those, their slip summary `slip_words` and `run_sums`, see `slip_summary`; needs
    `frame.threshold`) or True (`dx_samples` and the co-moving positions `u_samples`).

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
            kernel_field = _batched_kernel.kernel_field(field, carry.u.shape[0], n_devices)
            out = _batched_kernel.advance_blocks_major(kernel_field, stepping, carry, frame,
                                                       n_samples, collect, n_devices, rows)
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
