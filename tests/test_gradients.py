"""Gradients of event statistics: the AD plumbing, the differentiable statistics, the estimators
and the fit, on small systems (N = 8-16, a few thousand steps)."""

import dataclasses
import decimal
import importlib.util
import math
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
import scipy.optimize
import scipy.stats

import jaxslip
import jaxslip._gradients._smooth_statistics as ss
from jaxslip._gradients._differentiable_statistic import differentiable_statistic
from jaxslip._gradients._ensemble import Ensemble
from jaxslip._gradients._ensemble_statistics import (
    AbstractStatistic,
    EventRate,
    LeastSquaresB,
    MaximumLikelihoodB,
    SmoothedLogDensity,
)
from jaxslip._gradients._estimators._base import estimate_value
from jaxslip._gradients._estimators._finite_differences import FiniteDifferences, _slopes
from jaxslip._gradients._estimators._pathwise import (
    PathwiseForward,
    PathwiseReverse,
    _forward_terms,
    _reverse_terms,
)
from jaxslip._gradients._estimators._smoothed import Smoothed, smoothed_gradient
from jaxslip._fit._fit import fit
from jaxslip._fit._targets import (
    AbstractTarget,
    CurveTarget,
    load_target_curve,
    write_target_curve,
)
from jaxslip._gradients._gradient_check import compare_to_reference
from jaxslip._gradients._tails import tail_diagnostics
from jaxslip._model import Frame
from jaxslip._gradients._window import (
    WindowScan,
    params_with,
    window_displacements,
    window_geometry,
)


def truncated_exponential(rng, b, lo, hi, size):
    u = rng.random(size)
    return lo - np.log1p(-u * -np.expm1(-b * (hi - lo))) / b


# ------------------------------------------------------------------------------------------------
# Differentiable statistics


def test_mle_b_matches_host_fit_and_its_analytic_gradient(rng):
    mu = truncated_exponential(rng, 0.7, -6.0, 0.0, 3000)
    window = (-5.5, -1.0)
    b, grad = jax.value_and_grad(ss.b_maximum_likelihood)(jnp.asarray(mu), window)
    host = jaxslip.fit_b_maximum_likelihood(mu, window, n_bootstrap=0).b
    assert float(b) == pytest.approx(host, rel=1e-12)
    # Implicit function theorem on h(t) = r: db/dmu_e = -1 / (n L^2 q(bL)) inside the window.
    inside = (mu >= window[0]) & (mu <= window[1])
    n, length = inside.sum(), window[1] - window[0]
    t = host * length
    q = 1 / t**2 - 1 / (4 * np.sinh(t / 2) ** 2)
    np.testing.assert_allclose(np.asarray(grad)[inside], -1 / (n * length**2 * q), rtol=1e-10)
    assert np.all(np.asarray(grad)[~inside] == 0)
    # ... and against a finite difference of the host estimator (brentq) along a direction.
    direction = rng.standard_normal(mu.size) * inside
    h = 1e-6

    def host_b(x):
        return jaxslip.fit_b_maximum_likelihood(x, window, n_bootstrap=0).b

    fd = (host_b(mu + h * direction) - host_b(mu - h * direction)) / (2 * h)
    assert float(np.dot(np.asarray(grad), direction)) == pytest.approx(fd, rel=1e-6)


def exact_scaled_variance(t: float) -> float:
    """q(t) = 1/t^2 - e^t/(e^t - 1)^2 in 60-digit decimal arithmetic (float64's closed form loses
    ~1e-16 / t^2 to cancellation near t = 0)."""
    with decimal.localcontext() as context:
        context.prec = 60
        x = decimal.Decimal(t)
        e = x.exp()
        return float(1 / x**2 - e / (e - 1) ** 2)


