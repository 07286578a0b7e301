"""Stability: the predicted step limit, the refuse/warn policy, and blow-up detection in a run."""

import math
import warnings

import diffrax
import numpy as np
import pytest

import jaxslip
from jaxslip._integration import SymplecticEuler, VelocityVerlet
from jaxslip._integration import predict_stable_dt
from jaxslip._integration import OnUnstableDt, UnstableStepWarning

N = 8
LINEAR = jaxslip.Params(k=0.0)  # a linear chain: its modes are known exactly
FLAT = jaxslip.Potential(np.full(128, 0.5))  # long enough for every run here, so no recompiles
CHAIN = jaxslip.Chain(n_blocks=N, initial=jaxslip.RandomOffsets(0.1))  # excites every mode
CHUNK = 1000


def _free_chain_omega_max(params, n):
    """Highest angular frequency of a free chain without wells: s2 + 4 s1 sin^2(pi (N-1) / 2N)."""
    return math.sqrt(
        float(params.s2) + 4 * float(params.s1) * math.sin(math.pi * (n - 1) / (2 * n)) ** 2
    )


def _run(solver, dt, *, horizon=400.0, **integrator):
    # A fixed physical time: a weak instability (|amplification| just above 1) needs many steps
    # of a small dt to show, but as many time units at any dt.
    steps = CHUNK * max(1, math.ceil(horizon / dt / CHUNK))
    options = dict(solver=solver, dt=dt, check_stability=False, chunk_samples=CHUNK)
    options.update(integrator)
    return jaxslip.simulate(
        LINEAR,
        CHAIN,
        steps=steps,
        burn_steps=0,
        seed=2,
        potential=FLAT,
        integrator=jaxslip.Integrator(**options),
        throw=False,
    )


def _measured_limit(solver, guess, iterations=9):
    lo, hi = 0.7 * guess, 1.3 * guess
    assert _run(solver, lo).status == "ok" and _run(solver, hi).status == "unstable"
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if _run(solver, mid).status != "ok" else (mid, hi)
    return 0.5 * (lo + hi)


@pytest.mark.parametrize(
    "solver", [jaxslip.RK4(), diffrax.Heun(), VelocityVerlet()], ids=["rk4", "heun", "verlet"]
)
def test_measured_limit_matches_linear_prediction(solver):
    omega = _free_chain_omega_max(LINEAR, N)
    predicted = predict_stable_dt(solver, omega, float(LINEAR.gamma))
    measured = _measured_limit(solver, predicted)
    assert measured == pytest.approx(predicted, rel=0.02)
    # The library's own bound uses sqrt(4 s1 + s2 + k max R) >= every mode: conservative.
    library = predict_stable_dt(solver, LINEAR.highest_frequency(), float(LINEAR.gamma))
    assert library <= measured


def test_known_limits():
    omega, gamma = 17.0, 3.0
    # Forward Euler on a damped oscillator: |1 + h lambda|^2 = 1 - h gamma + h^2 omega^2.
    assert predict_stable_dt(diffrax.Euler(), omega, gamma) == pytest.approx(
        gamma / omega**2, rel=1e-6
    )
    # Classical RK4 reaches omega h of about 2.8 on the imaginary axis (a bit more with damping).
    assert 2.78 < omega * predict_stable_dt(jaxslip.RK4(), omega, 0.0) < 2.83
    # Undamped symplectic Euler and Verlet: omega h < 2.
    for solver in (SymplecticEuler(), VelocityVerlet()):
        assert omega * predict_stable_dt(solver, omega, 0.0) == pytest.approx(2.0, rel=1e-3)
    implicit = diffrax.Kvaerno5(root_finder=diffrax.VeryChord(rtol=1e-10, atol=1e-10))
    assert predict_stable_dt(implicit, omega, gamma) == math.inf


def test_refuse_is_the_default():
    assert jaxslip.Integrator().on_unstable_dt is OnUnstableDt.REFUSE
    with pytest.raises(ValueError, match="above the stability limit .* of euler"):
        jaxslip.simulate(
            steps=100, burn_steps=0, integrator=jaxslip.Integrator(solver=diffrax.Euler())
        )


def test_warn_runs_and_reports_the_blow_up():
    integrator = jaxslip.Integrator(solver=diffrax.Euler(), on_unstable_dt=OnUnstableDt.WARN)
    with pytest.warns(UnstableStepWarning, match="running anyway"):
        run = jaxslip.simulate(steps=20_000, burn_steps=0, integrator=integrator, throw=False)
    assert run.status == "unstable"
    assert "numerically unstable" in run.message and "0.00588" in run.message
    with (
        pytest.warns(UnstableStepWarning),
        pytest.raises(jaxslip.SimulationError, match="unstable"),
    ):
        jaxslip.simulate(steps=20_000, burn_steps=0, integrator=integrator)


def test_warn_is_silent_below_the_limit():
    integrator = jaxslip.Integrator(on_unstable_dt=OnUnstableDt.WARN)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnstableStepWarning)
        run = jaxslip.simulate(steps=500, burn_steps=0, integrator=integrator)
    assert run.status == "ok"


def test_policy_must_be_typed():
    with pytest.raises(ValueError, match="OnUnstableDt"):
        jaxslip.Integrator(on_unstable_dt="warn")


def test_blow_up_detected_during_a_run():
    predicted = predict_stable_dt(
        jaxslip.RK4(), _free_chain_omega_max(LINEAR, N), float(LINEAR.gamma)
    )
    # Far above the limit the state overflows to inf/nan; just above it grows slowly and stays
    # finite, flinging blocks out of the potential: both are "unstable".
    for factor, horizon in ((3.0, 400.0), (1.05, 400.0)):
        run = _run(jaxslip.RK4(), factor * predicted, horizon=horizon)
        assert run.status == "unstable", (factor, run.status, run.message)
    # The run stops at the failing chunk: with a blow-up in the first chunks, far fewer steps
    # were taken than asked for.
    run = _run(jaxslip.RK4(), 3.0 * predicted, horizon=4000.0)
    assert run.n_solver_steps[0] <= 2 * CHUNK
    # Just below the limit the same run is stable.
    assert _run(jaxslip.RK4(), 0.97 * predicted).status == "ok"


def test_adaptive_solvers_are_not_checked():
    integrator = jaxslip.Integrator(
        solver=diffrax.Tsit5(),
        dt=1.0,
        stepsize_controller=diffrax.PIDController(rtol=1e-5, atol=1e-7),
    )
    run = jaxslip.simulate(steps=200, burn_steps=0, integrator=integrator)
    assert run.status == "ok" and math.isinf(run.plan.stable_dt)


def test_implicit_solver_needs_tolerances_with_a_constant_step():
    with pytest.raises(ValueError, match="root_finder"):
        jaxslip.Integrator(solver=diffrax.Kvaerno5())
