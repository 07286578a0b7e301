"""Runs of the Carlson-Langer chain in jaxslip (issue 17): the same events as the independent
numba reference (benchmarks/carlson_langer/carlson_langer_reference.py) on short runs of both laws, the energy
and moment budgets, stuck blocks exactly at rest, a batch equal to separate runs, and bad input
refused with one clear line."""

import dataclasses
import math

import jax
import numpy as np
import pytest
from carlson_langer_exact import reference

import jaxslip
from jaxslip._integration import StickSlipCarry, StickSlipState, Targets, advance_stick_slip
from jaxslip._model import CarlsonLangerField
from jaxslip._simulation import execute_plan

SIGMA = 0.01


def _plan(n_blocks, params, *, seed=0, realizations=1, dt=0.02, rows=256, **length):
    chain = jaxslip.Chain(n_blocks=n_blocks, initial=jaxslip.RandomOffsets(0.002))
    return jaxslip.make_plan(
        params,
        chain,
        seed=seed,
        realizations=realizations,
        integrator=jaxslip.Integrator(dt=dt, chunk_samples=rows),
        **length,
    )


def _lattice(events):
    start = events.step_start if hasattr(events, "step_start") else events.start_step
    rows = zip(
        start,
        events.duration,
        events.first_block,
        events.last_block,
        events.n_points,
        events.moment,
    )
    return sorted(tuple(int(x) for x in row[:5]) + (float(row[5]),) for row in rows)


@pytest.mark.parametrize("law, travel, compared", [("1991", 2.2, 40), ("1989", 5.0, 150)])
def test_same_events_as_the_reference(law, travel, compared):
    # The same initial displacements in both codes: the events agree cell for cell (start,
    # duration, blocks, points) and in moment to rounding, until chaos has amplified the
    # rounding differences (after 55 events of the 1991 law and 215 of the 1989 law here).
    if law == "1991":
        params = jaxslip.CarlsonLangerParams(l=6.0, alpha=3.0, sigma=SIGMA, nu=0.0)
        kwargs = {"l": 6.0, "alpha": 3.0}
    else:
        params = jaxslip.CarlsonLangerParams(l=10.0, alpha=2.5, nu=0.01, law=jaxslip.Law1989())
        kwargs = {"l": 10.0, "alpha": 2.5, "law": "1989", "nu": 0.01}
    # (the first loading moves the plate by about 0.97, from the small initial forces)
    plan = _plan(40, params, seed=3, cycles=travel, burn_cycles=0)
    run = execute_plan(plan)
    ref = reference().simulate(
        40,
        sigma=SIGMA,
        dt=0.02,
        u_init=plan.initial_offsets[0],
        burn_travel=0.0,
        collect_travel=travel,
        max_events=10**6,
        **kwargs,
    )
    # jaxslip counts lattice rows from the first collected one, the reference rows of time from
    # t = 0 (skipped rows included): compare start times, from the plate at each event's start
    start = np.rint(run.diagnostics["event_plate"] / (0.01 * 0.02)).astype(np.int64)
    if law == "1991":  # the frozen plate: rows, and the reference's first one is quiet
        start = run.events.step_start + 1
    ours = _lattice(dataclasses.replace(run.events, step_start=start))
    theirs = _lattice(ref.events)
    assert len(ours) > compared and len(theirs) > compared
    for a, b in zip(ours[:compared], theirs[:compared]):
        assert a[:5] == b[:5]
        assert abs(a[5] / b[5] - 1) < 1e-11
    assert sum(e[3] > e[2] for e in ours[:compared]) >= 4  # events of several blocks too


def _budget_error(run):
    d = run.diagnostics
    return d["plate_work"] - d["dissipation"] - (d["energy_end"] - d["energy_start"])


def test_energy_budget_scales_with_dt4():
    # plate work = friction dissipation + change of stored energy: the imbalance is the method's
    # error, O((omega dt)^4) per unit dissipated (the reference: 0.009 (omega dt)^4 for the 1991
    # law, 0.002 for 1989); bound 0.05 (omega dt)^4, and at least 6x smaller per halving.
    omega = math.sqrt(2 * 36 + 1)
    params = jaxslip.CarlsonLangerParams(l=6.0, alpha=3.0, sigma=SIGMA, nu=0.0)
    errors = {}
    for dt in (0.04, 0.02):
        run = execute_plan(_plan(20, params, seed=3, dt=dt, cycles=6.0, burn_cycles=1.0))
        rel = abs(_budget_error(run)[0]) / run.diagnostics["dissipation"][0]
        assert rel < 0.05 * (omega * dt) ** 4
        errors[dt] = rel
    assert errors[0.04] / errors[0.02] > 6
    dt = 0.01
    params = jaxslip.CarlsonLangerParams(l=10.0, alpha=2.5, nu=0.01, law=jaxslip.Law1989())
    run = execute_plan(_plan(16, params, seed=2, dt=dt, cycles=3.0, burn_cycles=1.0))
    assert len(run.events) > 100
    rel = abs(_budget_error(run)[0]) / run.diagnostics["dissipation"][0]
    assert rel < 0.05 * (math.sqrt(201) * dt) ** 4


