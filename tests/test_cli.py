"""The `jaxslip` command line, in-process through `main(argv)` and once as the console script."""

import importlib.util
import json
import math
import os
import pathlib
import shutil
import subprocess
import sys

import numpy as np
import pytest
import scipy.optimize
from conftest import one_error_line
from reference_clusters import scipy_clusters

import jaxslip
from jaxslip._cli import main

REFERENCE_FILE = pathlib.Path(__file__).parents[1] / "benchmarks" / "speed" / "reference_loop.py"
TINY = ["--N", "8", "--steps", "2000", "--burn-steps", "0", "--quiet"]
ARRAYS = {
    "moment",
    "mu",
    "step_start",
    "duration",
    "n_points",
    "first_block",
    "last_block",
    "n_blocks",
    "realization",
    "param_index",
    "member",
    "depths",
    "initial_offsets",
    "final_positions",
    "final_velocities",
    "meta",
}


def read(path):
    with np.load(path) as data:
        arrays = {name: data[name] for name in data.files}
    return arrays, json.loads(str(arrays["meta"]))


@pytest.fixture(scope="module")
def tiny_file(tmp_path_factory):
    # 4 cycles of one chain of 8 (about 50 events): enough for b on a given window
    out = tmp_path_factory.mktemp("cli") / "tiny.npz"
    argv = ["run", "--N", "8", "--steps", "20000", "--burn-steps", "0", "--quiet"]
    assert main([*argv, "--seed", "4", "--save-positions", "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def reference_loop():
    """benchmarks/speed/reference_loop.py: plain numba RK4 in absolute coordinates."""
    spec = importlib.util.spec_from_file_location("reference_loop", REFERENCE_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_run_writes_the_documented_file(tmp_path, capsys):
    out = tmp_path / "tiny.npz"
    assert main(["run", *TINY, "--seed", "4", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    arrays, meta = read(out)
    assert ARRAYS <= set(arrays)
    assert "positions" not in arrays
    assert (meta["N"], meta["steps"], meta["burn_steps"], meta["seed"]) == (8, 2000, 0, 4)
    assert meta["params"] == jaxslip.Params.standard().as_dict()
    assert meta["solver"] == "rk4" and meta["boundary"] == "free"
    assert meta["status"] == "ok" and meta["n_events"] == len(arrays["mu"])
    # the default: 16 realizations (both cores), see `jaxslip run --help`
    assert arrays["depths"].shape[0] == 16 and arrays["initial_offsets"].shape == (16, 8)
    np.testing.assert_array_equal(arrays["initial_offsets"], 0.0)  # --init uniform
    assert f"{meta['n_events']} events" in printed
    assert "natural-log magnitude" in printed and "mu_0" in printed
    assert f"wrote {out}" in printed


def test_saved_positions(tiny_file, reference_loop):
    arrays, meta = read(tiny_file)
    assert arrays["positions"].shape == (20001, 8) and meta["saved_positions"]
    # The saved x_i at every step are the numba RK4 loop's from the file's depths and start
    # (co-moving coordinates there, absolute here: rounding only, ~1e-12 after 20000 steps).
    p = meta["params"]
    expected = reference_loop.rk4_trajectory(
        np.arange(1, 9) + arrays["initial_offsets"][0],
        np.zeros(8),
        arrays["depths"][0],
        *(p[name] for name in ("s1", "s2", "k", "d", "v", "gamma")),
        meta["dt"],
        20000,
        0.0,
        False,
    )
    np.testing.assert_allclose(arrays["positions"], expected, rtol=0, atol=1e-9)
    # ... and the events in the file are the clusters of those positions (scipy.ndimage)
    clusters = scipy_clusters(np.diff(expected, axis=0), 2 * p["v"] * meta["dt"], False)
    order = np.lexsort((arrays["moment"], arrays["first_block"], arrays["step_start"]))
    assert len(order) == len(clusters["moment"]) > 20
    for name in ("step_start", "duration", "first_block", "last_block", "n_points"):
        np.testing.assert_array_equal(arrays[name][order], clusters[name], err_msg=name)
    np.testing.assert_allclose(arrays["moment"][order], clusters["moment"], rtol=1e-9)


def minus_log_likelihood(b, x, length):
    """-sum ln f, f(x) = b e^{-b x} / (1 - e^{-b L}) on [0, L] (any sign of b)."""
    return -np.sum(np.log(abs(b)) - b * x - np.log(abs(-np.expm1(-b * length))))


def test_summary_command(tiny_file, capsys):
    # The numbers `summary` prints, against the raw arrays of the file (numpy, scipy)
    mu = read(tiny_file)[0]["mu"]
    assert main(["summary", str(tiny_file)]) == 0
    out = capsys.readouterr().out
    assert f"{mu.size} events; mu_max = {mu.max():.3g}; " in out
    assert f"fraction with mu > 0 = {np.mean(mu > 0):.3g}" in out
    # This chain's most populated bin lies less than one unit below -1: no automatic window,
    # and the summary says why.
    counts, edges = np.histogram(
        mu, bins=np.arange(np.floor(mu.min() * 4) / 4, mu.max() + 0.25, 0.25)
    )
    mode = edges[np.argmax(counts)] + 0.125
    assert -2.0 < mode and f"from the most populated bin ({mode:.3g}) to -1.0" in out
    assert "maximum likelihood  b = nan +/- n/a" in out
    assert main(["summary", str(tiny_file), "--window", "-6", "-2", "--bin-width", "0.5"]) == 0
    out = capsys.readouterr().out
    assert "[-6, -2] (given)" in out and "bins of 0.5" in out
    x = mu[(mu >= -6) & (mu <= -2)] + 6
    direct = scipy.optimize.minimize_scalar(
        minus_log_likelihood, bounds=(-5, 5), args=(x, 4.0), method="bounded",
        options={"xatol": 1e-10},
    )  # fmt: skip
    h = 1e-4
    curvature = (
        minus_log_likelihood(direct.x + h, x, 4.0)
        - 2 * minus_log_likelihood(direct.x, x, 4.0)
        + minus_log_likelihood(direct.x - h, x, 4.0)
    ) / h**2
    # one realization, no groups: the error printed is the analytic one (the file says so)
    expected = f"b = {direct.x:.3f} +/- {1 / math.sqrt(curvature):.3f}  ({x.size} events)"
    assert f"maximum likelihood  {expected}" in out, out
    counts, edges = np.histogram(mu, bins=np.arange(-6.0, -1.9, 0.5))
    used = counts > 0
    slope = np.polyfit(edges[:-1][used] + 0.25, np.log(counts[used] / (mu.size * 0.5)), 1)[0]
    assert (
        f"least squares       b = {-slope:.3f} +/-" in out and f"({used.sum()} bins of 0.5)" in out
    )
    # ... and the summary says these numbers mean little
    assert f"only {x.size} events in the b window [-6, -2]" in out and "1 independent group" in out


def test_plot_command(tiny_file, tmp_path, capsys, monkeypatch):
    import jaxslip._plotting as plots

    drawn, real = [], plots.save_figure

    def keep(figure, path, **kwargs):
        drawn.append(figure.axes[0].lines[0].get_xydata())
        return real(figure, path, **kwargs)

    monkeypatch.setattr(plots, "save_figure", keep)
    out_dir = tmp_path / "figures"
    assert main(["plot", str(tiny_file), "--out-dir", str(out_dir)]) == 0
    printed = capsys.readouterr().out.split()
    expected = [out_dir / "tiny_pmu.png", out_dir / "tiny_events.png"]
    assert printed == [str(p) for p in expected]
    for path in expected:
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # What was drawn, against the file's raw arrays: ln P of the non-empty bins of 0.25 on
    # multiples of 0.25, P per unit mu over all events; then mu against start time in cycles.
    arrays, meta = read(tiny_file)
    mu = arrays["mu"]
    edges = np.arange(np.floor(mu.min() * 4) / 4, mu.max() + 0.25, 0.25)
    counts, _ = np.histogram(mu, bins=edges)
    used = counts > 0
    np.testing.assert_allclose(drawn[0][:, 0], edges[:-1][used] + 0.125, rtol=0, atol=1e-12)
    np.testing.assert_allclose(drawn[0][:, 1], np.log(counts[used] / (mu.size * 0.25)), rtol=1e-12)
    cycle = 1 / (meta["params"]["v"] * meta["dt"])
    np.testing.assert_allclose(drawn[1][:, 0], arrays["step_start"] / cycle, rtol=1e-12)
    np.testing.assert_allclose(drawn[1][:, 1], mu, rtol=1e-12)


def test_explicit_potential_and_positions_are_used(tmp_path):
    rng = np.random.default_rng(0)
    depths = rng.uniform(0.0, 1.0, size=60)
    x0 = np.arange(1, 9) + rng.uniform(-0.05, 0.05, size=8)
    np.save(tmp_path / "R.npy", depths)
    np.save(tmp_path / "x0.npy", x0)
    out = tmp_path / "given.npz"
    assert (
        main(
            [
                "run",
                *TINY,
                "--potential",
                str(tmp_path / "R.npy"),
                "--positions",
                str(tmp_path / "x0.npy"),
                "--out",
                str(out),
            ]
        )
        == 0
    )
    arrays, meta = read(out)
    np.testing.assert_array_equal(arrays["depths"], depths[None, :])
    np.testing.assert_array_equal(arrays["initial_offsets"], (x0 - np.arange(1, 9))[None, :])
    assert meta["initial"]["kind"] == "given"
    np.testing.assert_array_equal(meta["initial"]["positions"], x0)


def test_two_dimensional_potential_sets_the_realizations(tmp_path):
    depths = np.random.default_rng(1).uniform(0.0, 1.0, size=(2, 40))
    np.save(tmp_path / "R2.npy", depths)
    out = tmp_path / "two.npz"
    assert main(["run", *TINY, "--potential", str(tmp_path / "R2.npy"), "--out", str(out)]) == 0
    arrays, meta = read(out)
    assert meta["realizations"] == 2
    np.testing.assert_array_equal(arrays["depths"], depths)


def test_presets_and_overrides(tmp_path):
    out = tmp_path / "fig2.npz"
    assert main(["run", *TINY, "--preset", "fig2", "--out", str(out)]) == 0
    params = read(out)[1]["params"]
    assert (params["s1"], params["s2"], params["k"], params["gamma"]) == (30.0, 20.0, 350.0, 4.0)
    assert main(["run", *TINY, "--preset", "fig2", "--k", "300", "--out", str(out)]) == 0
    params = read(out)[1]["params"]
    assert (params["s1"], params["k"], params["gamma"]) == (30.0, 300.0, 4.0)


def test_flags_reach_the_api(monkeypatch, tmp_path):
    """Defaults (16 realizations of 40 cycles after 100 burn-in cycles, progress bar) and the
    flag -> object map, checked on the arguments `simulate` receives (nothing is integrated)."""
    calls = []

    class Stop(Exception):
        pass

    def spy(params, chain, **kwargs):
        calls.append((params, chain, kwargs))
        raise Stop

    monkeypatch.setattr(jaxslip, "simulate", spy)
    with pytest.raises(Stop):
        main(["run", "--out", str(tmp_path / "x.npz")])
    params, chain, kwargs = calls[-1]
    assert kwargs["cycles"] == 40.0 and kwargs["burn_cycles"] == 100.0
    assert kwargs["realizations"] == 16
    assert kwargs["steps"] is None and kwargs["burn_steps"] is None
    assert kwargs["progress"] is True and chain.n_blocks == 50
    assert params.as_dict() == jaxslip.Params.standard().as_dict()
    with pytest.raises(Stop):
        main(
            [
                "run",
                "--quiet",
                "--steps",
                "1e4",
                "--burn-cycles",
                "3",
                "--N",
                "12",
                "--boundary",
                "periodic",
                "--init",
                "random",
                "--delta",
                "0.2",
                "--solver",
                "tsit5",
                "--rtol",
                "1e-5",
                "--precision",
                "float32",
                "--sample-every",
                "2",
                "--threshold-factor",
                "1.5",
                "--connectivity",
                "8",
                "--dt",
                "0.01",
                "--v",
                "0.02",
                "--out",
                str(tmp_path / "x.npz"),
            ]
        )
    params, chain, kwargs = calls[-1]
    assert kwargs["progress"] is False and kwargs["steps"] == 10_000
    assert kwargs["cycles"] is None and kwargs["burn_cycles"] == 3.0
    assert isinstance(chain.boundary, jaxslip.Periodic) and chain.initial.delta == 0.2
    integrator = kwargs["integrator"]
    assert type(integrator.solver).__name__ == "Tsit5"
    assert integrator.stepsize_controller.rtol == 1e-5 and integrator.dt == 0.01
    assert integrator.sample_every == 2 and np.dtype(integrator.dtype) == np.float32
    assert kwargs["events"].threshold_factor == 1.5 and kwargs["events"].connectivity == 8
    assert float(params.v) == 0.02
    assert not (tmp_path / "x.npz").exists()


def _bad_inputs(tmp):
    np.save(tmp / "cube.npy", np.ones((2, 2, 30)))
    np.save(tmp / "nan.npy", np.r_[np.ones(30), np.nan])
    np.save(tmp / "short.npy", np.ones(10))
    np.save(tmp / "two.npy", np.ones((2, 60)))
    np.save(tmp / "x3.npy", np.arange(1.0, 4.0))
    np.save(tmp / "text.npy", np.array(["a", "b"]))
    (tmp / "broken.npz").write_bytes(b"PK\x03\x04 broken")
    run = ["run", "--quiet", "--out", str(tmp / "never.npz")]
    return {
        "N < 2": run + ["--N", "1"],
        "N not an integer": run + ["--N", "eight"],
        "dt = 0": run + ["--dt", "0"],
        "dt < 0": run + ["--dt", "-0.01"],
        "dt nan": run + ["--dt", "nan"],
        "dt above the stability limit": run + ["--dt", "0.5"],
        "v = 0": run + ["--v", "0"],
        "v < 0": run + ["--v", "-0.015"],
        "v inf": run + ["--v", "inf"],
        "gamma < 0": run + ["--gamma", "-1"],
        "k < 0": run + ["--k", "-250"],
        "s1 < 0": run + ["--s1", "-60"],
        "s2 < 0": run + ["--s2", "-20"],
        "d < 0": run + ["--d", "-50"],
        "s1 nan": run + ["--s1", "nan"],
        "cycles and steps": run + ["--cycles", "2", "--steps", "100"],
        "burn cycles and steps": run + ["--burn-cycles", "2", "--burn-steps", "100"],
        "negative steps": run + ["--steps", "-5"],
        "fractional steps": run + ["--steps", "1.5"],
        "infinite cycles": run + ["--cycles", "inf"],
        "unknown solver": run + ["--solver", "rk5"],
        "tolerances with rk4": run + ["--rtol", "1e-6"],
        "negative tolerance": run + ["--solver", "tsit5", "--atol", "-1"],
        "save positions of several": run + ["--save-positions", "--realizations", "2"],
        "no realizations": run + ["--realizations", "0"],
        "3-D potential": run + ["--potential", str(tmp / "cube.npy")],
        "potential with NaN": run + ["--potential", str(tmp / "nan.npy")],
        "potential too short": run + ["--potential", str(tmp / "short.npy")],
        "potential not numbers": run + ["--potential", str(tmp / "text.npy")],
        "potential missing": run + ["--potential", str(tmp / "absent.npy")],
        "potential rows and realizations": run
        + ["--potential", str(tmp / "two.npy"), "--realizations", "3"],
        "positions of the wrong length": run + ["--N", "8", "--positions", str(tmp / "x3.npy")],
        "positions missing": run + ["--positions", str(tmp / "absent.npy")],
        "positions and init": run
        + ["--N", "3", "--positions", str(tmp / "x3.npy"), "--init", "random"],
        "delta without random init": run + ["--delta", "0.1"],
        "negative delta": run + ["--init", "random", "--delta", "-0.1"],
        "threshold factor 0": run + ["--threshold-factor", "0"],
        "connectivity 6": run + ["--connectivity", "6"],
        "sample every 0": run + ["--sample-every", "0"],
        "unknown precision": run + ["--precision", "float16"],
        "float32 below its resolution": run
        + ["--precision", "float32", "--threshold-factor", "0.005"],
        "unknown boundary": run + ["--boundary", "open"],
        "negative seed": run + ["--seed", "-1"],
        "out in a missing folder": ["run", "--quiet", "--out", str(tmp / "nowhere" / "x.npz")],
        "unknown flag": run + ["--speed", "3"],
        "no command": [],
        "summary of a missing file": ["summary", str(tmp / "absent.npz")],
        "summary of a corrupt file": ["summary", str(tmp / "broken.npz")],
        "plot of a missing file": ["plot", str(tmp / "absent.npz")],
        "plot of a corrupt file": ["plot", str(tmp / "broken.npz")],
    }


@pytest.fixture(scope="module")
def bad_inputs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("bad")
    return tmp, _bad_inputs(tmp)


BAD_NAMES = [
    "N < 2",
    "N not an integer",
    "dt = 0",
    "dt < 0",
    "dt nan",
    "dt above the stability limit",
    "v = 0",
    "v < 0",
    "v inf",
    "gamma < 0",
    "k < 0",
    "s1 < 0",
    "s2 < 0",
    "d < 0",
    "s1 nan",
    "cycles and steps",
    "burn cycles and steps",
    "negative steps",
    "fractional steps",
    "infinite cycles",
    "unknown solver",
    "tolerances with rk4",
    "negative tolerance",
    "save positions of several",
    "no realizations",
    "3-D potential",
    "potential with NaN",
    "potential too short",
    "potential not numbers",
    "potential missing",
    "potential rows and realizations",
    "positions of the wrong length",
    "positions missing",
    "positions and init",
    "delta without random init",
    "negative delta",
    "threshold factor 0",
    "connectivity 6",
    "sample every 0",
    "unknown precision",
    "float32 below its resolution",
    "unknown boundary",
    "negative seed",
    "out in a missing folder",
    "unknown flag",
    "no command",
    "summary of a missing file",
    "summary of a corrupt file",
    "plot of a missing file",
    "plot of a corrupt file",
]


# What each refusal must say: the flag or value at fault and, where there is one, the fix. (The
# exit status and the one line alone would pass any refusal, for the wrong reason too.)
BAD_WORDS = {
    "N < 2": ["--N 1", "N >= 2"],
    "N not an integer": ["--N", "'eight' is not an integer"],
    "dt = 0": ["dt=0.0", "positive finite time step", "0.0002/v"],
    "dt < 0": ["dt=-0.01", "positive finite time step"],
    "dt nan": ["dt=nan", "positive finite time step"],
    "dt above the stability limit": ["dt=0.5", "above the stability limit", "use dt <= 0.117"],
    "v = 0": ["v=0.0", "must be positive", "v=0.015"],
    "v < 0": ["v=-0.015", "must be positive"],
    "v inf": ["v=inf", "must be finite"],
    "gamma < 0": ["gamma=-1.0", "non-negative"],
    "k < 0": ["k=-250.0", "non-negative"],
    "s1 < 0": ["s1=-60.0", "non-negative"],
    "s2 < 0": ["s2=-20.0", "non-negative"],
    "d < 0": ["d=-50.0", "must be positive"],
    "s1 nan": ["s1=nan", "must be finite"],
    "cycles and steps": ["--steps", "not allowed with", "--cycles"],
    "burn cycles and steps": ["--burn-steps", "not allowed with", "--burn-cycles"],
    "negative steps": ["--steps -5", "must be a positive number of steps"],
    "fractional steps": ["--steps", "'1.5' is not an integer"],
    "infinite cycles": ["--cycles inf", "finite, positive number of loading cycles"],
    "unknown solver": ["--solver", "'rk5'", "'rk4'", "'tsit5'"],
    "tolerances with rk4": ["--rtol/--atol", "adaptive solver", "add --solver tsit5"],
    "negative tolerance": ["--atol=-1.0", "positive tolerance"],
    "save positions of several": ["--save-positions", "--realizations is 2", "drop one"],
    "no realizations": ["--realizations 0", "positive integer"],
    "3-D potential": ["--potential", "cube.npy", "shape (2, 2, 30)", "1-D array"],
    "potential with NaN": ["--potential", "nan.npy", "NaN or inf", "finite"],
    "potential too short": ["L=10 sites", "pass at least", "depths"],
    "potential not numbers": ["--potential", "text.npy", "real numbers"],
    "potential missing": ["--potential", "absent.npy", "no such file"],
    "potential rows and realizations": ["realizations=3", "holds 2 realizations", "drop one"],
    "positions of the wrong length": ["--positions", "x3.npy", "--N 8", "8 positions"],
    "positions missing": ["--positions", "absent.npy", "no such file"],
    "positions and init": ["--positions", "drop --init/--delta"],
    "delta without random init": ["--delta", "add --init random"],
    "negative delta": ["delta=-0.1", "non-negative"],
    "threshold factor 0": ["threshold_factor=0.0", "must be positive"],
    "connectivity 6": ["--connectivity", "invalid choice: 6", "4, 8"],
    "sample every 0": ["--sample-every 0", "positive integer"],
    "unknown precision": ["--precision", "'float16'", "'float64'", "'float32'"],
    "float32 below its resolution": ["float32 cannot resolve", "dx_min", "float64"],
    "unknown boundary": ["--boundary", "'open'", "'free'", "'periodic'"],
    "negative seed": ["--seed -1", "0 .. 2**63 - 1"],
    "out in a missing folder": ["--out", "nowhere", "does not exist", "create it first"],
    "unknown flag": ["unrecognized arguments: --speed 3", "jaxslip --help"],
    "no command": [
        "choose a command:",
        *("run", "summary", "plot", "scan", "plot-scan", "reproduce", "compare-models", "fit"),
    ],
    "summary of a missing file": ["no results file at", "absent.npz", "jaxslip run --out"],
    "summary of a corrupt file": ["broken.npz", "not a readable jaxslip results file"],
    "plot of a missing file": ["no results file at", "absent.npz", "jaxslip run --out"],
    "plot of a corrupt file": ["broken.npz", "not a readable jaxslip results file"],
}


@pytest.mark.parametrize("case", BAD_NAMES)
def test_bad_input_is_one_line_and_status_2(case, bad_inputs, capsys):
    tmp, cases = bad_inputs
    assert main(cases[case]) == 2
    line = one_error_line(capsys)
    for word in BAD_WORDS[case]:
        assert word in line, (case, word, line)
    assert not (tmp / "never.npz").exists()


def test_bad_input_cases_are_all_listed(bad_inputs):
    assert sorted(bad_inputs[1]) == sorted(BAD_NAMES) == sorted(BAD_WORDS)


@pytest.mark.parametrize(
    "argv, words",
    [
        (["run", "--N", "1"], ["N >= 2"]),
        (["run", "--dt", "0"], ["dt=0", "positive"]),
        (["run", "--v", "-1"], ["v=", "positive"]),
        (["run", "--gamma", "-1"], ["gamma", "non-negative"]),
        (["run", "--cycles", "1", "--steps", "5"], ["--steps", "--cycles"]),
        (["run", "--solver", "rk5"], ["rk5", "rk4", "tsit5"]),
        (
            ["run", "--save-positions", "--realizations", "3"],
            ["--save-positions", "--realizations"],
        ),
    ],
)
def test_error_messages_say_what_is_wrong(argv, words, tmp_path, capsys):
    assert main([*argv, "--quiet", "--out", str(tmp_path / "x.npz")]) == 2
    line = one_error_line(capsys)
    for word in words:
        assert word in line, (word, line)


def test_potential_and_positions_errors_name_the_file(bad_inputs, capsys):
    _, cases = bad_inputs
    for case, words in [
        ("potential too short", ["L=10", "sites"]),
        ("potential with NaN", ["nan.npy", "NaN"]),
        ("3-D potential", ["cube.npy", "shape (2, 2, 30)"]),
        ("positions of the wrong length", ["x3.npy", "--N 8"]),
    ]:
        assert main(cases[case]) == 2
        line = one_error_line(capsys)
        for word in words:
            assert word in line, (case, word, line)


def test_unstable_run_exits_1_and_writes_nothing(monkeypatch, tmp_path, capsys):
    message = (
        "the integration became numerically unstable (non-finite state) for the run "
        "between steps 0 and 100"
    )

    def unstable(*args, **kwargs):
        raise jaxslip.SimulationError(message)

    monkeypatch.setattr(jaxslip, "simulate", unstable)
    out = tmp_path / "unstable.npz"
    assert main(["run", *TINY, "--out", str(out)]) == 1
    line = one_error_line(capsys)
    assert message in line
    assert not out.exists()


def test_help_exits_0(capsys):
    assert main(["--help"]) == 0
    assert main(["run", "--help"]) == 0
    text = capsys.readouterr().out
    for flag in (
        "--N",
        "--s1",
        "--gamma",
        "--cycles",
        "--burn-steps",
        "--preset",
        "--potential",
        "--positions",
        "--save-positions",
        "--quiet",
    ):
        assert flag in text


def test_console_script(tmp_path):
    # The script beside this interpreter (a virtual environment need not be on PATH), else PATH's.
    script = shutil.which("jaxslip", path=os.path.dirname(sys.executable)) or shutil.which(
        "jaxslip"
    )
    assert script is not None, "the jaxslip console script is not installed (pip install -e .)"
    out = tmp_path / "script.npz"
    done = subprocess.run(
        [
            script,
            "run",
            "--N",
            "8",
            "--steps",
            "2000",
            "--burn-steps",
            "0",
            "--quiet",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert f"wrote {out}" in done.stdout
    assert len(jaxslip.load_run(out).events) == read(out)[1]["n_events"]
    bad = subprocess.run(
        [script, "run", "--N", "1"], capture_output=True, text=True, timeout=300, check=False
    )
    assert bad.returncode == 2
    assert bad.stderr.strip().startswith("jaxslip: error:") and "Traceback" not in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1
