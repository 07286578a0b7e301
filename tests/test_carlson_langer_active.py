"""The active-set stepping of long frozen-plate chains (`jaxslip/_integration/_stick_slip/
_active.py`): the same events as the dense stepping of every block and as the independent numba
reference, an overflowing set run again with more slots, and a resumed checkpoint."""

import dataclasses

import numpy as np
import pytest
from carlson_langer_exact import reference
from conftest import resumed_after_kill
from test_carlson_langer_runs import SIGMA, _lattice, _plan

import jaxslip
import jaxslip._simulation._carlson_langer_run as _carlson_langer_run
from jaxslip._simulation import execute_plan

PARAMS = jaxslip.CarlsonLangerParams(l=6.0, alpha=3.0, sigma=SIGMA, nu=0.0)
N = 160  # the active set is used on this chain (the fixture below); by default from 512 blocks
EVENT_FIELDS = ("step_start", "duration", "first_block", "last_block", "n_blocks", "n_points")


@pytest.fixture(autouse=True)
def _active_from_128_blocks(monkeypatch):
    # and 32 slots first (by default 128, which is dense stepping at N < 256)
    monkeypatch.setattr(_carlson_langer_run, "ACTIVE_MIN_BLOCKS", 128)
    monkeypatch.setattr(_carlson_langer_run, "FIRST_CAPACITY", 32)


def _dense(monkeypatch):
    monkeypatch.setattr(_carlson_langer_run, "ACTIVE_MIN_BLOCKS", 10**9)


def _same_runs(a, b, compared=100):
    """The first `compared` events of every member cell for cell, and their moments to rounding.
    Both steppings do the same arithmetic on every slipping block, but XLA fuses (and rounds)
    it differently, and the chain's chaos amplifies the rounding: by the 200th event of a member
    moments differ by 1e-12 to 1e-9, and a few hundred events later a large event takes another
    course. A wrong force, transition or row would show within the first few events."""
    for m in range(a.member.max() + 1):
        ours, theirs = _lattice(_member(a, m)), _lattice(_member(b, m))
        assert len(ours) > compared and len(theirs) > compared
        for x, y in zip(ours[:compared], theirs[:compared]):
            assert x[:5] == y[:5]
            assert abs(x[5] / y[5] - 1) < 1e-9


def _member(run, m):
    keep = run.member == m
    return dataclasses.replace(
        run.events, **{name: getattr(run.events, name)[keep] for name in EVENT_FIELDS + ("moment",)}
    )


def _budget(run):
    """plate work - dissipation - change of stored energy, per unit dissipated."""
    d = run.diagnostics
    return (d["plate_work"] - d["dissipation"] - (d["energy_end"] - d["energy_start"])) / d[
        "dissipation"
    ]


@pytest.fixture(scope="module")
def dense_runs():
    with pytest.MonkeyPatch.context() as patch:
        _dense(patch)
        return {ends: execute_plan(_ring_or_free(ends)) for ends in ("free", "periodic")}


def _ring_or_free(ends, **kwargs):
    plan = _plan(N, PARAMS, seed=4, realizations=3, rows=128, cycles=1.0, burn_cycles=0.5)
    if ends == "periodic":
        chain = dataclasses.replace(plan.chain, boundary=jaxslip.Periodic())
        plan = dataclasses.replace(plan, chain=chain)
    return plan


@pytest.mark.parametrize("ends", ["free", "periodic"])
def test_active_set_gives_the_events_of_the_dense_stepping(dense_runs, ends):
    dense = dense_runs[ends]
    assert np.all(dense.diagnostics["active_capacity"] == 0)
    run = execute_plan(_ring_or_free(ends))
    assert np.all(run.diagnostics["active_capacity"] >= 32)
    assert np.max(run.events.n_blocks) > 20  # large events too
    _same_runs(run, dense)
    # and the energy budget closes as in the dense stepping (`test_carlson_langer_runs.py`:
    # within 0.05 (omega dt)^4 of the dissipation)
    assert np.all(np.abs(_budget(run)) < 0.05 * (73**0.5 * 0.02) ** 4)
    np.testing.assert_allclose(
        np.sum(run.events.moment), np.sum(run.diagnostics["block_travel"]), rtol=1e-10
    )


def test_overflowing_set_runs_the_chunk_again_with_more_slots(dense_runs, monkeypatch):
    # 16 slots cannot hold the large events: their chunks are run again with 32, 64, ...
    # slots; the events are those of the dense stepping all the same.
    monkeypatch.setattr(_carlson_langer_run, "FIRST_CAPACITY", 16)
    run = execute_plan(_ring_or_free("free"))
    assert np.all(run.diagnostics["active_capacity"] >= 32)
    _same_runs(run, dense_runs["free"])


