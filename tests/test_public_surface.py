"""Public names no other test checked an answer of (issue 29, item 8): profile_fit's numbers
against the loss computed here, plot_fit and plot_fit_profile against what they were given,
BTarget's loss, AllEvents' normalization, default_estimator, Uniform, Snapshot, time-based
checkpoints, and the scan and fit flags no test passed, each checked in the results file it
names. Systems are tiny (N = 8, a cycle or less); the costs are given per test."""

import json
import math
import pickle

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize
import xarray as xr

import jaxslip
import jaxslip._simulation._checkpoint as checkpoint_module
from jaxslip._cli import main
from jaxslip._fit._curve_statistic import CurveStatistic
from jaxslip._simulation import execute_plan, make_plan
from reference_statistics import least_squares_b, maximum_likelihood_b


# ------------------------------------------------------------------------------------------------
# A b fit, its profile and its plots


@pytest.fixture(scope="module")
def b_fit():
    """gamma fitted to b = 0.6 +- 0.05 on [-6, -1], with the default estimator (2 steps). One
    collected cycle: with half a cycle (about 30 events per set) the Jacobian of central
    differences is lost in its own noise, the fit says gamma is undetermined and has no
    covariance, so there would be no profile (only the slice) to check with that estimator."""
    ensemble = jaxslip.Ensemble.prepare(
        jaxslip.Params(),
        jaxslip.Chain(n_blocks=8),
        realizations=4,
        burn_cycles=0.5,
        relax_cycles=0.1,
        cycles=1.0,
        seed=7,
        horizon_cycles=20.0,
    )
    target = jaxslip.BTarget(b=0.6, window=(-6.0, -1.0), sigma=0.05)
    result = jaxslip.fit(target, ensemble, names=("gamma",), steps=2, progress=False)
    return target, result


