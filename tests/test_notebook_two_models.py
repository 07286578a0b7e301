"""The two-models notebook runs top to bottom (quick mode), draws its figures, and its checks of
the Carlson-Langer chain come out as derived by hand."""

import re

import pytest
from conftest import execute_notebook


@pytest.mark.slow
def test_two_models_notebook_executes(monkeypatch, tmp_path):
    run = execute_notebook("two_models.ipynb", tmp_path, monkeypatch, timeout=900)
    text = run.text
    assert "quick mode" in text and "b_ML =" in text and "b_LS =" in text
    assert len(re.findall(r"b changes by .*: (falls|rises|undecided)", text)) == 2
    # the single-block spike sits within a bin of the linearized slip (1% low at alpha = 3)
    for line in re.findall(r"single-block slip ln = .*", text):
        mu, lo, hi = (float(x) for x in re.findall(r"-?\d+\.\d+", line)[:3])
        assert lo - 0.25 <= mu <= hi + 0.25, line
    budgets = [float(x) for x in re.findall(r"energy budget off by at most (\S+) of", text)]
    assert len(budgets) == 2 and max(budgets) < 1e-3
    assert len(run.images) == 2
    assert run.size < 1_500_000
