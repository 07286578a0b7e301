"""The b-fitting notebook runs top to bottom in quick mode, draws its figures and keeps its outputs
small."""

from conftest import NOTEBOOKS, execute_notebook


def test_fit_notebook_executes(monkeypatch):
    run = execute_notebook("fit_b_exponent.ipynb", NOTEBOOKS, monkeypatch)
    assert "quick mode" in run.text and "b_ML =" in run.text and "db/dgamma" in run.text
    assert "gamma after each step" in run.text and "fitted:" in run.text
    assert len(run.images) == 2  # the optax loop, the fit's target-vs-model plot
    assert run.size < 1_000_000