def test_mle_b_near_zero_slope_uses_the_series():
    # Events spread evenly over the window, shifted a little: t = b L = 4e-3, inside the
    # series branch of h and q (|t| < _SERIES_BELOW), where the closed forms cancel.
    lo, hi = -5.0, -1.0
    length = hi - lo
    mu = lo + length * (np.linspace(0.0, 1.0, 2001) - 3e-4).clip(0, 1)
    b, grad = jax.value_and_grad(ss.b_maximum_likelihood)(jnp.asarray(mu), (lo, hi))
    t = float(b) * length
    assert 1e-3 < abs(t) < ss._SERIES_BELOW
    host = jaxslip.fit_b_maximum_likelihood(mu, (lo, hi), n_bootstrap=0).b
    assert float(b) == pytest.approx(host, rel=1e-9)
    # Implicit function theorem: db/dmu_e = -1 / (n L^2 q(t)) for every event (all inside).
    expected = -1 / (mu.size * length**2 * exact_scaled_variance(t))
    np.testing.assert_allclose(np.asarray(grad), expected, rtol=1e-10)
    # ... and a finite difference of the host estimator (brentq) along a direction that keeps
    # the events on the window's edges in place (moved out, they would leave the window).
    interior = (mu > lo) & (mu < hi)
    direction = np.random.default_rng(3).standard_normal(mu.size) * interior
    h = 1e-6

    def host_b(x):
        return jaxslip.fit_b_maximum_likelihood(x, (lo, hi), n_bootstrap=0).b

    fd = (host_b(mu + h * direction) - host_b(mu - h * direction)) / (2 * h)
    assert float(np.dot(np.asarray(grad), direction)) == pytest.approx(fd, rel=1e-5)


def test_smoothed_histogram_mass_is_exact_and_tends_to_the_histogram(rng):
    mu = rng.normal(-3.0, 1.0, 4000)
    h = 0.2
    _, log_p = ss.smoothed_log_density(mu, mu_range=(-5.0, -1.0), bin_width=0.25, bandwidth=h)
    mass = float(np.sum(np.exp(np.asarray(log_p))) * 0.25)
    exact = np.mean(scipy.stats.norm.cdf((-1.0 - mu) / h) - scipy.stats.norm.cdf((-5.0 - mu) / h))
    assert mass == pytest.approx(exact, rel=1e-12)
    _, wide = ss.smoothed_log_density(mu, mu_range=(-12.0, 6.0), bandwidth=h)
    assert float(np.sum(np.exp(np.asarray(wide))) * 0.25) == pytest.approx(1.0, abs=1e-12)
    # As the bandwidth goes to 0, the paper's histogram and its least-squares b come back.
    hist = jaxslip.magnitude_distribution(mu, bin_width=0.25, mu_range=(-5.0, -1.0))
    _, sharp = ss.smoothed_log_density(mu, mu_range=(-5.0, -1.0), bandwidth=1e-6)
    np.testing.assert_allclose(np.asarray(sharp), hist.log_density, rtol=1e-9)
    b_sharp = float(ss.b_least_squares(mu, (-4.875, -1.125), bandwidth=1e-6))
    host = jaxslip.fit_b_least_squares(mu, (-4.875, -1.125), n_bootstrap=0).b
    assert b_sharp == pytest.approx(host, rel=1e-9)
    grad = jax.grad(lambda m: ss.b_least_squares(m, (-4.875, -1.125)))(jnp.asarray(mu))
    assert np.all(np.isfinite(np.asarray(grad))) and np.any(np.asarray(grad) != 0)


def test_event_moments_with_fixed_labels_match_the_detector(rng):
    dx = rng.exponential(1e-3, (300, 12)) * (rng.random((300, 12)) < 0.3)
    threshold = 4e-4
    labels, n = jaxslip.label_points(dx > threshold)
    moments = np.asarray(ss.event_moments(jnp.asarray(dx), labels, n))
    events = jaxslip.detect_events(dx, threshold)
    np.testing.assert_allclose(moments, events.moment, rtol=1e-12)
    # The derivative of a moment is the indicator of its points (labels held fixed).
    jac = jax.jacrev(lambda d: ss.event_moments(d, labels, n)[3])(jnp.asarray(dx))
    np.testing.assert_array_equal(np.asarray(jac), (labels == 4).astype(float))


