"""The reproduction notebook runs top to bottom (quick mode), draws its figures and keeps its
outputs small."""

import json
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "reproduce_paper.ipynb"


@pytest.mark.slow
def test_reproduce_notebook_executes(monkeypatch):
    monkeypatch.setenv("JAXSLIP_NOTEBOOK_QUICK", "1")
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": str(NOTEBOOK.parent)}}).execute()
    outputs = [out for cell in nb.cells if cell.cell_type == "code"
               for out in cell.get("outputs", [])]
    assert not [out for out in outputs if out.get("output_type") == "error"]
    text = "\n".join(out.get("text", "") for out in outputs if out.get("output_type") == "stream")
    assert "quick mode" in text and "events in" in text and "b_ML =" in text
    images = [out for out in outputs if "image/png" in out.get("data", {})]
    # Fig. 2a, 2b, 3, 4, 5a, and Fig. 9 only where the stored paper-scale runs exist (they are not
    # in git, so a clean clone such as CI's draws five).
    data = NOTEBOOK.parents[1] / "reproduction" / "data"
    stored = all((data / name).exists()
                 for name in ("fig9_c1.5.npz", "fig5a.npz", "fig9_c2.5.npz"))
    assert len(images) >= (6 if stored else 5)
    assert len(json.dumps(nb)) < 1_500_000
