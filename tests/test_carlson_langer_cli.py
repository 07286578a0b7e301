"""The Carlson-Langer chain on the command line and in results files (issue 17): `jaxslip run
--model carlson-langer` writes a file that records the model, `summary`, `plot`, `load_run` and
`replay` work on it, and flags of the other model or bad values are refused with one line."""

import json
import re

import numpy as np
import pytest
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


def test_load_replay_summary_and_plot(tiny_file, tmp_path, capsys):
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
    assert "Carlson-Langer chain (1991 law), N=12" in printed and "least squares" in printed
    assert main(["plot", str(tiny_file), "--out-dir", str(tmp_path)]) == 0
    assert (tmp_path / "tiny_pmu.png").stat().st_size > 0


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
