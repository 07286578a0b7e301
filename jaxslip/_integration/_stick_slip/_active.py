r"""The active set of a long chain with a frozen plate (`nu -> 0`): step the few blocks that
can move, not all N.

With the plate frozen during an event, a stuck block's force changes only when a neighbour moves.
So within an event only the *ready* blocks (slipping, or stuck at threshold and about to start)
and their nearest neighbours (which a ready block can set off) need a trial; every other block
is at rest and stays so, and it only enters the others' forces as a fixed displacement. A row of
the 1991 law at l = 6 has about 6 such blocks of N = 256 (99% of rows at most 37, the largest
seen 66), and the system-size events that dominate the work are pulses of about 8 slipping blocks
crossing the chain. This is the event-driven reference's algorithm in fixed shapes.

The active set is `capacity` *slots* (static) holding a block each, or none. `ActiveCarry` holds
the slots as a `StickSlipCarry` of `capacity` blocks (so the iterations of `_iteration.py` run on
them unchanged), the block of each slot, the slot of each block, and the displacements of the
blocks outside the set. `ActiveField` gives the slots the forces of the whole chain: a slot's
neighbour is another slot, a fixed displacement outside the set, or a free end; an empty slot
feels no force (its gap to threshold is that of `f = 0`, so it never starts).

The set changes at three moments, all outside an RK4 trial and never while a transition is being
located (`rebalance`, before each trial; `activate`, at a chunk's start and after a loading):
- **grow**: a neighbour outside the set of a ready block joins it (at rest, where it is);
- **shrink**, at the start of a row only (the finished row's cells and run sums have been
  emitted): a stuck block that is not ready and has no ready neighbour leaves it, its
  displacement written back;
- **a loading** (every block stuck, `_quiet`): the set is written back and the quiet stage runs
  on the whole chain (the plate moves until the most loaded of all N blocks reaches threshold);
  the blocks that start, with their neighbours, are the new set.
If a grow finds no free slot, the chain stops with `overflow` set and the host runs the chunk
again with twice the capacity (`_active_chunk.py`): nothing is dropped.

Every slot computes exactly what the dense stepping computes for its block (the same force
expression from the same neighbour values, the same transitions), so the trajectory is the same
to the last bit; only sums over blocks (the friction dissipation) are added in another order.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, Int

from ..._model import AbstractStickSlipField
from ._iteration import quiet_stage
from ._state import DONE, StickSlipCarry

# The per-block fields of `StickSlipCarry` (and of its state and bracket), by path.
_STATE_BLOCKS = ("u", "v", "mode", "fresh")
_CARRY_BLOCKS = ("in_row", "u_row", "sums", "collect_u")
_BRACKET_BLOCKS = ("ga", "gpa", "gb", "gpb", "ub", "vb")


def _neighbours(index, n_blocks: int, periodic: bool):
    """`(left block, right block, left end?, right end?)` of blocks `index` (valid ones)."""
    if periodic:
        no = jnp.zeros(index.shape, bool)
        return (index - 1) % n_blocks, (index + 1) % n_blocks, no, no
    return (
        jnp.maximum(index - 1, 0),
        jnp.minimum(index + 1, n_blocks - 1),
        index == 0,
        index == n_blocks - 1,
    )


class ActiveField(eqx.Module):
    """The equations of motion of the slots of one chain's active set (see the module
    docstring): `base` (the chain's field, nearest-neighbour form) and, per slot, whether it
    holds a block (`used`), the slot of its left / right neighbour (-1: outside the set, then
    `left_u` / `right_u` is the neighbour's fixed displacement), and whether it has none (a free
    end)."""

    base: AbstractStickSlipField
    used: Bool[Array, " slots"]
    left_slot: Int[Array, " slots"]
    right_slot: Int[Array, " slots"]
    left_u: Float[Array, " slots"]
    right_u: Float[Array, " slots"]
    left_end: Bool[Array, " slots"]
    right_end: Bool[Array, " slots"]

    @property
    def law(self):
        return self.base.law

    @property
    def periodic(self):
        return self.base.periodic

    def _differences(self, x, left_outside, right_outside):
        left = jnp.where(self.left_slot >= 0, x[jnp.maximum(self.left_slot, 0)], left_outside)
        right = jnp.where(self.right_slot >= 0, x[jnp.maximum(self.right_slot, 0)], right_outside)
        return (jnp.where(self.left_end, 0.0, left - x), jnp.where(self.right_end, 0.0, right - x))

    def force(self, u, plate, params):
        f = self.base.coupled_force(
            *self._differences(u, self.left_u, self.right_u), u, plate, params
        )
        return jnp.where(self.used, f, 0.0)

    def friction(self, v, mode, params):
        return self.base.friction(v, mode, params)

    def acceleration(self, u, v, plate, mode, params):
        return self.base.acceleration_at(self.force(u, plate, params), v, mode, params)

    def force_rate(self, v, params):
        # blocks outside the set are at rest
        return self.base.coupled_force_rate(*self._differences(v, 0.0, 0.0), params)


class ActiveCarry(eqx.Module):
    """One chain's state in the active-set stepping (see the module docstring).

    **Fields:** `carry` (the slots, as a `StickSlipCarry` of `capacity` blocks), `index` (the
    block of each slot, N where empty), `slot` (the slot of each block, -1 outside the set), `u`
    (the displacements of the blocks outside the set; stale inside it), `collect_u` (the
    displacements at the start of collection), `overflow` (a grow found no free slot).
    """

    carry: StickSlipCarry
    index: Int[Array, " slots"]
    slot: Int[Array, " blocks"]
    u: Float[Array, " blocks"]
    collect_u: Float[Array, " blocks"]
    overflow: Bool[Array, ""]


def active_field(base, ac: ActiveCarry) -> ActiveField:
    """The `ActiveField` of a chain's current set."""
    n = ac.u.shape[0]
    used = ac.index < n
    index = jnp.minimum(ac.index, n - 1)
    left, right, left_end, right_end = _neighbours(index, n, base.periodic)
    return ActiveField(
        base=base,
        used=used,
        left_slot=jnp.where(used & ~left_end, ac.slot[left], -1),
        right_slot=jnp.where(used & ~right_end, ac.slot[right], -1),
        left_u=ac.u[left],
        right_u=ac.u[right],
        left_end=left_end,
        right_end=right_end,
    )


def _map_blocks(carry: StickSlipCarry, fn) -> StickSlipCarry:
    """`carry` with `fn(name, array)` applied to each of its per-block arrays."""
    state = dataclasses.replace(
        carry.state, **{k: fn(k, getattr(carry.state, k)) for k in _STATE_BLOCKS}
    )
    bracket = dataclasses.replace(
        carry.bracket, **{k: fn(k, getattr(carry.bracket, k)) for k in _BRACKET_BLOCKS}
    )
    return dataclasses.replace(
        carry, state=state, bracket=bracket, **{k: fn(k, getattr(carry, k)) for k in _CARRY_BLOCKS}
    )


def _ready(field, params, carry: StickSlipCarry):
    """Blocks that slip, or are stuck at threshold (they start at the next trial)."""
    st = carry.state
    f = field.force(st.u, st.plate, params)
    return (st.mode != 0) | (field.law.gap(f) <= 0)


def activate(base, params, carry: StickSlipCarry, capacity: int) -> ActiveCarry:
    """The active set of one chain given whole (at the start of a row, nothing being
    located): its ready blocks and their neighbours."""
    n = carry.state.u.shape[0]
    ready = _ready(base, params, carry)
    blocks = jnp.arange(n)
    left, right, left_end, right_end = _neighbours(blocks, n, base.periodic)
    member = ready | (ready[left] & ~left_end) | (ready[right] & ~right_end)
    overflow = jnp.sum(member) > capacity
    index = jnp.nonzero(member, size=capacity, fill_value=n)[0].astype(jnp.int32)
    slot = (
        jnp.full(n, -1, jnp.int32).at[index].set(jnp.arange(capacity, dtype=jnp.int32), mode="drop")
    )
    used = index < n
    take = jnp.minimum(index, n - 1)

    def gather(name, x):
        if name in _BRACKET_BLOCKS or name == "sums":
            return jnp.zeros(capacity, x.dtype)
        return jnp.where(used, x[take], jnp.zeros((), x.dtype))

    slots = _map_blocks(carry, gather)
    return ActiveCarry(
        carry=slots,
        index=index,
        slot=slot,
        u=carry.state.u,
        collect_u=carry.collect_u,
        overflow=overflow,
    )


def deactivate(ac: ActiveCarry) -> StickSlipCarry:
    """One chain's carry given whole again (the bracket's arrays are zero: call it where
    nothing is being located)."""
    n = ac.u.shape[0]

    def scatter(name, x):
        if name == "collect_u":
            return ac.collect_u
        if name in ("u", "u_row"):
            base = ac.u
        else:
            base = jnp.zeros(n, x.dtype)
        return base.at[ac.index].set(x, mode="drop")

    return _map_blocks(ac.carry, scatter)


def active_quiet(base, params, dt, ac: ActiveCarry, targets, capacity: int):
    """The quiet stage (`_iteration.quiet_stage`) of a chain whose slots are all stuck, on the
    whole chain, and its new active set: `(carry, (row, plate))` as `quiet_stage`. The stage
    reads the displacements of all blocks (all stuck: no velocities) and writes the modes of
    those that start; everything else of the slots passes through it."""
    st, n = ac.carry.state, ac.u.shape[0]
    u = ac.u.at[ac.index].set(st.u, mode="drop")
    whole = dataclasses.replace(
        ac.carry,
        collect_u=ac.collect_u,
        state=dataclasses.replace(
            st, u=u, mode=jnp.zeros(n, st.mode.dtype), fresh=jnp.zeros(n, bool)
        ),
    )
    after, emission = quiet_stage(base, params, True, dt, whole, targets, jnp.ones((), bool))
    started = after.state.mode != 0
    left, right, left_end, right_end = _neighbours(jnp.arange(n), n, base.periodic)
    member = started | (started[left] & ~left_end) | (started[right] & ~right_end)
    index = jnp.nonzero(member, size=capacity, fill_value=n)[0].astype(jnp.int32)
    used, take = index < n, jnp.minimum(index, n - 1)
    slot = (
        jnp.full(n, -1, jnp.int32).at[index].set(jnp.arange(capacity, dtype=jnp.int32), mode="drop")
    )
    u_slots = jnp.where(used, u[take], 0.0)
    state = dataclasses.replace(
        after.state,
        u=u_slots,
        v=jnp.zeros(capacity),
        mode=jnp.where(used, after.state.mode[take], 0).astype(st.mode.dtype),
        fresh=jnp.where(used, after.state.fresh[take], False),
    )
    slots = dataclasses.replace(
        after,
        state=state,
        in_row=jnp.zeros(capacity, bool),
        u_row=u_slots,
        sums=jnp.zeros(capacity),
        collect_u=jnp.zeros(capacity),
    )
    return ActiveCarry(
        carry=slots,
        index=index,
        slot=slot,
        u=u,
        collect_u=after.collect_u,
        overflow=ac.overflow | (jnp.sum(member) > capacity),
    ), emission


def _candidates(base, params, n_valid, ac: ActiveCarry, ended):
    """`(field, active?, ready, need_left, need_right, shrink?)` of a chain before a trial."""
    c = ac.carry
    field = active_field(base, ac)
    active = (c.phase != DONE) & (c.row < n_valid) & ~ended & ~c.bracket.active & ~ac.overflow
    ready = field.used & _ready(field, params, c)
    need_right = active & ready & ~field.right_end & (field.right_slot < 0)
    need_left = active & ready & ~field.left_end & (field.left_slot < 0)
    # Shrinking is lazy: at a row start, once more than half the slots are taken.
    shrink = active & (c.s == 0) & (2 * jnp.sum(field.used) > ac.index.shape[0])
    return field, active, ready, need_left, need_right, shrink


def rebalance_needed(base, params, n_valid, ac: ActiveCarry, ended):
    """Whether `rebalance` would change a chain's set."""
    _, _, _, need_left, need_right, shrink = _candidates(base, params, n_valid, ac, ended)
    return jnp.any(need_left | need_right) | shrink


def rebalance(base, params, n_valid, ac: ActiveCarry, ended) -> ActiveCarry:
    """Before a trial: shrink the set (at a row start, once more than half full) and grow it
    (see the module docstring).
    Not while a transition is being located, nor for a chain that ended a row this iteration
    (it makes no trial)."""
    c = ac.carry
    st = c.state
    n, capacity = ac.u.shape[0], ac.index.shape[0]
    field, _active, ready, need_left, need_right, shrink = _candidates(
        base, params, n_valid, ac, ended
    )
    used = field.used
    left_ready = (field.left_slot >= 0) & ready[jnp.maximum(field.left_slot, 0)]
    right_ready = (field.right_slot >= 0) & ready[jnp.maximum(field.right_slot, 0)]
    drop = shrink & used & ~ready & ~left_ready & ~right_ready
    gone = jnp.where(drop, ac.index, n)
    u_outside = ac.u.at[gone].set(st.u, mode="drop")
    slot = ac.slot.at[gone].set(-1, mode="drop")
    index = jnp.where(drop, n, ac.index)

    # Grow: the neighbours outside the set of ready blocks (dropped blocks are not ready and
    # have no ready neighbour, so a ready block's neighbours are what they were).
    index_ok = jnp.minimum(ac.index, n - 1)
    left, right, _, _ = _neighbours(index_ok, n, base.periodic)
    # A block between two ready blocks is asked for twice: keep the request of its left one.
    left_of_wanted = _neighbours(left, n, base.periodic)[0]
    asker = slot[left_of_wanted]
    twice = (asker >= 0) & need_right[jnp.maximum(asker, 0)] & (left_of_wanted != index_ok)
    requests = jnp.concatenate(
        [jnp.where(need_right, right, n), jnp.where(need_left & ~twice, left, n)]
    )
    wanted = requests < n
    rank = jnp.cumsum(wanted) - 1
    empty = index >= n
    free = jnp.nonzero(empty, size=capacity, fill_value=capacity)[0]
    n_free = jnp.sum(empty)
    overflow = ac.overflow | (jnp.sum(wanted) > n_free)
    target = jnp.where(wanted & (rank < n_free), free[jnp.clip(rank, 0, capacity - 1)], capacity)
    index = index.at[target].set(requests.astype(index.dtype), mode="drop")
    slot = slot.at[jnp.where(target < capacity, requests, n)].set(
        target.astype(slot.dtype), mode="drop"
    )

    new = (index < n) & ~(used & ~drop)
    reset = new | drop
    u_new = u_outside[jnp.minimum(index, n - 1)]
    state = dataclasses.replace(
        st,
        u=jnp.where(new, u_new, st.u),
        v=jnp.where(reset, 0.0, st.v),
        mode=jnp.where(reset, 0, st.mode),
        fresh=jnp.where(reset, False, st.fresh),
    )
    c = dataclasses.replace(
        c,
        state=state,
        in_row=jnp.where(reset, False, c.in_row),
        u_row=jnp.where(new, u_new, c.u_row),
        sums=jnp.where(reset, 0.0, c.sums),
    )
    return ActiveCarry(
        carry=c, index=index, slot=slot, u=u_outside, collect_u=ac.collect_u, overflow=overflow
    )
