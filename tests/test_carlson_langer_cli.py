"""The Carlson-Langer chain on the command line and in results files (issue 17): `jaxslip run
--model carlson-langer` writes a file that records the model, `summary`, `plot`, `load_run` and
`replay` work on it, and flags of the other model or bad values are refused with one line."""

import json
import re

import numpy as np
import pytest
import scipy.optimize
from conftest import one_error_line

import jaxslip
from jaxslip._cli import main

TINY = [
    "--model",
    "carlson-langer",
    "--N",
    "12",
    "--cycles",
    "1",
    "--burn-cycles",
    "0.5",
    "--realizations",
    "2",
    "--quiet",
]


@pytest.fixture(scope="module")
def tiny_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("cl") / "tiny.npz"
    assert main(["run", *TINY, "--alpha", "2.5", "--seed", "3", "--out", str(out)]) == 0
    return out


def test_run_records_the_model(tiny_file):
    with np.load(tiny_file) as data:
        meta = json.loads(str(data["meta"]))
        travel = data["diagnostics_plate_travel"]
        assert data["depths"].shape == (2, 0) and data["initial_offsets"].shape == (2, 12)
        assert np.all(np.abs(data["initial_offsets"]) <= 0.001)  # RandomOffsets(0.002)
    assert meta["model"] == "carlson-langer" and meta["law"] == "1991"
    assert meta["params"] == {"l": 6.0, "alpha": 2.5, "sigma": 0.01, "nu": 0.0}
    assert (meta["N"], meta["realizations"], meta["collect_travel"]) == (12, 2, 1.0)
    assert meta["burn_travel"] == 0.5 and np.all(travel >= 1.0)


def test_load_replay_summary_and_plot(tiny_file, tmp_path, capsys, monkeypatch):
    saved = jaxslip.load_run(tiny_file)
    assert saved.model == "carlson-langer"
    assert isinstance(saved.plan(), jaxslip.CarlsonLangerPlan)
    again = jaxslip.replay(tiny_file)
    assert np.array_equal(again.events.moment, saved.events.moment)
    assert np.array_equal(again.member, saved.member)
    np.testing.assert_array_equal(
        again.diagnostics["dissipation"], saved.diagnostics["dissipation"]
    )
    assert main(["summary", str(tiny_file)]) == 0
    printed = capsys.readouterr().out
    assert "Carlson-Langer chain (1991 law), N=12" in printed
    # The numbers printed, against the file's raw magnitudes (numpy, scipy): the default window
    # runs from mu_1 + 1.5 to mu_1 + 6.5, mu_1 the centre of the most populated bin of 0.25
    # (docs/models.md), b by maximum likelihood there and by a line through ln P.
    with np.load(tiny_file) as data:
        mu = data["mu"]
    assert f"{mu.size} events; mu_max = {mu.max():.3g}; " in printed
    edges = np.arange(np.floor(mu.min() * 4) / 4, mu.max() + 0.5, 0.25)
    counts, _ = np.histogram(mu, bins=edges)
    mu_1 = edges[np.argmax(counts)] + 0.125
    lo, hi = mu_1 + 1.5, mu_1 + 6.5
    assert f"for mu in [{lo:.3g}, {hi:.3g}]" in printed, printed
    x = mu[(mu >= lo) & (mu <= hi)] - lo
    direct = scipy.optimize.minimize_scalar(
        lambda b: -np.sum(np.log(abs(b)) - b * x - np.log(abs(-np.expm1(-b * (hi - lo))))),
        bounds=(-5, 5),
        method="bounded",
        options={"xatol": 1e-10},
    )
    assert f"maximum likelihood  b = {direct.x:.3f} +/- " in printed, printed
    assert f"({x.size} events)" in printed
    inside = (edges[:-1] + 0.125 >= lo - 1e-9) & (edges[:-1] + 0.125 <= hi + 1e-9) & (counts > 0)
    slope = np.polyfit(edges[:-1][inside] + 0.125, np.log(counts[inside] / (mu.size * 0.25)), 1)[0]
    assert f"least squares       b = {-slope:.3f} +/- " in printed, printed
    assert f"only {x.size} events in the b window" in printed  # and it says they are too few
    # plot draws those bins
    import jaxslip._plotting as plots

    drawn, real = [], plots.save_figure

    def keep(figure, path, **kwargs):
        drawn.append(figure.axes[0].lines[0].get_xydata())
        return real(figure, path, **kwargs)

    monkeypatch.setattr(plots, "save_figure", keep)
    assert main(["plot", str(tiny_file), "--out-dir", str(tmp_path)]) == 0
    assert (tmp_path / "tiny_pmu.png").stat().st_size > 0
    filled = counts > 0
    np.testing.assert_allclose(drawn[0][:, 0], edges[:-1][filled] + 0.125, atol=1e-12)
    np.testing.assert_allclose(
        drawn[0][:, 1], np.log(counts[filled] / (mu.size * 0.25)), rtol=1e-12
    )


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--k", "300"], "--k belong"),
        (["--solver", "tsit5"], "--solver belong"),
        (["--precision", "float32"], "--precision belong"),
        (["--sigma", "1.5"], "sigma=1.5 .* inside \\(0, 1\\)"),
        (["--sigma", "1"], "sigma=1.0 .* inside \\(0, 1\\)"),
        (["--nu", "nan"], "nu=nan .* must be finite"),
        (["--boundary", "free-literal"], "supports free .* or periodic ends, not FreeLiteral"),
        (["--alpha", "-1"], "alpha=-1.0 .* non-negative"),
        (["--l", "-2"], "l=-2.0 .* non-negative"),
        (["--nu", "-0.1"], "nu=-0.1 .* non-negative"),
        (["--law", "1989"], "1989 law needs a moving plate"),
        (["--init", "uniform"], "uniform initial state"),
    ],
)
def test_bad_input_is_refused(argv, message, tmp_path, capsys):
    assert main(["run", *TINY, *argv, "--out", str(tmp_path / "x.npz")]) == 2
    line = one_error_line(capsys)
    assert re.search(message, line), line
    assert not (tmp_path / "x.npz").exists()


