"""The lab-curve fitting notebook runs top to bottom in quick mode, draws its figures and keeps its
outputs small."""

import json
from pathlib import Path

import nbformat
from nbclient import NotebookClient

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "fit_lab_curve.ipynb"


def test_fit_lab_notebook_executes(monkeypatch):
    monkeypatch.setenv("JAXSLIP_NOTEBOOK_QUICK", "1")
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": str(NOTEBOOK.parent)}}).execute()
    outputs = [out for cell in nb.cells if cell.cell_type == "code"
               for out in cell.get("outputs", [])]
    assert not [out for out in outputs if out.get("output_type") == "error"]
    text = "\n".join(out.get("text", "") for out in outputs if out.get("output_type") == "stream")
    assert "quick mode" in text and "mu,lnP,sigma" in text
    assert "magnitude_offset = " in text and "correlations:" in text and "chi2 = " in text
    assert "profile +/- " in text or "flat: not determined" in text
    assert "two curves:" in text and "gamma=5" in text
    images = [out for out in outputs if "image/png" in out.get("data", {})]
    assert len(images) == 3  # the fit, its profile, the two-curve fit
    assert len(json.dumps(nb)) < 1_000_000
