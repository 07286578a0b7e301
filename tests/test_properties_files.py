"""Property tests of results files (hypothesis): a file cut at any byte, with a byte changed
anywhere, or with its metadata mutated (a field dropped, or given a value of another type or
out of range) is either read as it is or refused with ONE ValueError, one line, that says the
file is unreadable and why, never a KeyError, a TypeError, an IndexError or an error from deep
inside NumPy or zipfile. The same holds for what the commands do with the file after reading it:
`SavedRun.plan()` (replay), `SavedRun.summary()` (`jaxslip summary` and `plot`), and
`jaxslip summary FILE` itself (exit status 2, one `jaxslip: error:` line, no traceback).

The files come from one tiny run of each model (module fixtures, N = 6, 3000 steps: about 4 s
to compile and run, once per worker).

Cost (ci profile, 2-core Zen 3): about 25 s for the file after the fixtures.
"""

import io
import json

import numpy as np
import pytest
from conftest import examples
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import jaxslip
from jaxslip._cli import main


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("files")
    runs = {
        "random-potential": ["--N", "6", "--steps", "3000", "--burn-steps", "500"],
        "carlson-langer": ["--model", "carlson-langer", "--N", "8", "--cycles", "1"]
        + ["--burn-cycles", "0.5"],
    }
    out = {}
    for model, flags in runs.items():
        path = folder / f"{model}.npz"
        argv = ["run", *flags, "--realizations", "2", "--seed", "3", "--quiet", "--out"]
        assert main([*argv, str(path)]) == 0
        assert len(jaxslip.load_run(path).events) > 0
        out[model] = path
    return out


FIXTURE = [HealthCheck.function_scoped_fixture]  # the files are read, never changed


def refused_in_one_line(error: ValueError) -> str:
    text = str(error)
    assert "\n" not in text.strip(), text
    return text


def read_everything(path):
    """What the commands do with a file: load it, rebuild its plan, summarize its events. Any
    error must be a ValueError in one line naming the file."""
    try:
        saved = jaxslip.load_run(path)
        saved.plan()
        saved.summary(n_bootstrap=5)
    except ValueError as error:
        text = refused_in_one_line(error)
        assert str(path) in text, text
        return text
    return None


def archive_members(data: bytes) -> dict:
    with np.load(io.BytesIO(data)) as archive:
        return {name: archive[name] for name in archive.files}


def write_archive(path, arrays: dict):
    with open(path, "wb") as file:
        np.savez(file, **arrays)


@settings(max_examples=examples(60), suppress_health_check=FIXTURE)  # ~15 ms each
@given(st.sampled_from(["random-potential", "carlson-langer"]), st.floats(0, 1, exclude_max=True))
def test_a_file_cut_at_any_byte_is_refused_in_one_line(files, tmp_path, model, where):
    data = files[model].read_bytes()
    cut = int(where * len(data))
    path = tmp_path / "cut.npz"
    path.write_bytes(data[:cut])
    with pytest.raises(ValueError) as refused:
        jaxslip.load_run(path)
    text = refused_in_one_line(refused.value)
    assert str(path) in text and ("truncated or corrupt" in text or "no results file" in text)


@settings(max_examples=examples(60), suppress_health_check=FIXTURE)  # ~40 ms each
@given(
    st.sampled_from(["random-potential", "carlson-langer"]),
    st.floats(0, 1, exclude_max=True),
    st.integers(1, 255),
)
def test_a_byte_changed_anywhere_reads_or_is_refused_in_one_line(
    files, tmp_path, model, where, flip
):
    data = bytearray(files[model].read_bytes())
    data[int(where * len(data))] ^= flip
    path = tmp_path / "changed.npz"
    path.write_bytes(bytes(data))
    read_everything(path)  # a change in, say, a header's timestamp may leave it readable


# ------------------------------------------------------------------ mutated metadata

JSON_VALUES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
    st.lists(st.integers(-3, 3), max_size=3),
    st.dictionaries(st.text(max_size=4), st.integers(-3, 3), max_size=3),
)


def field_paths(meta, prefix=()):
    """Every key path of a JSON object, nested objects and lists included."""
    for key, value in meta.items():
        yield (*prefix, key)
        if isinstance(value, dict):
            yield from field_paths(value, (*prefix, key))
        elif isinstance(value, list):
            for i, item in enumerate(value):
                if isinstance(item, dict):
                    yield from field_paths(item, (*prefix, key, i))