def test_statistics_pool_additively():
    rng = np.random.default_rng(3)
    groups = [truncated_exponential(rng, 0.5, -6.0, 1.0, int(m)) for m in (50, 200, 120)]
    pooled = np.concatenate(groups)
    for stat in (
        MaximumLikelihoodB(),
        LeastSquaresB(),
        SmoothedLogDensity(points=[-5, -3, -1]),
        EventRate(mu_range=(-4.0, 0.0)),
    ):
        parts = stat.group_summaries(groups, 2.0)
        np.testing.assert_allclose(
            stat.finalize_many(parts.sum(axis=0)[None])[0],
            np.asarray(
                stat.finalize(stat.summaries(jnp.asarray(pooled), jnp.ones(pooled.size), 6.0))
            ),
            rtol=1e-12,
        )


# ------------------------------------------------------------------------------------------------
# AD plumbing on a smooth problem


def _window_problem(k, n_samples, seed=0):
    chain = jaxslip.Chain(n_blocks=8)
    # Overdamped (gamma > 2 omega_max) and stretched behind the driver from rest: every block
    # creeps forward monotonically, so every displacement (and moment) of the window is positive.
    plan = jaxslip.make_plan(
        jaxslip.Params(k=k, gamma=40.0), chain, steps=n_samples, burn_steps=0, seed=seed
    )
    rng = np.random.default_rng(seed)
    u0 = -0.2 + rng.normal(0.0, 0.002, 8)
    w0 = np.zeros(8)
    starts = np.stack([u0, w0])[None]
    base, frac = window_geometry(plan, 0.015, [0])
    labels = 1 + np.arange(8)[None, :] // 4 + 2 * (np.arange(n_samples)[:, None] // 50)
    n_clusters = int(labels.max())
    return plan, starts, base, frac, labels.astype(np.int32)[None], np.ones((1, n_clusters))


def test_window_frames_match_the_core():
    from jaxslip._simulation import frame_at

    plan = jaxslip.make_plan(
        jaxslip.Params(), jaxslip.Chain(n_blocks=8), steps=100, burn_steps=0, seed=0
    )
    for step0 in (0, 1234, 50_000):
        frame = frame_at(plan, plan.params.broadcast(1), plan.depths, step0, np.float64)
        base, frac = window_geometry(plan, 0.015, [step0])
        np.testing.assert_array_equal(np.asarray(frame.base), base)
        np.testing.assert_allclose(np.asarray(frame.frac), frac, rtol=0, atol=1e-15)


@pytest.mark.parametrize(
    "k,names,n_samples",
    [
        (0.0, ("s1", "s2", "gamma"), 150),  # the damped linear chain, no potential
        (250.0, ("s1", "s2", "k", "gamma"), 120),  # the potential on, labels held fixed
    ],
)
def test_pathwise_plumbing_matches_finite_differences(k, names, n_samples):
    plan, starts, base, frac, labels, complete = _window_problem(k, n_samples)
    theta0 = np.array([float(getattr(plan.params, n)) for n in names])
    scan = WindowScan.of(plan, complete.shape[1])
    base_params = params_with(plan.params, names, jnp.asarray(theta0))
    args = (
        jnp.asarray(plan.depths[:1]),
        jnp.asarray(base),
        jnp.asarray(frac),
        jnp.asarray(starts),
        jnp.asarray(labels),
        jnp.asarray(complete),
    )

    def moments(theta):
        p = params_with(plan.params, names, theta)
        frame = Frame(p, args[0][0], args[1][0], args[2][0])
        return scan.moments(args[3][0], frame, args[4][0])[1:]

    mu0 = np.log(np.asarray(moments(jnp.asarray(theta0))))
    assert np.all(np.isfinite(mu0))
    statistic = MaximumLikelihoodB(window=(mu0.min() - 0.3, mu0.max() + 0.3))

    def b_of(theta):
        return statistic.finalize(
            statistic.summaries(jnp.log(moments(theta)), jnp.ones(mu0.size), 1.0)
        )

    cycles = jnp.asarray(1.0)
    jac_fin = jax.jacobian(statistic.finalize)(
        statistic.summaries(jnp.asarray(mu0), jnp.ones(mu0.size), 1.0)
    )
    forward = np.einsum(
        "k,wkp->p",
        np.asarray(jac_fin),
        np.asarray(
            _forward_terms(scan, statistic, base_params, names, jnp.asarray(theta0), cycles, *args)
        ),
    )
    checkpointed = WindowScan.of(plan, complete.shape[1], checkpoint_every=47)  # 47 does not
    reverse = np.asarray(
        _reverse_terms(  # divide n
            checkpointed,
            statistic,
            base_params,
            names,
            jnp.asarray(theta0),
            cycles,
            jnp.asarray(jac_fin)[None],
            *args,
        )
    )[0, 0]
    h = 1e-5 * theta0
    fd = np.array(
        [
            (
                float(b_of(jnp.asarray(theta0 + h[i] * np.eye(len(names))[i])))
                - float(b_of(jnp.asarray(theta0 - h[i] * np.eye(len(names))[i])))
            )
            / (2 * h[i])
            for i in range(len(names))
        ]
    )
    scale = np.linalg.norm(fd)
    assert scale > 0
    assert np.linalg.norm(forward - fd) / scale < 1e-6
    assert np.linalg.norm(reverse - forward) / scale < 1e-10


