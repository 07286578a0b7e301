"""`jaxslip fit`: bad input is refused with one line and status 2; a tiny fit writes its JSON (the
fitted values under "params" with their errors and the loss history beside them) and its plot."""

import json
import math

import numpy as np
import pytest

from jaxslip._cli import main
from jaxslip._fit._targets import write_target_curve

# One cycle (not half of one): enough events that no step of the fit is skipped, so it moves.
TINY = [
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
]


@pytest.mark.parametrize(
    "argv, message",
    [
        (["fit", "--target-b", "0.5", "--params", "v"], "--params 'v': choose from"),
        (["fit", "--target-b", "0.5", "--params", "k", "--init", "k:3"], "name=value pairs"),
        (
            ["fit", "--target-b", "0.5", "--params", "k", "--init", "gamma=3"],
            "not among the fitted --params",
        ),
        (["fit", "--params", "k"], "one of the arguments --target --target-b is required"),
        (
            ["fit", "--target-b", "0.5", "--params", "k", "--estimator", "pathwise"]
            + ["--directions", "4"],
            "--directions applies to --estimator smoothed, not pathwise",
        ),
        (
            [
                "fit",
                "--target-b",
                "0.5",
                "--params",
                "k",
                "--estimator",
                "smoothed",
                "--span",
                "0.1",
            ],
            "--span applies to --estimator central-differences, not smoothed",
        ),
        (
            ["fit", "--target-b", "0.5", "--params", "k", "--estimator", "central-differences"]
            + ["--span", "1.5"],
            "--estimator central-differences: span=1.5 must lie in (0, 1)",
        ),
        (
            ["fit", "--target-b", "0.5", "--params", "k", "--span", "0.1"],
            "--span applies to --estimator central-differences, not smoothed",
        ),
    ],
)
def test_fit_refuses_bad_input(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("jaxslip: error:") and message in err and err.count("\n") == 1


def test_fit_missing_target_file(tmp_path, capsys):
    assert main(["fit", "--target", str(tmp_path / "none.csv"), "--params", "k"]) == 2
    assert "no such file" in capsys.readouterr().err


def test_tiny_fit_writes_json_and_plot(tmp_path, monkeypatch):
    import jaxslip._plotting as plots

    drawn, real = [], plots.save_figure

    def keep(figure, path, **kwargs):
        ax = figure.axes[0]
        drawn.append((ax.containers[0].lines[0].get_xydata(), [l.get_xydata() for l in ax.lines]))
        return real(figure, path, **kwargs)

    monkeypatch.setattr(plots, "save_figure", keep)
    curve = write_target_curve(
        tmp_path / "curve.csv", [-5.0, -4.0, -3.0], [-1.6, -1.8, -2.1], sigma=[0.2, 0.2, 0.3]
    )
    out = tmp_path / "fit.json"
    status = main(
        [
            "fit",
            "--target",
            str(curve),
            "--params",
            "k,gamma",
            "--init",
            "k=250,gamma=3",
            "--iterations",
            "2",
            "--out",
            str(out),
            *TINY,
        ]
    )
    assert status == 0
    payload = json.loads(out.read_text())
    assert set(payload["params"]) == {"k", "gamma"} and set(payload["stderr"]) == {"k", "gamma"}
    assert len(payload["loss_history"]) == 2
    assert payload["init"] == {"k": 250.0, "gamma": 3.0}
    assert payload["best_step"] in (0, 1) and set(payload["best_params"]) == {"k", "gamma"}
    assert payload["target"]["mu"] == [-5.0, -4.0, -3.0]
    # The fitted values follow the documented rule: the mean of the last half of the iterates in
    # ln theta (here the last one of two), started at --init and kept inside the bounds.
    history = payload["history"]
    assert not any(h.get("skipped") for h in history), history
    assert history[0]["theta"] == pytest.approx([250.0, 3.0], rel=1e-12)
    assert [payload["params"]["k"], payload["params"]["gamma"]] == pytest.approx(
        history[-1]["theta"], rel=1e-12
    )
    assert payload["loss_history"] == pytest.approx([h["loss"] for h in history], rel=1e-12)
    assert payload["best_params"] == pytest.approx(
        dict(zip(("k", "gamma"), history[payload["best_step"]]["theta"])), rel=1e-12
    )
    for name, (lo, hi) in payload["bounds"].items():
        assert lo < payload["params"][name] < hi
    assert history[-1]["theta"] != history[0]["theta"]  # the optimizer moved
    assert len(payload["fitted_value"]) == 3 and all(map(math.isfinite, payload["fitted_value"]))
    assert (tmp_path / "fit.png").stat().st_size > 10_000
    # Each step's loss is its chi^2: sum_j (value_j - lnP_j)^2 / (sigma_j^2 + the model's own
    # variance), so at most the sum with the curve's sigma alone, and positive.
    y, sigma = np.array([-1.6, -1.8, -2.1]), np.array([0.2, 0.2, 0.3])
    for h in history:
        bound = float(np.sum(((np.ravel(h["values"]) - y) / sigma) ** 2))
        assert 0 < h["loss"] <= bound * (1 + 1e-9), (h["loss"], bound)
    # The plot draws the curve as given (the file's numbers) and the model at the fit.
    (points, lines), _ = drawn[0], None
    np.testing.assert_allclose(points, np.column_stack([[-5.0, -4.0, -3.0], y]), rtol=1e-12)
    assert any(np.allclose(line[:, 1], payload["fitted_value"], rtol=1e-12) for line in lines), (
        "the model at the fit is not drawn"
    )
