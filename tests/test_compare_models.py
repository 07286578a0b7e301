"""`jaxslip compare-models`: the verdict rule against the experiment's direction, the report's
numbers against fits done here on the stored runs, reuse of stored runs, and bad input."""

import math
import re

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from jaxslip._cli import main  # noqa: E402
from jaxslip._paper._curve import Value  # noqa: E402
from jaxslip._paper._models import ModelPoint, _trend, comparison_jobs  # noqa: E402
from reference_statistics import (  # noqa: E402
    automatic_window,
    least_squares_b,
    maximum_likelihood_b,
)


def _point(dissipation, b, half):
    return ModelPoint(
        "m", dissipation, np.zeros(0), Value(b, b - half, b + half), Value(math.nan), 0
    )


@pytest.mark.parametrize(
    "values, verdict",
    [
        ([(1.0, 0.9, 0.05), (3.0, 0.6, 0.05)], "like the experiment"),
        ([(3.0, 0.6, 0.05), (1.0, 0.9, 0.05), (2.0, 0.1, 0.5)], "like the experiment"),  # sorted
        ([(1.0, 0.4, 0.05), (3.0, 0.9, 0.05)], "the opposite"),
        ([(1.0, 0.9, 0.2), (3.0, 0.8, 0.2)], "undecided (the interval"),
        ([(1.0, 0.9, 0.05)], "undecided (fewer"),
    ],
)
def test_trend_is_judged_from_the_lowest_to_the_highest_dissipation(values, verdict):
    change, said = _trend([_point(*v) for v in values])
    assert said.startswith(verdict)
    if len(values) > 1:
        ends = sorted(values)
        assert change.value == pytest.approx(ends[-1][1] - ends[0][1])
        assert change.hi - change.value == pytest.approx(math.hypot(ends[0][2], ends[-1][2]))


def test_a_point_without_interval_decides_nothing():
    points = [
        _point(1.0, 0.9, 0.05),
        ModelPoint("m", 2.0, np.zeros(0), Value(0.1), Value(math.nan), 0),
    ]
    assert _trend(points)[1].startswith("undecided (the change of b has no interval)")


@pytest.fixture(scope="module")
def quick_comparison(tmp_path_factory):
    out = tmp_path_factory.mktemp("compare")
    assert main(["compare-models", "--out", str(out), "--quick", "--quiet"]) == 0
    return out


def _numbers(text: str) -> list[float]:
    return [float(x) for x in re.findall(r"-?\d+\.\d+", text)]


def _table_rows(report: str, heading: str) -> dict[float, str]:
    section = report.split(heading, 1)[1].split("\n## ", 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("| ") and "---" not in line]
    return {float(row.split("|")[1]): row for row in rows[1:]}


def test_report_numbers_are_fits_of_the_stored_runs(quick_comparison):
    out = quick_comparison
    report = (out / "MODEL_COMPARISON.md").read_text()
    assert (out / "figures" / "model_comparison.png").stat().st_size > 10_000
    rp_job, cl_job = comparison_jobs(quick=True)
    # the random potential: ML b from the small-event mode to mu = -1, computed here from the
    # file's raw magnitudes with numpy and scipy (the report prints 2 decimals: 0.006)
    with np.load(out / "data" / f"{rp_job.name}.npz") as raw:
        mu_all, param_index = raw["mu"], raw["param_index"]
    rows = _table_rows(report, "## Random potential")
    for j, p in enumerate(rp_job.param_sets):
        mu = mu_all[param_index == j]
        b, _, _ = maximum_likelihood_b(mu, *automatic_window(mu))
        assert _numbers(rows[p["gamma"]].split("|")[3])[0] == pytest.approx(b, abs=0.006)
        assert int(rows[p["gamma"]].split("|")[2]) == mu.size
    # the Carlson-Langer chain: least-squares b above the single-block spike mu_1 (the most
    # populated bin), from mu_1 + 1.5 to mu_1 + 6.5
    with np.load(out / "data" / f"{cl_job.name}.npz") as raw:
        mu_all, param_index = raw["mu"], raw["param_index"]
    rows = _table_rows(report, "## Carlson-Langer chain")
    b_of = {}
    for j, alpha in enumerate(cl_job.alphas):
        mu = mu_all[param_index == j]
        mu_1, _ = automatic_window(mu)
        b_of[alpha], _ = least_squares_b(mu, mu_1 + 1.5, mu_1 + 6.5)
        assert _numbers(rows[alpha].split("|")[3])[0] == pytest.approx(b_of[alpha], abs=0.006)
    # the verdict's change of b is the difference of the table's ends
    verdict = report.split("## Verdict", 1)[1]
    change = re.search(r"Carlson-Langer chain .*?b changes by (-?\d+\.\d+)", verdict)
    assert float(change.group(1)) == pytest.approx(
        b_of[cl_job.alphas[-1]] - b_of[cl_job.alphas[0]], abs=0.011
    )
    assert "behave" in verdict or "neither model" in verdict


def test_a_second_call_reuses_the_stored_runs(quick_comparison, capsys):
    data = quick_comparison / "data"
    before = {p.name: p.stat().st_mtime_ns for p in data.glob("*.npz")}
    assert main(["compare-models", "--out", str(quick_comparison), "--quick", "--quiet"]) == 0
    assert {p.name: p.stat().st_mtime_ns for p in data.glob("*.npz")} == before
    assert "random potential: gamma" not in capsys.readouterr().err


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--reproduction-data", "missing-folder"], "is not a folder"),
        (["--out-is-file"], "is a file"),
    ],
)
def test_bad_input_is_one_line(extra, message, tmp_path, capsys):
    out = tmp_path / "out"
    if extra == ["--out-is-file"]:
        out.write_text("x")
        extra = []
    else:
        extra = [extra[0], str(tmp_path / extra[1])]
    assert main(["compare-models", "--out", str(out), "--quick", *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("jaxslip: error:") and message in err[0]
