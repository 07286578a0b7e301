"""Bad input that nothing checked before (issue 29, item 6): each case is refused in one line
before any work starts, and the test asserts what the line names (the flag or the file, the
value, what to do).

"Before any work": the command-line cases run with `execute_plan`'s first step replaced by one
that fails the test (`no_work`), so a refusal that came only after a run had started fails here.
The results files come from one tiny run per model (module fixtures, about 5 s in all).
"""

import json
import math
import os

import numpy as np
import pytest
from conftest import one_error_line

import jaxslip
import jaxslip._simulation._chunk_loop as chunk_loop
from jaxslip._cli import main
from jaxslip._io import _format
from jaxslip._simulation._plan import check_positions_fit


class StartedWork(AssertionError):
    """The command began a run although its input was bad."""


@pytest.fixture
def no_work(monkeypatch):
    def started(*args, **kwargs):
        raise StartedWork("a run started before the bad input was refused")

    monkeypatch.setattr(chunk_loop, "model_run", started)


def refused(capsys, argv, *words):
    """`jaxslip ARGV` exits 2 with one line that contains every word."""
    assert main(argv) == 2
    line = one_error_line(capsys)
    for word in words:
        assert word in line, (word, line)
    return line


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A tiny results file of each model, one with no events, and their bytes."""
    folder = tmp_path_factory.mktemp("bad-input")
    runs = {
        "random-potential": ["--N", "6", "--steps", "3000", "--burn-steps", "500"],
        "carlson-langer": ["--model", "carlson-langer", "--N", "8", "--cycles", "1"]
        + ["--burn-cycles", "0.5"],
        # k = 0 and a tiny pulling speed: nothing ever slips faster than dx_min
        "no-events": ["--N", "4", "--steps", "400", "--burn-steps", "0", "--k", "0"],
    }
    paths = {}
    for name, flags in runs.items():
        path = folder / f"{name}.npz"
        argv = ["run", *flags, "--realizations", "2", "--seed", "3", "--quiet", "--out", str(path)]
        assert main(argv) == 0
        paths[name] = path
    assert len(jaxslip.load_run(paths["no-events"]).events) == 0
    assert len(jaxslip.load_run(paths["random-potential"]).events) > 0
    return folder, paths


def rewrite(source, target, change_meta=None, change_arrays=None):
    with np.load(source) as data:
        arrays = {name: data[name] for name in data.files}
    if change_meta is not None:
        meta = json.loads(str(arrays["meta"]))
        change_meta(meta)
        arrays["meta"] = np.asarray(json.dumps(meta))
    if change_arrays is not None:
        change_arrays(arrays)
    np.savez(target, **arrays)
    return target


# ------------------------------------------------------------------ damaged results files


@pytest.fixture(scope="module")
def damaged(files):
    folder, paths = files
    source = paths["random-potential"]
    data = source.read_bytes()
    truncated = folder / "truncated.npz"
    truncated.write_bytes(data[: int(len(data) * 0.7)])
    newer = rewrite(
        source,
        folder / "newer.npz",
        lambda m: m.update(format_version=_format.FORMAT_VERSION + 1),
    )
    not_json = rewrite(
        source, folder / "not-json.npz", change_arrays=lambda a: a.update(meta=np.asarray("{N: 6"))
    )
    no_version = rewrite(source, folder / "no-version.npz", lambda m: m.pop("format_version"))
    mismatched = rewrite(
        source, folder / "mismatched.npz", change_arrays=lambda a: a.update(mu=a["mu"][:-1])
    )
    corrupt = folder / "corrupt.npz"
    corrupt.write_bytes(data[:100] + bytes(b ^ 0x5A for b in data[100:300]) + data[300:])
    return {
        "truncated": (truncated, "truncated or corrupt"),
        "newer": (newer, "newer"),
        "not-json": (not_json, "meta is not JSON"),
        "no-version": (no_version, "format_version"),
        "mismatched": (mismatched, "mu has shape"),
        "corrupt": (corrupt, "truncated or corrupt"),
    }


@pytest.mark.parametrize(
    "case", ["truncated", "newer", "not-json", "no-version", "mismatched", "corrupt"]
)
def test_load_run_and_replay_refuse_a_damaged_file_in_one_line(damaged, case):
    path, words = damaged[case]
    for read in (jaxslip.load_run, jaxslip.replay):
        with pytest.raises(ValueError) as error:
            read(path)
        text = str(error.value)
        assert "\n" not in text and str(path) in text and words in text, text
    if case == "newer":
        assert f"version {_format.FORMAT_VERSION + 1}" in text and "upgrade jaxslip" in text


@pytest.mark.parametrize("command", ["summary", "plot"])
@pytest.mark.parametrize("case", ["truncated", "newer", "not-json", "mismatched"])
def test_summary_and_plot_refuse_a_damaged_file_in_one_line(damaged, command, case, capsys):
    path, words = damaged[case]
    refused(capsys, [command, str(path)], str(path), words)


# ------------------------------------------------------------------ bad values


@pytest.mark.parametrize("value", ["0", "-3"])
@pytest.mark.parametrize("command", ["run", "scan", "fit"])
def test_n_blocks_at_or_below_zero_is_refused(tmp_path, capsys, no_work, command, value):
    argv = {
        "run": ["run", "--quiet", "--out", str(tmp_path / "x.npz")],
        "scan": ["scan", "--k", "250,300", "--quiet", "--out", str(tmp_path / "x.nc")],
        "fit": ["fit", "--target-b", "1", "--params", "gamma", "--out", str(tmp_path / "x.json")],
    }[command]
    refused(capsys, [*argv, "--N", value], "--N", value)


def test_the_chain_refuses_zero_or_negative_blocks():
    for n in (0, -3):
        with pytest.raises(ValueError, match=f"N={n} blocks is too few"):
            jaxslip.Chain(n)


@pytest.mark.parametrize("value", ["0", "-1", "nan"])
@pytest.mark.parametrize("command", ["run", "scan", "fit"])
def test_cycles_zero_negative_or_nan_are_refused(tmp_path, capsys, no_work, command, value):
    argv = {
        "run": ["run", "--quiet", "--out", str(tmp_path / "x.npz")],
        "scan": ["scan", "--k", "250,300", "--quiet", "--out", str(tmp_path / "x.nc")],
        "fit": ["fit", "--target-b", "1", "--params", "gamma", "--out", str(tmp_path / "x.json")],
    }[command]
    line = refused(capsys, [*argv, "--cycles", value], "--cycles", value)
    assert "positive" in line or (value == "nan" and "not a number" in line)


def test_zero_steps_are_refused(tmp_path, capsys, no_work):
    refused(
        capsys, ["run", "--quiet", "--steps", "0", "--out", str(tmp_path / "x.npz")], "--steps 0"
    )


@pytest.mark.parametrize("name", ["l", "alpha", "sigma", "nu"])
def test_nan_carlson_langer_parameters_are_refused(tmp_path, capsys, no_work, name):
    argv = ["run", "--model", "carlson-langer", "--quiet", "--out", str(tmp_path / "x.npz")]
    refused(capsys, [*argv, f"--{name}", "nan"], name, "nan")
    with pytest.raises(ValueError, match=name):
        jaxslip.CarlsonLangerParams(**{name: math.nan})


@pytest.mark.parametrize("delta", [math.nan, math.inf, -0.1])
def test_random_offsets_refuse_a_width_that_is_not_a_finite_non_negative_number(delta):
    with pytest.raises(ValueError, match="delta"):
        jaxslip.RandomOffsets(delta)


def test_random_offsets_nan_on_the_command_line(tmp_path, capsys, no_work):
    argv = ["run", "--quiet", "--init", "random", "--delta", "nan"]
    refused(capsys, [*argv, "--out", str(tmp_path / "x.npz")], "delta", "nan")


# ------------------------------------------------------------------ output and memory


UNWRITABLE = "/proc/jaxslip-cannot-write-here.npz"  # /proc takes no new files, even from root


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="needs Linux's /proc")
@pytest.mark.parametrize("command", ["run", "fit", "scan"])
def test_an_output_that_cannot_be_written_is_refused_before_the_run(capsys, no_work, command):
    argv = {
        "run": ["run", "--quiet", "--out", UNWRITABLE],
        "fit": ["fit", "--target-b", "1", "--params", "gamma", "--out", UNWRITABLE],
        "scan": ["scan", "--k", "250,300", "--quiet", "--out", "/proc/jaxslip-scan.nc"],
    }[command]
    refused(capsys, argv, "--out", "/proc", "cannot write")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_folder_is_refused_before_the_run(tmp_path, capsys, no_work):
    folder = tmp_path / "read-only"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        refused(capsys, ["run", "--quiet", "--out", str(folder / "x.npz")], "--out", "cannot write")
    finally:
        folder.chmod(0o700)


def test_saved_positions_that_would_not_fit_are_refused_with_the_estimate(tmp_path, capsys):
    # 10^12 samples of 50 blocks: 8e14 bytes, more than any machine has; refused before the
    # potential of such a run is drawn or a step is taken.
    argv = ["run", "--quiet", "--save-positions", "--steps", "1e12", "--realizations", "1"]
    line = refused(capsys, [*argv, "--out", str(tmp_path / "x.npz")], "--save-positions")
    assert "GB" in line and "1,000,000,000,001 samples x 50 blocks" in line
    assert "--sample-every" in line and "--steps" in line


def test_the_positions_estimate_against_a_given_memory():
    # The estimate (2 copies x 8 bytes x rows x N) against a stated amount of memory: 1001 rows
    # of 4 blocks are 64,064 bytes.
    plan = jaxslip.make_plan(chain=jaxslip.Chain(4), steps=1000, burn_steps=0)
    check_positions_fit(plan, available=64_064)  # fits exactly
    with pytest.raises(ValueError, match=r"1,001 samples x 4 blocks, about 6.41e-05 GB"):
        check_positions_fit(plan, available=64_063)


# ------------------------------------------------------------------ scans


def test_a_corrupt_scan_manifest_or_truncated_netcdf_is_refused(tmp_path, capsys):
    truncated = tmp_path / "scan.nc"
    truncated.write_bytes(b"\x89HDF\r\n\x1a\n" + b"\0" * 40)
    refused(
        capsys,
        ["plot-scan", str(truncated), "--x", "k", "--y", "gamma"],
        str(truncated),
    )


# ------------------------------------------------------------------ zero events


def test_a_file_with_no_events_through_every_command(files, tmp_path, capsys):
    _, paths = files
    path = paths["no-events"]
    saved = jaxslip.load_run(path)
    assert len(saved.events) == 0 and saved.summary().n_events == 0
    again = jaxslip.replay(path)  # the same run again: still no event
    assert len(again.events) == 0
    assert main(["summary", str(path)]) == 0
    out = capsys.readouterr().out
    assert "no events" in out
    refused(capsys, ["plot", str(path), "--out-dir", str(tmp_path)], str(path), "no events")
    assert not list(tmp_path.glob("*.png"))
