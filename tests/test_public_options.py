"""Public behaviour no other test reached: the command line's --version, --param-set, plot-scan
--at and fit --target-b with --bounds; the scan's regime flags against their definition; the
order and accuracy of the symplectic solvers."""

import importlib.metadata
import json
import math

import numpy as np
import pytest

import jaxslip
from jaxslip._cli import main
from reference_statistics import automatic_window, least_squares_b, maximum_likelihood_b
from jaxslip._scans._options import ScanRegimes, ScanStatistics


def test_version_is_the_installed_distributions(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"jaxslip {importlib.metadata.version('jaxslip')}"
    assert jaxslip.__version__ == importlib.metadata.version("jaxslip")


@pytest.fixture(scope="module")
def two_sets(tmp_path_factory):
    """A results file with two parameter sets (k = 250, 320) of two realizations each."""
    run = jaxslip.simulate(
        jaxslip.Params(k=np.array([250.0, 320.0])),
        jaxslip.Chain(8),
        steps=6000,
        burn_steps=500,
        realizations=2,
        seed=9,
    )
    path = tmp_path_factory.mktemp("sets") / "two.npz"
    jaxslip.save_run(run, path)
    return run, path


def test_summary_and_plot_select_the_parameter_set(two_sets, capsys, monkeypatch, tmp_path):
    run, path = two_sets
    assert main(["summary", str(path)]) == 2
    assert "holds 2 parameter sets; choose one with --param-set 0..1" in capsys.readouterr().err
    assert main(["summary", str(path), "--param-set", "2"]) == 2
    assert "--param-set 2 is out of range" in capsys.readouterr().err
    with np.load(path) as raw:
        mu, param_index = raw["mu"], raw["param_index"]
    for index in (0, 1):
        assert main(["summary", str(path), "--param-set", str(index)]) == 0
        printed = capsys.readouterr().out
        # The selected set's numbers, from the file's raw arrays (numpy, scipy): a summary of
        # the other set, or of both, has other counts and another b.
        mine = mu[param_index == index]
        assert printed.splitlines()[1].startswith(f"{mine.size} events; mu_max = {mine.max():.3g}")
        lo, hi = automatic_window(mine)
        b, _, used = maximum_likelihood_b(mine, lo, hi)
        assert f"maximum likelihood  b = {b:.3f} +/- " in printed and f"({used} events)" in printed
        assert f"least squares       b = {least_squares_b(mine, lo, hi)[0]:.3f} +/- " in printed
    assert np.sum(param_index == 0) != np.sum(param_index == 1)  # so the counts tell them apart
    # plot draws the selected set's events, titled with its parameters
    import jaxslip._plotting as plots

    drawn = []
    real = plots.plot_magnitude_distribution

    def spy(events, **kwargs):
        drawn.append((events, kwargs["title"]))
        return real(events, **kwargs)

    monkeypatch.setattr(plots, "plot_magnitude_distribution", spy)
    assert main(["plot", str(path), "--param-set", "1", "--out-dir", str(tmp_path)]) == 0
    ((events, title),) = drawn
    np.testing.assert_array_equal(events.moment, run.events.select(run.param_index == 1).moment)
    assert "k=320" in title and (tmp_path / "two_pmu.png").stat().st_size > 10_000


def test_plot_scan_at_fixes_a_third_scanned_parameter(tmp_path, capsys, monkeypatch):
    out = tmp_path / "scan.nc"
    assert (
        main(
            [
                "scan",
                "--N",
                "8",
                "--steps",
                "3000",
                "--burn-steps",
                "500",
                "--n-bootstrap",
                "10",
                "--quiet",
                "--k",
                "250,320",
                "--gamma",
                "3,5",
                "--s1",
                "50,60",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    capsys.readouterr()
    assert main(["plot-scan", str(out), "--x", "k", "--y", "gamma"]) == 2
    assert "s1" in capsys.readouterr().err  # a third scanned parameter must be fixed
    import jaxslip._cli._scan as cli_scan

    seen = []
    real = cli_scan.plot_scan
    monkeypatch.setattr(
        cli_scan,
        "plot_scan",
        lambda ds, x, y, at, estimator: (
            seen.append(at) or real(ds, x, y, at=at, estimator=estimator)
        ),
    )
    figure = tmp_path / "at.png"
    assert (
        main(
            [
                "plot-scan",
                str(out),
                "--x",
                "k",
                "--y",
                "gamma",
                "--at",
                "s1=60",
                "--out",
                str(figure),
            ]
        )
        == 0
    )
    assert seen == [{"s1": 60.0}] and figure.stat().st_size > 10_000
    assert main(["plot-scan", str(out), "--x", "k", "--y", "gamma", "--at", "s1:60"]) == 2
    assert "--at 's1:60' must be NAME=VALUE" in capsys.readouterr().err


def test_regime_flags_follow_their_definition_on_the_stored_events():
    ds = jaxslip.scan(
        {"k": [250.0, 320.0], "gamma": [3.0, 5.0]},
        chain=jaxslip.Chain(8),
        steps=6000,
        burn_steps=500,
        seed=3,
        realizations=2,
        keep_events=True,
        statistics=ScanStatistics(n_bootstrap=10),
    )
    flat = ds.stack(p=("k", "gamma"))
    counts_small, fractions = [], []
    for i in range(flat.sizes["p"]):  # recomputed from the events alone
        point = flat.isel(p=i)
        mine = ds.event_point.values == i
        mu = np.log(ds.event_moment.values[mine])
        mu_0 = float(point.mu_0) if math.isfinite(float(point.mu_0)) else -1.0
        counts_small.append(int(np.sum(mu < mu_0)))
        fractions.append(float(np.mean(mu > 0)) if mu.size else 0.0)
        assert int(point.n_small) == counts_small[-1] and int(point.n_events) == mu.size
    counts_small, fractions = np.array(counts_small), np.array(fractions)
    b_missing = ~np.isfinite(flat.b_maximum_likelihood.values)
    # thresholds between the observed values, so that both outcomes occur
    for regimes in (
        ScanRegimes(),
        ScanRegimes(
            min_small_events=int(np.median(counts_small)),
            max_large_fraction=float(np.median(fractions)),
        ),
    ):
        flagged = jaxslip._scans._dataset.with_regimes(ds, regimes).stack(p=("k", "gamma"))
        np.testing.assert_array_equal(
            flagged.small_events_vanish.values,
            (counts_small < regimes.min_small_events) | b_missing,
        )
        np.testing.assert_array_equal(
            flagged.instability_lost.values, fractions <= regimes.max_large_fraction
        )
        assert json.loads(flagged.attrs["regimes"])["min_small_events"] == regimes.min_small_events
    mixed = jaxslip._scans._dataset.with_regimes(
        ds,
        ScanRegimes(
            min_small_events=int(np.median(counts_small)),
            max_large_fraction=float(np.median(fractions)),
        ),
    )
    assert 0 < int(mixed.instability_lost.sum()) < 4


@pytest.mark.parametrize(
    "solver, order, finest",
    [
        (jaxslip.VelocityVerlet(), 2, 1e-3),
        (jaxslip.SymplecticEuler(), 1, 4e-2),
    ],
    ids=["VelocityVerlet", "SymplecticEuler"],
)
def test_symplectic_solvers_converge_at_their_order(solver, order, finest):
    # Standard parameters (k = 250), six blocks up to 0.2 off their wells, over one time unit:
    # the final state against RK4 at 6400 steps (error ~1e-13). Measured slopes 1.95 and 1.06,
    # errors at 400 steps 6.0e-4 and 2.3e-2.
    rng = np.random.default_rng(20240611)
    n_blocks = 6
    depths = rng.random(n_blocks + 20)
    x0 = np.arange(1, n_blocks + 1) + rng.uniform(-0.2, 0.2, n_blocks)
    chain = jaxslip.Chain(n_blocks, jaxslip.Free(), jaxslip.Given(x0))

    def final_state(method, n_steps):
        run = jaxslip.simulate(
            chain=chain,
            potential=jaxslip.Potential(depths),
            steps=n_steps,
            burn_steps=0,
            seed=0,
            integrator=jaxslip.Integrator(solver=method, dt=1.0 / n_steps),
        )
        return np.concatenate([run.final_positions[0], run.final_velocities[0]])

    reference = final_state(jaxslip.RK4(), 6400)
    steps = [50, 100, 200, 400]
    errors = [np.max(np.abs(final_state(solver, n) - reference)) for n in steps]
    slope = np.polyfit(np.log(1.0 / np.asarray(steps)), np.log(errors), 1)[0]
    assert abs(slope - order) < 0.25, (errors, slope)
    assert 1e-6 < errors[-1] < finest  # its own method (RK4 would be ~1e-10), and accurate


def test_fit_to_a_b_stays_inside_its_bounds(tmp_path):
    out = tmp_path / "fit.json"
    assert (
        main(
            [
                "fit",
                "--target-b",
                "0.5",
                "--params",
                "gamma",
                "--init",
                "gamma=3",
                "--bounds",
                "gamma=2.95:3.05",
                "--iterations",
                "3",
                "--learning-rate",
                "0.5",
                "--N",
                "8",
                "--realizations",
                "4",
                "--cycles",
                "1",
                "--burn-cycles",
                "0.5",
                "--relax-cycles",
                "0.25",
                "--quiet",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    payload = json.loads(out.read_text())
    assert payload["target"]["b"] == 0.5 and len(payload["target"]["window"]) == 2
    assert payload["bounds"] == {"gamma": [2.95, 3.05]}
    thetas = [h["theta"][0] for h in payload["history"]]
    assert all(2.95 * (1 - 1e-12) <= t <= 3.05 * (1 + 1e-12) for t in thetas), thetas
    assert 2.95 * (1 - 1e-12) <= payload["params"]["gamma"] <= 3.05 * (1 + 1e-12)
    # a learning rate of 0.5 in ln gamma would leave the box at once: the bounds held it
    assert any(abs(t - 3.0) > 1e-6 for t in thetas[1:])
