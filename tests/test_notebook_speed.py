"""The speed-against-accuracy notebook draws its charts from the saved benchmark results."""

from pathlib import Path

import nbformat
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK = ROOT / "notebooks" / "speed_vs_accuracy.ipynb"
RESULTS = ROOT / "benchmarks" / "results"


def test_speed_notebook_draws_saved_results(monkeypatch, tmp_path):
    monkeypatch.setenv("JAXSLIP_BENCHMARK_RESULTS", str(RESULTS))
    monkeypatch.setenv("JAXSLIP_CHARTS_DIR", str(tmp_path))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(nb, timeout=300, kernel_name="python3",
                   resources={"metadata": {"path": str(tmp_path)}}).execute()
    errors = [out for cell in nb.cells if cell.cell_type == "code"
              for out in cell.get("outputs", []) if out.get("output_type") == "error"]
    assert not errors
    expected = {"work_precision": ["work_precision_trajectory", "work_precision_energy",
                                   "work_precision_statistics"],
                "stability_map": ["stability_map"], "scaling": ["scaling"], "peers": ["peers"]}
    for result, charts in expected.items():
        if (RESULTS / f"{result}.json").exists():  # committed with the benchmarks
            for chart in charts:
                png = tmp_path / f"{chart}.png"
                assert png.exists() and png.stat().st_size > 10_000, chart
