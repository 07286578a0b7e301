"""The b-fitting notebook runs top to bottom in quick mode, draws its figures and keeps its outputs
small."""

import json
from pathlib import Path

import nbformat
from nbclient import NotebookClient

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "fit_b_exponent.ipynb"


def test_fit_notebook_executes(monkeypatch):
    monkeypatch.setenv("JAXSLIP_NOTEBOOK_QUICK", "1")
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": str(NOTEBOOK.parent)}}).execute()
    outputs = [out for cell in nb.cells if cell.cell_type == "code"
               for out in cell.get("outputs", [])]
    assert not [out for out in outputs if out.get("output_type") == "error"]
    text = "\n".join(out.get("text", "") for out in outputs if out.get("output_type") == "stream")
    assert "quick mode" in text and "b_ML =" in text and "db/dgamma" in text
    assert "gamma after each step" in text and "fitted:" in text
    images = [out for out in outputs if "image/png" in out.get("data", {})]
    assert len(images) == 2  # the optax loop, the fit's target-vs-model plot
    assert len(json.dumps(nb)) < 1_000_000
