"""Integration of one chunk of a run: the compiled heart of jaxslip.

`advance` integrates a batch of chains over `n_samples` sampling intervals of `sample_every`
constant steps (or, with an adaptive controller, lets `diffrax.diffeqsolve` choose the steps
between the sampling times) and returns the co-moving displacement `u` at every sampling time.
The batch is `jax.vmap`ped and, when several devices are present (one CPU device per core, see
`_jax_configuration.py`), split over them with `jax.shard_map` (`_devices.py`).

The one-chain integration is `_constant_steps.py` (a constant step) or `_adaptive_steps.py` (an
adaptive controller); what a chunk records of its samples is `_recording.py`; wide batches at a
constant step run on the blocks-major kernel instead (`_blocks_major.py`).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.core
import numpy as np

from .._model import ChainField, Frame
from . import _blocks_major
from ._adaptive_steps import adaptive_steps
from ._constant_steps import constant_steps
from ._devices import over_devices
from ._solvers import uses_constant_step
from ._types import Carry, ChunkOutput, Collect, Stepping


def _advance_one(field, stepping, carry, frame, n_samples, collect, n_valid=None):
    if uses_constant_step(stepping.controller):
        return constant_steps(field, stepping, carry, frame, n_samples, collect, n_valid)
    return adaptive_steps(field, stepping, carry, frame, n_samples, collect, n_valid)


def advance(
    field: ChainField,
    stepping: Stepping,
    carry: Carry,
    frame: Frame,
    n_samples: int,
    collect: Collect,
    n_devices: int,
    n_valid: int | None = None,
) -> ChunkOutput:
    """Integrate a batch (leading axis of `carry` and `frame`) over one chunk.

    `n_samples`, `collect` and `n_devices` are static (Python ints/bools). The batch size must be
    a multiple of `n_devices`. `collect`: False (only the final state and extremes), `"dx"`
    (also the displacement of every block over every sampling interval, `dx_samples`), `"runs"`
    (instead of those, their slip summary `slip_words` and `run_sums`, see `slip_summary`; needs
    `frame.threshold`) or True (`dx_samples` and the co-moving positions `u_samples`).

    A wide batch stepped by an explicit tableau at a constant step runs on the blocks-major kernel
    (`_blocks_major.py`, the same arithmetic, vectorized over chains); a chunk in which a block
    left its depth window is rerun here on the vmapped path. Under a JAX transformation (tracer
    inputs) the vmapped path is used directly.

    `n_valid` (optional, a runtime value: changing it does not recompile): integrate only the
    first `n_valid` of the compiled `n_samples` samples (`_recording.only_valid`); the outputs
    keep their `n_samples` rows, the later ones zero (positions: the last state). Runs of any
    length then share one compiled chunk, the last one shorter.
    """
    valid = None if n_valid is None else np.asarray(n_valid, np.int32)
    leaves = jax.tree.leaves((carry, frame, stepping.dt))
    concrete = not any(isinstance(leaf, jax.core.Tracer) for leaf in leaves)
    if concrete and _blocks_major.applies(stepping, carry.u.shape[0], n_devices, carry.u.shape[1]):
        rows = _blocks_major.rows_for(field, stepping, frame, n_samples)
        if rows is not None:
            kernel_field = _blocks_major.kernel_field(field, carry.u.shape[0], n_devices)
            sequential = _blocks_major.steps_sequentially(kernel_field, stepping, carry.u.shape[1])
            out = _blocks_major.advance_blocks_major(
                kernel_field,
                stepping,
                carry,
                frame,
                n_samples,
                collect,
                n_devices,
                rows,
                sequential,
                valid,
            )
            if bool(np.all(np.asarray(out.window_ok))):
                return out
            WINDOW_RERUNS.append(int(np.sum(np.asarray(out.window_ok) == 0)))
    return _advance_vmapped(field, stepping, carry, frame, n_samples, collect, n_devices, valid)


# Chunks rerun on the vmapped path because a block left its depth window (number of chains
# concerned, one entry per rerun): read by the tests and the throughput benchmark.
WINDOW_RERUNS: list[int] = []


@eqx.filter_jit
def _advance_vmapped(
    field: ChainField,
    stepping: Stepping,
    carry: Carry,
    frame: Frame,
    n_samples: int,
    collect: Collect,
    n_devices: int,
    n_valid=None,
) -> ChunkOutput:
    """`advance` by `jax.vmap` of the one-chain integration (any solver and controller)."""

    def batch_fn(carry, frame, n_valid):
        return jax.vmap(
            lambda c, f: _advance_one(field, stepping, c, f, n_samples, collect, n_valid)
        )(carry, frame)

    return over_devices(batch_fn, n_devices)(carry, frame, n_valid)
