r"""The blocks-major kernel: constant-step explicit Runge-Kutta for a wide batch of chains.

`advance` (`_chunk.py`) normally `jax.vmap`s the one-chain vector field over the batch, which
puts the batch on the leading axis: every array is (B, N) and XLA:CPU loops over blocks innermost.
The Laplacian's shifted slices and the depth gather then sit inside that inner loop, and LLVM
leaves the whole fused stage kernel scalar (measured: 226 us per RK4 step for 64 chains of 50
blocks, ~18 ns per block and stage). This kernel stores the batch on the *trailing* axis instead,
(2, N, B) for the state: the same vector field (`ChainField`, whose operations act on the leading
block axis and broadcast over trailing ones) then shifts whole rows of B chains, and the inner loop
over chains is branch-free and vectorizes. The depths are looked up in a `DepthWindow` (a few
sites around each block, built once per chunk) by selects rather than gathered.

The arithmetic is the same as the vmapped path's, term by term, so both give the same trajectory;
a test checks it. After the chunk the kernel checks that no block left its window (with half a
site to spare for the Runge-Kutta stages between steps); `advance` reruns a chunk that failed the
check on the vmapped path, so the window only ever changes the speed.

Used only where it pays (measured, `benchmarks/HISTORY.md`): a constant step of an explicit tableau
(`tableau_step`) and at least `min_chains_per_device()` chains per device (with fewer, the inner
loop is too short to vectorize and the vmapped layout is faster), or exactly one chain per
device. How few depends on how XLA compiles the loop (`_jax_configuration.whole_loops`):
compiled whole, 4
chains per device already run 3x faster here than vmapped; as a sequence of kernels it took 16.
A single chain has no row of chains to vectorize over. Compiled whole, its stage vectorizes over
blocks with the shifted slices. As a sequence of kernels, its Laplacian is taken as a product
with its (N, N) matrix instead (a separate small kernel), which leaves the rest of the stage free
of shifted slices and gathers (`kernel_field`).
"""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _jax_configuration
from .._model import ChainField, DepthWindow, Frame
from ._devices import over_devices
from ._recording import initial_sums, only_valid, record_sample, steps_taken
from ._solvers import (
    has_tableau_fast_path,
    is_sequential,
    sequential_step,
    tableau_step,
    uses_constant_step,
)
from ._types import Carry, ChunkOutput, Collect

MIN_CHAINS_PER_DEVICE = 16  # with XLA's default loop compilation (a sequence of kernels)
MIN_CHAINS_WHOLE_LOOPS = 4  # with loops compiled whole (`_jax_configuration.whole_loops`)
MAX_BLOCKS_MATRIX = 128  # one chain per device: Laplacian by an (N, N) product up to this N
ROW_BUCKETS = (8, 12, 16)  # window sizes compiled (rounded up to one: a new dt rarely recompiles)
SINGLE_CHAIN_CHUNK = 8192  # samples per chunk of one chain (drive 1.6 sites at the default dt)
BELOW = 1  # sites kept below each block's start (it may swing back a little)
ABOVE = 3  # sites kept above it, beyond the driver's travel (a slip jumps ahead)
STAGE_MARGIN = 0.5  # sites: Runge-Kutta stages between two steps stay this close to them


def window_rows(wells_per_side: int, drive: float) -> int:
    """Rows of the depth window for a chunk in which the driver travels `drive` sites."""
    return BELOW + 2 * wells_per_side + ABOVE + math.ceil(drive)


def min_chains_per_device() -> int:
    """The fewest chains per device that the blocks-major kernel takes (measured, see the
    module docstring: it depends on whether XLA compiles the loop whole,
    `_jax_configuration.py`)."""
    return MIN_CHAINS_WHOLE_LOOPS if _jax_configuration.whole_loops() else MIN_CHAINS_PER_DEVICE


