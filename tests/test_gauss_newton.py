"""The fit's Gauss-Newton step (`jaxslip/_fit/_gauss_newton.py`) against numpy's least squares:
exact on a linear problem, the offset column profiled, robust to an outlying Jacobian, clipped to
its trust region."""

import numpy as np
import pytest

import jaxslip
from jaxslip._fit._gauss_newton import GaussNewton


def _problem(seed=0, n=(7, 5), p=2):
    rng = np.random.default_rng(seed)
    jacobians = [rng.normal(size=(m, p)) for m in n]
    weights = [rng.uniform(0.5, 2.0, size=m) for m in n]
    residuals = [rng.normal(size=m) for m in n]
    return jacobians, weights, residuals


def _lstsq(jacobians, weights, residuals):
    """The minimizer of sum w (r + J delta)^2 by numpy (an independent route: QR, not the normal
    equations)."""
    a = np.concatenate([j * np.sqrt(w)[:, None] for j, w in zip(jacobians, weights)])
    b = np.concatenate([r * np.sqrt(w) for r, w in zip(residuals, weights)])
    return np.linalg.lstsq(a, -b, rcond=None)[0]


def test_one_undamped_step_is_the_least_squares_solution_of_a_linear_problem():
    jac, w, r = _problem()
    step = GaussNewton(max_step=1e9, damping=0.0).step(r, w, [jac], None)
    np.testing.assert_allclose(step, _lstsq(jac, w, r), rtol=1e-7, atol=1e-12)


def test_a_free_offset_is_solved_jointly_and_only_theta_is_returned():
    jac, w, r = _problem(1)
    slopes = [np.full(len(x), -1.0) for x in r]  # d lnP / dc of a shift
    full = _lstsq([np.column_stack([j, s]) for j, s in zip(jac, slopes)], w, r)
    step = GaussNewton(max_step=1e9, damping=0.0).step(r, w, [jac], slopes)
    assert step.shape == (2,)
    np.testing.assert_allclose(step, full[:2], rtol=1e-7, atol=1e-12)
    # and it differs from the step with the offset held fixed (the offset matters here)
    fixed = _lstsq(jac, w, r)
    assert np.max(np.abs(step - fixed)) > 1e-3


def test_the_median_of_the_window_ignores_one_outlying_jacobian():
    jac, w, r = _problem(2)
    wild = [j.copy() for j in jac]
    wild[0][3, 1] = 3.0e4  # one entry off by orders of magnitude, as the estimator's can be
    history = [jac, jac, wild, jac, jac]
    optimizer = GaussNewton(max_step=1e9, damping=0.0, window=5)
    np.testing.assert_allclose(optimizer.step(r, w, history, None), _lstsq(jac, w, r), rtol=1e-7)
    # only the last `window` steps count: an old, different Jacobian is forgotten
    old = [2.0 * j for j in jac]
    np.testing.assert_allclose(
        optimizer.step(r, w, [old] * 4 + history, None), _lstsq(jac, w, r), rtol=1e-7
    )


def test_a_long_step_is_clipped_to_the_trust_region_keeping_its_direction():
    jac, w, r = _problem(3)
    r = [100.0 * x for x in r]
    free = _lstsq(jac, w, r)
    step = GaussNewton(max_step=0.15, damping=0.0).step(r, w, [jac], None)
    assert np.max(np.abs(step)) == pytest.approx(0.15)
    np.testing.assert_allclose(step / np.linalg.norm(step), free / np.linalg.norm(free), rtol=1e-7)


def test_damping_shortens_the_step_towards_the_gradient_direction():
    jac, w, r = _problem(4)
    plain = GaussNewton(max_step=1e9, damping=0.0).step(r, w, [jac], None)
    damped = GaussNewton(max_step=1e9, damping=10.0).step(r, w, [jac], None)
    assert np.linalg.norm(damped) < np.linalg.norm(plain)
    gradient = sum(j.T @ (wi * ri) for j, wi, ri in zip(jac, w, r))
    assert float(damped @ gradient) < 0  # still downhill


def test_non_finite_points_are_left_out_and_a_parameter_without_data_does_not_move():
    jac, w, r = _problem(5)
    r_bad = [x.copy() for x in r]
    r_bad[0][2] = np.nan
    keep = [np.delete(jac[0], 2, axis=0), jac[1]]
    expect = _lstsq(keep, [np.delete(w[0], 2), w[1]], [np.delete(r[0], 2), r[1]])
    step = GaussNewton(max_step=1e9, damping=0.0).step(r_bad, w, [jac], None)
    np.testing.assert_allclose(step, expect, rtol=1e-7)
    flat = [np.column_stack([j[:, 0], np.zeros(len(j))]) for j in jac]
    step = GaussNewton(max_step=1e9, damping=0.0).step(r, w, [flat], None)
    assert step[1] == 0.0 and np.isfinite(step[0])


