"""The reproduction notebook runs top to bottom (quick mode), draws its figures and keeps its
outputs small."""

import pytest
from conftest import execute_notebook


@pytest.mark.slow
def test_reproduce_notebook_executes(monkeypatch, tmp_path):
    # Run in a folder of its own, so that what it finds beside it (the stored paper-scale runs
    # in ../reproduction/data) is what this test decides, not what a checkout happens to hold:
    # none, so the Fig. 9 cell says so and draws nothing.
    folder = tmp_path / "notebooks"
    folder.mkdir()
    assert not (tmp_path / "reproduction").exists()
    run = execute_notebook("reproduce_paper.ipynb", folder, monkeypatch)
    assert "quick mode" in run.text and "events in" in run.text and "b_ML =" in run.text
    assert "no stored paper-scale runs here" in run.text
    assert len(run.images) == 5  # Fig. 2a, 2b, 3, 4, 5a; Fig. 9 needs the stored runs
    assert run.size < 1_500_000
