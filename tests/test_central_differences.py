"""Central differences (`jaxslip.CentralDifferences`, the fit's default estimator) against the
analytic derivative of a linear chain, its cost in parameter sets, the bootstrap of `Smoothed`
(realizations resampled, the directions held fixed) and the two-sided calibration check.

The linear chain: with k = 0 the blocks feel no potential, and with the slip threshold below the
creep (threshold_factor 0.5 < 1) every block slips at every step, so a run's collected window is
one event whose moment is the chain's total displacement. From the snapshot's steady lag
u0 = -gamma0 v / s2_0, a set at (gamma, s2) relaxes (damped, within about 1 / gamma time units) to
u* = -gamma v / s2, so over a window of T time units started at the snapshot (no relaxation)

    M = N (v T + u* - u0) = N v (T + gamma0 / s2_0 - gamma / s2),   mu = ln M,

exact once the transient has died out (exp(-gamma T / 2) = e^-20 here). Its derivatives at the
centre are d mu / d gamma = -1 / (s2 T) and d mu / d s2 = gamma / (s2^2 T). The realizations of
this chain are all alike (the potential does not act), so a bootstrap over realizations finds no
noise at all.
"""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxslip
from jaxslip._gradients._gradient_check import calibration

V, GAMMA, S2, N = 0.015, 3.0, 20.0, 4


class MeanMagnitude(jaxslip.AbstractStatistic):
    """The mean mu of the pooled events (a smooth statistic of the linear chain's one event)."""

    def summaries(self, mu, weights, cycles):
        return jnp.stack([jnp.sum(mu * weights), jnp.sum(weights)])

    def finalize(self, totals):
        return totals[0] / totals[1]

    @property
    def label(self):
        return "mean mu"


@pytest.fixture(scope="module")
def linear_chain():
    return jaxslip.Ensemble.prepare(
        jaxslip.Params(k=0.0, gamma=GAMMA, s2=S2, v=V),
        jaxslip.Chain(n_blocks=N),
        realizations=2,
        burn_cycles=0.5,  # the lag settles within about 1 / gamma = 0.005 cycles
        relax_cycles=0.0,
        cycles=0.2,
        events=jaxslip.EventOptions(threshold_factor=0.5),
        horizon_cycles=5.0,
    )


def _window(ensemble) -> float:
    """T, the collected time units."""
    return ensemble.steps / ensemble.cycle_steps / V


def _mu(t: float, gamma: float, s2: float) -> float:
    """The closed form of the linear chain's one event (module docstring)."""
    return float(np.log(N * V * (t + GAMMA / S2 - gamma / s2)))


def test_central_differences_match_the_analytic_slope_of_a_linear_chain(linear_chain):
    names, h = ("gamma", "s2"), 0.1
    estimate = jaxslip.CentralDifferences(span=h).estimate(
        MeanMagnitude(), linear_chain, names, seed=3
    )
    t = _window(linear_chain)
    # The finite differences of the closed form: the simulated mu agrees with it to ~1e-10
    # (RK4 on a lag that relaxes with omega dt = 0.06), so the differences, 2 h theta f' ~ 2e-3,
    # agree to ~1e-7 relative (measured: 1.5e-9); 1e-5 fails on any real error.
    np.testing.assert_allclose(estimate.value, _mu(t, GAMMA, S2), rtol=1e-9)
    exact = np.array(
        [
            (_mu(t, GAMMA * (1 + h), S2) - _mu(t, GAMMA * (1 - h), S2)) / (2 * h * GAMMA),
            (_mu(t, GAMMA, S2 * (1 + h)) - _mu(t, GAMMA, S2 * (1 - h))) / (2 * h * S2),
        ]
    )
    np.testing.assert_allclose(estimate.gradient, exact, rtol=1e-5)
    # Against the derivative itself: off by (h theta)^2 / 6 times the third derivative, which
    # for mu ~ ln(c - gamma / s2) is a relative (2 / 3) (h gamma / (s2 T))^2 ~ 1e-8 along gamma
    # and h^2 (1 + O(1 / T)) = 1.0 % along s2: the estimate converges at second order in h.
    analytic = np.array([-1.0 / (S2 * t), GAMMA / (S2**2 * t)])
    relative = estimate.gradient / analytic - 1
    assert abs(relative[0]) < 1e-5
    assert relative[1] == pytest.approx(h**2, rel=0.05)
    # identical realizations: the paired bootstrap over realizations has no noise to find but
    # rounding (measured: 4e-19, against a gradient of 6e-4)
    assert np.all(estimate.stderr <= 1e-9 * np.abs(estimate.gradient))


