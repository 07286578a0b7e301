"""float32 runs of the random-potential chain: refused where float32 cannot resolve the slip
threshold in the co-moving frame, accepted at the paper's sets; the scale the check uses bounds
the co-moving state (`jaxslip/_integration/_precision.py`). The statistics are compared in
`test_economy.py::test_float32_statistics_match_float64` and `benchmarks/accuracy/float32.py`."""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxslip
from jaxslip._integration import (
    FLOAT32_MAX_RESOLUTION,
    co_moving_scale,
    float32_resolution,
)

FLOAT32 = jaxslip.Integrator(dtype=jnp.float32)


@pytest.mark.parametrize("params", [jaxslip.Params.standard(), jaxslip.Params.fig2()])
def test_float32_accepted_at_the_papers_sets(params):
    # U = 1 + k / (s2 sqrt(2 e d)) = 1.76 (standard), 2.06 (Fig. 2): float32's spacing 1.2e-7 and
    # 2.4e-7 against dx_min = 4e-4, rho 3e-4 and 6e-4, far inside the validated 1e-2.
    plan = jaxslip.make_plan(params, cycles=1.0, burn_cycles=0.0, integrator=FLOAT32)
    scale = co_moving_scale(0.0, float(params.k), float(params.d), float(params.s2), 1.0)
    assert 1.5 < scale < 2.5
    rho = float32_resolution(scale, 2 * float(params.v) * plan.dt)
    assert rho < 1e-3


def _refusals():
    standard = jaxslip.Params.standard()
    n = 50
    return {
        # dx_min = 0.005 v dt = 1e-6: float32's spacing near 1.76 (1.2e-7) is 0.12 of it.
        "small threshold": {"events": jaxslip.EventOptions(threshold_factor=0.005)},
        # dt = Delta / 64: dx_min = 6.25e-6, rho = 0.019.
        "small step": {"integrator_dt": 0.0002 / 0.015 / 64, "params": standard},
        # s2 = 0.02: the chain lags by up to k / (s2 sqrt(2 e d)) = 758 sites, spacing 6.1e-5.
        "weak driver spring": {"params": jaxslip.Params(s2=0.02)},
        # A chain started 3000 sites ahead (a saved state's absolute positions as offsets).
        "large offsets": {
            "chain": jaxslip.Chain(n, initial=jaxslip.Given(np.arange(1, n + 1) + 3000.0))
        },
    }


@pytest.mark.parametrize("case", list(_refusals()))
def test_float32_refused_where_it_cannot_resolve_the_threshold(case):
    kwargs = dict(_refusals()[case])
    dt = kwargs.pop("integrator_dt", None)
    for dtype in (jnp.float64, jnp.float32):
        kwargs["integrator"] = jaxslip.Integrator(dtype=dtype, dt=dt)
        if dtype == jnp.float64:  # the same run in float64 is accepted
            jaxslip.make_plan(cycles=0.1, burn_cycles=0.0, **kwargs)
            continue
        with pytest.raises(ValueError, match="float32 cannot resolve this run") as error:
            jaxslip.make_plan(cycles=0.1, burn_cycles=0.0, **kwargs)
        message = str(error.value)
        assert "\n" not in message and "dtype=jnp.float64" in message


def test_refusal_threshold_is_the_resolution_limit():
    # The check refuses exactly above FLOAT32_MAX_RESOLUTION: a threshold factor c gives
    # rho = spacing32(1.76) / (c v dt); the c at which rho crosses the limit, and 1% either side.
    spacing = float(np.spacing(np.float32(co_moving_scale(0.0, 250.0, 50.0, 20.0, 1.0))))
    c_limit = spacing / (FLOAT32_MAX_RESOLUTION * 0.0002)
    jaxslip.make_plan(
        cycles=0.1,
        burn_cycles=0.0,
        integrator=FLOAT32,
        events=jaxslip.EventOptions(threshold_factor=1.01 * c_limit),
    )
    with pytest.raises(ValueError, match="float32 cannot resolve"):
        jaxslip.make_plan(
            cycles=0.1,
            burn_cycles=0.0,
            integrator=FLOAT32,
            events=jaxslip.EventOptions(threshold_factor=0.99 * c_limit),
        )


@pytest.mark.parametrize("s2", [20.0, 2.0])
def test_scale_bounds_the_co_moving_state(s2):
    # The check's U must bound |u| = |x - i - v t| over a run, transient included, or it would
    # accept runs it cannot resolve. At s2 = 2 the chain lags ~10x further than at s2 = 20.
    # 8 blocks, 8 cycles from rest (the lag at s2 = 2 builds up within ~3 cycles): ~2 s.
    params = jaxslip.Params(s2=s2)
    run = jaxslip.simulate(
        params,
        jaxslip.Chain(n_blocks=8),
        cycles=8.0,
        burn_cycles=0.0,
        seed=3,
        save_positions=True,
    )
    assert run.status == "ok"
    t = np.arange(run.positions.shape[0]) * run.plan.dt  # samples from t = 0
    u = run.positions - np.arange(1, 9)[None, :] - 0.015 * t[:, None]
    scale = co_moving_scale(0.0, 250.0, 50.0, s2, 1.0)
    assert np.abs(u).max() <= scale
    # ... and is not loose by orders of magnitude (it would refuse runs float32 resolves).
    assert np.abs(u).max() >= 0.05 * scale
