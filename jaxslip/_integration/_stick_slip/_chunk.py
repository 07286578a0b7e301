r"""One chunk of a stick-slip run: `n_rows` rows of the event lattice for a batch of chains.

The iterations of `_iteration.py` run in one `lax.while_loop` until every chain has its
`n_valid` rows (or is done), each iteration `jax.vmap`ped over the chains, so a chain never
waits for another inside a row: a chunk costs as many iterations as its busiest chain needs,
about 1.2-1.7 per row in the literature's runs. The loop's condition is taken over the whole
batch (the loop is not itself vmapped, which would select every buffer of every chain at every
iteration), and each chain writes its finished rows into its own rows of the output: the slip
summary of `_recording.py` (`slip_words`, `run_sums`, read by
`EnsembleEventDetector.push_summary`), and the plate at the end of each row.

With `transitions > 0` (the Carlson-Langer reading of events) the chunk also records every onset
and stop of its collecting chains, up to that many per chain (`_transitions.py`); with 0 (the
lattice reading) nothing of that is compiled, and the chunk is the same computation as without it.

What is compiled: the field (ends and law), whether the plate is frozen (`nu = 0`), the number of
chains, blocks and rows, the transitions' capacity; `dt`, the parameters, the targets and `n_valid`
are runtime values.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, Int

from .._recording import pack_bits
from ._iteration import commit_located, locate, quiet_needed, quiet_stage, trial_stage
from ._state import DONE, StickSlipCarry, Targets
from ._transitions import Transitions, record_iteration

# Iterations a chunk may take per row of its busiest chain before it is declared stalled
# (the literature's runs need 1.2-1.7 on average, at most ~45 for one row).
ITERATIONS_PER_ROW = 64


class StickSlipChunk(eqx.Module):
    """What a stick-slip chunk returns for a batch of chains (leading axis).

    **Fields:** `carry` (to continue from), `slip_words` (chains, rows, words) and `run_sums`
    (chains, rows, blocks): the slip summary; `plate` (chains, rows): the plate at the end of
    each row; `iterations`: the loop's iterations; `stalled`: chains that did not finish their
    rows within `ITERATIONS_PER_ROW` iterations per row; `transitions`: the onsets and stops of
    the collecting chains (`Transitions`), or None when not recorded; `sum_blocks`: None, or
    (chains, rows, slots) when `run_sums` is given as slots (the active set's chunk: the sum
    of slot k goes to block `sum_blocks[..., k]`, N for none; `_events.SlotSums`).
    """

    carry: StickSlipCarry
    slip_words: Int[Array, "chains rows words"]
    run_sums: Float[Array, "chains rows blocks_or_slots"]
    plate: Float[Array, "chains rows"]
    iterations: Int[Array, ""]
    stalled: Int[Array, " chains"]
    transitions: Transitions | None = None
    sum_blocks: Int[Array, "chains rows slots"] | None = None


def _empty_row(c):
    """The (cells, sums, plate) of no row, for every chain."""
    n_chains, n_blocks = c.state.u.shape
    return (
        jnp.zeros((n_chains, n_blocks), bool),
        jnp.zeros((n_chains, n_blocks)),
        jnp.zeros(n_chains),
    )


def _write(buffers, emission, n_rows):
    (row, cells, sums, plate), (quiet_row, quiet_plate) = emission
    words = pack_bits(cells)
    out_words, out_sums, out_plate = buffers
    row = jnp.where(row < 0, n_rows, row)
    quiet_row = jnp.where(quiet_row < 0, n_rows, quiet_row)
    out_plate = out_plate.at[quiet_row].set(quiet_plate)
    return (out_words.at[row].set(words), out_sums.at[row].set(sums), out_plate.at[row].set(plate))


@eqx.filter_jit
def advance_stick_slip(
    field,
    frozen: bool,
    dt,
    carry: StickSlipCarry,
    params,
    targets: Targets,
    n_rows: int,
    n_valid=None,
    transitions: int = 0,
) -> StickSlipChunk:
    """Run `n_valid` (default `n_rows`) rows of every chain (leading axis of `carry`, `params`,
    `targets`); `frozen`, `n_rows` and `transitions` (the capacity of the transitions' buffer per
    chain; 0: none recorded) are static (see the module docstring). Pass `dt` as an array:
    `eqx.filter_jit` takes a Python float as static and compiles once per value."""
    dt = jnp.asarray(dt, jnp.float64)
    n_valid = jnp.asarray(n_rows if n_valid is None else n_valid, jnp.int32)
    n_chains, n_blocks = carry.state.u.shape
    n_words = -(-n_blocks // 64)
    carry = dataclasses.replace(
        carry, row=jnp.zeros_like(carry.row), sums=jnp.zeros_like(carry.sums)
    )
    buffers = (
        jnp.zeros((n_chains, n_rows + 1, n_words), jnp.uint64),
        jnp.zeros((n_chains, n_rows + 1, n_blocks)),
        jnp.zeros((n_chains, n_rows + 1)),
    )
    limit = ITERATIONS_PER_ROW * n_valid + 16

    def pending(c):
        return (c.phase != DONE) & (c.row < n_valid)

    def cond(loop):
        count, c = loop[:2]
        return jnp.any(pending(c)) & (count < limit)

    def lanes(fn, *args):
        return jax.vmap(fn)(*args)

    def body(loop):
        count, c, buffers = loop[:3]
        c_commit = c
        commit, failed, aim = lanes(lambda c: locate(dt, n_valid, c), c)
        # Stages a chain needs in some iterations only run when one chain needs them (the loop
        # is outside vmap, so these are real branches): most iterations commit nothing located
        # and load nothing.
        no_row = -jnp.ones_like(c.row)
        skipped_a = (c, jnp.zeros_like(commit), (no_row,) + _empty_row(c))
        c, ended, emission_a = jax.lax.cond(
            jnp.any(commit),
            lambda c: lanes(
                lambda c, p, k, f: commit_located(field, p, frozen, dt, c, k, f),
                c,
                params,
                commit,
                failed,
            ),
            lambda c: skipped_a,
            c,
        )
        c_quiet = c
        quiet = lanes(lambda c, e: quiet_needed(n_valid, c, e), c, ended)
        c, emission_q = jax.lax.cond(
            jnp.any(quiet),
            lambda c: lanes(
                lambda c, p, t, q: quiet_stage(field, p, frozen, dt, c, t, q),
                c,
                params,
                targets,
                quiet,
            ),
            lambda c: (c, (no_row, c.state.plate)),
            c,
        )
        c_trial = c
        c, emission_f = lanes(
            lambda c, p, e, a: trial_stage(field, p, frozen, dt, n_valid, c, e, a),
            c,
            params,
            ended,
            aim,
        )
        emission = jax.tree.map(
            lambda a, f: jnp.where((ended if a.ndim == 1 else ended[:, None]), a, f),
            emission_a,
            emission_f,
        )
        buffers = jax.vmap(lambda b, e, q: _write(b, (e, q), n_rows))(buffers, emission, emission_q)
        if not transitions:
            return count + 1, c, buffers
        return (
            count + 1,
            c,
            buffers,
            record_iteration(loop[3], (c_commit, c_quiet, c_trial, c), field.periodic),
        )

    loop: tuple = (jnp.zeros((), jnp.int32), carry, buffers)  # (+ the transitions, if kept)
    if transitions:
        loop += (Transitions.empty(n_chains, transitions),)
    loop = jax.lax.while_loop(cond, body, loop)
    count, carry, (words, sums, plate) = loop[:3]
    return StickSlipChunk(
        carry=carry,
        slip_words=words[:, :n_rows],
        run_sums=sums[:, :n_rows],
        plate=plate[:, :n_rows],
        iterations=count,
        stalled=pending(carry).astype(jnp.int32),
        transitions=loop[3] if transitions else None,
    )
