r"""One iteration of the stick-slip stepping of ONE chain: at most one RK4 trial.

A chain's work is a sequence of trials (`_trial.py`): each sub-step is first tried whole to the
end of its row; if a transition happened in it, the earliest one is located by further trials
(`_locate.py`), the step is committed to it, the blocks that crossed switch mode, and the rest of
the row is a new sub-step. Written as a loop over rows with an inner loop over sub-steps and an
innermost one over aims, a batch of chains (`jax.vmap`) would run every row at the pace of its
worst chain. So the loops are flattened into a state machine: every iteration, each chain
advances by exactly one trial of its own, whatever it is doing, and a chunk is as many iterations
as its busiest chain needs for its rows (`_chunk.py`).

One iteration of a chain, in order:

1. **Commit a located transition** (a chain locating one whose bracket has converged): the state
   becomes the trial state at the crossed end `b`; crossed stuck blocks start (at rest, in the
   law's direction for their force), crossed slipping blocks stop, and stick if their force is
   in the static range or slip on at once (a restart or, 1989 law, a reversal). If that ends the
   row, the row is emitted and the chain waits for the next iteration.
2. **All blocks stuck at the start of a row**: with `nu = 0` one *quiet row* (no slipping cell,
   so consecutive episodes are separate in the lattice), then the plate moves exactly until the
   most loaded block reaches threshold, `P += 1 - max f` (no time passes), and that block (with
   any other at threshold) starts; with `nu > 0` the `k = floor((1 - ftol - max f)/(nu dt))`
   whole rows before the next onset are skipped exactly, counted as one quiet row. Here, with
   every block stuck, the chain's phase may change (burn-in -> collection -> done, see
   `Targets`).
3. **A trial**: a new sub-step starts stuck blocks at or past threshold (in zero time) and is
   tried whole; a chain locating a transition tries its next aim. Either the trial crossed (the
   bracket is set or shrinks), or the whole sub-step is committed, which ends the row.

A row is emitted with its slip summary: the bits of its slipping cells (a block slips in a row
if it slips during a positive part of it) and the run sums of `_recording.py` (the moment of a
cell is the block's displacement over the row; stuck blocks do not move, so the loading puts
nothing into moments). Chains not collecting emit empty rows.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from ._locate import earliest_root, next_aim
from ._state import BURN, COLLECT, DONE, Bracket, count_index
from ._trial import crossed, event_functions, rk4_trial

TOLERANCE = 1e-13  # of a located transition time, in steps


def _with(module, updates: dict):
    return dataclasses.replace(module, **updates)


def _select(pred, new, old):
    return jax.tree.map(lambda x, y: jnp.where(pred, x, y), new, old)


def _add(counts, name, amount, where):
    return counts.at[count_index(name)].add(jnp.where(where, amount, 0).astype(counts.dtype))


def plate_at(params, state, s, dt, frozen: bool):
    """The plate at time `s` into the current row (`nu (n dt + s)`, or the frozen plate)."""
    if frozen:
        return state.plate
    return params.nu * (state.time_rows.astype(s.dtype) * dt + s)


def _commit(field, params, frozen, dt, c, u1, v1, dissipation, work, g1, span, h, located, f=None):
    """The carry with the sub-step `[s, s + span]` committed and its transitions applied (`f`:
    the spring force there, if known; it only matters for the blocks that switch)."""
    st, law = c.state, field.law
    slipping, collecting = st.mode != 0, c.phase == COLLECT
    fresh = st.fresh & slipping
    s = jnp.where(span == h, dt, c.s + span)
    plate = plate_at(params, st, s, dt, frozen)
    f = field.force(u1, plate, params) if f is None else f
    hit = located & (g1 <= 0) & ~fresh
    onset = hit & ~slipping
    stop = (hit & slipping) | (fresh & (g1 < 0))
    rest = law.mode_at_rest(f).astype(st.mode.dtype)
    mode = jnp.where(onset, law.start_direction(f).astype(st.mode.dtype), st.mode)
    mode = jnp.where(stop, rest, mode)
    new_fresh = jnp.where(fresh & (g1 > 0), False, st.fresh)
    new_fresh = jnp.where(onset, True, jnp.where(stop, rest != 0, new_fresh))
    counts = _add(c.counts, "onsets", jnp.sum(onset), collecting)
    counts = _add(counts, "stops", jnp.sum(stop & (rest == 0)), collecting)
    counts = _add(counts, "restarts", jnp.sum(stop & (rest == st.mode)), collecting)
    counts = _add(counts, "reversals", jnp.sum(stop & (rest != 0) & (rest != st.mode)), collecting)
    state = type(st)(
        u=u1,
        v=jnp.where(onset | stop, 0.0, v1),
        mode=mode,
        fresh=new_fresh,
        plate=plate,
        time_rows=st.time_rows,
    )
    bracket = _with(c.bracket, {"active": jnp.zeros((), bool)})
    return _with(
        c,
        {
            "state": state,
            "s": s,
            "in_row": c.in_row | (onset & (s < dt)),
            "substeps": c.substeps + 1,
            "bracket": bracket,
            "counts": counts,
            "work": c.work + jnp.where(collecting, work, 0.0),
            "dissipation": c.dissipation + jnp.where(collecting, dissipation, 0.0),
        },
    )


def _end_row(params, frozen, dt, c):
    """`(carry, emission)`: the finished row emitted (its row, slipping cells, run sums and
    plate), the next one begun."""
    st, collecting = c.state, c.phase == COLLECT
    cells = c.in_row
    sums = jnp.where(cells, c.sums + (st.u - c.u_row), 0.0)
    n = st.time_rows + 1
    plate = st.plate if frozen else params.nu * (n.astype(c.s.dtype) * dt)
    emission = (c.row, cells & collecting, jnp.where(collecting, sums, 0.0), plate)
    counts = _add(c.counts, "rows", 1, collecting)
    counts = _add(counts, "cells", jnp.sum(cells), collecting)
    counts = counts.at[count_index("max_substeps")].max(
        jnp.where(collecting, c.substeps, 0).astype(counts.dtype)
    )
    state = _with(st, {"plate": plate, "time_rows": n})
    new = _with(
        c,
        {
            "state": state,
            "row": c.row + 1,
            "s": jnp.zeros_like(c.s),
            "sums": sums,
            "substeps": jnp.zeros_like(c.substeps),
            "phase_rows": c.phase_rows + 1,
            "counts": counts,
        },
    )
    return new, emission


def _phase_change(c, targets):
    """At a moment with every block stuck: start collecting, or finish, when the targets are
    reached (plate travel and rows in the phase)."""
    st = c.state
    travel = st.plate - c.phase_plate
    # a target of 0 is no target (a loading may move the plate back by a rounding error)
    start = (
        (c.phase == BURN)
        & ((travel >= targets.burn_travel) | (targets.burn_travel <= 0))
        & (c.phase_rows >= targets.burn_rows)
    )
    finish = (
        (c.phase == COLLECT)
        & ((travel >= targets.collect_travel) | (targets.collect_travel <= 0))
        & (c.phase_rows >= targets.collect_rows)
    )
    zero = jnp.zeros_like(c.work)
    started = _with(
        c,
        {
            "phase": jnp.full_like(c.phase, COLLECT),
            "collect_row": c.row,
            "phase_rows": jnp.zeros_like(c.phase_rows),
            "phase_plate": st.plate,
            "collect_u": st.u,
            "collect_plate": st.plate,
            "work": zero,
            "dissipation": zero,
            "counts": jnp.zeros_like(c.counts),
            "sums": jnp.zeros_like(c.sums),
        },
    )
    c = _select(start, started, c)
    return _with(c, {"phase": jnp.where(finish, DONE, c.phase)})


def _quiet(field, params, frozen, dt, c, targets):
    """`(carry, quiet row?)` of a chain whose blocks are all stuck at the start of a row."""
    st = c.state
    f = field.force(st.u, st.plate, params)
    n_blocks = st.u.shape[0]

    def quiet_row(c, skipped_to=None):
        collecting = c.phase == COLLECT
        counts = _add(c.counts, "rows", 1, collecting)
        counts = _add(counts, "quiet_rows", 1, collecting)
        return _with(
            c,
            {
                "row": c.row + 1,
                "phase_rows": c.phase_rows + 1,
                "sums": jnp.zeros_like(c.sums),
                "counts": counts,
            },
        )

    if frozen:
        c = _phase_change(quiet_row(c), targets)
        loaded = c.phase != DONE
        top = jnp.argmax(f)
        step = 1.0 - f[top]
        collecting = c.phase == COLLECT
        work = step * jnp.sum(st.plate - st.u) + 0.5 * n_blocks * step * step
        plate = st.plate + step
        f2 = field.force(st.u, plate, params)
        starts = loaded & ((jnp.arange(n_blocks) == top) | (field.law.gap(f2) <= 0))
        mode = jnp.where(starts, field.law.start_direction(f2).astype(st.mode.dtype), st.mode)
        state = _with(
            st,
            {"mode": mode, "fresh": st.fresh | starts, "plate": jnp.where(loaded, plate, st.plate)},
        )
        counts = _add(c.counts, "onsets", jnp.sum(starts), collecting)
        c = _with(
            c,
            {
                "state": state,
                "counts": counts,
                "work": c.work + jnp.where(loaded & collecting, work, 0.0),
            },
        )
        return c, jnp.ones((), bool)
    # nu > 0: skip the whole rows before the next onset
    nu = params.nu
    rows = jnp.floor(((1.0 - field.law.ftol) - jnp.max(f)) / (nu * dt))
    skip = rows >= 1
    n = st.time_rows + jnp.where(skip, rows, 0).astype(st.time_rows.dtype)
    plate = nu * (n.astype(dt.dtype) * dt)
    collecting = c.phase == COLLECT
    work = (plate - st.plate) * jnp.sum(st.plate - st.u) + 0.5 * n_blocks * (plate - st.plate) ** 2
    skipped = quiet_row(c)
    skipped = _with(
        skipped,
        {
            "state": _with(st, {"plate": plate, "time_rows": n}),
            "work": c.work + jnp.where(collecting, work, 0.0),
        },
    )
    c = _select(skip, skipped, c)
    return _phase_change(c, targets), skip


def locate(dt, n_valid, c):
    """Stage 1a, for every chain: `(commit?, failed?, aim)` of a chain locating a transition
    (its bracket has converged, or 100 aims were spent; else the next trial's span)."""
    br = c.bracket
    fresh = c.state.fresh & (c.state.mode != 0)
    converged, failed, aim = next_aim(br, earliest_root(br, fresh), TOLERANCE * dt)
    active = (c.phase != DONE) & (c.row < n_valid)
    return active & br.active & (converged | failed), failed & ~converged, aim


def commit_located(field, params, frozen: bool, dt, c, commit, failed):
    """Stage 1b: `(carry, ended?, emission)`: a converged transition committed (and the row
    emitted if that ended it)."""
    br = c.bracket
    done = _commit(
        field,
        params,
        frozen,
        dt,
        c,
        br.ub,
        br.vb,
        br.dissipation_b,
        br.work_b,
        br.gb,
        br.b,
        br.h,
        True,
    )
    done = _with(
        done, {"counts": _add(done.counts, "locate_failures", 1, failed & (c.phase == COLLECT))}
    )
    ended = commit & (done.s == dt)
    finished, emission = _end_row(params, frozen, dt, done)
    row = jnp.where(ended, emission[0], -1)
    return _select(commit, _select(ended, finished, done), c), ended, (row,) + emission[1:]


def quiet_needed(n_valid, c, ended):
    """Stage 2a: whether a chain has every block stuck at the start of a row."""
    active = (c.phase != DONE) & (c.row < n_valid)
    return active & ~ended & ~c.bracket.active & (c.s == 0) & jnp.all(c.state.mode == 0)


def quiet_stage(field, params, frozen: bool, dt, c, targets, quiet):
    """Stage 2b: `(carry, (row, plate))`: a quiet row (or a skip) where `quiet`."""
    row0 = c.row
    after, emitted = _quiet(field, params, frozen, dt, c, targets)
    c = _select(quiet, after, c)
    return c, (jnp.where(quiet & emitted, row0, -1), c.state.plate)


def trial_stage(field, params, frozen: bool, dt, n_valid, c, ended, aim):
    """Stage 3: `(carry, emission)`: one trial of every chain that is still busy (see the
    module docstring), and the row it finished, if any."""
    locating = c.bracket.active
    trial = (c.phase != DONE) & (c.row < n_valid) & ~ended
    st, law = c.state, field.law
    plate0 = plate_at(params, st, c.s, dt, frozen)
    f0 = field.force(st.u, plate0, params)
    starts = trial & ~locating & (st.mode == 0) & (law.gap(f0) <= 0)
    mode = jnp.where(starts, law.start_direction(f0).astype(st.mode.dtype), st.mode)
    st = _with(st, {"mode": mode, "fresh": st.fresh | starts, "v": jnp.where(starts, 0.0, st.v)})
    row_start = trial & ~locating & (c.s == 0)
    in_row = jnp.where(row_start, mode != 0, c.in_row | starts)
    counts = _add(c.counts, "onsets", jnp.sum(starts), c.phase == COLLECT)
    counts = _add(counts, "trials", 1, trial & (c.phase == COLLECT))
    c = _with(
        c,
        {
            "state": st,
            "in_row": in_row,
            "counts": counts,
            "u_row": jnp.where(row_start, st.u, c.u_row),
        },
    )
    fresh = st.fresh & (st.mode != 0)
    g0, gp0 = event_functions(field, params, st.u, st.v, st.mode, plate0, f0)
    span = jnp.where(locating, aim, dt - c.s)
    u1, v1, dissipation, work = rk4_trial(field, params, st.u, st.v, st.mode, plate0, span, frozen)
    f1 = field.force(u1, plate0 + params.nu * span, params)
    g1, gp1 = event_functions(field, params, u1, v1, st.mode, plate0 + params.nu * span, f1)
    hit = jnp.any(crossed(g1, fresh))

    br = c.bracket
    one = jnp.ones((), bool)
    to_b = Bracket(
        active=one,
        a=br.a,
        b=span,
        h=br.h,
        ga=br.ga,
        gpa=br.gpa,
        gb=g1,
        gpb=gp1,
        ub=u1,
        vb=v1,
        dissipation_b=dissipation,
        work_b=work,
        aims=br.aims + 1,
    )
    to_a = _with(br, {"a": span, "ga": g1, "gpa": gp1, "aims": br.aims + 1})
    opened = Bracket(
        active=one,
        a=jnp.zeros_like(span),
        b=span,
        h=span,
        ga=g0,
        gpa=gp0,
        gb=g1,
        gpb=gp1,
        ub=u1,
        vb=v1,
        dissipation_b=dissipation,
        work_b=work,
        aims=jnp.zeros_like(br.aims),
    )
    bracket = _select(locating, _select(hit, to_b, to_a), opened)
    # committed whole, nothing crossed: no block switches, whatever the force at the end
    whole = _commit(
        field, params, frozen, dt, c, u1, v1, dissipation, work, g1, span, span, False, f1
    )
    finished, emission = _end_row(params, frozen, dt, whole)
    stepped = _select(~locating & ~hit, finished, _with(c, {"bracket": bracket}))
    row = jnp.where(trial & ~locating & ~hit, emission[0], -1)
    return _select(trial, stepped, c), (row,) + emission[1:]
