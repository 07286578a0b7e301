"""The reproduction notebook runs top to bottom (quick mode), draws its figures and keeps its
outputs small."""

import json
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "reproduce_paper.ipynb"


@pytest.mark.slow
def test_reproduce_notebook_executes(monkeypatch, tmp_path):
    # Run in a folder of its own, so that what it finds beside it (the stored paper-scale runs
    # in ../reproduction/data) is what this test decides, not what a checkout happens to hold:
    # none, so the Fig. 9 cell says so and draws nothing.
    folder = tmp_path / "notebooks"
    folder.mkdir()
    assert not (tmp_path / "reproduction").exists()
    monkeypatch.setenv("JAXSLIP_NOTEBOOK_QUICK", "1")
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": str(folder)}}).execute()
    outputs = [out for cell in nb.cells if cell.cell_type == "code"
               for out in cell.get("outputs", [])]
    assert not [out for out in outputs if out.get("output_type") == "error"]
    text = "\n".join(out.get("text", "") for out in outputs if out.get("output_type") == "stream")
    assert "quick mode" in text and "events in" in text and "b_ML =" in text
    assert "no stored paper-scale runs here" in text
    images = [out for out in outputs if "image/png" in out.get("data", {})]
    assert len(images) == 5  # Fig. 2a, 2b, 3, 4, 5a; Fig. 9 needs the stored runs
    assert len(json.dumps(nb)) < 1_500_000
