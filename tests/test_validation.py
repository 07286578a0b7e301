"""Validation: an independent implementation, refused inputs, instability during a run and the
stability prediction."""

import importlib.util
import math
import pathlib
import re

import diffrax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize

import jaxslip
from jaxslip._integration import solver_from_name
from jaxslip._simulation import make_plan
from reference_clusters import scipy_clusters

PAPER_DT = 0.0002 / 0.015
REFERENCE_FILE = pathlib.Path(__file__).parents[1] / "benchmarks" / "speed" / "reference_loop.py"


@pytest.fixture(scope="module")
def reference_loop():
    """benchmarks/speed/reference_loop.py: plain numba RK4 in absolute coordinates."""
    spec = importlib.util.spec_from_file_location("reference_loop", REFERENCE_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# --------------------------------------------------------------- independent implementation


@pytest.mark.parametrize(
    "boundary,burn_steps",
    [(jaxslip.Free(), 0), (jaxslip.Periodic(), 1000)],
    ids=["free", "periodic-after-burn-in"],
)
def test_matches_numba_reference(reference_loop, boundary, burn_steps, rng):
    # Same method (RK4, same dt), different coordinates (absolute x there, co-moving u here, in
    # chunks with an integer shift after burn-in): only rounding separates the two. A wrong
    # sign, constant or end rule would show at 1e-3 or more after 3000 steps.
    n_blocks, steps = 8, 3000
    depths = rng.random(40)
    x0 = np.arange(1, n_blocks + 1) + (rng.random(n_blocks) - 0.5) * 0.1
    run = jaxslip.simulate(
        chain=jaxslip.Chain(n_blocks, boundary, jaxslip.Given(x0)),
        potential=jaxslip.Potential(depths),
        steps=steps,
        burn_steps=burn_steps,
        seed=0,
        save_positions=True,
    )
    reference = reference_loop.rk4_trajectory(
        x0,
        np.zeros(n_blocks),
        depths,
        60.0,
        20.0,
        250.0,
        50.0,
        0.015,
        3.0,
        PAPER_DT,
        burn_steps + steps,
        0.0,
        boundary.periodic,
    )[burn_steps:]
    assert run.positions.shape == reference.shape
    assert np.max(np.abs(run.positions - reference)) < 1e-9
    # The events found while integrating (chunk by chunk, from the slip summary of each
    # sample) are the clusters of the independent trajectory's slip mask, found here by
    # scipy.ndimage (no code of the library's event detection is shared).
    threshold = 2 * 0.015 * PAPER_DT
    expected = scipy_clusters(np.diff(reference, axis=0), threshold, boundary.periodic)
    assert len(expected["moment"]) > 5  # blocks slipped: the potential's force was exercised
    # both sorted by start step, then first block, then moment (ties of the first two are rare)
    order = np.lexsort((run.events.moment, run.events.first_block, run.events.step_start))
    for name in ("step_start", "duration", "first_block", "last_block", "n_blocks", "n_points"):
        np.testing.assert_array_equal(
            getattr(run.events, name)[order], expected[name], err_msg=name
        )
    # dx from differences of absolute positions ~10 loses ~1e-15 of each dx ~1e-4
    np.testing.assert_allclose(run.events.moment[order], expected["moment"], rtol=1e-9)


def test_float32_stays_close_to_float64(rng):
    # Co-moving coordinates keep the floats O(1), so float32 tracks float64 to a few 1e-7 here
    # (measured 1.2e-7 to 4.3e-7 over four seeds). Absolute float32 positions near x = 8 are
    # rounded by up to 4.8e-7 at every step, which against a step's creep v dt = 2e-4 adds up
    # to ~1e-5 over 3000 steps (a random walk; more if systematic): 2e-6 tells the two apart.
    n_blocks, steps = 8, 3000
    depths = rng.random(40)
    chain = jaxslip.Chain(n_blocks, jaxslip.Free(), jaxslip.RandomOffsets(0.1))
    runs = {
        dtype: jaxslip.simulate(
            chain=chain,
            potential=jaxslip.Potential(depths),
            steps=steps,
            burn_steps=0,
            seed=2,
            save_positions=True,
            integrator=jaxslip.Integrator(dtype=dtype),
        )
        for dtype in (jnp.float32, jnp.float64)
    }
    difference = np.max(np.abs(runs[jnp.float32].positions - runs[jnp.float64].positions))
    assert difference < 2e-6
    assert difference > 1e-9  # the float32 run really ran in float32


# ------------------------------------------------------------------------- refused inputs


def _short_potential_run():
    return jaxslip.simulate(
        chain=jaxslip.Chain(4),
        potential=jaxslip.Potential(np.full(10, 0.5)),
        steps=1000,
        burn_steps=0,
    )


BAD_INPUTS = {
    "one block": (lambda: jaxslip.Chain(1), r"N >= 2"),
    "dt zero": (lambda: jaxslip.Integrator(dt=0.0), r"positive finite time step"),
    "dt negative": (lambda: jaxslip.Integrator(dt=-0.01), r"positive finite time step"),
    "dt nan": (lambda: jaxslip.Integrator(dt=math.nan), r"positive finite time step"),
    "v zero": (lambda: jaxslip.Params(v=0.0), r"must be positive; the paper uses v=0.015"),
    "v negative": (lambda: jaxslip.Params(v=-0.015), r"must be positive"),
    "gamma negative": (lambda: jaxslip.Params(gamma=-1.0), r"must be non-negative"),
    "k negative": (lambda: jaxslip.Params(k=-1.0), r"must be non-negative"),
    "s1 negative": (lambda: jaxslip.Params(s1=-1.0), r"must be non-negative"),
    "s2 negative": (lambda: jaxslip.Params(s2=-1.0), r"must be non-negative"),
    "d negative": (lambda: jaxslip.Params(d=-1.0), r"must be positive"),
    "k nan": (lambda: jaxslip.Params(k=math.nan), r"must be finite"),
    "s1 inf": (lambda: jaxslip.Params(s1=math.inf), r"must be finite"),
    "batched gamma inf": (
        lambda: jaxslip.Params(gamma=np.array([3.0, math.inf])),
        r"must be finite",
    ),
    "potential nan": (
        lambda: jaxslip.Potential(np.array([0.1, math.nan, 0.3, 0.4, 0.5])),
        r"every R\[l\] must be a finite number",
    ),
    "potential 3-d": (lambda: jaxslip.Potential(np.zeros((2, 2, 5))), r"1-D array of L sites"),
    "potential too short": (_short_potential_run, r"pass at least \d+ depths"),
    "given wrong length": (
        lambda: jaxslip.simulate(
            chain=jaxslip.Chain(4, initial=jaxslip.Given([1.0, 2.0, 3.0])), steps=10, burn_steps=0
        ),
        r"pass exactly N positions",
    ),
    "given nan": (lambda: jaxslip.Given([1.0, math.nan, 3.0]), r"non-finite"),
    "unknown solver name": (lambda: solver_from_name("rk5"), r"choose one of .*rk4"),
    "steps and cycles": (
        lambda: jaxslip.simulate(chain=jaxslip.Chain(4), steps=10, cycles=1.0),
        r"^give either steps=\.\.\. or cycles=\.\.\., not both",
    ),
    "burn steps and cycles": (
        lambda: jaxslip.simulate(chain=jaxslip.Chain(4), steps=10, burn_steps=1, burn_cycles=1.0),
        r"^give either burn_steps=\.\.\. or burn_cycles=\.\.\., not both",
    ),
    "negative steps": (
        lambda: jaxslip.simulate(chain=jaxslip.Chain(4), steps=-5, burn_steps=0),
        r"^steps=-5 must be a non-negative integer",
    ),
    "adaptive RK4": (
        lambda: jaxslip.Integrator(
            solver=jaxslip.RK4(), stepsize_controller=diffrax.PIDController(rtol=1e-6, atol=1e-9)
        ),
        r"no embedded error estimate.*use diffrax.ConstantStepSize\(\) or an adaptive solver",
    ),
    "Euler at the paper's dt": (
        lambda: jaxslip.simulate(
            chain=jaxslip.Chain(4),
            steps=10,
            burn_steps=0,
            integrator=jaxslip.Integrator(solver=diffrax.Euler()),
        ),
        r"above the stability limit .* of euler.*use dt <= ",
    ),
    "RK4 at dt=0.2": (
        lambda: jaxslip.simulate(
            chain=jaxslip.Chain(4), steps=10, burn_steps=0, integrator=jaxslip.Integrator(dt=0.2)
        ),
        r"dt=0.2 is above the stability limit .* of rk4.*use dt <= ",
    ),
}


@pytest.mark.parametrize("make,phrase", BAD_INPUTS.values(), ids=BAD_INPUTS.keys())
def test_bad_input_is_refused(make, phrase):
    with pytest.raises(ValueError, match=phrase):
        make()


def test_euler_is_refused_at_the_paper_dt_but_runs_below_its_limit():
    # The refusal above is a prediction, not a blanket ban: Euler runs at a dt under its limit.
    chain = jaxslip.Chain(4)
    limit = make_plan(
        chain=chain,
        steps=10,
        burn_steps=0,
        integrator=jaxslip.Integrator(solver=diffrax.Euler(), dt=1e-3),
    ).stable_dt
    assert limit < PAPER_DT  # hence the refusal at the paper's dt
    run = jaxslip.simulate(
        chain=chain,
        steps=200,
        burn_steps=0,
        integrator=jaxslip.Integrator(solver=diffrax.Euler(), dt=0.9 * limit),
    )
    assert run.status == "ok"


# ------------------------------------------------------------------- instability in a run


STEPS = re.compile(r"between steps (\d+) and (\d+)")


def test_instability_raises_with_advice():
    chain = jaxslip.Chain(8, jaxslip.Free(), jaxslip.RandomOffsets(0.1))
    integrator = jaxslip.Integrator(dt=0.2, check_stability=False)
    with pytest.raises(jaxslip.SimulationError) as info:
        jaxslip.simulate(chain=chain, steps=3000, burn_steps=0, seed=1, integrator=integrator)
    message = str(info.value)
    assert "unstable" in message and "rk4" in message and "dt=0.2" in message
    first, last = map(int, STEPS.search(message).groups())
    assert 0 <= first < last <= 3000
    advised = float(re.search(r"use dt <= ([0-9.e-]+)", message).group(1))
    predicted = make_plan(chain=chain, steps=10, burn_steps=0).stable_dt
    assert advised <= predicted < 0.2  # the advice is a step the prediction calls stable

    run = jaxslip.simulate(
        chain=chain, steps=3000, burn_steps=0, seed=1, integrator=integrator, throw=False
    )
    assert run.status == "unstable"
    assert run.message == message
    assert np.all(np.isfinite(run.events.moment))


def test_events_before_a_blow_up_are_kept_and_finite():
    # The k = 0 ring at 0.1% above its exact limit: the alternating mode grows ~1% per step and
    # the chain slips (spuriously) for several chunks before the state runs away.
    params = jaxslip.Params(k=0.0)
    chain = ring_with_alternating_offsets(1e-3)
    limit = make_plan(params, chain, steps=10, burn_steps=0).stable_dt
    run = jaxslip.simulate(
        params,
        chain,
        steps=3000,
        burn_steps=0,
        seed=0,
        throw=False,
        integrator=jaxslip.Integrator(dt=1.001 * limit, chunk_samples=100, check_stability=False),
    )
    assert run.status == "unstable"
    first, last = map(int, STEPS.search(run.message).groups())
    assert 0 < first < last < 3000  # caught in a later chunk, not at the start or the end
    assert len(run.events) > 0
    assert np.all(np.isfinite(run.events.moment)) and np.all(np.isfinite(run.mu))
    assert np.all(run.events.step_start + run.events.duration <= first)


# ------------------------------------------------------------------ stability prediction


def test_rk4_limit_on_a_pure_oscillator():
    # |R(i y)| = 1 at y = 2 sqrt(2) for the classical RK4 stability polynomial.
    for omega in (1.0, 22.6):
        dt = jaxslip.predict_stable_dt(jaxslip.RK4(), omega, 0.0)
        assert omega * dt == pytest.approx(2 * math.sqrt(2), rel=1e-6)


def test_euler_limit_with_damping():
    # |1 + h lambda|^2 = 1 - h gamma + h^2 omega^2 for lambda = -gamma/2 +- i sqrt(omega^2 -
    # gamma^2/4): stable up to h = gamma / omega^2. The prediction accepts |R| <= 1 + 1e-9,
    # which moves the limit by 2e-9 omega^2 / gamma^2 relative (2e-6 for the last case).
    for omega, gamma in ((10.0, 3.0), (22.6, 3.0), (16.0, 0.5)):
        dt = jaxslip.predict_stable_dt(diffrax.Euler(), omega, gamma)
        assert dt == pytest.approx(gamma / omega**2, rel=1e-5)
        assert dt != pytest.approx(1.001 * gamma / omega**2, rel=1e-5)


def ring_with_alternating_offsets(amplitude, n_blocks=4):
    # On an even ring the alternating mode has the top frequency sqrt(4 s1 + s2) of the bound
    # the prediction uses, so for k = 0 the predicted limit is exact, not just conservative.
    pattern = (-1.0) ** np.arange(n_blocks)
    x0 = np.arange(1, n_blocks + 1) + amplitude * pattern
    return jaxslip.Chain(n_blocks, jaxslip.Periodic(), jaxslip.Given(x0))


def rk4_limit(omega_squared, gamma):
    """The largest stable step of classical RK4 on x'' = -w^2 x - gamma x', by numpy's
    polynomial and scipy's brentq: |R(h lambda)| - 1 changes sign there, R(z) = sum z^k / k!."""
    lam = complex(-gamma / 2, math.sqrt(omega_squared - gamma**2 / 4))

    def growth(h):
        return abs(np.polyval([1 / 24, 1 / 6, 1 / 2, 1, 1], h * lam)) - 1

    grid = np.linspace(1e-6, 4 / math.sqrt(omega_squared), 4001)
    first = np.argmax([growth(h) > 0 for h in grid])  # the first unstable point of the grid
    return scipy.optimize.brentq(growth, grid[first - 1], grid[first], xtol=1e-15, rtol=1e-14)


@pytest.mark.parametrize("factor", [0.999, 1.001])
def test_run_blows_up_just_above_the_predicted_limit(factor):
    params = jaxslip.Params(k=0.0)
    amplitude = 1e-3
    chain = ring_with_alternating_offsets(amplitude)
    plan = make_plan(params, chain, steps=10, burn_steps=0)
    # The plan's limit against the classical RK4 polynomial solved here: the first step h at
    # which |R(h lambda)| = 1 for the ring's top mode, lambda = -gamma/2 + i sqrt(w^2 - gamma^2/4)
    # with w^2 = 4 s1 + s2 (rel 1e-6: the prediction accepts |R| <= 1 + 1e-9, which moves the
    # limit by ~1e-9 relative; a wrong frequency or damping term moves it by 1e-3 or more).
    assert plan.stable_dt == pytest.approx(rk4_limit(4 * 60.0 + 20.0, 3.0), rel=1e-6)
    run = jaxslip.simulate(
        params,
        chain,
        steps=3000,
        burn_steps=0,
        seed=0,
        throw=False,
        save_positions=True,
        integrator=jaxslip.Integrator(
            dt=factor * plan.stable_dt, chunk_samples=100, check_stability=False
        ),
    )
    pattern = (-1.0) ** np.arange(4)
    mode = np.abs((run.positions - np.arange(1, 5)) @ pattern / 4)
    if factor < 1:
        assert run.status == "ok"
        assert np.max(mode[-100:]) < 1e-2 * amplitude  # decays (the damping wins)
    else:
        assert run.status == "unstable"
        assert np.max(mode) > 100 * amplitude  # grew before the run was stopped