@pytest.mark.parametrize(
    "bad",
    [
        {"max_step": 0.0},
        {"max_step": float("nan")},
        {"damping": -1.0},
        {"window": 0},
        {"window": 2.5},
    ],
)
def test_bad_settings_are_refused_at_construction(bad):
    with pytest.raises(ValueError, match="GaussNewton"):
        GaussNewton(**bad)


def test_it_is_public_and_the_fit_refuses_a_target_that_is_not_least_squares():
    assert jaxslip.GaussNewton is GaussNewton

    class Own(jaxslip.AbstractTarget):
        @property
        def statistic(self):
            return jaxslip.EventRate()

        @property
        def label(self):
            return "my own loss"

        def loss(self, value):
            return value**2

    with pytest.raises(TypeError, match="least-squares"):
        jaxslip.fit(Own(), None, names=("gamma",))


def test_residuals_measured_elsewhere_are_moved_to_the_current_point_with_the_jacobian():
    # on a linear model S(z) = S0 + J z the residual at z_bar moved by J (z - z_bar) is the
    # residual at z, so the step from there lands on the same minimum
    jac, w, r_here = _problem(6)
    shift = np.array([0.03, -0.02])
    r_there = [r - j @ shift for r, j in zip(r_here, jac)]
    optimizer = GaussNewton(max_step=1e9, damping=0.0)
    np.testing.assert_allclose(
        optimizer.step(r_there, w, [jac], None, shift), _lstsq(jac, w, r_here), rtol=1e-7
    )


def test_pooled_event_groups_hold_every_event_of_each_realization_and_add_the_cycles():
    from jaxslip._fit._curve_statistic import EventGroups

    rng = np.random.default_rng(7)
    runs = [[rng.normal(size=rng.integers(0, 9)) for _ in range(3)] for _ in range(4)]
    groups = [EventGroups.of_groups(run, cycles=2.0, floor=-9.0) for run in runs]
    pooled = EventGroups.pool(groups)
    assert pooled.mu.shape[0] == 3 and pooled.cycles == 8.0 and pooled.floor == -9.0
    for r in range(3):
        expect = np.sort(np.concatenate([run[r] for run in runs]))
        np.testing.assert_array_equal(np.sort(pooled.mu[r, pooled.weights[r] > 0]), expect)
    assert pooled.n_events == sum(g.n_events for g in groups)


def test_the_sandwich_matches_the_spread_of_fits_whose_noise_is_correlated_between_points():
    # a linear model y = J p + e, e with a realization-like correlated part (a common tilt and
    # shift) on top of independent errors; fitted by weighted least squares with the diagonal
    # weights the loss uses. Reference: the spread of 20000 such fits (its own error ~1 %).
    from jaxslip._fit._uncertainty import gauss_newton, with_correlated_noise

    rng = np.random.default_rng(11)
    n = 30
    x = np.linspace(-1.0, 1.0, n)
    jac = np.column_stack([np.ones(n), x, x**2])
    sigma = np.full(n, 0.1)
    shape = np.column_stack([np.ones(n), x])  # correlated: a shift and a tilt
    model_cov = shape @ np.diag([0.05**2, 0.08**2]) @ shape.T + np.diag(np.full(n, 0.03**2))
    weights = 1.0 / (sigma**2 + np.diag(model_cov))
    names = ("a", "b", "c")
    plain = gauss_newton(names, [jac], [weights], [np.zeros_like(jac)])
    sandwich = with_correlated_noise(plain, [jac], [weights], [model_cov])
    draws = 20000
    noise = rng.normal(size=(draws, n)) * sigma + rng.multivariate_normal(
        np.zeros(n), model_cov, size=draws
    )
    a = jac * np.sqrt(weights)[:, None]
    fits = np.linalg.lstsq(a, (noise * np.sqrt(weights)).T, rcond=None)[0].T
    spread = np.std(fits, axis=0)
    np.testing.assert_allclose(sandwich.stderr, spread, rtol=0.04)
    # the shift and the tilt: the curvature alone is too small
    assert np.all(plain.stderr[:2] < 0.8 * spread[:2])
    # independent errors: the sandwich is the curvature's covariance
    same = with_correlated_noise(plain, [jac], [weights], [np.diag(np.diag(model_cov))])
    np.testing.assert_allclose(
        same.covariance, plain.covariance, rtol=1e-10, atol=1e-12 * np.abs(plain.covariance).max()
    )
