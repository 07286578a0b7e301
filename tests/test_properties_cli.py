"""Property tests of the command line's numeric flags (hypothesis): every flag that takes a
number, of every command, given nan, inf, -0, 1e308, huge integers, denormals or any float,
either is refused with exit status 2 and ONE line `jaxslip: error: ...` that names the flag, or
is accepted and reaches the work (a run, a scan, a fit) with a value that is a number the
command can use: never a traceback, never a NaN taken silently.

No simulation runs here: `execute_plan`'s first step (`_chunk_loop.model_run`) and a fit's
first runs (`jaxslip._fit.prepare_ensembles`) are replaced by one that raises `WouldRun`, so a
value the checks accept is seen at the door of the work, and a value refused must have been
refused before it (the point of the checks: bad input never costs a run). `summary` and `plot`
work on a tiny results file made once (they are cheap); `catalog` runs whole on a small
catalog file (its one costly step, the bootstrap of Mc, is held to 2 resamples whatever
`--bootstrap` asks, on the seed given); `plot-scan` reads a tiny scan file and stops where the
drawing starts (`WouldRun` from `_scans._plot._pyplot`).

The flags are read from the parser itself (every option whose type turns "1.5" or "2" into a
number), so a numeric flag added later is tried too; the options that take a number as text
(`catalog --completeness auto|VALUE`, `plot-scan --at NAME=VALUE`) are listed in `TEXT_NUMBERS`.
Cost (ci profile, 2-core Zen 3): the module fixture's tiny run and tiny 8-point scan, then one
parse and check per example (see `test_properties_cli.py --durations` in docs/testing.md).
"""

import argparse
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import examples
from hypothesis import HealthCheck, given, settings, strategies as st

import jaxslip._catalogs._statistics as catalog_statistics
import jaxslip._fit
import jaxslip._scans._plot as scan_plot
import jaxslip._simulation._chunk_loop as chunk_loop
import jaxslip._simulation._plan as plan_module
from jaxslip._cli import main
from jaxslip._cli._catalog import COMPLETENESS
from jaxslip._cli._main import _build_parser


class WouldRun(Exception):
    """Raised where the work would start: the command's checks accepted its input."""


def _numeric(action) -> bool:
    convert = action.type
    if convert is None or not action.option_strings or action.choices is not None:
        return False
    try:
        value = convert("2")
    except (argparse.ArgumentTypeError, TypeError, ValueError):
        return False
    values = value if isinstance(value, (list, tuple)) else [value]
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def numeric_flags() -> dict:
    """command -> [(flag, nargs)] for every numeric option of every command."""
    parser = _build_parser()
    commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices
    return {
        name: sorted(
            (action.option_strings[-1], action.nargs) for action in sub._actions if _numeric(action)
        )
        for name, sub in commands.items()
    }


FLAGS = numeric_flags()
# Options whose argparse type is text but whose value is a number (or a word), parsed by the
# command: (command, flag, prefix of the value) -- `--at s1=VALUE` sets the scan's s1.
TEXT_NUMBERS = [("catalog", "--completeness", ""), ("plot-scan", "--at", "s1=")]
CASES = [(command, flag, nargs) for command, flags in FLAGS.items() for flag, nargs in flags] + [
    (command, flag, prefix) for command, flag, prefix in TEXT_NUMBERS
]

