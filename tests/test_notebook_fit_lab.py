"""The lab-curve fitting notebook runs top to bottom in quick mode, draws its figures and keeps its
outputs small; the chi^2 it prints for each fit is the weighted sum of squares of the curve
against the model at the fit, recomputed here from the fit's own numbers with numpy (the
model's variance added to each point's sigma^2, as `TargetFit.chi2` documents), and the
degrees of freedom are the points less the fitted parameters."""

import json
import re

import numpy as np
from conftest import NOTEBOOKS, execute_notebook

SAVE = """
import json
def _pack(fit):
    return {
        "chi2": fit.chi2,
        "dof": fit.dof,
        "n_params": len(fit.params),
        "targets": [
            {
                "label": t.target.label,
                "model": np.asarray(t.fitted_value, float).ravel().tolist(),
                "model_se": np.asarray(t.fitted_value_stderr, float).ravel().tolist(),
                "data": np.asarray(t.target.log_density, float).tolist(),
                "sigma": np.asarray(t.target.sigmas, float).tolist(),
                "chi2": t.chi2,
                "n_points": t.n_points,
            }
            for t in fit.targets
        ],
    }
json.dump({"one": _pack(result), "both": _pack(both)}, open("check.json", "w"))
"""


def _chi2(target: dict) -> float:
    model, se = np.asarray(target["model"]), np.asarray(target["model_se"])
    data, sigma = np.asarray(target["data"]), np.asarray(target["sigma"])
    assert model.shape == data.shape == sigma.shape == se.shape
    return float(np.sum((model - data) ** 2 / (sigma**2 + se**2)))


def test_fit_lab_notebook_executes(monkeypatch, tmp_path):
    run = execute_notebook("fit_lab_curve.ipynb", tmp_path, monkeypatch, extra=SAVE)
    text = run.text
    assert "quick mode" in text and "mu,lnP,sigma" in text
    assert "magnitude_offset = " in text and "correlations:" in text
    assert "profile +/- " in text or "flat: not determined" in text
    assert "two curves:" in text and "gamma=5" in text
    assert len(run.images) == 3  # the fit, its profile, the two-curve fit
    assert run.size < 1_000_000
    check = json.loads((tmp_path / "check.json").read_text())
    # one curve, k, gamma and the offset fitted: its chi^2 (printed to 0.1) and dof
    one = check["one"]
    (target,) = one["targets"]
    mine = _chi2(target)
    assert np.isclose(target["chi2"], mine, rtol=1e-6), (target["chi2"], mine)
    assert np.isclose(one["chi2"], mine, rtol=1e-6)
    assert one["dof"] == target["n_points"] - one["n_params"]
    printed = re.search(r"chi2 = ([\d.]+) for (\d+) degrees of freedom", text)
    assert printed and abs(float(printed.group(1)) - mine) <= 0.05 + 1e-9
    assert int(printed.group(2)) == one["dof"]
    # two curves, one k and one offset: each curve's printed chi^2 and their sum
    both = check["both"]
    lines = dict(re.findall(r"^  (.+): chi2 ([\d.]+) for \d+ points$", text, re.MULTILINE))
    assert len(both["targets"]) == 2 and len(lines) == 2
    for t in both["targets"]:
        mine = _chi2(t)
        assert np.isclose(t["chi2"], mine, rtol=1e-6), (t["label"], t["chi2"], mine)
        assert abs(float(lines[t["label"]]) - mine) <= 0.05 + 1e-9
    assert np.isclose(both["chi2"], sum(_chi2(t) for t in both["targets"]), rtol=1e-6)
