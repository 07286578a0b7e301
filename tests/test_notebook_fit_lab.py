"""The lab-curve fitting notebook runs top to bottom in quick mode, draws its figures and keeps its
outputs small."""

from conftest import NOTEBOOKS, execute_notebook


def test_fit_lab_notebook_executes(monkeypatch):
    run = execute_notebook("fit_lab_curve.ipynb", NOTEBOOKS, monkeypatch)
    text = run.text
    assert "quick mode" in text and "mu,lnP,sigma" in text
    assert "magnitude_offset = " in text and "correlations:" in text and "chi2 = " in text
    assert "profile +/- " in text or "flat: not determined" in text
    assert "two curves:" in text and "gamma=5" in text
    assert len(run.images) == 3  # the fit, its profile, the two-curve fit
    assert run.size < 1_000_000
