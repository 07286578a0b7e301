"""The parameter-scan notebook runs top to bottom in quick mode and draws its phase diagram."""

from conftest import execute_notebook


def test_parameter_scan_notebook_executes(monkeypatch, tmp_path):
    run = execute_notebook("parameter_scan.ipynb", tmp_path, monkeypatch)
    assert "4 points, quick mode: True" in run.text
    assert "events in" in run.text and "seed 0" in run.text
    assert run.text.count("b_ML =") == 2
    assert len(run.images) == 2  # the phase diagram and the two P(mu) panels
    tables = [out for out in run.outputs if "text/html" in out.get("data", {})]
    assert tables and "b_maximum_likelihood" in tables[0]["data"]["text/html"]
