"""The quickstart notebook runs top to bottom (quick mode) and its numbers come out."""

import pytest
from conftest import execute_notebook


@pytest.mark.slow
def test_quickstart_executes(monkeypatch, tmp_path):
    run = execute_notebook("quickstart.ipynb", tmp_path, monkeypatch, inline=False)
    assert "events in" in run.text
    assert "b_ML =" in run.text