def test_active_set_gives_the_reference_events():
    # As `test_carlson_langer_runs.test_same_events_as_the_reference`, on a chain long enough
    # for the active set: the independent event-driven numba code finds the same events.
    plan = _plan(N, PARAMS, seed=3, cycles=1.2, burn_cycles=0)
    run = execute_plan(plan)
    assert run.diagnostics["active_capacity"][0] >= 32
    ref = reference().simulate(
        N,
        sigma=SIGMA,
        dt=0.02,
        u_init=plan.initial_offsets[0],
        burn_travel=0.0,
        collect_travel=1.2,
        max_events=10**6,
        l=6.0,
        alpha=3.0,
    )
    ours = _lattice(dataclasses.replace(run.events, step_start=run.events.step_start + 1))
    theirs = _lattice(ref.events)
    # every event of the 1.2 plate units (93), of which 7 span several blocks
    assert len(ours) == len(theirs) > 60
    for a, b in zip(ours, theirs):
        assert a[:5] == b[:5]
        assert abs(a[5] / b[5] - 1) < 1e-11
    assert sum(e[3] > e[2] for e in ours) >= 4


def test_resumed_checkpoint_gives_the_same_events(tmp_path, monkeypatch):
    # Killed after the 4th checkpoint, with sets grown past their first capacity (16 slots),
    # the same call resumes with the capacities it had and gives the uninterrupted run's
    # events bit for bit.
    monkeypatch.setattr(_carlson_langer_run, "FIRST_CAPACITY", 16)
    plan = _plan(N, PARAMS, seed=5, realizations=2, rows=64, cycles=1.5, burn_cycles=0.5)
    whole = execute_plan(plan)
    assert np.all(whole.diagnostics["active_capacity"] != 16)  # grown, or dense (0)
    run = resumed_after_kill(plan, tmp_path / "run.ckpt", 4, monkeypatch)
    for name in EVENT_FIELDS + ("moment",):
        np.testing.assert_array_equal(getattr(run.events, name), getattr(whole.events, name))
    np.testing.assert_array_equal(run.final_positions, whole.final_positions)
    np.testing.assert_array_equal(
        run.diagnostics["active_capacity"], whole.diagnostics["active_capacity"]
    )


@pytest.mark.parametrize("n_blocks", [160, 1000])
def test_slot_rows_give_the_words_and_run_sums_of_the_dense_lattice(rng, n_blocks):
    # The active chunk sets the slip words bit by bit from the slots (the dense way: a
    # (rows, N) mask through `pack_bits`; N not a multiple of 64 here, so the last word is
    # partial) and hands over the run sums as slots (`SlotSums`), read where the detector
    # reads the dense array: at any flat index, in several groups of members.
    import jax.numpy as jnp

    from jaxslip._events import SlotSums
    from jaxslip._events._runs import _take_flat
    from jaxslip._integration._recording import pack_bits
    from jaxslip._integration._stick_slip._active_chunk import _words

    chains, rows, capacity = 3, 40, 32
    index = np.full((chains, rows, capacity), n_blocks, np.int32)
    for c in range(chains):
        for r in range(rows):
            k = rng.integers(0, capacity + 1)
            index[c, r, rng.permutation(capacity)[:k]] = rng.choice(n_blocks, k, replace=False)
    cells = (rng.random(index.shape) < 0.7) & (index < n_blocks)
    sums = rng.standard_normal(index.shape)
    mask = np.zeros((chains, rows, n_blocks), bool)
    dense = np.zeros((chains, rows, n_blocks))
    for c, r, k in zip(*np.nonzero(index < n_blocks)):
        mask[c, r, index[c, r, k]] = cells[c, r, k]
        dense[c, r, index[c, r, k]] = sums[c, r, k]
    assert mask.sum() > 100

    words = _words(jnp.asarray(index), jnp.asarray(cells), n_blocks)
    expected = np.moveaxis(np.asarray(pack_bits(jnp.moveaxis(jnp.asarray(mask), 2, 0))), 0, 2)
    np.testing.assert_array_equal(np.asarray(words), expected)

    flat = rng.integers(0, dense.size, 5000)
    flat[:500] = np.flatnonzero(mask)[:500]  # the run ends the detector reads are cells
    slots = SlotSums(index, sums, n_blocks)
    assert slots.shape == dense.shape and slots.size == dense.size
    np.testing.assert_array_equal(slots.take(flat), dense.ravel()[flat])
    groups = [SlotSums(index[:1], sums[:1], n_blocks), SlotSums(index[1:], sums[1:], n_blocks)]
    np.testing.assert_array_equal(_take_flat(groups, flat), dense.ravel()[flat])
