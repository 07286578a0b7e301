"""Validation of benchmarks/carlson_langer/carlson_langer_reference.py (issue 17): the plain event-driven numba
reference for the Carlson-Langer (Burridge-Knopoff) chain, against the closed forms and the exact
piecewise solutions of benchmarks/carlson_langer/carlson_langer_analytics.md, the energy and moment budgets, the
convergence order of event moments, exact rest of stuck blocks, and scipy.ndimage.label on the
saved slip mask. One core, about a minute (most of it numba compiling the engine once)."""

import math

import numpy as np
import pytest
from carlson_langer_exact import exact_event, reference, rk4_slip_tolerance, state_with_forces
from scipy import ndimage
from scipy.optimize import brentq

SIGMA = 0.01


@pytest.fixture(scope="module")
def cl():
    return reference()


# --------------------------------------------------------------------------- single block


@pytest.mark.parametrize("dt", [0.04, 0.02])
@pytest.mark.parametrize("where", ["interior", "end"])
def test_single_block_slip_alpha_zero(cl, dt, where):
    # alpha = 0: constant friction 1 - sigma, the block oscillates about U + sigma / omega^2 and
    # stops after half a period: slip 2 sigma / omega^2, omega^2 = 2 l^2 + 1 (l^2 + 1 at an end).
    l = 6.0
    forces = [0.9, 1.0, 0.9] if where == "interior" else [1.0, 0.9, 0.9]
    omega2 = 2 * l * l + 1 if where == "interior" else l * l + 1
    events, run = cl.single_event_moment(state_with_forces(forces, l), l, 0.0, SIGMA, dt=dt)
    assert len(events) == 1 and events.n_points[0] == events.duration[0]
    expected = 2 * SIGMA / omega2
    assert abs(events.moment[0] / expected - 1) < rk4_slip_tolerance(math.sqrt(omega2), dt)
    # the moment is the slip: the loading moved no block (quiet row)
    assert run.counts["quiet_rows"] == 1 and run.counts["onsets"] == 1


@pytest.mark.parametrize("alpha", [0.3, 0.1, 0.03, 0.01])
def test_single_block_slip_finite_alpha(cl, alpha):
    # Linearized friction phi ~ (1 - sigma) - 2 alpha V: x'' - 2 alpha x' + omega^2 x = sigma,
    # slip (sigma / omega^2)(1 + exp(alpha pi / Omega)), Omega^2 = omega^2 - alpha^2; to first
    # order (2 sigma / omega^2)(1 + alpha pi / (2 omega)). The neglected quadratic part of phi
    # shifts the slip by at most 2 T alpha^2 sigma e^{3 alpha T} omega^2 / Omega^3 (relative),
    # T = pi / Omega (analytics note, section 3).
    l, dt = 6.0, 0.02
    omega2 = 2 * l * l + 1
    Omega = math.sqrt(omega2 - alpha**2)
    T = math.pi / Omega
    events, _ = cl.single_event_moment(
        state_with_forces([0.9, 1.0, 0.9], l), l, alpha, SIGMA, dt=dt
    )
    linear = SIGMA / omega2 * (1 + math.exp(alpha * T))
    bound = 2 * T * alpha**2 * SIGMA * math.exp(3 * alpha * T) * omega2 / Omega**3
    assert abs(events.moment[0] / linear - 1) < bound + rk4_slip_tolerance(math.sqrt(omega2), dt)
    first_order = 2 * SIGMA / omega2 * (1 + alpha * math.pi / (2 * math.sqrt(omega2)))
    assert abs(events.moment[0] / first_order - 1) < 2 * (alpha * T) ** 2  # second order left
    # and the alpha -> 0 limit is approached linearly in alpha
    assert abs(events.moment[0] / (2 * SIGMA / omega2) - 1) < alpha * math.pi / math.sqrt(omega2)