def mutate(meta, path, action, value):
    """`meta` with the field at `path` dropped ("drop") or set to `value` ("set")."""
    meta = json.loads(json.dumps(meta))
    parent = meta
    for key in path[:-1]:
        parent = parent[key]
    if action == "drop" and isinstance(parent, dict):
        del parent[path[-1]]
    else:
        parent[path[-1]] = value
    return meta


@settings(max_examples=examples(120), suppress_health_check=FIXTURE)  # ~50 ms each
@given(
    st.sampled_from(["random-potential", "carlson-langer"]),
    st.data(),
    st.sampled_from(["drop", "set"]),
    JSON_VALUES,
)
def test_mutated_metadata_reads_or_is_refused_in_one_line(
    files, tmp_path, model, data, action, value
):
    arrays = archive_members(files[model].read_bytes())
    meta = json.loads(str(arrays["meta"]))
    paths = sorted(field_paths(meta), key=repr)
    path = data.draw(st.sampled_from(paths), label="field")
    changed = mutate(meta, path, action, value)
    # JSON itself has no nan or inf: Python's json writes NaN and Infinity, which it reads back.
    arrays["meta"] = np.asarray(json.dumps(changed))
    target = tmp_path / "mutated.npz"
    write_archive(target, arrays)
    text = read_everything(target)
    if text is None:
        return
    # A refusal names what is wrong: the field, or the part of the file it concerns.
    assert "meta" in text or "format" in text or path[0] in text, (path, text)


@settings(max_examples=examples(15), suppress_health_check=FIXTURE)  # ~200 ms each
@given(st.data(), st.sampled_from(["drop", "set"]), JSON_VALUES)
def test_summary_command_on_mutated_metadata_is_one_line_and_status_2(
    files, tmp_path, capsys, data, action, value
):
    arrays = archive_members(files["random-potential"].read_bytes())
    meta = json.loads(str(arrays["meta"]))
    path = data.draw(st.sampled_from(sorted(field_paths(meta), key=repr)), label="field")
    arrays["meta"] = np.asarray(json.dumps(mutate(meta, path, action, value)))
    target = tmp_path / "mutated.npz"
    write_archive(target, arrays)
    capsys.readouterr()
    status = main(["summary", str(target)])
    captured = capsys.readouterr()
    assert "Traceback" not in captured.out + captured.err
    if status == 0:
        assert captured.err == "" and "b" in captured.out
    else:
        assert status == 2, (status, captured.err)
        lines = captured.err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("jaxslip: error: "), captured.err


# ------------------------------------------------------------------ arrays that disagree

ARRAY_NAMES = (
    "moment",
    "mu",
    "step_start",
    "duration",
    "n_points",
    "first_block",
    "last_block",
    "n_blocks",
    "member",
    "realization",
    "param_index",
    "depths",
    "initial_offsets",
    "final_positions",
    "final_velocities",
    "n_solver_steps",
)


@settings(max_examples=examples(60), suppress_health_check=FIXTURE)  # ~40 ms each
@given(
    st.sampled_from(["random-potential", "carlson-langer"]),
    st.sampled_from(ARRAY_NAMES),
    st.sampled_from(["shorter", "longer", "scalar", "text", "drop"]),
)
def test_arrays_of_mismatched_lengths_are_refused_in_one_line(files, tmp_path, model, name, how):
    arrays = archive_members(files[model].read_bytes())
    if name not in arrays:
        return
    array = arrays[name]
    changed = {
        "shorter": array[:-1] if array.ndim and len(array) else np.zeros((1,) + array.shape[1:]),
        "longer": np.concatenate(
            [array, array[:1] if len(array) else np.zeros((1,) + array.shape[1:])]
        ),
        "scalar": np.asarray(1.0),
        "text": np.asarray(["a"] * max(len(array), 1)),
        "drop": None,
    }[how]
    if changed is None:
        del arrays[name]
    else:
        arrays[name] = changed
    target = tmp_path / "arrays.npz"
    write_archive(target, arrays)
    text = read_everything(target)
    if name != "n_solver_steps" or how != "drop":  # files before it was saved lack it
        assert text is not None and "truncated or corrupt" in text, (name, how, text)