SPECIAL = [
    "nan", "-nan", "NaN", "inf", "-inf", "+inf", "Infinity", "-0", "0", "-0.0", "0.0", "1e308",
    "-1e308", "1e309", "-1e309", "1" + "0" * 400, "-" + "9" * 40, "1e-320", "2.5", "-3", "7",
    "1e4", "2e9", "1_000", "0x10", " 3", "", "1e", "--",
]  # fmt: skip
VALUES = st.one_of(
    st.sampled_from(SPECIAL),
    st.floats().map(repr),
    st.integers(-(2**200), 2**200).map(str),
)


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cli-flags")
    results = folder / "tiny.npz"
    tiny = ["--N", "6", "--steps", "3000", "--burn-steps", "0", "--seed", "2", "--quiet"]
    assert main(["run", *tiny, "--out", str(results)]) == 0
    # A catalog: 600 Gutenberg-Richter magnitudes (b = 1) above 2.0, rounded to 0.1.
    rng = np.random.default_rng(5)
    magnitudes = np.round(rng.exponential(math.log10(math.e), 600) + 1.95, 1)
    (folder / "catalog.csv").write_text("mag\n" + "\n".join(f"{m:.1f}" for m in magnitudes))
    # A scan of three parameters (2 x 2 x 2 tiny points), for plot-scan's --at s1=...
    scan = ["--N", "4", "--steps", "600", "--burn-steps", "0", "--n-bootstrap", "2", "--quiet"]
    grid = ["--k", "250,320", "--gamma", "3,5", "--s1", "50,60"]
    assert main(["scan", *scan, *grid, "--out", str(folder / "scan.nc")]) == 0
    return folder, results


def base_argv(command, folder, results, flag=None) -> list[str] | None:
    """A command line of `command` that reaches its work at once (None: not tried here).
    `catalog` is given its completeness (no bootstrap: it runs to its curve) except for the
    bootstrap's own flags, which need the bootstrap."""
    catalog = ["catalog", str(folder / "catalog.csv"), "--out", str(folder / "curve.csv")]
    if flag not in ("--bootstrap", "--seed", "--completeness"):
        catalog += ["--completeness", "2.5"]
    return {
        "catalog": catalog,
        "plot-scan": ["plot-scan", str(folder / "scan.nc"), "--x", "k", "--y", "gamma"],
        "run": ["run", "--quiet", "--out", str(folder / "never.npz")],
        "summary": ["summary", str(results)],
        "plot": ["plot", str(results), "--out-dir", str(folder / "plots")],
        "scan": ["scan", "--k", "250,300", "--quiet", "--out", str(folder / "never.nc")],
        "fit": ["fit", "--target-b", "1.0", "--params", "gamma", "--out"]
        + [str(folder / "never.json")],
        "reproduce": ["reproduce", "--out", str(folder / "never-reproduce")],
        "compare-models": ["compare-models", "--out", str(folder / "never-compare")],
    }.get(command)


def would_run(*args, **kwargs):
    raise WouldRun


def two_resamples(method, x, width, x_per_magnitude, resamples, seed):
    """`bootstrap_completeness` held to 2 resamples (on the seed given): the catalog runs whole,
    and a huge --bootstrap is not waited for."""
    return real_bootstrap(method, x, width, x_per_magnitude, min(resamples, 2), seed)


real_bootstrap = catalog_statistics.bootstrap_completeness


def attempt(monkeypatch, capsys, argv):
    """(status, error line or None): status None when the work would have started."""
    monkeypatch.setattr(chunk_loop, "model_run", would_run)
    monkeypatch.setattr(jaxslip._fit, "prepare_ensembles", would_run)  # a fit's first runs
    monkeypatch.setattr(scan_plot, "_pyplot", would_run)  # where plot-scan starts to draw
    monkeypatch.setattr(catalog_statistics, "bootstrap_completeness", two_resamples)
    # The memory checks of a plan see 200 MiB: a flag that asks for a huge run is refused at once
    # (as on a small machine) instead of drawing gigabytes of potential before the sentinel.
    monkeypatch.setattr(plan_module, "available_memory", lambda: 200 * 2**20)
    capsys.readouterr()
    try:
        status = main(argv)
    except WouldRun:
        status = None
    finally:
        # A scan stopped at its first task leaves its partial folder (as an interrupted scan
        # does, to be resumed): each example starts a new scan, not the last one's remains.
        if "--out" in argv:
            out = Path(argv[argv.index("--out") + 1])
            shutil.rmtree(out.with_name(out.name + ".partial"), ignore_errors=True)
    captured = capsys.readouterr()
    assert "Traceback" not in captured.out + captured.err, captured.err
    lines = captured.err.strip().splitlines()
    if status == 2:
        assert len(lines) == 1 and lines[0].startswith("jaxslip: error: "), captured.err
        return status, lines[0]
    assert status in (None, 0, 1), (status, captured.err)
    return status, None