def applies(stepping, n_chains: int, n_devices: int, n_blocks: int) -> bool:
    """Whether the blocks-major kernel is used for this chunk (see the module docstring)."""
    per_device = n_chains // n_devices
    wide = per_device >= min_chains_per_device()
    # One chain: compiled whole, its stage vectorizes over blocks with shifted slices; as a
    # sequence of kernels, its Laplacian is an (N, N) product (up to MAX_BLOCKS_MATRIX).
    single = per_device == 1 and (_jax_configuration.whole_loops() or n_blocks <= MAX_BLOCKS_MATRIX)
    return (
        has_tableau_fast_path(stepping.solver)
        and uses_constant_step(stepping.controller)
        and (wide or single)
    )


def _window(frame: Frame, u0, rows: int, m: int) -> DepthWindow:
    """The depth window of every block (leading-batch frame in, blocks-major window out)."""
    start = jnp.floor(u0 + frame.frac[:, None]).astype(frame.base.dtype)
    offset = start - (m - 1) - BELOW  # (B, N): window row 0 is site base + offset
    sites = (frame.base + offset)[..., None] + jnp.arange(rows, dtype=frame.base.dtype)
    # Sites outside the realization have no well (R = 0), as in `well_force`.
    depths = jax.vmap(
        lambda r, s: r.at[s].get(mode="fill", fill_value=0.0, wrap_negative_indices=False)
    )(frame.depths, sites)
    return DepthWindow(depths=jnp.transpose(depths, (2, 1, 0)), offset=offset.T)


def _kernel(
    field: ChainField,
    stepping,
    carry,
    frame: Frame,
    n_samples: int,
    collect: Collect,
    rows: int,
    sequential: bool,
    n_valid=None,
):
    """One device's share: leading-batch arrays in and out, blocks-major inside."""
    dtype = carry.u.dtype
    h = jnp.asarray(stepping.dt, dtype)
    m = stepping.sample_every
    wells = field.wells_per_side
    window = _window(frame, carry.u, rows, wells)
    tframe = Frame(
        params=frame.params,
        depths=frame.depths,
        base=frame.base.T,
        frac=frame.frac,
        window=window,
        threshold=frame.threshold,
    )
    tableau = stepping.solver.tableau

    v = frame.params.v

    def one_step(s, c):
        # Extremes over every step, for the window check, of the position the wells are looked
        # up at, q - frac = u + v tau (not of u alone: a block at rest in its well has a falling
        # u, and a check on min u, or on max u plus the driver's whole travel, rejected chunks
        # whose blocks never left their windows: 1-4 reruns of a 16 x 40-cycle run, each on the
        # slower vmapped path and the first also tracing it, 1.2-1.4 s; issue 12).
        y, qlo, qhi = c
        tau = s.astype(dtype) * h
        if sequential:  # y = (u, w)
            u, w = y
            y = sequential_step(tableau, field, tau, u, w, tframe, h)
        else:  # y = [u, w], stacked
            y = tableau_step(tableau, field, tau, y, tframe, h)
        q = y[0] + v * ((s + 1).astype(dtype) * h)
        return y, jnp.minimum(qlo, q), jnp.maximum(qhi, q)

    drive = v * h * m

    def sample(c, n):
        y, qlo, qhi, lo, hi, sums = c
        u_before = y[0]
        if m == 1:
            y, qlo, qhi = one_step(n, (y, qlo, qhi))
        else:
            y, qlo, qhi = jax.lax.fori_loop(
                0, m, lambda j, c2: one_step(n * m + j, c2), (y, qlo, qhi)
            )
        lo, hi = jnp.minimum(lo, y[0]), jnp.maximum(hi, y[0])
        recorded, sums = record_sample(collect, u_before, y[0], drive, sums, frame.threshold)
        return (y, qlo, qhi, lo, hi, sums), recorded

    u0 = carry.u.T
    y0 = (u0, carry.w.T) if sequential else jnp.stack([u0, carry.w.T])
    init = (y0, u0, u0, u0, u0, initial_sums(collect, u0))
    (y, qlo, qhi, lo, hi, _), (us, dx, words, sums) = jax.lax.scan(
        only_valid(sample, n_valid), init, jnp.arange(n_samples)
    )
    # Did every block stay inside its window, stages included?
    steps = steps_taken(n_samples, m, n_valid)
    low = jnp.floor(qlo + frame.frac - STAGE_MARGIN).astype(window.offset.dtype)
    high = jnp.floor(qhi + frame.frac + STAGE_MARGIN).astype(window.offset.dtype)
    inside = (low - (wells - 1) - window.offset >= 0) & (high + wells - window.offset <= rows - 1)
    leading = lambda a: None if a is None else jnp.transpose(a, (2, 0, 1))
    return ChunkOutput(
        Carry(y[0].T, y[1].T),
        leading(us),
        leading(dx),
        lo.T,
        hi.T,
        jnp.ones(carry.u.shape[0], jnp.int32),
        jnp.full(carry.u.shape[0], steps),
        jnp.all(inside, axis=0).astype(jnp.int32),
        leading(words),
        leading(sums),
    )


