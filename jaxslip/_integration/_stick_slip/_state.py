"""The state of a stick-slip chain and of its stepping: pytrees for ONE chain (vmapped over
chains by `_chunk.py`), and the per-chain inputs of a chunk."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

# Phases of a chain: burn-in, collection, done (collection complete; the chain rests).
BURN, COLLECT, DONE = 0, 1, 2
# Integer counters of the collection (`StickSlipCarry.counts`), in this order.
COUNT_NAMES = (
    "rows",
    "quiet_rows",
    "cells",
    "trials",
    "onsets",
    "stops",
    "restarts",
    "reversals",
    "locate_failures",
    "max_substeps",
)
_COUNT = {name: i for i, name in enumerate(COUNT_NAMES)}


def count_index(name: str) -> int:
    return _COUNT[name]


class StickSlipState(eqx.Module):
    """The physical state of one chain.

    **Fields:** `u` (displacements `U_j`), `v` (velocities `U_j'`, exactly 0 where stuck),
    `mode` (0 stuck, +1 / -1 slipping forward / backward), `fresh` (started at rest and watched
    for its velocity turning negative), `plate` (`P`; with `nu > 0`, `P = nu (n dt + s)`),
    `time_rows` (`n`: whole steps of time elapsed, with `nu > 0`; rows otherwise).
    """

    u: Float[Array, " blocks"]
    v: Float[Array, " blocks"]
    mode: Int[Array, " blocks"]
    fresh: Bool[Array, " blocks"]
    plate: Float[Array, ""]
    time_rows: Int[Array, ""]

    @property
    def stuck(self) -> Bool[Array, " blocks"]:
        return self.mode == 0

    @classmethod
    def at_rest(cls, u) -> StickSlipState:
        """Every block stuck at `u`, plate at 0 (batched over leading axes of `u`)."""
        u = jnp.asarray(u, jnp.float64)
        return cls(
            u=u,
            v=jnp.zeros_like(u),
            mode=jnp.zeros(u.shape, jnp.int32),
            fresh=jnp.zeros(u.shape, bool),
            plate=jnp.zeros(u.shape[:-1]),
            time_rows=jnp.zeros(u.shape[:-1], jnp.int64),
        )


class Bracket(eqx.Module):
    """A transition being located inside a sub-step `[s, s + h]`: the event functions at both
    ends of the bracket `[a, b]` (offsets from s), and the trial state at `b` (the crossed end,
    to which the step is committed)."""

    active: Bool[Array, ""]
    a: Float[Array, ""]
    b: Float[Array, ""]
    h: Float[Array, ""]
    ga: Float[Array, " blocks"]
    gpa: Float[Array, " blocks"]
    gb: Float[Array, " blocks"]
    gpb: Float[Array, " blocks"]
    ub: Float[Array, " blocks"]
    vb: Float[Array, " blocks"]
    dissipation_b: Float[Array, ""]
    work_b: Float[Array, ""]
    aims: Int[Array, ""]


class StickSlipCarry(eqx.Module):
    """Everything one chain carries from iteration to iteration and from chunk to chunk.

    **Fields:**

    - `state`: the physical state.
    - The current row: `row` (its index in the chunk), `s` (time into it), `in_row` (its
      slipping cells so far), `u_row` (positions at its start), `sums` (the run sums of the slip
      summary, reset at every quiet row, chunk start and collection start), `substeps`.
    - `bracket`: the transition being located, if any.
    - The phase: `phase`, `collect_row` (the row of the chunk in which collection started, if
      it did in this chunk), `phase_rows` and `phase_plate` (rows and plate since its start),
      `collect_u` and `collect_plate` (state at the start of collection), `work` and
      `dissipation` (plate work and friction dissipation since then), `counts` (`COUNT_NAMES`,
      since then).
    """

    state: StickSlipState
    row: Int[Array, ""]
    s: Float[Array, ""]
    in_row: Bool[Array, " blocks"]
    u_row: Float[Array, " blocks"]
    sums: Float[Array, " blocks"]
    substeps: Int[Array, ""]
    bracket: Bracket
    phase: Int[Array, ""]
    collect_row: Int[Array, ""]
    phase_rows: Int[Array, ""]
    phase_plate: Float[Array, ""]
    collect_u: Float[Array, " blocks"]
    collect_plate: Float[Array, ""]
    work: Float[Array, ""]
    dissipation: Float[Array, ""]
    counts: Int[Array, " counts"]

    @classmethod
    def start(cls, state: StickSlipState) -> StickSlipCarry:
        """The carry of one chain at rest at the start of its burn-in."""
        n = state.u.shape[-1]
        zeros, zero = jnp.zeros(n), jnp.zeros(())
        small = jnp.zeros((), jnp.int32)
        bracket = Bracket(
            active=jnp.zeros((), bool),
            a=zero,
            b=zero,
            h=zero,
            ga=zeros,
            gpa=zeros,
            gb=zeros,
            gpb=zeros,
            ub=zeros,
            vb=zeros,
            dissipation_b=zero,
            work_b=zero,
            aims=small,
        )
        return cls(
            state=state,
            row=small,
            s=zero,
            in_row=jnp.zeros(n, bool),
            u_row=state.u,
            sums=zeros,
            substeps=small,
            bracket=bracket,
            phase=jnp.asarray(BURN, jnp.int32),
            collect_row=small,
            phase_rows=jnp.zeros((), jnp.int64),
            phase_plate=state.plate,
            collect_u=state.u,
            collect_plate=state.plate,
            work=zero,
            dissipation=zero,
            counts=jnp.zeros(len(COUNT_NAMES), jnp.int64),
        )


class Targets(eqx.Module):
    """When a chain's burn-in and collection end (runtime values, one per chain): at the first
    moment with every block stuck once both its plate travel and its rows reach these."""

    # (NumPy arrays as made by `of`, one entry per chain; JAX arrays inside the compiled chunk)
    burn_travel: Float[Array | np.ndarray, ""]
    burn_rows: Int[Array | np.ndarray, ""]
    collect_travel: Float[Array | np.ndarray, ""]
    collect_rows: Int[Array | np.ndarray, ""]

    @classmethod
    def of(cls, burn_travel, burn_rows, collect_travel, collect_rows, size: int) -> Targets:
        def full(x, dtype):
            return np.full(size, x, dtype)

        return cls(
            full(burn_travel, np.float64),
            full(burn_rows, np.int64),
            full(collect_travel, np.float64),
            full(collect_rows, np.int64),
        )
