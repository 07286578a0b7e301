"""The quickstart notebook runs top to bottom (quick mode) and the numbers it prints are those of
its runs' magnitudes, computed here with numpy and scipy."""

import re

import numpy as np
import pytest
from conftest import execute_notebook
from reference_statistics import automatic_window, maximum_likelihood_b

SAVE = (
    "import numpy as np\n"
    'np.savez("check.npz", mu=run.mu, batch_mu=batch.mu, batch_param=batch.param_index)'
)


@pytest.mark.slow
def test_quickstart_executes(monkeypatch, tmp_path):
    run = execute_notebook("quickstart.ipynb", tmp_path, monkeypatch, inline=False, extra=SAVE)
    with np.load(tmp_path / "check.npz") as saved:
        mu, batch_mu, batch_param = saved["mu"], saved["batch_mu"], saved["batch_param"]
    assert f"{mu.size} events in" in run.text
    # the summary's maximum-likelihood b (3 decimals), in its automatic window
    b, _, used = maximum_likelihood_b(mu, *automatic_window(mu))
    assert f"maximum likelihood  b = {b:.3f} +/- " in run.text and f"({used} events)" in run.text
    # each parameter set of the batch: its events and b_ML (2 decimals)
    lines = re.findall(r"k=(\d+), gamma=(\d+): (\d+) events, b_ML = (-?[\d.]+) \+/-", run.text)
    assert len(lines) == 2
    for p, (_, _, n_events, printed) in enumerate(lines):
        mine = batch_mu[batch_param == p]
        assert int(n_events) == mine.size
        assert float(printed) == round(maximum_likelihood_b(mine, *automatic_window(mine))[0], 2)
