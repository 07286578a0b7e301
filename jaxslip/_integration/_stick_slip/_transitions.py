r"""The transitions of a chunk, for the Carlson-Langer reading of events (`_events/
_carlson_langer.py`): every onset and every stop of a collecting chain, in order, in a per-chain
buffer of fixed capacity.

A stage of an iteration (`_chunk.py`: the located commit, the quiet stage, the trial) switches
blocks at one instant, so its transitions are read off the modes before and after it: an *onset*
is a block stuck before and slipping after, a *stop* one slipping before and stuck after (a
restart or a reversal slips on: it is neither). Each is recorded with its row (of the chunk), its
block and its displacement (at the onset, before the stage; at the stop, after it); an onset also
with whether its left and right neighbours slip at that instant: slipping before the stage or
after it, i.e. counting the neighbours that stop, or start, at the same commit point, as the
numba reference's membership rule does (its onsets of a commit point are processed before its
stops). In the buffer a stage's onsets come first (by block), then its stops.

The entries go to positions `count + cumsum(mask) - 1`; those past the capacity are dropped by the
scatter, but `count` goes on, so `count > capacity` tells the host that the chunk overflowed
(it reruns the chunk with a larger buffer: a transition is never lost silently).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, Int

from ._state import COLLECT

# `Transitions.kind` bits
ONSET, STOP, LEFT_SLIPS, RIGHT_SLIPS = 1, 2, 4, 8


class Transitions(eqx.Module):
    """The transitions of a chunk, per chain (leading axis; see the module docstring).

    **Fields:** `row` (of the chunk; an onset of a loading at the end of a chunk's last row is in
    row `n_rows`), `block`, `u` (the displacement at the onset or the stop), `kind` (`ONSET` or
    `STOP`, with `LEFT_SLIPS` / `RIGHT_SLIPS` for an onset), each (chains, capacity); `count`
    (chains): transitions of the chunk, more than the capacity when it overflowed.
    """

    row: Int[Array, "chains capacity"]
    block: Int[Array, "chains capacity"]
    u: Float[Array, "chains capacity"]
    kind: Int[Array, "chains capacity"]
    count: Int[Array, " chains"]

    @classmethod
    def empty(cls, n_chains: int, capacity: int) -> Transitions:
        zeros = jnp.zeros((n_chains, capacity), jnp.int32)
        return cls(
            row=zeros,
            block=zeros,
            u=jnp.zeros((n_chains, capacity)),
            kind=jnp.zeros((n_chains, capacity), jnp.int8),
            count=jnp.zeros(n_chains, jnp.int32),
        )


def _neighbours_slip(slips, periodic: bool):
    """Whether each block's left and right neighbour slips (none beyond a free end)."""
    left, right = jnp.roll(slips, 1), jnp.roll(slips, -1)
    if not periodic:
        left, right = left.at[0].set(False), right.at[-1].set(False)
    return left, right


def _append(buffer, mode0, mode1, u0, u1, row, on, periodic: bool):
    """One chain's buffer (a tuple of its rows) with a stage's transitions appended."""
    rows, blocks, us, kinds, count = buffer
    capacity = rows.shape[0]
    before, after = mode0 != 0, mode1 != 0
    onset, stop = on & ~before & after, on & before & ~after
    left, right = _neighbours_slip(before | after, periodic)
    kind = jnp.where(onset, ONSET + LEFT_SLIPS * left + RIGHT_SLIPS * right, STOP)
    n_onsets = jnp.sum(onset, dtype=jnp.int32)
    position = jnp.where(
        onset,
        count + jnp.cumsum(onset, dtype=jnp.int32) - 1,
        count + n_onsets + jnp.cumsum(stop, dtype=jnp.int32) - 1,
    )
    position = jnp.where(onset | stop, position, capacity)  # out of range: dropped
    index = jnp.arange(mode0.shape[0], dtype=jnp.int32)
    return (
        rows.at[position].set(row.astype(jnp.int32), mode="drop"),
        blocks.at[position].set(index, mode="drop"),
        us.at[position].set(jnp.where(onset, u0, u1), mode="drop"),
        kinds.at[position].set(kind.astype(jnp.int8), mode="drop"),
        count + n_onsets + jnp.sum(stop, dtype=jnp.int32),
    )


def record(transitions: Transitions, before, after, row, collecting, periodic: bool) -> Transitions:
    """`transitions` with those of one stage appended, for every chain: `before`/`after` the
    carries around the stage, `row` (chains) the row it happened in, `collecting` (chains) where
    to record. Skipped (a real branch: the loop is not vmapped) when no block of any chain
    switched."""
    mode0, mode1 = before.state.mode, after.state.mode
    u0 = before.state.u
    fields = (
        transitions.row,
        transitions.block,
        transitions.u,
        transitions.kind,
        transitions.count,
    )

    def append(fields):
        return jax.vmap(lambda b, m0, m1, a, z, r, on: _append(b, m0, m1, a, z, r, on, periodic))(
            fields, mode0, mode1, u0, after.state.u, row, collecting
        )

    fields = jax.lax.cond(
        jnp.any((mode0 != mode1) & collecting[:, None]), append, lambda fields: fields, fields
    )
    return Transitions(*fields)


def record_iteration(transitions: Transitions, stages, periodic: bool) -> Transitions:
    """`transitions` with those of one iteration of `_chunk.py` appended, stage by stage in their
    order. `stages`: the carries before the located commit, before the quiet stage, before the
    trial and after it. A commit's transitions are in the row it commits in (before the row may
    end there), a loading's onsets in the row after its quiet row, a trial's onsets (blocks at
    threshold at the start of its sub-step) in its row."""
    commit, quiet, trial, end = stages
    transitions = record(transitions, commit, quiet, commit.row, commit.phase == COLLECT, periodic)
    transitions = record(transitions, quiet, trial, trial.row, trial.phase == COLLECT, periodic)
    return record(transitions, trial, end, trial.row, trial.phase == COLLECT, periodic)
