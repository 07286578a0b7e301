"""Economy of the model: float32 against float64, and the truncation of the sum over wells."""

import jax.numpy as jnp
import numpy as np
import pytest
import scipy.stats

import jaxslip
from jaxslip._model import truncation_bound, well_force, wells_per_side


def _ensemble(dtype, seed):
    return jaxslip.simulate(
        chain=jaxslip.Chain(n_blocks=16),
        steps=30_000,
        burn_steps=5_000,
        seed=seed,
        realizations=4,
        integrator=jaxslip.Integrator(dtype=dtype),
    )


def test_float32_statistics_match_float64():
    double = _ensemble(jnp.float64, seed=1)
    single = _ensemble(jnp.float32, seed=1)
    other = _ensemble(jnp.float64, seed=2)  # independent realizations: the noise scale
    assert double.status == single.status == "ok"
    assert len(double.events) > 300
    assert abs(len(single.events) - len(double.events)) <= 0.05 * len(double.events)
    ks_precision = scipy.stats.ks_2samp(double.mu, single.mu).statistic
    ks_noise = scipy.stats.ks_2samp(double.mu, other.mu).statistic
    assert ks_precision < 0.05
    assert ks_precision <= ks_noise
    assert abs(double.mu.mean() - single.mu.mean()) < 0.05
    # Co-moving coordinates keep float32 near O(1): the chains end where float64 puts them.
    np.testing.assert_allclose(single.final_positions, double.final_positions, atol=1e-3)
    # More than the same distribution: the same events (start, blocks, duration), and their
    # magnitudes within float32's rounding. Measured here: 502 of 502 events matched, max
    # |delta mu| 7.1e-5 (benchmarks/accuracy/float32.py: 99.97% and 99.94% of the events of 8
    # chains of 50 blocks over 60 cycles, standard and Fig. 2 sets). Each dx carries at most float32's spacing near |u| < 2, 2.4e-7, against
    # dx >= dx_min = 4e-4, so |delta mu| <= 6e-4 even if every point's rounding added up; 1e-3
    # holds that, and a lost or split event fails the count. Independent realizations share
    # none (0 of 502).
    matched, deltas = _same_events(single, double)
    assert matched >= 0.99 * len(double.events)
    assert max(deltas) < 1e-3
    assert _same_events(other, double)[0] < 0.1 * len(double.events)


def _same_events(run_a, run_b):
    """Events of run_a that run_b has too (same member, start, blocks, duration), and the
    magnitude differences of those."""

    def keyed(run):
        e = run.events
        keys = zip(run.member, e.step_start, e.first_block, e.last_block, e.duration)
        return {tuple(int(x) for x in key): mu for key, mu in zip(keys, run.mu)}

    a, b = keyed(run_a), keyed(run_b)
    common = a.keys() & b.keys()
    return len(common), [abs(a[k] - b[k]) for k in common] or [np.inf]


@pytest.mark.parametrize("d", [0.5, 2.0, 5.0, 50.0])
@pytest.mark.parametrize("m", [1, 2, 3, 5])
def test_truncation_bound_holds(d, m, rng):
    k, n_sites = 250.0, 200
    depths = rng.random(n_sites)
    x = 100.0 + 3.0 * rng.random(2000)
    base = np.floor(x).astype(np.int32) - 1  # an integer part, as the co-moving frame keeps it
    truncated = np.asarray(
        well_force(jnp.asarray(x - base), jnp.asarray(base), jnp.asarray(depths), k, d, m)
    )
    z = x[:, None] - np.arange(n_sites)[None, :]
    full = -k * np.sum(depths[None, :] * z * np.exp(-d * z * z), axis=1)
    bound = truncation_bound(k, d, depths.max(), m)
    rounding = 1e3 * np.finfo(float).eps * k
    error = np.abs(truncated - full).max()
    assert error <= bound + rounding
    if bound > 1e3 * rounding:  # where truncation dominates, the bound is not loose
        assert error >= bound / 10


def test_wells_follow_the_tolerance():
    # At the paper's d = 50 the two nearest wells leave 2 k e^{-50} ~ 1e-19.
    assert wells_per_side(250.0, 50.0, 1.0, 1e-12) == 1
    assert truncation_bound(250.0, 50.0, 1.0, 1) < 1e-18
    assert wells_per_side(250.0, 50.0, 1.0, 1e-30) == 2
    for d, tol in ((2.0, 1e-3), (2.0, 1e-12), (0.5, 1e-6)):
        m = wells_per_side(250.0, d, 1.0, tol)
        assert truncation_bound(250.0, d, 1.0, m) <= tol < truncation_bound(250.0, d, 1.0, m - 1)
    plan = jaxslip.make_plan(
        jaxslip.Params(d=2.0),
        jaxslip.Chain(n_blocks=4),
        steps=10,
        burn_steps=0,
        integrator=jaxslip.Integrator(potential_tolerance=1e-3),
    )
    assert plan.wells_per_side == wells_per_side(250.0, 2.0, plan.depths.max(), 1e-3)
