r"""One chunk of a frozen-plate run stepped on the active set (`_active.py`): the same rows,
slip summary and carry as `advance_stick_slip`, at a cost per trial of the set's `capacity`
slots instead of the chain's N blocks. The slip summary comes as slots too: the words are set
from them (`_words`), and the run sums stay slots (`StickSlipChunk.sum_blocks`, read on the host
as `_events.SlotSums`).

The loop is `_chunk.py`'s, with the set's upkeep between its stages: a chunk starts from the
whole carry (`activate`), the quiet stage of a loading runs on the whole chain (`active_quiet`),
`rebalance` precedes every trial, and the chunk ends with the whole carry again (`deactivate`),
so that the host, checkpoints and the next chunk see what the dense stepping gives them.

A chain whose set would need more than `capacity` slots stops (`overflow`); the caller runs the
chunk again from the same carry with a larger capacity (`advance_active_growing`).
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._active import activate, active_field, active_quiet, deactivate, rebalance, rebalance_needed
from ._chunk import ITERATIONS_PER_ROW, StickSlipChunk, advance_stick_slip
from ._iteration import commit_located, locate, quiet_needed, trial_stage
from ._state import DONE

# The first capacity, and the chain size from which the active set pays; below it, and once a
# capacity reaches half the chain, the dense stepping runs. Measured (docs/models.md, "Speed"; 1991
# law, l = 6, 2 devices): dense / active wall time, compilation excluded, 0.94 at N = 256 (the
# large events grow the set to 128 slots, half the chain), 1.71 at N = 512, 3.1 at
# N = 1024, 10.6 at N = 4096. Every capacity is a program of its own, compiled once per device
# in 4-7 s: sets started at 32 slots grew to 64 and 128 within a plate unit, and the first
# call of a new process (N = 1024, 4 chains, 1.5 plate units, no compilation cache) took
# 19.2 s, against 9.7 s started at 128 (7.9 s dense); the steady state is within 5 % either way.
FIRST_CAPACITY = 128
MIN_BLOCKS = 512
# Chains whose loading (O(N)) one iteration runs at most.
QUIET_CHAINS = 2


def _write(buffers, emission, quiet, index, n_rows):
    """A chain's emitted row written as its slots (blocks, cells, run sums)."""
    (row, cells, sums, plate), (quiet_row, quiet_plate) = emission, quiet
    out_index, out_cells, out_sums, out_plate = buffers
    row = jnp.where(row < 0, n_rows, row)
    quiet_row = jnp.where(quiet_row < 0, n_rows, quiet_row)
    return (
        out_index.at[row].set(index),
        out_cells.at[row].set(cells),
        out_sums.at[row].set(sums),
        out_plate.at[quiet_row].set(quiet_plate).at[row].set(plate),
    )


