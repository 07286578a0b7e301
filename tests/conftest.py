"""Test configuration: float64 and strict dtype promotion, once for the whole suite; two CPU
devices whatever the machine's core count (the device split and the padding of batches are
then tested everywhere, and tests that count devices or chains per device do not depend on the
machine), unless JAXSLIP_CPU_DEVICES says otherwise.

**The compilation cache.** The suite never writes the user's compilation cache
(`~/.cache/jaxslip/xla`, or the folder their shell's `JAXSLIP_CACHE_DIR` names): the session
gets a temporary folder of its own, empty at the start (as a newcomer's), shared by the xdist
workers (they inherit it from the controller, which loads this file first) and removed at the
end. `JAXSLIP_TEST_CACHE_DIR=FOLDER` keeps one between sessions instead (faster reruns), and
`JAXSLIP_TEST_CACHE_DIR=off` runs without.

**Hypothesis.** The property tests (`tests/test_properties_*.py`) run under the profile
`HYPOTHESIS_PROFILE` names: `ci` (the default) is derandomized (the same examples on every
run, so a failure reproduces with the same command) with no example database (nothing written
into the working tree) and the example counts each test sets for the suite's time budget;
`thorough` draws fresh random examples, `THOROUGH_FACTOR` times as many (Hypothesis prints the
failing example and `@reproduce_failure` blob); `unshrunk` is `ci` without shrinking (a failure
shown at once, for debugging). No deadline in any: the first example of a
test compiles JAX programs.
"""

import atexit
import dataclasses
import json
import os
import shutil
import tempfile
from pathlib import Path

os.environ.setdefault("JAXSLIP_CPU_DEVICES", "2")  # before jaxslip starts JAX's backends


def _test_cache_dir() -> str:
    """The compilation cache of this test session (see the module docstring)."""
    kept = os.environ.get("JAXSLIP_TEST_CACHE_DIR")
    if kept is not None:
        return kept
    if "_JAXSLIP_TEST_CACHE" not in os.environ:  # the controller, or a lone process
        folder = tempfile.mkdtemp(prefix="jaxslip-test-xla-")
        os.environ["_JAXSLIP_TEST_CACHE"] = folder
        atexit.register(shutil.rmtree, folder, ignore_errors=True)
    return os.environ["_JAXSLIP_TEST_CACHE"]


os.environ["JAXSLIP_CACHE_DIR"] = _test_cache_dir()  # before jaxslip configures JAX's cache

import hypothesis
import jax
import numpy as np
import pytest

import jaxslip  # noqa: F401  (configures float64 and the CPU devices before JAX starts)

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "standard")

THOROUGH_FACTOR = 10
hypothesis.settings.register_profile(
    "ci", deadline=None, derandomize=True, database=None, print_blob=True
)
hypothesis.settings.register_profile(
    "thorough", deadline=None, derandomize=False, database=None, print_blob=True
)
hypothesis.settings.register_profile(  # a failure at once, without shrinking it (debugging)
    "unshrunk",
    deadline=None,
    derandomize=True,
    database=None,
    phases=[hypothesis.Phase.explicit, hypothesis.Phase.generate],
)
hypothesis.settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


def examples(n: int) -> int:
    """A property test's example count: `n` (what the suite's time budget allows, said beside
    each test) under the `ci` profile, `THOROUGH_FACTOR` times more under `thorough`."""
    return n * (THOROUGH_FACTOR if os.environ.get("HYPOTHESIS_PROFILE") == "thorough" else 1)


# The test files that take longest, longest first (worker-seconds of the whole suite, measured
# with `python -m pytest --durations=0` on the 2-core Zen 3 VM on 2026-12-25; each is at least
# 1.5 % of the suite). `--dist loadfile` hands whole files to the workers in collection order,
# so a long file collected last runs alone at the end while the other core idles (about 3
# minutes of the suite's 20 there): longest first, the rest in their usual order, leaves the
# short files for the end (longest processing time first).
LONGEST_FILES = (
    "test_carlson_langer_reading.py",
    "test_fit_lab.py",
    "test_gradients.py",
    "test_carlson_langer_active.py",
    "test_scan.py",
    "test_kernels.py",
    "test_carlson_langer_runs.py",
    "test_reproduce.py",
    "test_fit_carlson_langer.py",
    "test_public_surface.py",
    "test_carlson_langer_reference.py",
    "test_integration.py",
    "test_compilation.py",
    "test_model.py",
    "test_literal_ends.py",
)