def test_single_block_1989_law(cl):
    # 1989 law, nu > 0: the block starts at f = 1 with zero acceleration and is driven by the
    # plate: x'' - 2 alpha x' + omega^2 x = nu t (phi = 1/(1 + y) linearized), stops at the first
    # zero of x' after t = 0. Closed form in the analytics note (section 4); slip is O(nu).
    l, alpha, nu, dt = 10.0, 2.5, 0.001, 0.01
    omega2 = 2 * l * l + 1
    Omega = math.sqrt(omega2 - alpha**2)
    A = -2 * alpha * nu / omega2**2
    B = -(nu / omega2 + alpha * A) / Omega

    def x(t):
        return (
            nu * t / omega2
            + 2 * alpha * nu / omega2**2
            + math.exp(alpha * t) * (A * math.cos(Omega * t) + B * math.sin(Omega * t))
        )

    def v(t):
        return nu / omega2 + math.exp(alpha * t) * (
            -nu / omega2 * math.cos(Omega * t) + (alpha * B - Omega * A) * math.sin(Omega * t)
        )

    grid = np.linspace(1e-3, 3 * math.pi / Omega, 3000)
    k = int(np.argmax(np.array([v(t) for t in grid]) < 0))
    t_stop = brentq(v, grid[k - 1], grid[k], xtol=1e-15)
    # a chain of 3, middle block most loaded, the others far from threshold
    run = cl.simulate(
        3,
        l,
        alpha,
        law="1989",
        nu=nu,
        dt=dt,
        u_init=state_with_forces([0.5, 0.9, 0.5], l),
        max_events=1,
    )
    assert len(run.events) == 1 and run.events.first_block[0] == run.events.last_block[0] == 1
    assert abs(run.events.moment[0] / x(t_stop) - 1) < 1e-4  # linearization: y = 2 alpha V ~ 1e-5
    assert abs(run.events.duration[0] * dt - t_stop) <= 2 * dt


# ----------------------------------------------------------------------------- few blocks


def test_two_block_chain_closed_forms(cl):
    # Free chain of 2, block 0 at threshold, block 1 a gap g below it (analytics section 2):
    # g = 0: both slip in phase, omega = 1, moment 4 sigma;
    # g > g_c = 2 sigma l^2 / (l^2 + 1): block 0 alone, moment 2 sigma / (l^2 + 1);
    # g -> g_c from below: block 1 starts as block 0 stops, moment -> 4 sigma / (l^2 + 1).
    l, dt = 6.0, 0.02
    gc = 2 * SIGMA * l * l / (l * l + 1)
    cases = [
        (0.0, 4 * SIGMA, 1.0),
        (1.001 * gc, 2 * SIGMA / (l * l + 1), math.sqrt(l * l + 1)),
        (0.9999 * gc, 4 * SIGMA / (l * l + 1), None),
    ]
    for g, expected, omega in cases:
        u0 = state_with_forces([1.0, 1.0 - g], l)
        events, run = cl.single_event_moment(u0, l, 0.0, SIGMA, dt=dt)
        assert len(events) == 1
        if omega is not None:
            assert abs(events.moment[0] / expected - 1) < rk4_slip_tolerance(omega, dt)
            assert run.counts["onsets"] == (2 if g == 0.0 else 1)
        else:
            # the limit formula is reached as g -> g_c; at 1 - 1e-4 the exact value is within 1%
            assert abs(events.moment[0] / expected - 1) < 0.01
            assert run.counts["onsets"] == 2
    # interior pair at threshold together, outer neighbours far below: in phase, each block
    # feels one outer spring and the plate: moment 4 sigma / (l^2 + 1)
    events, _ = cl.single_event_moment(
        state_with_forces([0.5, 1.0, 1.0, 0.5], l), l, 0.0, SIGMA, dt=dt
    )
    assert abs(events.moment[0] / (4 * SIGMA / (l * l + 1)) - 1) < rk4_slip_tolerance(
        math.sqrt(l * l + 1), dt
    )


@pytest.mark.parametrize(
    "forces",
    [
        [1.0, 0.9999],
        [1.0, 0.998],
        [1.0, 0.991],
        [1.0, 0.985],  # 2-block chain, g < g_c
        [0.989, 1.0, 0.95],
        [0.993, 1.0, 0.95],
        [0.995, 1.0, 0.995],  # interior block: trigger?
        [0.994, 1.0, 0.997, 0.96],
        [0.995, 1.0, 0.9985, 0.999, 0.97],
        [0.99, 1.0, 0.997, 0.996, 0.999, 0.98],  # cascades
    ],
    ids=lambda f: "-".join(f"{x:g}" for x in f),
)
def test_few_block_events_against_exact_solution(cl, forces):
    # alpha = 0: every stretch between transitions is linear with constant coefficients, so the
    # exact event is the piecewise modal solution (exact_event). The interior trigger threshold
    # is g_c = 2 sigma l^2 / (2 l^2 + 1) = 0.00986 at l = 6: [0.989, 1, 0.95] is above it (one
    # block slips), [0.993, 1, 0.95] below it on one side, [0.995, 1, 0.995] on both sides (the
    # two neighbours start at the same instant, by symmetry).
    l, dt = 6.0, 0.02
    u0 = state_with_forces(forces, l)
    exact, log = exact_event(u0, l, 0.0, SIGMA)
    events, run = cl.single_event_moment(u0, l, 0.0, SIGMA, dt=dt)
    assert len(events) == 1
    assert run.counts["onsets"] == sum(1 for kind, _ in log if kind == "start") + 1
    assert run.counts["stops"] == sum(1 for kind, _ in log if kind == "stop")
    # 4th order: measured |error| <= 1e-6 relative at dt = 0.02 for all of these
    assert abs(events.moment[0] / exact - 1) < 1e-5


