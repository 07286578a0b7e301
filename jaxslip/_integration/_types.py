"""What a chunk of integration takes and returns: the carried state, the stepping options and the
chunk's output. Shared by both kernels (`_chunk.py`'s vmapped path, `_blocks_major.py`)."""

from __future__ import annotations

from typing import Literal

import diffrax
import equinox as eqx
from jaxtyping import Array, ArrayLike, Float, Int

# What a chunk records besides its final state (`advance`): nothing (False), the displacements
# ("dx"), their slip summary ("runs"), or the displacements and positions (True).
Collect = bool | Literal["dx", "runs"]


class Carry(eqx.Module):
    """State carried from chunk to chunk (co-moving coordinates, see `ChainField`)."""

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
    # 1 where every block stayed inside its depth window (`_blocks_major.py`); always 1 on the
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
    dt: Float[ArrayLike, ""]
    sample_every: int = eqx.field(static=True)
    max_steps: int = eqx.field(static=True)