def test_central_differences_run_the_centre_and_one_pair_per_parameter(linear_chain):
    names, span = ("gamma", "s2"), 0.1
    estimate = jaxslip.CentralDifferences(span=span).estimate(MeanMagnitude(), linear_chain, names)
    theta = np.array([GAMMA, S2])
    expected = [theta]
    for p in range(len(names)):
        for factor in (1 - span, 1 + span):
            t = theta.copy()
            t[p] *= factor
            expected.append(t)
    assert estimate.diagnostics["n_sets"] == 2 * len(names) + 1
    np.testing.assert_allclose(estimate.diagnostics["thetas"], np.asarray(expected), rtol=1e-15)
    assert estimate.run.n_param_sets == 2 * len(names) + 1
    forward = linear_chain.realizations * (linear_chain.relax_steps + linear_chain.steps)
    assert estimate.member_steps == (2 * len(names) + 1) * forward
    assert estimate.n_events == linear_chain.realizations  # the centre's own events


def test_central_differences_refuse_a_bad_span():
    with pytest.raises(ValueError, match="span=1.5 must lie in"):
        jaxslip.CentralDifferences(span=1.5)


def test_smoothed_bootstrap_resamples_realizations_not_directions(linear_chain):
    # Without the control variate each direction's estimate eps_m eps_m^T grad differs from the
    # next, so resampling the directions gives a spread; the realizations of the linear chain are
    # all alike, so resampling them alone gives none.
    estimate = jaxslip.Smoothed(n_directions=4, control_variate=False).estimate(
        MeanMagnitude(), linear_chain, ("gamma", "s2"), seed=1
    )
    # (resampled directions spread by about |gradient| / sqrt(4); resampled realizations, by
    # rounding alone: measured 3e-18)
    assert np.all(np.isfinite(estimate.gradient)) and np.all(estimate.gradient != 0)
    assert np.all(estimate.stderr <= 1e-9 * np.abs(estimate.gradient))


def test_bootstraps_find_the_noise_of_realizations_that_differ():
    ensemble = jaxslip.Ensemble.prepare(
        jaxslip.Params(k=250.0, gamma=3.0),
        jaxslip.Chain(n_blocks=8),
        realizations=3,
        burn_cycles=1.0,
        relax_cycles=0.25,
        cycles=0.5,
        seed=5,
    )
    for estimator in (jaxslip.CentralDifferences(), jaxslip.Smoothed(n_directions=2)):
        estimate = estimator.estimate(MeanMagnitude(), ensemble, ("gamma",), seed=2)
        assert np.all(np.isfinite(estimate.stderr)) and np.all(estimate.stderr > 0)


def test_calibration_is_two_sided():
    z = np.random.default_rng(11).standard_normal(400)
    right, wide, narrow = calibration(z), calibration(0.7 * z), calibration(1.4 * z)
    # errors 1.4x too wide or too small move sum z^2 by ~(1/1.4^2 - 1) 400 = -196 or +384,
    # 7 and 14 of its standard deviations (sqrt(800) = 28): p far below 1e-6 either way
    assert right.probability > 0.05
    assert wide.probability < 1e-6 and wide.rms < 1
    assert narrow.probability < 1e-6 and narrow.rms > 1
    # fractions inside +/-1 and +/-2 of N(0, 1): 0.683 and 0.954, binomial se 0.023 and 0.010
    assert abs(right.inside_1 - 0.683) < 0.07 and abs(right.inside_2 - 0.954) < 0.04
    # residuals from a fitted mean: fewer degrees of freedom than values
    assert calibration(z, dof=300).rms == pytest.approx(np.sqrt(np.sum(z**2) / 300))