def _words(out_index, out_cells, n_blocks: int):
    """The slip words (`pack_bits`'s) of a chunk's rows from its slots, set bit by bit: a block
    holds one slot of a row at most, so the bits added to a word are distinct and their sum is
    their bitwise or. (Through a (rows, N) mask and `pack_bits`, with the dense run sums, this
    took 75 ms a chunk of 512 rows x 2 chains at N = 4096; the words alone with the dense sums
    16 ms.)"""
    n_chains, n_rows, _ = out_index.shape
    n_words = -(-n_blocks // 64)
    chain = jnp.arange(n_chains)[:, None, None]
    row = jnp.arange(n_rows)[None, :, None]
    block = jnp.where(out_index < n_blocks, out_index, n_blocks)
    word = jnp.where(out_cells & (block < n_blocks), block // 64, n_words)
    bit = jnp.left_shift(jnp.uint64(1), (block % 64).astype(jnp.uint64))
    return (
        jnp.zeros((n_chains, n_rows, n_words), jnp.uint64)
        .at[chain, row, word]
        .add(bit, mode="drop")
    )


def _take(tree, who):
    return jax.tree.map(lambda x: x[who], tree)


def _put(tree, who, part):
    return jax.tree.map(lambda x, y: x.at[who].set(y, mode="drop"), tree, part)


@eqx.filter_jit
def advance_active(field, dt, carry, params, targets, n_rows: int, capacity: int, n_valid=None):
    """`(chunk, overflow)`: `advance_stick_slip` with a frozen plate, on active sets of
    `capacity` slots (static; see the module docstring). `overflow` (chains): chains that
    stopped for want of a slot; where any did, the chunk must be run again.

    The loadings of an iteration run on at most `QUIET_CHAINS` chains gathered from the batch
    (they cost O(N) each); a chain that needs one beyond those waits an iteration."""
    dt = jnp.asarray(dt, jnp.float64)
    n_valid = jnp.asarray(n_rows if n_valid is None else n_valid, jnp.int32)
    n_chains, n_blocks = carry.state.u.shape
    n_quiet = min(n_chains, QUIET_CHAINS)
    carry = dataclasses.replace(
        carry, row=jnp.zeros_like(carry.row), sums=jnp.zeros_like(carry.sums)
    )
    ac = jax.vmap(lambda p, c: activate(field, p, c, capacity))(params, carry)
    buffers = (
        jnp.full((n_chains, n_rows + 1, capacity), n_blocks, jnp.int32),
        jnp.zeros((n_chains, n_rows + 1, capacity), bool),
        jnp.zeros((n_chains, n_rows + 1, capacity)),
        jnp.zeros((n_chains, n_rows + 1)),
    )
    limit = ITERATIONS_PER_ROW * n_valid + 16
    no_row = -jnp.ones(n_chains, jnp.int32)
    empty = (
        jnp.zeros((n_chains, capacity), bool),
        jnp.zeros((n_chains, capacity)),
        jnp.zeros(n_chains),
    )

    def pending(ac):
        c = ac.carry
        return (c.phase != DONE) & (c.row < n_valid) & ~ac.overflow

    def loadings(ac, quiet):
        who = jnp.nonzero(quiet, size=n_quiet, fill_value=n_chains)[0]
        take = jnp.minimum(who, n_chains - 1)
        part, (row, _plate) = jax.vmap(lambda p, a, t: active_quiet(field, p, dt, a, t, capacity))(
            _take(params, take), _take(ac, take), _take(targets, take)
        )
        ac = _put(ac, who, part)
        served = jnp.zeros(n_chains, bool).at[who].set(True, mode="drop")
        rows = no_row.at[who].set(row, mode="drop")
        return ac, (rows, ac.carry.state.plate), served

    def body(loop):
        count, ac, buffers = loop
        c = ac.carry
        fields = jax.vmap(lambda a: active_field(field, a))(ac)
        commit, failed, aim = jax.vmap(lambda c: locate(dt, n_valid, c))(c)
        commit = commit & ~ac.overflow
        c, ended, emission_a = jax.lax.cond(
            jnp.any(commit),
            lambda c: jax.vmap(lambda f, c, p, k, e: commit_located(f, p, True, dt, c, k, e))(
                fields, c, params, commit, failed
            ),
            lambda c: (c, jnp.zeros_like(commit), (no_row,) + empty),
            c,
        )
        ac = dataclasses.replace(ac, carry=c)
        quiet = jax.vmap(lambda c, e: quiet_needed(n_valid, c, e))(c, ended) & ~ac.overflow
        ac, emission_q, served = jax.lax.cond(
            jnp.any(quiet),
            loadings,
            lambda ac, q: (ac, (no_row, ac.carry.state.plate), jnp.zeros_like(q)),
            ac,
            quiet,
        )
        skip = ended | ac.overflow | (quiet & ~served)  # no trial in this iteration
        need = jax.vmap(lambda p, a, e: rebalance_needed(field, p, n_valid, a, e))(params, ac, skip)
        ac = jax.lax.cond(
            jnp.any(need),
            lambda ac: jax.vmap(lambda p, a, e: rebalance(field, p, n_valid, a, e))(
                params, ac, skip | ~need
            ),
            lambda ac: ac,
            ac,
        )
        fields = jax.vmap(lambda a: active_field(field, a))(ac)
        c, emission_f = jax.vmap(
            lambda f, c, p, e, a: trial_stage(f, p, True, dt, n_valid, c, e, a)
        )(fields, ac.carry, params, skip, aim)
        ac = dataclasses.replace(ac, carry=c)
        emission = jax.tree.map(
            lambda a, f: jnp.where((ended if a.ndim == 1 else ended[:, None]), a, f),
            emission_a,
            emission_f,
        )
        buffers = jax.vmap(lambda b, e, q, i: _write(b, e, q, i, n_rows))(
            buffers, emission, emission_q, ac.index
        )
        return count + 1, ac, buffers

    loop = (jnp.zeros((), jnp.int32), ac, buffers)
    loop = jax.lax.while_loop(
        lambda loop: jnp.any(pending(loop[1])) & (loop[0] < limit), body, loop
    )
    count, ac, (index, cells, sums, plate) = loop
    words = _words(index[:, :n_rows], cells[:, :n_rows], n_blocks)
    whole = jax.vmap(deactivate)(ac)
    chunk = StickSlipChunk(
        carry=whole,
        slip_words=words,
        run_sums=sums[:, :n_rows],
        sum_blocks=index[:, :n_rows],
        plate=plate[:, :n_rows],
        iterations=count,
        stalled=pending(ac).astype(jnp.int32),
    )
    return chunk, ac.overflow


def advance_active_growing(
    field, dt, carry, params, targets, n_rows: int, capacity: int, n_valid=None
):
    """`(chunk, capacity)`: the chunk on the active set, run again with twice the capacity
    while a chain overflowed, and on the dense stepping once the capacity would reach half the
    chain (the capacity then returned is the chain's size)."""
    n_blocks = carry.state.u.shape[-1]
    while 2 * capacity <= n_blocks:
        chunk, overflow = advance_active(
            field, dt, carry, params, targets, n_rows, capacity, n_valid
        )
        if not np.any(np.asarray(overflow)):
            return chunk, capacity
        capacity *= 2
    return advance_stick_slip(field, True, dt, carry, params, targets, n_rows, n_valid), n_blocks
