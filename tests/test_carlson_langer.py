"""The Carlson-Langer chain in jaxslip (issue 17): single and few-block events against the closed
forms and the exact piecewise solutions of benchmarks/carlson_langer/carlson_langer_analytics.md, the
convergence order of event moments (transitions located inside the step), and the plate-trigger
threshold where taking transitions at step ends would halve the moment."""

import dataclasses
import math

import numpy as np
import pytest
from carlson_langer_exact import exact_event, rk4_slip_tolerance, state_with_forces
from scipy.optimize import brentq

import jaxslip
from jaxslip._simulation import execute_plan

SIGMA = 0.01


def first_event(u0, l, alpha, sigma=SIGMA, *, dt=0.02, law=None, nu=0.0):
    """The run of a chain at rest at displacements `u0` (exactly) until its first event ends."""
    n = len(u0)
    params = jaxslip.CarlsonLangerParams(
        l=l, alpha=alpha, sigma=sigma, nu=nu, law=law or jaxslip.Law1991()
    )
    chain = jaxslip.Chain(n_blocks=n, initial=jaxslip.Given(np.arange(1, n + 1) + u0))
    plan = jaxslip.make_plan(
        params,
        chain,
        steps=1,
        burn_cycles=0,
        integrator=jaxslip.Integrator(dt=dt, chunk_samples=64),
    )
    plan = dataclasses.replace(plan, initial_offsets=np.asarray(u0, float)[None])
    return execute_plan(plan)


# --------------------------------------------------------------------------- single block


@pytest.mark.parametrize("dt", [0.04, 0.02])
@pytest.mark.parametrize("where", ["interior", "end"])
def test_single_block_slip_alpha_zero(dt, where):
    # alpha = 0: the block oscillates about sigma / omega^2 and stops after half a period:
    # slip 2 sigma / omega^2, omega^2 = 2 l^2 + 1 (l^2 + 1 for an end block).
    l = 6.0
    forces = [0.9, 1.0, 0.9] if where == "interior" else [1.0, 0.9, 0.9]
    omega2 = 2 * l * l + 1 if where == "interior" else l * l + 1
    run = first_event(state_with_forces(forces, l), l, 0.0, dt=dt)
    events = run.events
    assert len(events) == 1 and events.n_points[0] == events.duration[0]
    assert events.first_block[0] == events.last_block[0] == (1 if where == "interior" else 0)
    expected = 2 * SIGMA / omega2
    assert abs(events.moment[0] / expected - 1) < rk4_slip_tolerance(math.sqrt(omega2), dt)
    # the event takes pi / omega (18.4 steps of 0.02 at l = 6, interior)
    assert abs(events.duration[0] * dt - math.pi / math.sqrt(omega2)) <= dt
    d = run.diagnostics
    assert d["onsets"][0] == d["stops"][0] == 1 and d["quiet_rows"][0] == 1


@pytest.mark.parametrize("alpha", [0.3, 0.03])
def test_single_block_slip_finite_alpha(alpha):
    # Linearized friction: x'' - 2 alpha x' + omega^2 x = sigma, slip
    # (sigma / omega^2)(1 + exp(alpha pi / Omega)); the neglected quadratic part of phi shifts it
    # by at most 2 T alpha^2 sigma e^{3 alpha T} omega^2 / Omega^3 (analytics note, section 3).
    l, dt = 6.0, 0.02
    omega2 = 2 * l * l + 1
    big_omega = math.sqrt(omega2 - alpha**2)
    t_stop = math.pi / big_omega
    moment = first_event(state_with_forces([0.9, 1.0, 0.9], l), l, alpha).events.moment[0]
    linear = SIGMA / omega2 * (1 + math.exp(alpha * t_stop))
    bound = 2 * t_stop * alpha**2 * SIGMA * math.exp(3 * alpha * t_stop) * omega2 / big_omega**3
    assert abs(moment / linear - 1) < bound + rk4_slip_tolerance(math.sqrt(omega2), dt)
    assert abs(moment / (2 * SIGMA / omega2) - 1) < alpha * math.pi / math.sqrt(omega2)


