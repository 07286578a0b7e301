"""Lyapunov exponents by the QR (Benettin) method (`jaxslip.lyapunov_exponents`, issue 30 item 4).

Checked against what the code does not compute: the eigenvalues of a linear chain (k = 0) by
NumPy, the trace of the Jacobian (the sum of all 2N exponents is -N gamma), the pairing rule of a
conformally symplectic flow, and finite differences of the plain integration.
"""

import numpy as np
import pytest

import jaxslip
from jaxslip._gradients._lyapunov import tangent_run


def _linear_chain_spectrum(n, s1, s2, gamma):
    """Real parts of the eigenvalues of u'' = s1 L u - s2 u - gamma u' (free ends), descending."""
    laplacian = (
        np.diag(-2.0 * np.ones(n)) + np.diag(np.ones(n - 1), 1) + np.diag(np.ones(n - 1), -1)
    )
    laplacian[0, 0] = laplacian[-1, -1] = -1.0  # free ends: the missing neighbour moves along
    system = np.block(
        [[np.zeros((n, n)), np.eye(n)], [s1 * laplacian - s2 * np.eye(n), -gamma * np.eye(n)]]
    )
    return np.sort(np.linalg.eigvals(system).real)[::-1]


@pytest.fixture(scope="module")
def linear_ensemble():
    # gamma = 4 > 2 omega for the two slowest modes (overdamped: four distinct real rates) and
    # < 2 omega for the two fastest (underdamped: four rates -gamma/2).
    params = jaxslip.Params(s1=2.0, s2=1.0, k=0.0, gamma=4.0)
    return jaxslip.Ensemble.prepare(
        params, jaxslip.Chain(n_blocks=4), realizations=2, burn_cycles=0.1, cycles=1
    )


def test_linear_chain_exponents_are_the_real_parts_of_its_eigenvalues(linear_ensemble):
    expected = _linear_chain_spectrum(4, 2.0, 1.0, 4.0)  # -0.27, -0.65, -2 (x4), -3.35, -3.73
    result = jaxslip.lyapunov_exponents(linear_ensemble, 8, cycles=3.0)
    # After the transient (one cycle, 67 time units, in which the tangent vectors turn towards
    # the leading directions at the rate of the gaps, 0.38 and more) the QR estimate converges
    # like c / T with T = 200 time units (c of order 1: the oscillation of the underdamped pairs
    # and the eigenvectors' non-orthogonality): 0.02 is a few c / T, far below the gaps between
    # the rates and far above RK4's error (of order (h lambda)^4 lambda with h = 0.013).
    np.testing.assert_allclose(result.exponents, np.tile(expected, (2, 1)), atol=0.02)
    # per unit time and per loading cycle (1 / v = 66.7 time units)
    np.testing.assert_allclose(result.per_cycle, result.exponents / 0.015)
    assert result.running.shape == (2, result.time.size, 8)
    np.testing.assert_allclose(result.running[:, -1], result.exponents)
    assert result.time[-1] == pytest.approx(3.0)


def test_the_estimate_does_not_depend_on_the_orthonormalization_interval(linear_ensemble):
    # Q_n R_n ... R_1 is the QR decomposition of the whole product M Q_0 whatever the intervals,
    # so the final exponents agree to rounding (a dropped or doubled interval would not).
    options = {"cycles": 0.3, "transient_cycles": 0.0}
    a = jaxslip.lyapunov_exponents(linear_ensemble, 3, orthonormalize_every=25, **options)
    b = jaxslip.lyapunov_exponents(linear_ensemble, 3, orthonormalize_every=125, **options)
    np.testing.assert_allclose(a.exponents, b.exponents, rtol=1e-9)
    assert a.log_growth.shape[1] == 5 * b.log_growth.shape[1]


def test_full_spectrum_of_the_nonlinear_chain_sums_to_minus_n_gamma_and_pairs():
    ensemble = jaxslip.Ensemble.prepare(
        jaxslip.Params(),
        jaxslip.Chain(n_blocks=6),
        realizations=2,
        burn_cycles=2.0,
        cycles=1,
        seed=3,
    )
    result = jaxslip.lyapunov_exponents(ensemble, 12, cycles=2.0)
    spectrum = result.exponents
    # Liouville: the tangent map's determinant is exp(-N gamma t) for the exact flow; RK4's
    # differs by O((h omega)^5) per step (h omega ~ 0.2 here), far below 1e-4 relative.
    np.testing.assert_allclose(spectrum.sum(axis=1), -6 * 3.0, rtol=1e-4)
    # Conformal symplecticity: lambda_i + lambda_{2N+1-i} = -gamma. The finite-T QR estimates
    # pair only as the estimates converge (c / T with T = 133 time units): 0.05 is a few c / T,
    # far below the spread of the spectrum about -gamma/2 that a broken tangent would leave.
    np.testing.assert_allclose(spectrum + spectrum[:, ::-1], -3.0, atol=0.05)
    assert np.all(spectrum[:, 0] > -1.5 - 0.05)  # lambda_1 >= -gamma / 2


def test_tangent_growth_matches_finite_perturbations(rng):
    # Started at phase 0.5 of the drive, inside the part of the cycle where the blocks slip.
    ensemble = jaxslip.Ensemble.prepare(
        jaxslip.Params(), jaxslip.Chain(n_blocks=8), realizations=2, burn_cycles=1.5, cycles=1
    )
    plan = ensemble.plan
    y0 = np.stack([ensemble.snapshot.u, ensemble.snapshot.w], axis=1)
    direction = rng.standard_normal(y0.shape)
    direction /= np.linalg.norm(direction.reshape(2, -1), axis=1)[:, None, None]
    eps = 1e-7
    run = tangent_run(
        plan,
        ensemble.params,
        np.tile(plan.depths, (2, 1)),
        np.concatenate([y0 - eps * direction, y0 + eps * direction]),
        np.tile(direction[:, None], (2, 1, 1, 1)),
        40,
        10,
        step0=ensemble.snapshot.step,
        states=True,
    )
    ends = run.states.reshape(2, 2, 40, -1)
    finite = np.linalg.norm(ends[1] - ends[0], axis=-1) / (2 * eps)
    # ||xi(t)|| / ||xi(0)|| from the QR bookkeeping with one tangent vector (of the run started
    # at y0 - eps xi; the tangent at y0 differs by O(eps), far below the tolerance).
    tangent = np.exp(np.cumsum(run.log_growth[:2, :, 0], axis=1))
    assert tangent.min() < 0.1 < tangent.max()  # the comparison spans growth and decay
    # Central differences: error O(eps^2) relative; rounding of the states (1e-15 after a few
    # hundred steps) / (2 eps) = 5e-9 absolute. A misplaced step or tangent is off by far more.
    np.testing.assert_allclose(finite, tangent, rtol=1e-5, atol=2e-8)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"n_exponents": 0}, "from 1 to 2N = 8"),
        ({"n_exponents": 9}, "from 1 to 2N = 8"),
        ({"n_exponents": 2.5}, "whole number"),
        ({"orthonormalize_every": 0}, "at least 1 step"),
        ({"cycles": -1.0}, "positive number of loading cycles"),
        ({"cycles": float("nan")}, "positive number of loading cycles"),
        ({"transient_cycles": -0.5}, "non-negative number of loading cycles"),
    ],
)
def test_bad_arguments_are_refused_in_one_line(linear_ensemble, kwargs, message):
    with pytest.raises(ValueError, match=message):
        jaxslip.lyapunov_exponents(linear_ensemble, **{"n_exponents": 2, **kwargs})
