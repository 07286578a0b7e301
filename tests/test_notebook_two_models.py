"""The two-models notebook runs top to bottom (quick mode), draws its figures, and its checks of
the Carlson-Langer chain come out as derived by hand."""

import json
import re
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "two_models.ipynb"


@pytest.mark.slow
def test_two_models_notebook_executes(monkeypatch, tmp_path):
    monkeypatch.setenv("JAXSLIP_NOTEBOOK_QUICK", "1")
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(nb, timeout=900, kernel_name="python3",
                   resources={"metadata": {"path": str(tmp_path)}}).execute()
    outputs = [out for cell in nb.cells if cell.cell_type == "code"
               for out in cell.get("outputs", [])]
    assert not [out for out in outputs if out.get("output_type") == "error"]
    text = "\n".join(out.get("text", "") for out in outputs if out.get("output_type") == "stream")
    assert "quick mode" in text and "b_ML =" in text and "b_LS =" in text
    assert len(re.findall(r"b changes by .*: (falls|rises|undecided)", text)) == 2
    # the single-block spike sits within a bin of the linearized slip (1% low at alpha = 3)
    for line in re.findall(r"single-block slip ln = .*", text):
        mu, lo, hi = (float(x) for x in re.findall(r"-?\d+\.\d+", line)[:3])
        assert lo - 0.25 <= mu <= hi + 0.25, line
    budgets = [float(x) for x in re.findall(r"energy budget off by at most (\S+) of", text)]
    assert len(budgets) == 2 and max(budgets) < 1e-3
    images = [out for out in outputs if "image/png" in out.get("data", {})]
    assert len(images) == 2
    assert len(json.dumps(nb)) < 1_500_000
