"""Drawn potentials cover the wells below site 0 that small d needs."""

import numpy as np

import jaxslip


def test_small_d_uses_several_wells_and_runs():
    # d = 5 needs 3 wells per side: block 1 at x = 1 feels sites down to -2, which a potential
    # starting at site 0 does not have (this stopped with "left_potential" at the first chunk).
    run = jaxslip.simulate(jaxslip.Params(d=5.0), jaxslip.Chain(8), steps=2000, burn_steps=0,
                           seed=3)
    assert run.plan.wells_per_side == 3
    assert run.plan.first_site <= -run.plan.wells_per_side
    assert run.status == "ok"
    assert np.all(np.isfinite(run.final_positions))


def test_explicit_potential_starts_at_site_zero():
    depths = np.random.default_rng(0).random(80)
    run = jaxslip.simulate(chain=jaxslip.Chain(8), potential=jaxslip.Potential(depths), steps=2000,
                           burn_steps=0)
    assert run.plan.first_site == 0
    np.testing.assert_array_equal(run.plan.depths[0], depths)