def pytest_collection_modifyitems(config, items):
    """Run the longest test files first (`LONGEST_FILES`); within a file, the tests keep their
    order (the sort is stable)."""
    rank = {name: i for i, name in enumerate(LONGEST_FILES)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


def pytest_xdist_auto_num_workers(config):
    """`-n auto` (pyproject.toml's addopts): one worker per core, at most 4. Each worker is a JAX
    process with two CPU devices and its own compiled programs; much of the suite's work is
    single-threaded compilation, so more workers than cores only add memory."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, min(4, cores or 1))


@pytest.fixture
def seed(request):
    """A seed for one test, printed on failure (set JAXSLIP_TEST_SEED to reproduce)."""
    value = int(os.environ.get("JAXSLIP_TEST_SEED", "1234"))
    request.node.user_properties.append(("seed", value))
    print(f"test seed = {value}")
    return value


@pytest.fixture
def rng(seed):
    return np.random.default_rng(seed)


def tree_allclose(a, b, *, rtol=None, atol=None):
    """Leaf-wise allclose with dtype-dependent default tolerances."""
    leaves_a, leaves_b = jax.tree.leaves(a), jax.tree.leaves(b)
    if len(leaves_a) != len(leaves_b):
        return False
    for x, y in zip(leaves_a, leaves_b):
        x, y = np.asarray(x), np.asarray(y)
        if x.shape != y.shape:
            return False
        eps = np.finfo(x.dtype).eps if np.issubdtype(x.dtype, np.floating) else 0.0
        r = 1e3 * eps if rtol is None else rtol
        t = 1e3 * eps if atol is None else atol
        if not np.allclose(x, y, rtol=r, atol=t):
            return False
    return True


def unregister_duration_listener(listener) -> None:
    """`jax.monitoring.unregister_event_duration_listener`, public from jax 0.8 on; before, the
    same function under a private name (the suite also runs with the lowest jax allowed)."""
    unregister = getattr(jax.monitoring, "unregister_event_duration_listener", None)
    if unregister is None:
        from jax._src import monitoring

        unregister = monitoring._unregister_event_duration_listener_by_callback
    unregister(listener)


def one_error_line(capsys) -> str:
    """What a refused command printed: exactly one line `jaxslip: error: ...` on stderr and no
    traceback anywhere."""
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("jaxslip: error: "), lines[0]
    assert "Traceback" not in captured.err + captured.out
    return lines[0]


NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"


@dataclasses.dataclass(frozen=True)
class ExecutedNotebook:
    notebook: dict
    outputs: list
    text: str  # every stream output, joined

    @property
    def images(self) -> list:
        return [out for out in self.outputs if "image/png" in out.get("data", {})]

    @property
    def size(self) -> int:
        return len(json.dumps(self.notebook))


def execute_notebook(
    name: str,
    folder,
    monkeypatch,
    *,
    quick: bool = True,
    inline: bool = True,
    timeout: int = 600,
    extra: str | None = None,
) -> ExecutedNotebook:
    """Run `notebooks/<name>` top to bottom in `folder` (its working directory), in quick mode,
    and check that no cell raised. `extra`: code run after the last cell (not in the returned
    outputs), e.g. to save the data a test checks the printed numbers against."""
    import nbformat
    from nbclient import NotebookClient

    if quick:
        monkeypatch.setenv("JAXSLIP_NOTEBOOK_QUICK", "1")
    monkeypatch.setenv(
        "MPLBACKEND", "module://matplotlib_inline.backend_inline" if inline else "Agg"
    )
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    n_cells = len(nb.cells)
    if extra is not None:
        nb.cells.append(nbformat.v4.new_code_cell(extra))
    NotebookClient(
        nb, timeout=timeout, kernel_name="python3", resources={"metadata": {"path": str(folder)}}
    ).execute()
    every = [
        out for cell in nb.cells if cell.cell_type == "code" for out in cell.get("outputs", [])
    ]
    errors = [out for out in every if out.get("output_type") == "error"]
    assert not errors, "\n".join(f"{e.get('ename')}: {e.get('evalue')}" for e in errors)
    nb.cells = nb.cells[:n_cells]
    outputs = [
        out for cell in nb.cells if cell.cell_type == "code" for out in cell.get("outputs", [])
    ]
    text = "\n".join(out.get("text", "") for out in outputs if out.get("output_type") == "stream")
    return ExecutedNotebook(nb, outputs, text)


class Killed(Exception):
    """Raised by `resumed_after_kill` in place of a kill."""


def resumed_after_kill(plan, path, after: int, monkeypatch):
    """`execute_plan(plan)` with a checkpoint at every chunk, killed right after its
    `after`-th checkpoint was written, then the same call again: the resumed run."""
    import pickle

    import jaxslip._simulation._checkpoint as checkpoint
    from jaxslip._simulation import execute_plan

    real, saves = checkpoint.write_atomically, []

    def killing(target, write):
        saves.append(target)
        real(target, write)
        if len(saves) == after:
            raise Killed

    monkeypatch.setattr(checkpoint, "write_atomically", killing)
    with pytest.raises(Killed):
        execute_plan(plan, checkpoint=path, checkpoint_every=0)
    with open(path, "rb") as file:
        assert pickle.load(file)["state"].next_chunk == after
    monkeypatch.setattr(checkpoint, "write_atomically", real)
    return execute_plan(plan, checkpoint=path, checkpoint_every=0)