@pytest.mark.parametrize("law", ["1991", "1989"])
def test_moment_budget(law):
    # Over a long run each block moves as far as the plate (up to the O(1) change of P - U_j),
    # and every displacement is inside exactly one event: sum of moments = sum of travels.
    if law == "1991":
        params = jaxslip.CarlsonLangerParams(l=6.0, alpha=3.0, sigma=SIGMA, nu=0.0)
    else:
        params = jaxslip.CarlsonLangerParams(l=10.0, alpha=2.5, nu=0.01, law=jaxslip.Law1989())
    run = execute_plan(_plan(24, params, seed=5, cycles=100.0, burn_cycles=5.0, rows=1024))
    d = run.diagnostics
    travel = d["plate_travel"][0]
    assert travel >= 100.0
    assert np.all(np.abs(d["block_travel"][0] / travel - 1) < 0.05)
    assert abs(run.events.moment.sum() / d["block_travel"][0].sum() - 1) < 1e-10
    assert np.all(run.events.moment > 0 if law == "1991" else run.events.moment != 0)
    assert np.all(d["final_mode"] == 0)  # it ended between events


def test_stuck_blocks_exactly_at_rest():
    # One row per chunk: between two rows a block with no slipping cell did not move, bitwise.
    n = 30
    field = CarlsonLangerField(periodic=False, law=jaxslip.Law1991())
    params = jaxslip.CarlsonLangerParams(
        l=np.full(1, 6.0), alpha=np.full(1, 3.0), sigma=np.full(1, SIGMA), nu=np.zeros(1)
    )
    u0 = -1e-3 * np.random.default_rng(4).random((1, n))
    carry = jax.vmap(StickSlipCarry.start)(StickSlipState.at_rest(u0))
    targets = Targets.of(0.0, 0, 1e9, 0, 1)
    moved = still = 0
    u = np.asarray(carry.state.u[0])
    for _ in range(600):
        out = advance_stick_slip(field, True, 0.02, carry, params, targets, 1)
        carry = out.carry
        cells = np.unpackbits(np.asarray(out.slip_words[0, 0]).view(np.uint8), bitorder="little")[
            :n
        ].astype(bool)
        u_new = np.asarray(carry.state.u[0])
        assert np.array_equal(u_new[~cells], u[~cells])  # bitwise, not approximately
        assert np.all(u_new[cells] >= u[cells])  # no backward slip (1991 law)
        moved += cells.sum()
        still += (~cells).sum()
        stuck = np.asarray(carry.state.mode[0]) == 0
        assert np.all(np.asarray(carry.state.v[0])[stuck] == 0.0)
        u = u_new
    assert moved > 200 and still > 1000


def test_batch_equals_separate_runs():
    # Members of a batch (2 parameter sets x 2 realizations, vmapped, split over the devices)
    # run as they would alone: the same events (XLA's code for another batch width may round
    # sums differently: moments agree to 1e-12, measured 4e-14).
    params = jaxslip.CarlsonLangerParams(l=np.array([6.0, 8.0]), alpha=3.0, sigma=SIGMA, nu=0.0)
    length = {"cycles": 0.5, "burn_cycles": 0.5}
    batch = execute_plan(_plan(16, params, seed=7, realizations=2, **length))
    for p in range(2):
        for r in range(2):
            one = _plan(16, params.member(p), seed=7, realizations=2, **length)
            one = dataclasses.replace(one, initial_offsets=one.initial_offsets[r : r + 1])
            alone = execute_plan(one)
            mine = batch.events_of(2 * p + r)
            assert len(mine) == len(alone.events) > 10
            np.testing.assert_allclose(mine.moment, alone.events.moment, rtol=1e-12, atol=0)
            for name in ("step_start", "duration", "first_block", "last_block", "n_points"):
                assert np.array_equal(getattr(mine, name), getattr(alone.events, name))
            np.testing.assert_allclose(
                batch.diagnostics["dissipation"][2 * p + r],
                alone.diagnostics["dissipation"][0],
                rtol=1e-12,
            )
    assert not np.allclose(batch.final_positions[0], batch.final_positions[2], atol=1e-6)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"sigma": 1.5}, "sigma=1.5 .* must be inside \\(0, 1\\)"),
        ({"sigma": 0.0}, "must be inside \\(0, 1\\)"),
        ({"alpha": -1.0}, "alpha=-1.0 .* must be non-negative"),
        ({"l": -6.0}, "l=-6.0 .* must be non-negative"),
        ({"nu": -0.01}, "nu=-0.01 .* must be non-negative"),
        ({"nu": 0.0, "law": jaxslip.Law1989()}, "1989 law needs a moving plate, nu > 0"),
    ],
)
def test_bad_parameters_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        jaxslip.CarlsonLangerParams(**kwargs)


def test_bad_runs_are_refused():
    params = jaxslip.CarlsonLangerParams()
    with pytest.raises(ValueError, match="uniform initial state"):
        jaxslip.make_plan(params, jaxslip.Chain(n_blocks=8), cycles=1.0)
    with pytest.raises(ValueError, match="give the run length"):
        jaxslip.make_plan(params)
    with pytest.raises(ValueError, match="float64"):
        jaxslip.make_plan(params, cycles=1.0, integrator=jaxslip.Integrator(dtype=np.float32))
    with pytest.raises(ValueError, match="stability limit"):
        jaxslip.make_plan(params, cycles=1.0, integrator=jaxslip.Integrator(dt=0.5))


def test_another_step_size_compiles_nothing():
    # dt is a runtime value of the stick-slip chunk: a run at a second dt reuses the program of
    # the first (a Python float passed to eqx.filter_jit would compile once per value).
    from test_compilation import CompileCounter

    params = jaxslip.CarlsonLangerParams()
    chain = jaxslip.Chain(n_blocks=12, initial=jaxslip.RandomOffsets(0.002))

    def run(dt):
        return jaxslip.simulate(
            params,
            chain,
            cycles=0.3,
            burn_cycles=0.7,
            seed=2,
            integrator=jaxslip.Integrator(dt=dt, chunk_samples=64),
        )

    first = run(0.02)
    with CompileCounter() as counter:
        second = run(0.015)
    assert counter.count == 0
    assert len(first.events) > 0 and len(second.events) > 0
