"""The catalog notebook runs top to bottom in quick mode, and the numbers it prints are the API's:
the catalog's counts, Mc and b (`catalog_statistics`), the b at each Mc, and the model's reach
(`ModelReach.b_range`) against the curve's slope."""

import importlib.resources

import pytest
from conftest import NOTEBOOKS, execute_notebook

import jaxslip

pytest.importorskip("powerlaw")


def test_fit_catalog_notebook_executes_and_prints_the_apis_numbers(monkeypatch):
    run = execute_notebook("fit_catalog.ipynb", NOTEBOOKS, monkeypatch)
    text = run.text
    path = importlib.resources.files("powerlaw") / "reference_data" / "quakes_original.txt"
    catalog = jaxslip.read_catalog(path, missing=(0.0,))
    assert catalog.describe().split(": ", 1)[1] in text
    stats = jaxslip.catalog_statistics(catalog)
    assert stats.format() in text
    at4 = jaxslip.catalog_statistics(catalog, completeness=4.0)
    assert f"Mc = 4.0: b = {at4.b:.3f} +/- {at4.b_stderr:.3f} ({at4.n_above} events)" in text
    from jaxslip._catalogs._reach import curve_slope

    curve = jaxslip.catalog_curve(catalog, stats)
    b_mu, b_se, width = curve_slope(curve.mu, curve.log_density, curve.sigma)
    found = jaxslip.ModelReach.load().b_range(
        width, "free", {"k": (10.0, 2000.0), "gamma": (0.2, 20.0)}, {"s1": 60.0, "s2": 20.0}
    )
    assert found.format(b_mu, b_se) in text
    assert "diagnosis:" in text and "alpha = " in text and "chi2 = " in text
    assert len(run.images) == 3  # the frequency-magnitude plot, the two fits with residuals
    assert run.size < 1_000_000