def test_interior_trigger_condition(cl):
    l, dt = 6.0, 0.02
    gc = 2 * SIGMA * l * l / (2 * l * l + 1)
    for factor, blocks in ((1.01, 1), (0.99, 2)):
        events, _ = cl.single_event_moment(
            state_with_forces([0.5, 1.0, 1.0 - factor * gc, 0.5], l), l, 0.0, SIGMA, dt=dt
        )
        assert events.last_block[0] - events.first_block[0] + 1 == blocks


# ---------------------------------------------------------------------------------- budgets


def _budget_error(run):
    d = run.diagnostics
    return d["plate_work"] - d["dissipation"] - (d["energy_end"] - d["energy_start"])


def test_energy_budget_scales_with_dt4(cl):
    # plate work = friction dissipation + change of stored energy (springs + kinetic). RK4
    # integrates the dissipation with the state, the plate work of a loading is exact, so the
    # imbalance is the method's error, O((omega dt)^4) per unit dissipated, omega^2 = 2 l^2 + 1:
    # measured |imbalance| / dissipation = 0.009 (omega dt)^4 (1991, alpha = 3, l = 6, N = 20,
    # dt = 0.04 and 0.02) and 0.002 (omega dt)^4 (1989 law, l = 10); bound 0.05 (omega dt)^4.
    errors = {}
    omega = math.sqrt(2 * 36 + 1)
    for dt in (0.04, 0.02):
        run = cl.simulate(
            20,
            6.0,
            3.0,
            SIGMA,
            dt=dt,
            seed=3,
            burn_travel=1.0,
            collect_travel=10.0,
            max_events=10**6,
        )
        rel = abs(_budget_error(run)) / run.diagnostics["dissipation"]
        assert rel < 0.05 * (omega * dt) ** 4
        errors[dt] = rel
    assert errors[0.04] / errors[0.02] > 6  # about 16, over different (chaotic) trajectories
    # the 1989 law with nu > 0: plate work integrated through the events and the skipped rows
    dt = 0.01
    run = cl.simulate(
        16,
        10.0,
        2.5,
        law="1989",
        nu=0.01,
        dt=dt,
        seed=2,
        burn_travel=1.0,
        collect_travel=5.0,
        max_events=10**6,
    )
    assert len(run.events) > 100
    rel = abs(_budget_error(run)) / run.diagnostics["dissipation"]
    assert rel < 0.05 * (math.sqrt(201) * dt) ** 4


def test_moment_budget(cl):
    # Over a long run every block moves as far as the plate, up to the change of P - U_j (O(1));
    # and every displacement belongs to exactly one event (sum of moments = sum of travels).
    for kw in (
        {"l": 6.0, "alpha": 3.0, "dt": 0.02},
        {"l": 10.0, "alpha": 2.5, "law": "1989", "nu": 0.01, "dt": 0.02},
    ):
        run = cl.simulate(24, seed=5, burn_travel=5.0, collect_travel=200.0, max_events=10**6, **kw)
        travel = run.diagnostics["plate_travel"]
        assert travel >= 200.0
        assert np.all(np.abs(run.block_travel / travel - 1) < 0.03)
        total = run.block_travel.sum()
        assert abs(run.events.moment.sum() / total - 1) < 1e-10
        assert abs(run.events_cl.moment.sum() / total - 1) < 1e-10
        assert np.all(run.events.moment > 0)


# -------------------------------------------------------------------------------- numerics


def test_convergence_order_of_event_moment(cl):
    # One event of a fixed 6-block chain at alpha = 3 (nonlinear friction, 6 onsets, 6 stops),
    # dt halved 4 times: successive differences fall by 2^p with p = 3.8-4.0 (measured 13.6,
    # 14.8, 15.7, 15.5). Stops and onsets taken at step ends instead would give p = 1.
    l = 6.0
    u0 = state_with_forces([0.99, 1.0, 0.997, 0.996, 0.999, 0.98], l)
    moments = []
    for dt in (0.08, 0.04, 0.02, 0.01, 0.005):
        events, run = cl.single_event_moment(u0, l, 3.0, SIGMA, dt=dt)
        assert len(events) == 1 and run.counts["onsets"] == 6
        moments.append(events.moment[0])
    diffs = np.abs(np.diff(moments))
    orders = np.log2(diffs[:-1] / diffs[1:])
    assert np.all(orders[1:] > 3.5) and np.all(orders < 4.5), orders


