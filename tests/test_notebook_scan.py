"""The parameter-scan notebook runs top to bottom in quick mode and draws its phase diagram."""

from pathlib import Path

import nbformat
from nbclient import NotebookClient

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "parameter_scan.ipynb"


def test_parameter_scan_notebook_executes(monkeypatch, tmp_path):
    monkeypatch.setenv("JAXSLIP_NOTEBOOK_QUICK", "1")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": str(tmp_path)}}).execute()
    outputs = [out for cell in nb.cells if cell.cell_type == "code"
               for out in cell.get("outputs", [])]
    assert not [out for out in outputs if out.get("output_type") == "error"]
    text = "\n".join(out.get("text", "") for out in outputs if out.get("output_type") == "stream")
    assert "4 points, quick mode: True" in text
    assert "events in" in text and "seed 0" in text
    assert text.count("b_ML =") == 2
    images = [out for out in outputs if "image/png" in out.get("data", {})]
    assert len(images) == 2  # the phase diagram and the two P(mu) panels
    tables = [out for out in outputs if "text/html" in out.get("data", {})]
    assert tables and "b_maximum_likelihood" in tables[0]["data"]["text/html"]