# ------------------------------------------------------------------------------------------------
# Estimators


def test_smoothed_gradient_is_unbiased_for_the_smoothed_objective():
    # S(z) = sum_p a_p sin(z_p) + z_0 z_1 in units of sigma: the gradient of the Gaussian
    # smoothing at 0 is (a_p e^{-1/2}) (the product term has zero smoothed gradient at 0).
    rng = np.random.default_rng(7)
    a = np.array([1.0, -2.0, 0.5])
    truth = a * math.exp(-0.5)
    trials, m = 6000, 6
    eps = rng.standard_normal((trials, m, 3))

    def s(z):
        return np.sum(a * np.sin(z), axis=-1) + z[..., 0] * z[..., 1]

    half = 0.5 * (s(eps) - s(-eps))  # (trials, M)
    for control in (True, False):
        estimates = np.stack(
            [smoothed_gradient(half[i][None], eps[i], control)[0] for i in range(trials)]
        )
        mean = estimates.mean(axis=0)
        se = estimates.std(axis=0, ddof=1) / math.sqrt(trials)
        assert np.all(np.abs(mean - truth) < 4 * se), (control, mean, truth, se)
        # ... a check with teeth: measured se 0.006-0.009, so a bias above ~0.04 would show
        assert np.all(se < 0.015), se
    # Exact on a linear objective with the control variate, whatever the directions.
    g = np.array([0.3, -1.2, 2.0])
    direction = rng.standard_normal((m, 3))
    np.testing.assert_allclose(
        smoothed_gradient((direction @ g)[None], direction, True)[0], g, rtol=1e-12
    )


def test_regression_slope_is_exact_for_a_quadratic():
    x = 250.0 * (1 + np.linspace(-0.2, 0.2, 5))
    y = 0.3 + 0.002 * (x - 250) - 1e-5 * (x - 250) ** 2
    slope, quadratic = _slopes(x, y[None, :])
    assert slope[0] == pytest.approx(0.002 - 2e-5 * (x.mean() - 250), rel=1e-10)
    assert quadratic[0] == pytest.approx(-1e-5, rel=1e-8)


def test_tail_diagnostics_flag_heavy_tails():
    rng = np.random.default_rng(0)
    cauchy = tail_diagnostics(rng.standard_cauchy(4000))
    gauss = tail_diagnostics(rng.standard_normal(4000))
    assert cauchy["heavy"] and 0.7 < cauchy["hill_alpha"] < 1.4
    assert not gauss["heavy"] and gauss["hill_alpha"] > 2