def _set_mu(run, s):
    """The magnitudes of parameter set s of an EnsembleRun, all realizations pooled."""
    return run.events.mu[run.member // run.realizations == s]


def _score_root_b(mu, lo, hi) -> float:
    """b of the exponential truncated to [lo, hi] as the root of its score equation,
    mean(mu - lo) = 1 / b - L / (e^{b L} - 1), by scipy's brentq: precise to ~1e-15, where a
    minimization of the likelihood (reference_statistics) finds b only to ~sqrt(eps) of its
    scale (measured: 6e-9 to 1.6e-8 off at b = 0.02-0.44 from 17-42 events)."""
    x = np.asarray(mu)[(mu >= lo) & (mu <= hi)] - lo
    length, mean = hi - lo, float(np.mean(x))

    def score(b):
        t = b * length
        if abs(t) < 1e-6:  # 1/b - L/(e^t - 1) -> L/2 - b L^2/12 near b = 0
            return length / 2 - b * length**2 / 12 - mean
        return 1.0 / b - length / math.expm1(t) - mean

    return scipy.optimize.brentq(score, -50.0, 49.9, xtol=1e-15, rtol=1e-15)


def test_b_target_loss_and_the_default_estimator(b_fit):
    target, result = b_fit
    # BTarget's loss is ((b - target) / sigma)^2 of the b it is handed
    assert float(target.loss(0.7)) == pytest.approx(((0.7 - 0.6) / 0.05) ** 2, rel=1e-12)
    # The fit used the default estimator (none was given): the smoothed one, whose description
    # the result records
    assert isinstance(jaxslip.default_estimator(), jaxslip.Smoothed)
    assert result.estimator == jaxslip.default_estimator().description


def test_profile_is_the_loss_computed_here_at_its_points(b_fit):
    # Cost: the fit (module fixture) and two runs of 7 parameter sets, about 30 s here.
    target, result = b_fit
    # +/- 1 standard error (here 43 % of gamma): at the default 3 the grid reaches a factor e, where
    # a set has no event in the window and b is undefined.
    profile = jaxslip.profile_fit(result, points=3, span=1.0, n_bootstrap=20)
    (gamma,) = profile.profiles
    assert gamma.name == "gamma" and gamma.grid.size == 3
    assert gamma.grid[1] == pytest.approx(result.params["gamma"], rel=1e-12)
    # The profile's runs again, the same batch (the fit, the slice's points, the profile's: one
    # fitted parameter, so the same values), from the fit's final state ...
    ensemble = result.ensembles[0]
    values = np.r_[result.params["gamma"], gamma.grid, gamma.grid]
    run = ensemble.run(jaxslip.Params(**{**ensemble.params.as_dict(), "gamma": values}))
    # ... and b of each set by scipy's root of the maximum-likelihood equation on its pooled events.
    b = np.array([_score_root_b(_set_mu(run, s), -6.0, -1.0) for s in range(7)])
    np.testing.assert_allclose(b[1:4], b[4:7], rtol=1e-12)  # the slice and the profile agree
    # Delta chi^2 = w ((b_j - 0.6)^2 - (b_0 - 0.6)^2), the weight w = 1 / (sigma^2 + the model's
    # variance of b at the fit) held fixed: one w fits all three points, and 1/w >= sigma^2.
    delta = (b[1:4] - 0.6) ** 2 - (b[0] - 0.6) ** 2
    w = float(np.dot(gamma.slice, delta) / np.dot(delta, delta))
    # b to ~1e-15 on both sides: a weight that differs between the points, or a b of other
    # events, is off by far more than 1e-9.
    np.testing.assert_allclose(gamma.slice, w * delta, rtol=1e-9, atol=1e-9)
    assert gamma.slice[1] == pytest.approx(0.0, abs=1e-9) and 1 / w >= 0.05**2 * (1 - 1e-9)
    np.testing.assert_allclose(gamma.profile, gamma.slice, rtol=1e-9, atol=1e-12)
    # plot_fit_profile draws those points; plot_fit each step's b, the target and the losses
    figure = jaxslip.plot_fit_profile(profile)
    drawn = figure.axes[0].containers[0].lines[0].get_xydata()
    np.testing.assert_allclose(drawn[:, 0], gamma.grid, rtol=1e-12)
    np.testing.assert_allclose(drawn[:, 1], gamma.slice, rtol=1e-12, atol=1e-12)
    figure = jaxslip.plot_fit(result)
    b_panel, loss_panel = figure.axes[0], figure.axes[1]
    steps_b = b_panel.containers[0].lines[0].get_xydata()
    np.testing.assert_allclose(steps_b[:, 1], [np.ravel(h["values"])[0] for h in result.history])
    assert any(np.allclose(line.get_ydata(), 0.6) for line in b_panel.lines)  # the target
    np.testing.assert_allclose(loss_panel.lines[0].get_ydata(), result.loss_history, rtol=1e-12)


# ------------------------------------------------------------------------------------------------
# AllEvents, Uniform, Snapshot


def test_all_events_normalizes_by_every_event(rng):
    # Events at bin centres (a kernel of w/32 then gives hard counts exactly), some outside the
    # curve's range: ln P_j = ln(n_j / (N w)) with N every event, counted with numpy.
    w = 0.25
    centres = np.arange(-5.0, -0.9, w) + w / 2
    mu = rng.choice(np.r_[centres, [-8.125, 1.125]], size=3000)
    curve = jaxslip.CurveTarget(
        mu=centres[2:-2],
        log_density=np.zeros(centres.size - 4),
        normalization=jaxslip.AllEvents(),
        bin_width=w,
    )
    assert isinstance(curve.statistic_at(0.0), CurveStatistic)
    counts = np.array([np.sum(mu == c) for c in centres[2:-2]])
    # jaxslip's smoothed counts carry half an event each (c0 = 0.5, docs/fits.md)
    expected = np.log((counts + 0.5) / (mu.size * w))
    np.testing.assert_allclose(np.asarray(curve.statistic_at(0.0)(mu)), expected, rtol=1e-9)


def test_uniform_start_moves_the_chain_as_one_block():
    # k = 0 and every block at x_i = i at rest: the springs between blocks stay at rest length
    # and each block follows X'' = s2 (v t - X) - gamma X' from X = X' = 0, the exact affine
    # solution (matrix exponential, scipy). RK4's error at omega dt = 0.06: measured 6e-12.
    steps = 3000
    run = jaxslip.simulate(
        jaxslip.Params(k=0.0),
        jaxslip.Chain(4, initial=jaxslip.Uniform()),
        steps=steps,
        burn_steps=0,
        save_positions=True,
    )
    np.testing.assert_array_equal(run.plan.initial_offsets, 0.0)
    offsets = run.positions - np.arange(1, 5)
    assert np.max(np.ptp(offsets, axis=1)) < 1e-12  # one block
    s2, v, gamma, dt = 20.0, 0.015, 3.0, run.plan.dt
    # (X, X', t, 1): X'' = -s2 X - gamma X' + s2 v t, t' = 1
    system = np.zeros((4, 4))
    system[0, 1], system[1, :3], system[2, 3] = 1.0, (-s2, -gamma, s2 * v), 1.0
    exact = [
        (scipy.linalg.expm(system * n * dt) @ [0.0, 0.0, 0.0, 1.0])[0] for n in range(steps + 1)
    ]
    np.testing.assert_allclose(offsets[:, 0], exact, rtol=0, atol=1e-9)
    assert np.max(np.abs(exact)) > 1e-3  # the chain moved


def test_snapshot_is_the_state_a_simulation_reaches():
    # The ensemble's burnt-in state against `simulate` of the same potentials for the same
    # number of steps: u = x - i - v t, w = x' - v.
    ensemble = jaxslip.Ensemble.prepare(
        jaxslip.Params(),
        jaxslip.Chain(n_blocks=8),
        realizations=2,
        burn_cycles=0.2,
        relax_cycles=0.0,
        cycles=0.1,
        seed=3,
        horizon_cycles=5.0,
    )
    snapshot = ensemble.snapshot
    assert isinstance(snapshot, jaxslip.Snapshot) and snapshot.realizations == 2
    run = jaxslip.simulate(
        jaxslip.Params(),
        jaxslip.Chain(n_blocks=8),
        steps=snapshot.step,
        burn_steps=0,
        realizations=2,
        potential=jaxslip.Potential(ensemble.plan.depths),
    )
    t = snapshot.step * run.plan.dt
    np.testing.assert_allclose(
        snapshot.u, run.final_positions - np.arange(1, 9) - 0.015 * t, rtol=0, atol=1e-9
    )
    np.testing.assert_allclose(snapshot.w, run.final_velocities - 0.015, rtol=0, atol=1e-9)
    assert snapshot.step == round(0.2 / (0.015 * run.plan.dt))


# ------------------------------------------------------------------------------------------------
# Time-based checkpoints (checkpoint_every > 0)


class _Clock:
    """time.monotonic for the checkpoint module: one second more at every reading."""

    def __init__(self):
        self.now = 0.0

    def monotonic(self):
        self.now += 1.0
        return self.now


def test_checkpoints_every_few_seconds_and_a_resumed_run_equals_a_whole_one(tmp_path, monkeypatch):
    # The clock reads once when the checkpoint starts and once per chunk (due?) and per save: with
    # a save due every 2.5 s, the loop saves after chunks 3, 6 and 9 of 10 (next_chunk 3, 6, 9).
    plan = make_plan(
        jaxslip.Params(),
        jaxslip.Chain(4, initial=jaxslip.RandomOffsets(0.1)),
        steps=1000,
        burn_steps=0,
        seed=2,
        integrator=jaxslip.Integrator(chunk_samples=100),
    )
    whole = execute_plan(plan)
    saved, real = [], checkpoint_module.write_atomically

    class Killed(Exception):
        pass

    def spy(target, write, kill_after=None):
        real(target, write)
        with open(target, "rb") as file:
            saved.append(pickle.load(file)["header"]["next_chunk"])
        if len(saved) == 2:
            raise Killed

    monkeypatch.setattr(checkpoint_module, "time", _Clock())
    monkeypatch.setattr(checkpoint_module, "write_atomically", spy)
    path = tmp_path / "run.ckpt"
    with pytest.raises(Killed):
        execute_plan(plan, checkpoint=path, checkpoint_every=2.5)
    assert saved == [3, 6] and path.exists()
    monkeypatch.setattr(checkpoint_module, "write_atomically", real)
    resumed = execute_plan(plan, checkpoint=path, checkpoint_every=2.5)
    assert not path.exists()  # spent when the run ended
    for name in ("step_start", "duration", "first_block", "last_block", "n_points", "moment"):
        np.testing.assert_array_equal(getattr(resumed.events, name), getattr(whole.events, name))
    np.testing.assert_array_equal(resumed.final_positions, whole.final_positions)


# ------------------------------------------------------------------------------------------------
# Scan flags, each in the file it names


def test_scan_flags_reach_the_scan(tmp_path, capsys):
    # Cost: one tiny adaptive float32 scan of two points (compilation dominates).
    out = tmp_path / "scan.nc"
    argv = ["scan", "--N", "8", "--steps", "20000", "--burn-steps", "200", "--quiet"]
    argv += ["--preset", "fig2", "--k", "320,350", "--threshold-factor", "1.5"]
    argv += ["--connectivity", "8", "--precision", "float32", "--solver", "tsit5"]
    argv += ["--rtol", "1e-5", "--atol", "1e-8", "--dt", "0.01", "--sample-every", "2"]
    argv += ["--init", "random", "--delta", "0.05", "--window", "-7", "-2", "--bin-width", "0.5"]
    argv += ["--n-bootstrap", "5", "--keep-events", "--out", str(out)]
    assert main(argv) == 0, capsys.readouterr().err
    with xr.open_dataset(out) as ds:
        ds = ds.load()
    settings = json.loads(ds.attrs["settings"])
    base, integrator = settings["base"], settings["integrator"]
    assert (base["s1"], base["gamma"], base["threshold_factor"]) == (30.0, 4.0, 1.5)  # fig2
    assert settings["grid"] == {"k": [320.0, 350.0]} and settings["connectivity"] == 8
    assert integrator["solver"] == "tsit5" and integrator["precision"] == "float32"
    controller = integrator["controller"]
    assert (controller["kind"], controller["rtol"], controller["atol"]) == ("pid", 1e-5, 1e-8)
    assert (integrator["dt"], integrator["sample_every"]) == (0.01, 2)
    assert settings["chain"]["initial"] == {"kind": "random", "delta": 0.05}
    assert settings["statistics"]["window"] == [-7.0, -2.0]
    assert settings["statistics"]["bin_width"] == 0.5
    # ... and the numbers: each point's b on [-7, -2], ML by scipy and least squares in bins of
    # 0.5 by numpy, on the point's own stored events
    for k in (320.0, 350.0):
        point = ds.sel(k=k)
        mu = ds.event_mu.values[ds.event_k.values == k]
        assert int(point.n_events) == mu.size > 10
        b, _, _ = maximum_likelihood_b(mu, -7.0, -2.0)
        assert float(point.b_maximum_likelihood) == pytest.approx(b, abs=1e-6)
        assert float(point.b_least_squares) == pytest.approx(
            least_squares_b(mu, -7.0, -2.0, 0.5)[0], rel=1e-9
        )


def test_scan_law_reaches_the_carlson_langer_scan(tmp_path, capsys):
    out = tmp_path / "cl.nc"
    argv = ["scan", "--model", "carlson-langer", "--law", "1989", "--nu", "0.05"]
    argv += ["--alpha", "2,3", "--N", "8", "--cycles", "0.3", "--burn-cycles", "0.3"]
    argv += ["--n-bootstrap", "5", "--quiet", "--out", str(out)]
    assert main(argv) == 0, capsys.readouterr().err
    with xr.open_dataset(out) as ds:
        settings = json.loads(ds.attrs["settings"])
    assert settings["base"]["law"] == "1989" and settings["base"]["nu"] == 0.05
    assert settings["grid"] == {"alpha": [2.0, 3.0]}


# ------------------------------------------------------------------------------------------------
# Fit flags, each in the results file it names

FIT_TINY = ["--N", "8", "--realizations", "2", "--cycles", "0.5", "--burn-cycles", "0.3"]
FIT_TINY += ["--relax-cycles", "0.1", "--quiet", "--no-plot"]


def test_fit_flags_reach_the_fit_of_a_curve(tmp_path, capsys):
    curve = jaxslip.write_target_curve(
        tmp_path / "curve.csv", [-5.0, -4.0, -3.0], [-1.6, -1.8, -2.1], sigma=[0.2, 0.2, 0.3]
    )
    out = tmp_path / "fit.json"
    argv = ["fit", "--target", str(curve), "--params", "k", "--iterations", "2"]
    argv += ["--optimizer", "adam", "--learning-rate", "0.02", "--estimator", "smoothed"]
    argv += ["--scale", "0.2", "--directions", "2", "--curve-binning", "smoothed"]
    argv += ["--target-correlation", "independent", "--bin-width", "0.5"]
    argv += ["--initial-state", "random", "--fit-seed", "3", "--out", str(out), *FIT_TINY]
    assert main(argv) == 0, capsys.readouterr().err
    payload = json.loads(out.read_text())
    assert payload["optimizer"] == "adam(learning_rate=0.02)"
    assert payload["estimator"] == jaxslip.Smoothed(scale=0.2, n_directions=2).description
    target = payload["target"]
    assert (target["bin_width"], target["binning"], target["correlation"]) == (
        0.5,
        "smoothed",
        "independent",
    )
    assert payload["ensemble"]["initial"] == {"kind": "random", "delta": 0.1}
    assert payload["fit_seed"] == 3
    # adam's first step in ln k is -learning_rate * sign(gradient) (its bias-corrected moments)
    z = np.log([h["theta"][0] for h in payload["history"]])
    assert abs(z[1] - z[0]) == pytest.approx(0.02, rel=1e-6)


def test_fit_flags_reach_the_fit_of_a_b_value(tmp_path, capsys):
    out = tmp_path / "fit.json"
    argv = ["fit", "--target-b", "0.5", "--target-sigma", "0.1", "--window", "-6", "-2"]
    argv += ["--params", "gamma", "--iterations", "2", "--max-step", "0.05"]
    argv += ["--estimator", "finite-differences", "--out", str(out), *FIT_TINY]
    assert main(argv) == 0, capsys.readouterr().err
    payload = json.loads(out.read_text())
    target = payload["target"]
    assert (target["b"], target["window"], target["sigma"]) == (0.5, [-6.0, -2.0], 0.1)
    assert payload["estimator"] == jaxslip.FiniteDifferences().description
    assert "max_step=0.05" in payload["optimizer"]
    # --max-step bounds each Gauss-Newton step in ln gamma
    z = np.log([h["theta"][0] for h in payload["history"]])
    assert 0 < abs(z[1] - z[0]) <= 0.05 + 1e-12
    # the loss of each step is ((b - 0.5) / sigma)^2 with sigma^2 = 0.1^2 + the model's variance
    for h in payload["history"]:
        b = np.ravel(h["values"])[0]
        assert h["loss"] <= ((b - 0.5) / 0.1) ** 2 * (1 + 1e-9)
        assert math.isfinite(h["loss"]) and h["loss"] >= 0
