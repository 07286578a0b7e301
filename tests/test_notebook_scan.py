"""The parameter-scan notebook runs top to bottom in quick mode, draws its phase diagram, and the
b it prints per panel is that of the panel's stored events (numpy, scipy)."""

import re

import numpy as np
import xarray as xr
from conftest import execute_notebook
from reference_statistics import automatic_window, maximum_likelihood_b


def test_parameter_scan_notebook_executes(monkeypatch, tmp_path):
    run = execute_notebook(
        "parameter_scan.ipynb", tmp_path, monkeypatch, extra='ds.to_netcdf("check.nc")'
    )
    assert "4 points, quick mode: True" in run.text
    assert "events in" in run.text and "seed 0" in run.text
    assert len(run.images) == 2  # the phase diagram and the two P(mu) panels
    tables = [out for out in run.outputs if "text/html" in out.get("data", {})]
    assert tables and "b_maximum_likelihood" in tables[0]["data"]["text/html"]
    with xr.open_dataset(tmp_path / "check.nc") as ds:
        ds = ds.load()
    assert f"{int(ds.n_events.sum())} events in" in run.text
    lines = re.findall(r"k=(\S+) gamma=(\S+): (\d+) events, b_ML = (-?[\d.]+)", run.text)
    assert len(lines) == 2
    for k, gamma, n_events, printed in lines:
        keep = (ds.event_k.values == float(k)) & (ds.event_gamma.values == float(gamma))
        mu = ds.event_mu.values[keep]
        assert int(n_events) == mu.size == int(ds.n_events.sel(k=float(k), gamma=float(gamma)))
        assert float(printed) == round(maximum_likelihood_b(mu, *automatic_window(mu))[0], 3)
