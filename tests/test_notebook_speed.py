"""The speed-against-accuracy notebook draws its charts from the saved benchmark results."""

from conftest import NOTEBOOKS, execute_notebook

RESULTS = NOTEBOOKS.parent / "benchmarks" / "results"


def test_speed_notebook_draws_saved_results(monkeypatch, tmp_path):
    monkeypatch.setenv("JAXSLIP_BENCHMARK_RESULTS", str(RESULTS))
    monkeypatch.setenv("JAXSLIP_CHARTS_DIR", str(tmp_path))
    execute_notebook(
        "speed_vs_accuracy.ipynb", tmp_path, monkeypatch, quick=False, inline=False, timeout=300
    )
    expected = {
        "work_precision": [
            "work_precision_trajectory",
            "work_precision_energy",
            "work_precision_statistics",
        ],
        "stability_map": ["stability_map"],
        "scaling": ["scaling"],
        "peers": ["peers"],
    }
    for result, charts in expected.items():
        if (RESULTS / f"{result}.json").exists():  # committed with the benchmarks
            for chart in charts:
                png = tmp_path / f"{chart}.png"
                assert png.exists() and png.stat().st_size > 10_000, chart