def test_stuck_blocks_exactly_at_rest(cl):
    run = cl.simulate(
        30, 6.0, 3.0, SIGMA, dt=0.02, seed=4, burn_travel=2.0, max_events=300, record_rows=30_000
    )
    rec = run.record
    assert rec["mask"].shape[0] == run.counts["rows"]
    before = np.vstack([rec["U"][:1] * np.nan, rec["U"][:-1]])
    still = ~rec["mask"][1:]
    assert np.array_equal(rec["U"][1:][still], before[1:][still])  # bitwise, not approximately
    assert np.all(run.V[run.mode == 0] == 0.0)
    moved = rec["dU"][rec["mask"]]
    assert np.all(moved >= 0) and np.mean(moved > 0) > 0.999  # no backward slip (1991 law)


def _scipy_events(rec):
    labels, count = ndimage.label(rec["mask"])  # default structure: 4-connected
    found = ndimage.find_objects(labels)
    out = []
    for k in range(count):
        rows, cols = found[k]
        sub = labels[rows, cols] == k + 1
        out.append(
            (
                rec["step"][rows.start],
                rec["step"][rows.stop - 1] - rec["step"][rows.start] + 1,
                cols.start,
                cols.stop - 1,
                int(sub.sum()),
                float(rec["dU"][rows, cols][sub].sum()),
            )
        )
    out.sort()
    return out


@pytest.mark.parametrize(
    "kw",
    [{"l": 6.0, "alpha": 3.0}, {"l": 10.0, "alpha": 2.5, "law": "1989", "nu": 0.01}],
    ids=["1991", "1989"],
)
def test_detector_against_scipy_label(cl, kw):
    run = cl.simulate(
        40, dt=0.02, seed=6, burn_travel=3.0, max_events=400, record_rows=30_000, **kw
    )
    rec = run.record
    assert len(rec["step"]) < 30_000 and run.counts["truncated"] == 0  # ~12,000 rows used
    reference = _scipy_events(rec)
    ev = run.events
    mine = sorted(
        zip(ev.start_step, ev.duration, ev.first_block, ev.last_block, ev.n_points, ev.moment)
    )
    assert len(mine) == len(reference) > 100
    for a, b in zip(mine, reference):
        assert a[:5] == b[:5]
        assert abs(a[5] - b[5]) <= 1e-12 * max(1.0, b[5])
    assert max(e[3] - e[2] for e in mine) > 5  # multi-block events were exercised


def test_carlson_langer_reading(cl):
    # nu -> 0: a stuck block can only start through a slipping neighbour, so the two readings
    # coincide event for event. nu > 0 (1989 law): loading starts isolated blocks and the
    # readings differ in a few events; both conserve the total moment (test_moment_budget).
    run = cl.simulate(200, 6.0, 3.0, SIGMA, dt=0.02, seed=7, burn_travel=5.0, max_events=3000)
    a, b = run.events.sorted(), run.events_cl.sorted()
    assert len(a) == len(b) >= 3000
    for name in ("start_step", "duration", "first_block", "last_block", "n_points"):
        assert np.array_equal(getattr(a, name), getattr(b, name))
    assert np.allclose(a.moment, b.moment, rtol=1e-12, atol=0)
    run = cl.simulate(
        100,
        10.0,
        2.5,
        law="1989",
        nu=0.01,
        dt=0.02,
        seed=7,
        burn_travel=2.0,
        collect_travel=10.0,
        max_events=10**6,
    )
    n_lat, n_cl = len(run.events), len(run.events_cl)
    assert n_lat != n_cl and abs(n_lat - n_cl) < 0.05 * n_lat


def test_seed_reproduces_and_batch_matches(cl):
    kw = {"n_blocks": 50, "l": 6.0, "alpha": 3.0, "dt": 0.02, "burn_travel": 1.0, "max_events": 500}
    runs = [cl.simulate(seed=s, **kw) for s in (11, 12)]
    again = cl.simulate(seed=11, **kw)
    assert np.array_equal(runs[0].events.moment, again.events.moment)
    batch = cl.simulate_batch([11, 12], **kw)
    for one, other in zip(runs, batch):
        assert np.array_equal(one.events.moment, other.events.moment)
        assert np.array_equal(one.events.n_points, other.events.n_points)
        assert one.diagnostics == other.diagnostics


def test_refuses_1989_law_without_plate_speed(cl):
    with pytest.raises(ValueError, match="nu > 0"):
        cl.simulate(4, 10.0, 2.5, law="1989", nu=0.0)