def names_the_flag(line: str, flag: str, prefix: str = "") -> bool:
    """The refusal names the flag: as written (`--dt`), or as the option it sets (`dt=`,
    `threshold_factor`), which is how the model's own checks name it; for `--at s1=VALUE`, the
    parameter it sets (`s1`)."""
    if prefix:
        return prefix.rstrip("=") in line
    dest = flag.lstrip("-")
    return any(name in line for name in (flag, dest, dest.replace("-", "_")))


def number(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


@settings(
    max_examples=examples(100),  # a parse and the checks, sometimes a plan: 0.1-2 s each
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(st.sampled_from([c for c in CASES if c[0] != "plot"]), VALUES, st.data())
def test_a_numeric_flag_is_refused_in_one_line_naming_it_or_reaches_the_work(
    workdir, monkeypatch, capsys, case, value, data
):
    # (`plot` is left to the nan test below: a tiny bin width accepted there draws a million
    # bars, a legitimate but slow plot.)
    command, flag, nargs = case
    folder, results = workdir
    base = base_argv(command, folder, results, flag)
    if base is None:
        return
    if nargs == 2:  # a pair (LO HI): the value at either end
        other = data.draw(st.sampled_from(["-5", "0", "5"]), label="other end")
        values = data.draw(st.sampled_from([[value, other], [other, value]]), label="pair")
    else:
        values = [value]
    prefix = nargs if isinstance(nargs, str) else ""  # TEXT_NUMBERS: `--at s1=VALUE`
    status, line = attempt(monkeypatch, capsys, [*base, flag, *(prefix + v for v in values)])
    if line is not None:
        assert names_the_flag(line, flag, prefix), (flag, values, line)
        return
    if command == "catalog" and flag == "--completeness" and value.strip().lower() in COMPLETENESS:
        return  # a method's name (`auto`, `maxc`, ...), not a number
    # Accepted: then every value given was a number, and not a NaN taken silently.
    parsed = [number(v) for v in values]
    assert all(p is not None for p in parsed), (flag, values, status)
    assert not any(math.isnan(p) for p in parsed), (flag, values, status)


@pytest.mark.parametrize("command, flag, nargs", CASES)
def test_every_numeric_flag_refuses_nan(workdir, monkeypatch, capsys, command, flag, nargs):
    # The whole list, not a sample: nan is refused by every numeric flag, in one line naming it.
    folder, results = workdir
    base = base_argv(command, folder, results, flag)
    if base is None:
        pytest.skip(f"{command} is not tried here")
    prefix = nargs if isinstance(nargs, str) else ""
    values = [prefix + "nan"] * (nargs if isinstance(nargs, int) else 1)
    status, line = attempt(monkeypatch, capsys, [*base, flag, *values])
    assert status == 2, (flag, status)
    assert names_the_flag(line, flag, prefix), (flag, line)


def test_the_flags_are_found():
    # The parser-driven list holds the flags a user knows (a guard against an empty list).
    assert ("--dt", None) in FLAGS["run"] and ("--N", None) in FLAGS["run"]
    assert ("--window", 2) in FLAGS["summary"] and ("--bin-width", None) in FLAGS["plot"]
    assert len(CASES) > 40
    assert ("--bootstrap", None) in FLAGS["catalog"] and ("--upper", None) in FLAGS["catalog"]
    known = ("run", "summary", "plot", "scan", "fit", "reproduce", "compare-models", "catalog")
    assert set(known) <= set(FLAGS)
    # every command with a number to give is tried: a new command needs its base command line
    tried = {command for command, *_ in CASES}
    assert all(base_argv(c, Path("x"), Path("x.npz")) is not None for c in tried)