@pytest.fixture(scope="module")
def reference_loop():
    """benchmarks/speed/reference_loop.py: plain numba RK4 in absolute coordinates."""
    spec = importlib.util.spec_from_file_location(
        "reference_loop",
        pathlib.Path(__file__).parents[1] / "benchmarks" / "speed" / "reference_loop.py",
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def small_ensembles():
    options = {
        "realizations": 8,
        "burn_cycles": 2.0,
        "relax_cycles": 0.5,
        "cycles": 1.5,
        "horizon_cycles": 60.0,
    }
    chain = jaxslip.Chain(n_blocks=8)
    return (
        Ensemble.prepare(jaxslip.Params(), chain, seed=12, **options),
        Ensemble.prepare(jaxslip.Params(), chain, seed=22, **options),
    )


def test_ensemble_restart_reproduces_simulate():
    chain = jaxslip.Chain(n_blocks=8)
    ensemble = Ensemble.prepare(
        jaxslip.Params(),
        chain,
        realizations=2,
        burn_cycles=0.4,
        relax_cycles=0.0,
        cycles=0.4,
        seed=5,
        horizon_cycles=5.0,
    )
    run = ensemble.run()
    reference = jaxslip.simulate(
        jaxslip.Params(),
        chain,
        steps=2000,
        burn_steps=2000,
        seed=5,
        realizations=2,
        potential=jaxslip.Potential(ensemble.plan.depths),
    )
    for member in range(2):
        np.testing.assert_allclose(
            np.sort(run.events.select(run.member == member).moment),
            np.sort(reference.events_of(member).moment),
            rtol=1e-12,
        )


def test_default_estimator_agrees_with_the_reference(small_ensembles):
    reference_ensemble, estimator_ensemble = small_ensembles
    names = ("k", "gamma")
    rate = EventRate()
    reference = FiniteDifferences(n_points=5, span=0.2).estimate(rate, reference_ensemble, names)
    estimate = Smoothed(scale=0.15, n_directions=8).estimate(rate, estimator_ensemble, names)
    checks = compare_to_reference(estimate, reference)
    # The rate's gradient is well determined (measured d rate / d ln k = 19.0 +- 4.1 against the
    # reference's 18.0 +- 3.3, d / d ln gamma -17.3 +- 6.2 against -20.6 +- 3.5): "pass" needs
    # |z| < 3, the reference's sign and a ratio in [0.5, 2], so a sign-flipped estimate (z near
    # 7) fails, as does one half or twice as large.
    assert [c.verdict for c in checks] == ["pass", "pass"], checks
    assert all(abs(c.reference) > 4 * c.reference_stderr for c in checks), checks
    flipped = dataclasses.replace(estimate, gradient=-np.asarray(estimate.gradient))
    assert all(c.verdict == "fail" for c in compare_to_reference(flipped, reference))
    # b's gradient is indistinguishable from 0 at this size (reference -0.02 +- 0.14 for k,
    # -0.08 +- 0.19 for gamma), so its sign cannot be checked, only the estimator's error: it
    # must agree within the noise, and the noise must stay bounded (measured combined errors
    # 0.28 and 0.38 in d b / d ln theta: under 0.5, so |z| < 3 rules out errors above ~1.5,
    # and a noisier estimator -- fewer directions, a broken error estimate -- fails).
    b = MaximumLikelihoodB()
    checks = compare_to_reference(
        Smoothed(scale=0.15, n_directions=8).estimate(b, estimator_ensemble, names),
        FiniteDifferences(n_points=5, span=0.2).estimate(b, reference_ensemble, names),
    )
    assert all(abs(c.z) < 3 for c in checks), checks
    assert all(math.hypot(c.stderr, c.reference_stderr) < 0.5 for c in checks), checks
    assert all(c.stderr > 0 and c.reference_stderr > 0 for c in checks), checks


def test_central_differences_agree_with_the_reference(small_ensembles):
    reference_ensemble, estimator_ensemble = small_ensembles
    names = ("k", "gamma")
    central = jaxslip.CentralDifferences()
    rate = EventRate()
    reference = FiniteDifferences(n_points=5, span=0.2).estimate(rate, reference_ensemble, names)
    checks = compare_to_reference(central.estimate(rate, estimator_ensemble, names), reference)
    assert [c.verdict for c in checks] == ["pass", "pass"], checks
    b = MaximumLikelihoodB()
    checks = compare_to_reference(
        central.estimate(b, estimator_ensemble, names),
        FiniteDifferences(n_points=5, span=0.2).estimate(b, reference_ensemble, names),
    )
    assert all(abs(c.z) < 3 for c in checks), checks
    # bounded noise, as for Smoothed above: measured combined errors 0.26 (k) and 0.26 (gamma)
    # in d b / d ln theta (CentralDifferences(span=0.1): 0.27 and 0.45; its k slope of the rate
    # failed, z = -1.5 at ratio 0.44: the noise of a narrow span), so |z| < 3 rules out errors
    # above ~0.8
    assert all(math.hypot(c.stderr, c.reference_stderr) < 0.6 for c in checks), checks
    assert all(c.stderr > 0 and c.reference_stderr > 0 for c in checks), checks


def test_windows_continue_the_recorded_run(small_ensembles):
    # A window integrated from its recorded start must land on the next window's recorded start:
    # the same potential, frame and step as the ensemble's run.
    ensemble = small_ensembles[1].with_lengths(cycles=0.5)
    window = ensemble.steps // 2
    run = ensemble.run(window_steps=window)
    starts = run.window_starts[0]  # (realizations, windows, 2, N)
    step0 = run.start_step + run.relax_steps
    dx = window_displacements(
        ensemble.plan,
        ensemble.params,
        ensemble.plan.depths,
        starts[:, 0],
        np.full(ensemble.realizations, step0),
        window,
    )
    u_end = starts[:, 0, 0] + np.sum(dx - 0.015 * ensemble.plan.dt, axis=1)
    np.testing.assert_allclose(u_end, starts[:, 1, 0], rtol=0, atol=1e-9)


def test_pathwise_forward_and_reverse_agree_and_miss_the_rate(small_ensembles):
    ensemble = small_ensembles[1].with_lengths(cycles=0.5)
    names = ("k", "gamma")
    forward = PathwiseForward(window_cycles=0.25).estimate(MaximumLikelihoodB(), ensemble, names)
    reverse = PathwiseReverse(window_cycles=0.25, checkpoint_every=300).estimate(
        MaximumLikelihoodB(), ensemble, names
    )
    np.testing.assert_allclose(reverse.gradient, forward.gradient, rtol=1e-9, atol=1e-14)
    assert forward.diagnostics["n_windows"] == 2 * ensemble.realizations
    # A count is piecewise constant: with the labels held fixed its derivative is exactly 0.
    rate = PathwiseForward(window_cycles=0.25).estimate(EventRate(), ensemble, names)
    assert np.all(rate.gradient == 0)


def test_statistic_function_works_with_jax_grad(small_ensembles):
    ensemble = small_ensembles[1].with_lengths(cycles=0.5)
    seen = []
    estimator = Smoothed(n_directions=3)
    b = differentiable_statistic(
        MaximumLikelihoodB(), ensemble, estimator, names=("k", "gamma"), on_estimate=seen.append
    )
    theta = {"k": 250.0, "gamma": 3.0}
    value, grad = jax.value_and_grad(lambda t: (b(t, 4) - 0.5) ** 2)(theta)
    direct = estimator.estimate(MaximumLikelihoodB(), ensemble, ("k", "gamma"), seed=4)
    assert float(value) == pytest.approx((float(direct.value) - 0.5) ** 2, rel=1e-12)
    outer = 2 * (float(direct.value) - 0.5)
    assert float(grad["k"]) == pytest.approx(outer * direct.gradient[0], rel=1e-10)
    assert float(grad["gamma"]) == pytest.approx(outer * direct.gradient[1], rel=1e-10)
    assert len(seen) == 1
    with pytest.raises(ValueError, match="outside jit"):
        jax.jit(b)(theta)


# ------------------------------------------------------------------------------------------------
# Fitting


class _RateTarget(AbstractTarget):
    rate: float

    @property
    def statistic(self) -> AbstractStatistic:
        return EventRate()

    def loss(self, value):
        return (value / self.rate - 1.0) ** 2

    @property
    def label(self):
        return f"rate {self.rate:g}"


def test_fit_recovers_a_synthetic_target(small_ensembles):
    ensemble = small_ensembles[1]
    true_k = 275.0  # the fit starts at 250 and is not told
    truth, _, _ = estimate_value(EventRate(), ensemble, ("k",), {"k": true_k})
    target = _RateTarget(rate=float(truth))
    result = fit(
        target,
        ensemble,
        names=("k",),
        init={"k": 250.0},
        estimator=Smoothed(scale=0.1, n_directions=3),
        optimizer=optax.adam(0.03),
        steps=12,
        progress=False,
    )
    assert abs(result.params["k"] - true_k) < 0.04 * true_k, result.params
    assert result.loss_history[-1] < result.loss_history[0]
    assert math.isfinite(result.stderr["k"]) and result.stderr["k"] > 0


def test_target_curve_round_trip(tmp_path):
    path = write_target_curve(
        tmp_path / "curve.csv", [-5.0, -4.5, -4.0], [-1.5, -1.6, -1.8], sigma=[0.1, 0.1, 0.2]
    )
    target = load_target_curve(path)
    assert isinstance(target, CurveTarget)
    assert target.mu == (-5.0, -4.5, -4.0) and target.sigma == (0.1, 0.1, 0.2)
    assert float(target.loss(jnp.asarray([-1.5, -1.6, -1.8]))) == 0.0
    (tmp_path / "bad.csv").write_text("x,y\n1,2\n")
    with pytest.raises(ValueError, match="columns mu and lnP"):
        load_target_curve(tmp_path / "bad.csv")


def test_pathwise_growth_is_the_pathwise_gradient_at_each_length(small_ensembles, reference_loop):
    ensemble = small_ensembles[1].with_lengths(cycles=0.5)
    names = ("k", "gamma")
    growth = jaxslip.pathwise_growth(
        MaximumLikelihoodB(), ensemble, names, window_cycles=(0.5, 0.25), n_tangent_windows=3
    )
    np.testing.assert_array_equal(growth.window_cycles, [0.25, 0.5])  # sorted
    assert growth.names == names and growth.gradient.shape == (2, 2)
    # Each length is PathwiseForward at that length over the same stretch of the same run.
    for i, length in enumerate((0.25, 0.5)):
        est = PathwiseForward(window_cycles=length).estimate(MaximumLikelihoodB(), ensemble, names)
        g, s = est.relative()
        np.testing.assert_allclose(growth.gradient[i], np.ravel(g), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(growth.stderr[i], np.ravel(s), rtol=1e-12, atol=1e-15)
    # The state tangent |d(x, x')/d ln theta| along the first windows, against central finite
    # differences (ln theta +- 1e-6) of the numba RK4 loop of benchmarks/ integrated from the same
    # window starts in absolute coordinates (x = i + u + v t): measured relative differences
    # below 3e-7 (the differences' own error: 1e-12 truncation, ~1e-9 rounding); 1e-5.
    run = ensemble.run(window_steps=ensemble.steps)
    starts = run.window_starts[0, :3, 0]
    t0 = (run.start_step + run.relax_steps) * ensemble.plan.dt
    p = {n: float(v) for n, v in jaxslip.Params().as_dict().items()}
    blocks = np.arange(1, 9)

    def state(r, name, factor, n_steps):
        q = {**p, name: p[name] * factor}
        x, velocity = reference_loop.rk4_run(
            blocks + starts[r, 0] + q["v"] * t0,
            starts[r, 1] + q["v"],
            np.asarray(ensemble.plan.depths[r], float),
            *(q[n] for n in ("s1", "s2", "k", "d", "v", "gamma")),
            ensemble.plan.dt,
            n_steps,
            t0,
        )
        return np.concatenate([x, velocity])

    h = 1e-6
    for j in range(0, growth.tangent_time.size, growth.tangent_time.size // 5):
        n_steps = int(round(growth.tangent_time[j] * ensemble.cycle_steps))
        norms = [
            math.sqrt(
                sum(
                    np.sum(((state(r, n, math.exp(h), n_steps) - state(r, n, math.exp(-h), n_steps))
                            / (2 * h)) ** 2)
                    for n in names
                )
            )
            for r in range(3)
        ]  # fmt: skip
        assert growth.tangent_median[j] == pytest.approx(np.median(norms), rel=1e-5), j
        assert growth.tangent_max[j] == pytest.approx(np.max(norms), rel=1e-5), j
    assert 0 < growth.tangent_time[0] < growth.tangent_time[-1] <= 0.5 + 1e-12
    # The rate is the slope of the log median over the window: against numpy's line through the
    # returned curve, which keeps one sample in 12 (measured 1 % apart: -2.18 and -2.20).
    slope = np.polyfit(growth.tangent_time, np.log(growth.tangent_median), 1)[0]
    assert growth.growth_rate == pytest.approx(slope, rel=0.03)