def steps_sequentially(field: ChainField, stepping, n_blocks: int) -> bool:
    """Whether the kernel steps u and w apart, the stages in a loop, u with its ghost rows
    (`_solvers.sequential_step`), rather than the stacked state (`tableau_step`).

    Measured per width (issue 31, `docs/performance.md`, `benchmarks/speed/kernel_ab.py`) on an
    AMD Zen 3: at 128 bits (SSE4.2) the stacked form compiled to stage loops LLVM left scalar
    (their branches at the chain's ends and on the stack index need masked loads, which SSE
    lacks), and the sequential form ran 1.6x faster, 1 and 16 chains; at 256 bits (AVX2) both
    were vectorized and the stacked form was as fast for one chain and 10 % faster for 16.
    So: sequential where vectors are 128 bits wide (`_jax_configuration.vector_bits`), for
    tableaus whose stages use only the previous one, boundaries with ghost rows, and loops
    compiled whole (else the loop over the stages is a sequence of kernels). Decided outside
    the compiled function: it is part of the compilation's key."""
    return (
        _jax_configuration.vector_bits() <= 128
        and _jax_configuration.whole_loops()
        and is_sequential(stepping.solver.tableau)
        and not field.matrix_laplacian
        and field.boundary.ghost_rows_apply(n_blocks)
    )


def kernel_field(field: ChainField, n_chains: int, n_devices: int) -> ChainField:
    """The vector field as the kernel uses it: one chain per device compiled as a sequence of
    kernels has no row of chains to vectorize over, so its Laplacian is an (N, N) product (see
    `ChainField`). Decided here, outside the compiled function, so that it is part of the
    compilation's key."""
    matrix = n_chains // n_devices == 1 and not _jax_configuration.whole_loops()
    return dataclasses.replace(field, matrix_laplacian=matrix)


@eqx.filter_jit
def advance_blocks_major(
    field: ChainField,
    stepping,
    carry,
    frame: Frame,
    n_samples: int,
    collect: Collect,
    n_devices: int,
    rows: int,
    sequential: bool,
    n_valid=None,
):
    """`advance` on the blocks-major kernel (same arguments, plus the static window `rows` and
    the kernel's form, `steps_sequentially`)."""

    def batch_fn(carry, frame, n_valid):
        return _kernel(field, stepping, carry, frame, n_samples, collect, rows, sequential, n_valid)

    return over_devices(batch_fn, n_devices)(carry, frame, n_valid)


def rows_for(field: ChainField, stepping, frame: Frame, n_samples: int) -> int | None:
    """Window rows for this chunk, or None if the driver travels too far for a small window."""
    v_max = float(np.max(np.abs(np.asarray(frame.params.v))))
    drive = v_max * float(np.asarray(stepping.dt)) * n_samples * stepping.sample_every
    rows = window_rows(field.wells_per_side, drive)
    return next((bucket for bucket in ROW_BUCKETS if bucket >= rows), None)
