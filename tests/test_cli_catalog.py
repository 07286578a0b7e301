"""`jaxslip catalog`: the statistics file holds the issue's keys with the API's values, the curve
file is a target `jaxslip fit` reads (with its bin width), and every bad input of issue 28's
item 6 is refused with one line and exit status 2 naming what is wrong."""

import json
import math

import numpy as np
import pytest

import jaxslip
from jaxslip._cli import main

KEYS = {
    "completeness_mu",
    "completeness_magnitude",
    "b",
    "b_stderr",
    "b_mu",
    "b_mu_stderr",
    "n_events",
    "n_above",
    "magnitude_scale",
    "completeness_method",
    "rounding_step",
}


def _gr_file(path, n=3000, seed=0, step=0.1, extra=""):
    rng = np.random.default_rng(seed)
    m = np.round((rng.exponential(math.log10(math.e), n) + 1.95) / step) * step
    with path.open("w") as handle:
        handle.write("event_type,mag\n")
        for i, value in enumerate(m):
            handle.write(f"{'blast' if i % 10 == 0 else 'earthquake'},{value:.2f}\n")
        handle.write(extra)
    return path


def test_catalog_writes_statistics_and_a_curve_fit_reads(tmp_path, capsys):
    source = _gr_file(tmp_path / "cat.csv", extra="earthquake,\nearthquake,nan\n")
    stats_path, curve_path = tmp_path / "stats.json", tmp_path / "curve.csv"
    argv = ["catalog", str(source), "--column", "mag", "--where", "event_type=earthquake"]
    assert main([*argv, "--json", str(stats_path), "--out", str(curve_path)]) == 0
    out = capsys.readouterr().out
    assert "magnitude scale c = 1.5" in out and "2 missing" in out and "300 dropped" in out
    stats = json.loads(stats_path.read_text())
    assert KEYS <= set(stats)
    catalog = jaxslip.read_catalog(source, column="mag", where=("event_type=earthquake",))
    expected = jaxslip.catalog_statistics(catalog).as_dict()
    for key in KEYS:
        assert stats[key] == expected[key]
    assert stats["n_events"] == 2700 and stats["rounding_step"] == 0.1
    # the curve file records its bin width, and fit's reader reads it back
    from jaxslip._fit._targets import curve_bin_width

    curve = jaxslip.load_target_curve(curve_path, bin_width=curve_bin_width(curve_path))
    assert curve.bin_width == pytest.approx(0.1 * 1.5 * math.log(10))
    assert curve.mu[0] == pytest.approx(stats["completeness_mu"] + curve.bin_width / 2)


@pytest.mark.parametrize(
    "case, argv_tail, message",
    [
        ("no numeric column", ["--column", "event_type"], "holds no numbers"),
        ("unknown column", ["--column", "magnitude_xx"], "column 'magnitude_xx' is not in"),
        ("unknown filter", ["--column", "mag", "--where", "kind=quake"], "no such column"),
        ("filter drops all", ["--column", "mag", "--where", "event_type=quake"], "drop every"),
        ("bad filter", ["--column", "mag", "--where", "event_type"], "COLUMN=VALUE"),
        ("bin width", ["--column", "mag", "--bin-width", "0.15"], "not a whole number"),
        (
            "too few above",
            ["--column", "mag", "--completeness", "4.5", "--out", "c.csv"],
            "at least 50",
        ),
        ("bad completeness", ["--column", "mag", "--completeness", "high"], "--completeness"),
        ("bad scale", ["--column", "mag", "--magnitude-scale", "0"], "must be positive"),
        ("no column named", [], "name the one with the event sizes"),
    ],
)
def test_bad_input_is_refused(tmp_path, capsys, monkeypatch, case, argv_tail, message):
    monkeypatch.chdir(tmp_path)
    source = _gr_file(tmp_path / "cat.csv")
    name = "size" if case == "no column named" else "mag"  # "mag" is found without --column
    source.write_text(source.read_text().replace("event_type,mag", f"event_type,{name},depth"))
    assert main(["catalog", str(source), *argv_tail]) == 2, case
    err = capsys.readouterr().err
    assert err.startswith("jaxslip: error:") and message in err and err.count("\n") == 1, err


def test_too_few_events_says_how_many(tmp_path, capsys):
    source = _gr_file(tmp_path / "cat.csv", n=3000)
    assert (
        main(
            [
                "catalog",
                str(source),
                "--column",
                "mag",
                "--completeness",
                "4.0",
                "--out",
                str(tmp_path / "c.csv"),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    catalog = jaxslip.read_catalog(source, column="mag")
    n = int(np.sum(catalog.x >= 4.0 - 0.05))
    assert f"{n} events lie at or above" in err and "needs at least 50" in err


def test_all_missing_and_nonpositive_moments(tmp_path, capsys):
    empty = tmp_path / "empty.txt"
    empty.write_text("nan\n\nNA\nnan\n")
    assert main(["catalog", str(empty)]) == 2
    assert "every value" in capsys.readouterr().err
    blank = tmp_path / "blank.csv"
    blank.write_text("mag,depth\n,1\nnan,2\n")
    assert main(["catalog", str(blank), "--column", "mag"]) == 2
    assert "is missing" in capsys.readouterr().err
    moments = tmp_path / "moments.txt"
    moments.write_text("1e12\n3e12\n0\n-5e11\n2e13\n")
    assert main(["catalog", str(moments), "--kind", "moment"]) == 2
    err = capsys.readouterr().err
    assert "2 of 5 moments are zero or negative" in err and err.count("\n") == 1
    assert main(["catalog", str(tmp_path / "nothing.csv")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_whitespace_file_with_moments(tmp_path, capsys):
    # whitespace-separated, no header: column 2 holds moments (log10 M = 1.5 m + 9.1)
    rng = np.random.default_rng(2)
    m = rng.exponential(math.log10(math.e), 2000) + 1.0
    path = tmp_path / "ae.txt"
    path.write_text("".join(f"{i}  {10 ** (1.5 * v + 9.1):.6e}\n" for i, v in enumerate(m)))
    stats = tmp_path / "s.json"
    assert (
        main(
            [
                "catalog",
                str(path),
                "--column",
                "2",
                "--kind",
                "moment",
                "--completeness",
                str(math.log(10) * (1.5 * 1.0 + 9.1)),
                "--json",
                str(stats),
            ]
        )
        == 0
    )
    data = json.loads(stats.read_text())
    assert data["rounding_step"] == 0.0 and data["n_events"] == 2000
    # b of the moment magnitude is 1 (the law drawn): within 3 Shi-Bolt errors
    assert abs(data["b"] - 1.0) < 3 * data["b_stderr"]


def test_the_parsers_kind_names_are_the_catalogs_kinds():
    # `jaxslip catalog --kind` lists the names itself, so that building the parser imports no
    # catalog code (`jaxslip run` starts without it): they must be KINDS's, all of them.
    from jaxslip._catalogs import KINDS
    from jaxslip._cli._catalog import KIND_NAMES

    assert KIND_NAMES == tuple(KINDS)
