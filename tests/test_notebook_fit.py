"""The b-fitting notebook runs top to bottom in quick mode, draws its figures and keeps its outputs
small; the b it prints first is that of its run's events (scipy)."""

import re

import numpy as np
from conftest import NOTEBOOKS, execute_notebook
from reference_statistics import maximum_likelihood_b

SAVE = (
    "import numpy as np\n"
    'np.save("check.npy", np.asarray(run.events.mu[run.member // run.realizations == 0]))'
)


def test_fit_notebook_executes(monkeypatch, tmp_path):
    run = execute_notebook(
        "fit_b_exponent.ipynb",
        NOTEBOOKS,
        monkeypatch,
        extra=SAVE.replace("check.npy", str(tmp_path / "check.npy")),
    )
    assert "quick mode" in run.text and "db/dgamma" in run.text
    assert "gamma after each step" in run.text and "fitted:" in run.text
    assert len(run.images) == 2  # the optax loop, the fit's target-vs-model plot
    assert run.size < 1_000_000
    # "N events; b_ML = ..." of the ensemble at (k, gamma) = (250, 3), on mu in [-5.5, -1]
    mu = np.load(tmp_path / "check.npy")
    found = re.search(r"(\d+) events; b_ML = (-?[\d.]+) \+/-", run.text)
    b, _, _ = maximum_likelihood_b(mu, -5.5, -1.0)
    assert float(found.group(2)) == round(b, 3)