def test_carlson_langer_flags_need_the_model(tmp_path, capsys):
    assert main(["run", "--alpha", "3", "--out", str(tmp_path / "x.npz")]) == 2
    assert "add --model carlson-langer" in one_error_line(capsys)


def test_scan_over_alpha(tmp_path, capsys):
    # A scan of the Carlson-Langer chain is one batched simulate per task: here both points in
    # one, exactly the batched run below (a narrower batch compiles other code, whose last bits
    # chaos amplifies within a plate unit: test_carlson_langer_runs checks that to 1e-12).
    chain = jaxslip.Chain(n_blocks=12, initial=jaxslip.RandomOffsets(0.002))
    length = {"cycles": 0.5, "burn_cycles": 0.5, "seed": 2, "realizations": 2}
    ds = jaxslip.scan(
        {"alpha": [1.0, 3.0]}, params=jaxslip.CarlsonLangerParams(), chain=chain, **length
    )
    batch = jaxslip.simulate(
        jaxslip.CarlsonLangerParams(alpha=np.array([1.0, 3.0])), chain, **length
    )
    for p, alpha in enumerate((1.0, 3.0)):
        assert int(ds.n_events.sel(alpha=alpha)) == int(np.sum(batch.param_index == p))
        summary = batch.summary(param_index=p)
        np.testing.assert_allclose(
            float(ds.b_least_squares.sel(alpha=alpha)), summary.least_squares.b, rtol=1e-12
        )
    assert json.loads(ds.attrs["settings"])["base"]["law"] == "1991"
    with pytest.raises(ValueError, match="cannot scan k for the Carlson-Langer chain"):
        jaxslip.scan({"k": [250.0, 300.0]}, params=jaxslip.CarlsonLangerParams(), cycles=1.0)
    out = tmp_path / "scan.nc"
    assert (
        main(
            [
                "scan",
                "--model",
                "carlson-langer",
                "--alpha",
                "1,3",
                "--N",
                "12",
                "--cycles",
                "0.5",
                "--burn-cycles",
                "0.5",
                "--seed",
                "2",
                "--realizations",
                "2",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    assert "2 point(s) over alpha (2)" in capsys.readouterr().out
    assert (
        main(
            ["scan", "--model", "carlson-langer", "--gamma", "3,4", "--out", str(tmp_path / "x.nc")]
        )
        == 2
    )
    assert "--gamma belong(s) to the random-potential model" in one_error_line(capsys)


def test_scan_refuses_a_bad_grid_value(tmp_path, capsys):
    argv = [
        "scan",
        "--model",
        "carlson-langer",
        "--sigma",
        "0.01,1.5",
        "--N",
        "8",
        "--cycles",
        "1",
        "--burn-cycles",
        "1",
        "--realizations",
        "2",
        "--out",
        str(tmp_path / "s.nc"),
    ]
    assert main(argv) == 2
    line = one_error_line(capsys)
    assert "scan point 1 (sigma=1.5)" in line and "inside (0, 1)" in line
    assert not (tmp_path / "s.nc").exists()


# ------------------------------------------------------------------------------------------------
# Each model's flags with the other model, and every mutually exclusive pair: the lists whole

VALUES = {
    "--preset": ["fig2"],
    "--potential": ["R.npy"],
    "--solver": ["tsit5"],
    "--rtol": ["1e-6"],
    "--atol": ["1e-9"],
    "--sample-every": ["2"],
    "--precision": ["float32"],
    "--threshold-factor": ["1.5"],
    "--save-positions": [],
    **{f"--{name}": ["30"] for name in ("s1", "s2", "k", "d", "v", "gamma")},
    "--law": ["1991"],  # the default law, given explicitly: still the other model's flag
    **{f"--{name}": ["0.5"] for name in ("l", "alpha", "sigma", "nu")},
    "--event-reading": ["lattice"],
    "--cycles": ["1"],
    "--steps": ["100"],
    "--burn-cycles": ["1"],
    "--burn-steps": ["100"],
    "--scheduler": ["tcp://127.0.0.1:1"],
    "--scheduler-file": ["scheduler.json"],
    "--workers": ["2"],
    "--target": ["curve.csv"],
    "--target-b": ["0.5"],
}
RANDOM_POTENTIAL_ONLY = {
    "run": ["--preset", "--potential", "--solver", "--rtol", "--atol", "--sample-every"]
    + ["--precision", "--threshold-factor", "--save-positions"]
    + [f"--{name}" for name in ("s1", "s2", "k", "d", "v", "gamma")],
    "scan": ["--preset", "--solver", "--rtol", "--atol", "--sample-every", "--precision"]
    + ["--threshold-factor"]
    + [f"--{name}" for name in ("s1", "s2", "k", "d", "v", "gamma")],
}
CARLSON_LANGER_ONLY = {
    "run": ["--law", "--l", "--alpha", "--sigma", "--nu", "--event-reading"],
    "scan": ["--law", "--l", "--alpha", "--sigma", "--nu"],
}
# The flags both models take (so that a new flag must be put in one of the three lists).
SHARED = {
    "run": ["--N", "--boundary", "--init", "--delta", "--positions", "--cycles", "--steps"]
    + ["--burn-cycles", "--burn-steps", "--seed", "--realizations", "--dt", "--connectivity"]
    + ["--out", "--quiet", "--model"],
    "scan": ["--N", "--model", "--boundary", "--init", "--delta", "--cycles", "--steps"]
    + ["--burn-cycles", "--burn-steps", "--seed", "--realizations", "--dt", "--connectivity"]
    + ["--event-reading", "--bin-width", "--window", "--n-bootstrap", "--keep-events"]
    + ["--members-per-task", "--scheduler", "--scheduler-file", "--workers", "--out", "--quiet"],
}


def _options(command):
    from jaxslip._cli._main import _build_parser, _commands

    return _commands(_build_parser())[command]


@pytest.mark.parametrize("command", ["run", "scan"])
def test_the_model_flag_lists_are_whole(command):
    flags = {a.option_strings[0] for a in _options(command)._actions if a.option_strings}
    listed = RANDOM_POTENTIAL_ONLY[command] + CARLSON_LANGER_ONLY[command] + SHARED[command]
    assert sorted(listed) == sorted(flags - {"-h"})


@pytest.mark.parametrize(
    "command, flag", [(c, f) for c, flags in RANDOM_POTENTIAL_ONLY.items() for f in flags]
)
def test_a_random_potential_flag_is_refused_with_the_carlson_langer_chain(
    command, flag, tmp_path, capsys
):
    out = str(tmp_path / ("x.npz" if command == "run" else "x.nc"))
    argv = [command, "--model", "carlson-langer", flag, *VALUES[flag], "--quiet", "--out", out]
    assert main(argv) == 2
    line = one_error_line(capsys)
    assert f"{flag} belong(s) to the random-potential model" in line, line
    assert "drop it with --model carlson-langer" in line, line
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize(
    "command, flag", [(c, f) for c, flags in CARLSON_LANGER_ONLY.items() for f in flags]
)
def test_a_carlson_langer_flag_is_refused_with_the_random_potential(
    command, flag, tmp_path, capsys
):
    out = str(tmp_path / ("x.npz" if command == "run" else "x.nc"))
    assert main([command, flag, *VALUES[flag], "--quiet", "--out", out]) == 2
    line = one_error_line(capsys)
    assert f"{flag} belong(s) to the Carlson-Langer chain; add --model carlson-langer" in line
    assert not any(tmp_path.iterdir())


def _exclusive_pairs():
    pairs = []
    for command in ("run", "scan", "fit"):
        for group in _options(command)._mutually_exclusive_groups:
            flags = [a.option_strings[0] for a in group._group_actions]
            pairs += [(command, a, b) for i, a in enumerate(flags) for b in flags[i + 1 :]]
    return pairs


@pytest.mark.parametrize("command, first, second", _exclusive_pairs())
def test_every_mutually_exclusive_pair_is_refused(command, first, second, tmp_path, capsys):
    out = str(tmp_path / {"run": "x.npz", "scan": "x.nc", "fit": "x.json"}[command])
    extra = ["--params", "k"] if command == "fit" else []
    argv = [command, first, *VALUES[first], second, *VALUES[second], *extra, "--out", out]
    assert main(argv) == 2
    line = one_error_line(capsys)
    assert f"argument {second}: not allowed with argument {first}" in line, line
    assert not any(tmp_path.iterdir())