def test_single_block_1989_law():
    # The block starts at f = 1 with zero acceleration and is driven by the plate:
    # x'' - 2 alpha x' + omega^2 x = nu t, stops at the first zero of x' (analytics section 4).
    l, alpha, nu, dt = 10.0, 2.5, 0.001, 0.01
    omega2 = 2 * l * l + 1
    big_omega = math.sqrt(omega2 - alpha**2)
    a = -2 * alpha * nu / omega2**2
    b = -(nu / omega2 + alpha * a) / big_omega

    def x(t):
        return (
            nu * t / omega2
            + 2 * alpha * nu / omega2**2
            + math.exp(alpha * t) * (a * math.cos(big_omega * t) + b * math.sin(big_omega * t))
        )

    def v(t):
        return nu / omega2 + math.exp(alpha * t) * (
            -nu / omega2 * math.cos(big_omega * t)
            + (alpha * b - big_omega * a) * math.sin(big_omega * t)
        )

    grid = np.linspace(1e-3, 3 * math.pi / big_omega, 3000)
    k = int(np.argmax(np.array([v(t) for t in grid]) < 0))
    t_stop = brentq(v, grid[k - 1], grid[k], xtol=1e-15)
    run = first_event(
        state_with_forces([0.5, 0.9, 0.5], l), l, alpha, dt=dt, law=jaxslip.Law1989(), nu=nu
    )
    events = run.events
    assert len(events) == 1 and events.first_block[0] == events.last_block[0] == 1
    assert abs(events.moment[0] / x(t_stop) - 1) < 1e-4  # linearization: y = 2 alpha V ~ 1e-5
    assert abs(events.duration[0] * dt - t_stop) <= 2 * dt
    # the plate moved by 0.1 to start it (quiet rows skipped exactly), then during the event
    start = run.diagnostics["event_plate"][0]
    assert abs(start - 0.1) <= nu * dt


# ----------------------------------------------------------------------------- few blocks


def test_two_block_closed_forms_and_the_trigger_jump():
    # Free chain of 2, block 0 at threshold, block 1 a gap g below (analytics section 2):
    # g = 0: in phase, moment 4 sigma; g > g_c = 2 sigma l^2/(l^2 + 1): block 0 alone,
    # 2 sigma/(l^2 + 1); g -> g_c from below: block 1 starts as block 0 stops, moment ->
    # 4 sigma/(l^2 + 1), twice as much: onsets taken at step ends would miss it.
    l, dt = 6.0, 0.02
    gc = 2 * SIGMA * l * l / (l * l + 1)
    cases = [
        (0.0, 4 * SIGMA, 1.0, 2),
        (1.001 * gc, 2 * SIGMA / (l * l + 1), math.sqrt(37), 1),
        (0.9999 * gc, 4 * SIGMA / (l * l + 1), None, 2),
    ]
    for g, expected, omega, onsets in cases:
        run = first_event(state_with_forces([1.0, 1.0 - g], l), l, 0.0, dt=dt)
        assert len(run.events) == 1 and run.diagnostics["onsets"][0] == onsets
        tolerance = 0.01 if omega is None else rk4_slip_tolerance(omega, dt)
        assert abs(run.events.moment[0] / expected - 1) < tolerance


@pytest.mark.parametrize(
    "forces",
    [
        [1.0, 0.991],
        [0.995, 1.0, 0.995],
        [0.994, 1.0, 0.997, 0.96],
        [0.99, 1.0, 0.997, 0.996, 0.999, 0.98],
    ],
    ids=lambda f: "-".join(f"{x:g}" for x in f),
)
def test_few_block_events_against_exact_solution(forces):
    # alpha = 0: each stretch between transitions is linear, so the exact event is the piecewise
    # modal solution (`exact_event`, independent of RK4): same transitions, moment to 1e-5
    # (measured 1e-9 .. 6e-7 at dt = 0.02 by the reference, which this matches).
    l = 6.0
    u0 = state_with_forces(forces, l)
    exact, log = exact_event(u0, l, 0.0, SIGMA)
    run = first_event(u0, l, 0.0)
    assert len(run.events) == 1
    d = run.diagnostics
    assert d["onsets"][0] == sum(1 for kind, _ in log if kind == "start") + 1
    assert d["stops"][0] == sum(1 for kind, _ in log if kind == "stop")
    assert abs(run.events.moment[0] / exact - 1) < 1e-5


def test_interior_trigger_condition():
    # A slipping interior block starts a stuck neighbour iff its gap is below
    # g_c = 2 sigma l^2 / (2 l^2 + 1) (analytics section 1).
    l = 6.0
    gc = 2 * SIGMA * l * l / (2 * l * l + 1)
    for factor, blocks in ((1.01, 1), (0.99, 2)):
        run = first_event(state_with_forces([0.5, 1.0, 1.0 - factor * gc, 0.5], l), l, 0.0)
        events = run.events
        assert events.last_block[0] - events.first_block[0] + 1 == blocks


def test_convergence_order_of_event_moment():
    # One event of a 6-block chain at alpha = 3 (nonlinear friction, 6 onsets, 6 stops), dt
    # halved 4 times: successive differences fall by 2^p, p near 4 (the reference measured
    # 3.8-3.96); transitions taken at step ends would give p = 1.
    l = 6.0
    u0 = state_with_forces([0.99, 1.0, 0.997, 0.996, 0.999, 0.98], l)
    moments = []
    for dt in (0.08, 0.04, 0.02, 0.01, 0.005):
        run = first_event(u0, l, 3.0, dt=dt)
        assert len(run.events) == 1 and run.diagnostics["onsets"][0] == 6
        moments.append(run.events.moment[0])
    diffs = np.abs(np.diff(moments))
    orders = np.log2(diffs[:-1] / diffs[1:])
    assert np.all(orders[1:] > 3.5) and np.all(orders < 4.5), orders
