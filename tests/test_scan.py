"""Parameter scans: equal to separate runs, netCDF round trip, resume after kills, Dask, CLI."""

import concurrent.futures
import errno
import io
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import psutil
import pytest
import xarray as xr

import jaxslip
from conftest import one_error_line
from jaxslip._atomic import DiskFullError
from jaxslip._cli import main
from jaxslip._scans import _tasks
from jaxslip._scans._executor import ScanTaskError
from jaxslip._scans._scan import scan
from jaxslip._scans._workers import WorkerLostError
from jaxslip._scans._options import ScanBatching, ScanStatistics
from jaxslip._scans._store import ScanConfigurationError, store_path

CHAIN = jaxslip.Chain(n_blocks=8)
RUN = dict(steps=4000, burn_steps=1000, seed=5, realizations=2)
STATS = ScanStatistics(n_bootstrap=20)
GRID = {"k": [250.0, 320.0], "gamma": [3.0, 5.0]}


def without_run_info(ds):
    ds = ds.copy()
    ds.attrs = {k: v for k, v in ds.attrs.items() if k != "run_info"}
    return ds


def assert_point_equals_run(point, events, run):
    """A scan point's statistics and events against a separate `simulate` run of it."""
    assert int(point.n_events) == len(run.events) == events.sizes["event"]
    np.testing.assert_array_equal(events.event_step_start.values, run.events.step_start)
    np.testing.assert_array_equal(events.event_duration.values, run.events.duration)
    np.testing.assert_array_equal(events.event_n_points.values, run.events.n_points)
    np.testing.assert_array_equal(events.event_realization.values, run.realization)
    # Batched and single runs compile to different programs (vmap width, sharding), so moments
    # may differ in the last bits; the events themselves are the same.
    np.testing.assert_allclose(events.event_moment.values, run.events.moment, rtol=1e-12)
    summary = run.summary(n_bootstrap=STATS.n_bootstrap)
    expected = {
        "mu_max": summary.mu_max,
        "fraction_positive": summary.fraction_positive,
        "b_maximum_likelihood": summary.maximum_likelihood.b,
        "b_least_squares": summary.least_squares.b,
        "mu_0": summary.crossover.mu_0,
        "b_maximum_likelihood_stderr": summary.maximum_likelihood.stderr,
    }
    for name, value in expected.items():
        np.testing.assert_allclose(
            float(point[name]), value, rtol=1e-9, equal_nan=True, err_msg=name
        )


def test_scan_equals_separate_simulate_runs_per_point():
    ds = scan(
        GRID,
        chain=CHAIN,
        **RUN,
        statistics=STATS,
        keep_events=True,
        batching=ScanBatching(members_per_task=4),
    )
    assert ds.n_events.dims == ("k", "gamma") and ds.sizes["realization"] == 2
    assert json.loads(ds.attrs["run_info"])["tasks"] == 2  # 2 points x 2 realizations per task
    for k in GRID["k"]:
        for gamma in GRID["gamma"]:
            run = jaxslip.simulate(jaxslip.Params(k=k, gamma=gamma), CHAIN, **RUN)
            point = ds.sel(k=k, gamma=gamma)
            mine = (ds.event_k.values == k) & (ds.event_gamma.values == gamma)
            assert_point_equals_run(point, ds.isel(event=np.flatnonzero(mine)), run)
            np.testing.assert_array_equal(
                point.n_events_realization.values, np.bincount(run.realization, minlength=2)
            )
    # common random numbers: every point has the same potentials, so they differ by k, gamma only
    assert len(set(ds.n_events.values.ravel().tolist())) > 1


def test_list_of_points_groups_by_shape_and_equals_separate_runs():
    points = [
        {"N": 8, "threshold_factor": 2.0, "s2": 20.0},
        {"N": 10, "threshold_factor": 1.5, "s2": 40.0},
    ]
    ds = scan(points=points, **RUN, statistics=STATS, keep_events=True)
    assert ds.n_events.dims == ("point",)
    assert ds.N.values.tolist() == [8, 10] and ds.threshold_factor.values.tolist() == [2.0, 1.5]
    for index, point in enumerate(points):
        run = jaxslip.simulate(
            jaxslip.Params(s2=point["s2"]),
            jaxslip.Chain(n_blocks=point["N"]),
            **RUN,
            events=jaxslip.EventOptions(threshold_factor=point["threshold_factor"]),
        )
        mine = ds.isel(event=np.flatnonzero(ds.event_point.values == index))
        assert_point_equals_run(ds.isel(point=index), mine, run)


def test_dataset_round_trip_through_netcdf_with_xarray_alone(tmp_path):
    out = tmp_path / "scan.nc"
    ds = scan(
        {"k": [250.0, 300.0]}, chain=CHAIN, **RUN, statistics=STATS, keep_events=True, out=out
    )
    assert out.is_file() and not store_path(out).exists()
    with xr.open_dataset(out) as opened:  # the default engine, no jaxslip involved
        xr.testing.assert_identical(opened.load(), ds)
    # A fresh interpreter with xarray only reads every variable and the settings.
    code = textwrap.dedent(f"""
        import json, sys, xarray as xr
        ds = xr.open_dataset({str(out)!r})
        assert "jaxslip" not in sys.modules
        settings = json.loads(ds.attrs["settings"])
        print(json.dumps({{"dims": dict(ds.sizes), "seed": settings["seed"],
                          "k": ds.k.values.tolist(), "n": ds.n_events.values.tolist(),
                          "status": ds.status.values.tolist(),
                          "flags": ds.small_events_vanish.dtype.name,
                          "versions": json.loads(ds.attrs["versions"])["jaxslip"],
                          "length": settings["length"]}}))
    """)
    printed = json.loads(
        subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True
        ).stdout
    )
    assert printed["dims"]["k"] == 2 and printed["dims"]["event"] == int(ds.n_events.sum())
    assert printed["seed"] == 5 and printed["k"] == [250.0, 300.0]
    assert printed["n"] == ds.n_events.values.tolist() and printed["status"] == ["ok", "ok"]
    assert printed["flags"] == "bool" and printed["versions"] == jaxslip.__version__
    assert printed["length"] == {
        "steps": 4000,
        "cycles": None,
        "burn_steps": 1000,
        "burn_cycles": None,
    }
    # the same call again finds the finished file and runs nothing
    again = scan(
        {"k": [250.0, 300.0]}, chain=CHAIN, **RUN, statistics=STATS, keep_events=True, out=out
    )
    assert json.loads(again.attrs["run_info"]) == json.loads(ds.attrs["run_info"])


# ---------------------------------------------------------------------------------------------
# Resuming

KILL_GRID = {"k": [250.0, 300.0, 350.0], "gamma": [3.0, 4.0]}
KILL_RUN = dict(steps=6000, burn_steps=500, seed=11, realizations=2)
KILL_ARGV = [
    "scan",
    "--N",
    "8",
    "--k",
    "250,300,350",
    "--gamma",
    "3,4",
    "--steps",
    "6000",
    "--burn-steps",
    "500",
    "--seed",
    "11",
    "--realizations",
    "2",
    "--n-bootstrap",
    "20",
    "--keep-events",
    "--members-per-task",
    "2",
    "--quiet",
]  # the same scan from the CLI

# Deterministic stops: imported by a test's script, its worker processes or Dask workers, this
# module holds the first arrival at each task named in JAXSLIP_TEST_HOLD (writing its process id
# to held-<task> in JAXSLIP_TEST_HOOK_DIR) until it is killed; later arrivals run the task.
HOOK = """
import os, pathlib, time
import jaxslip._scans._tasks as tasks

# Dask imports a preload and then reloads it: keep the original through both.
real_run_task = tasks.__dict__.setdefault("_unhooked_run_task", tasks.run_task)


def run_task(task):  # also what tasks.run_task names from now on (Dask sends it by name)
    if str(task.index) in os.environ.get("JAXSLIP_TEST_HOLD", "").split(","):
        held = pathlib.Path(os.environ["JAXSLIP_TEST_HOOK_DIR"]) / f"held-{task.index}"
        try:
            descriptor = os.open(held, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            return real_run_task(task)
        os.write(descriptor, str(os.getpid()).encode())
        os.close(descriptor)
        time.sleep(600)  # until killed
    return real_run_task(task)


tasks.run_task = run_task
"""


def write_hook(folder, hold: str) -> dict:
    """The hook module in `folder`, and the environment that arms it."""
    (folder / "jaxslip_test_hook.py").write_text(HOOK)
    return {
        **os.environ,
        "JAXSLIP_TEST_HOLD": hold,
        "JAXSLIP_TEST_HOOK_DIR": str(folder),
        "PYTHONPATH": os.pathsep.join([str(folder), os.environ.get("PYTHONPATH", "")]),
    }


def wait_for(predicate, what: str, process=None, timeout: float = 240.0):
    deadline = time.monotonic() + timeout
    while not predicate():
        if process is not None and process.poll() is not None:
            raise AssertionError(f"the process ended before {what}: {process.communicate()}")
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.02)


def held_pid(folder, task: int, process=None) -> int:
    path = folder / f"held-{task}"
    wait_for(lambda: path.is_file() and path.read_text(), f"task {task} to be held", process)
    return int(path.read_text())


SCRIPT = """
import io, os, signal, sys
import jaxslip
import jaxslip._scans._executor as executor
import jaxslip._scans._store as store
import jaxslip_test_hook
from jaxslip._atomic import temporary_name
from jaxslip._scans._scan import scan
from jaxslip._scans._options import ScanBatching, ScanStatistics

real_write, writes = store.write_atomically, []


def torn_write(path, write):  # the kill in the middle of writing the n-th task file
    writes.append(path)
    if len(writes) == int(sys.argv[2]):
        buffer = io.BytesIO()
        write(buffer)
        with open(temporary_name(path), "wb") as file:
            file.write(buffer.getvalue()[: len(buffer.getvalue()) // 2])
        os.kill(os.getpid(), signal.SIGKILL)
    return real_write(path, write)


executor.run_task, store.write_atomically = jaxslip_test_hook.run_task, torn_write
scan({grid!r}, chain=jaxslip.Chain(n_blocks=8), **{run!r}, keep_events=True,
     statistics=ScanStatistics(n_bootstrap=20), batching=ScanBatching(members_per_task=2),
     out=sys.argv[1], executor=None)
"""


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("reference") / "scan.nc"
    return scan(
        KILL_GRID,
        chain=CHAIN,
        **KILL_RUN,
        keep_events=True,
        statistics=STATS,
        batching=ScanBatching(members_per_task=2),
        out=out,
        executor=None,
    )


@pytest.fixture(scope="module")
def on_workers(tmp_path_factory):
    """The same scan on two pinned worker processes (one device each)."""
    with jaxslip.CpuWorkers(2) as pool:
        return scan(
            KILL_GRID,
            chain=CHAIN,
            **KILL_RUN,
            keep_events=True,
            statistics=STATS,
            batching=ScanBatching(members_per_task=2),
            executor=pool,
        )


def assert_same_scan_on_other_devices(ds, reference):
    """One device per worker, two here: the same events and counts, moments to rounding."""
    mine, reference = without_run_info(ds), without_run_info(reference)
    for name in (
        "n_events",
        "n_events_realization",
        "n_small",
        "n_large",
        "event_step_start",
        "event_point",
        "event_realization",
        "status",
    ):
        np.testing.assert_array_equal(mine[name].values, reference[name].values, err_msg=name)
    xr.testing.assert_allclose(mine, reference, rtol=1e-9)
    assert mine.attrs == reference.attrs


def test_resume_after_sigkill_equals_uninterrupted(tmp_path, uninterrupted):
    script = tmp_path / "scan_script.py"
    script.write_text(SCRIPT.format(grid=KILL_GRID, run=KILL_RUN))
    out = tmp_path / "killed.nc"
    store = store_path(out)

    def start(tear_at, hold):
        return subprocess.Popen(
            [sys.executable, str(script), str(out), str(tear_at)],
            env=write_hook(tmp_path, hold),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )

    # 1. killed in the middle of writing the second task file: a torn temporary file remains
    process = start(tear_at=2, hold="")
    assert process.wait(timeout=240) == -signal.SIGKILL, process.stderr.read()
    assert [p.name for p in store.glob("task-*.npz")] == ["task-00000.npz"]
    assert len(list(store.glob(".task-00001.npz.*.tmp"))) == 1
    # 2. killed inside task 3 (held there), after tasks 1 and 2 were stored
    process = start(tear_at=0, hold="3")
    os.kill(held_pid(tmp_path, 3, process), signal.SIGKILL)
    assert process.wait(timeout=60) == -signal.SIGKILL
    assert sorted(p.name for p in store.glob("task-*.npz")) == [
        f"task-0000{i}.npz" for i in range(3)
    ]
    assert not list(store.glob(".task-00001.npz.*.tmp"))  # the second start cleared it
    # 3. the same call again finishes the scan: the dataset of an uninterrupted scan
    resumed = scan(
        KILL_GRID,
        chain=CHAIN,
        **KILL_RUN,
        keep_events=True,
        statistics=STATS,
        batching=ScanBatching(members_per_task=2),
        out=out,
        executor=None,
    )
    assert json.loads(resumed.attrs["run_info"])["tasks_resumed"] == 3
    assert not store.exists()
    xr.testing.assert_identical(without_run_info(resumed), without_run_info(uninterrupted))
    with xr.open_dataset(out) as opened:
        xr.testing.assert_identical(
            without_run_info(opened.load()), without_run_info(uninterrupted)
        )


def test_resume_ignores_a_corrupt_task_file_and_refuses_other_settings(
    tmp_path, uninterrupted, monkeypatch
):
    out = tmp_path / "scan.nc"
    import jaxslip._scans._executor as executor

    calls = []
    real = executor.run_task

    def stop_after_two(task):
        if len(calls) == 2:
            raise KeyboardInterrupt
        calls.append(task.index)
        return real(task)

    monkeypatch.setattr(executor, "run_task", stop_after_two)
    with pytest.raises(KeyboardInterrupt):
        scan(
            KILL_GRID,
            chain=CHAIN,
            **KILL_RUN,
            keep_events=True,
            statistics=STATS,
            batching=ScanBatching(members_per_task=2),
            out=out,
            executor=None,
        )
    monkeypatch.setattr(executor, "run_task", real)
    store = store_path(out)
    assert sorted(p.name for p in store.glob("task-*.npz")) == ["task-00000.npz", "task-00001.npz"]
    # other settings are refused, naming what differs
    with pytest.raises(ScanConfigurationError, match=r"different configuration.*length\.steps"):
        scan(
            KILL_GRID,
            chain=CHAIN,
            **{**KILL_RUN, "steps": 5000},
            keep_events=True,
            statistics=STATS,
            batching=ScanBatching(members_per_task=2),
            out=out,
            executor=None,
        )
    # a damaged task file (cut in half) is dropped with a warning and its task runs again
    damaged = store / "task-00001.npz"
    damaged.write_bytes(damaged.read_bytes()[: damaged.stat().st_size // 2])
    with pytest.warns(UserWarning, match="task-00001.npz"):
        resumed = scan(
            KILL_GRID,
            chain=CHAIN,
            **KILL_RUN,
            keep_events=True,
            statistics=STATS,
            batching=ScanBatching(members_per_task=2),
            out=out,
            executor=None,
        )
    assert json.loads(resumed.attrs["run_info"])["tasks_resumed"] == 1
    xr.testing.assert_identical(without_run_info(resumed), without_run_info(uninterrupted))


def _fill_the_disk_at(write_atomically, n: int, calls: list):
    """`write_atomically` whose n-th call finds the disk full half-way through the file."""

    def write(path, fill):
        calls.append(path)
        if len(calls) != n:
            return write_atomically(path, fill)

        def half_then_full(file):
            buffer = io.BytesIO()
            fill(buffer)
            file.write(buffer.getvalue()[: len(buffer.getvalue()) // 2])
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

        return write_atomically(path, half_then_full)

    return write


def test_a_full_disk_stops_the_scan_keeps_the_finished_tasks_and_resumes(
    tmp_path, uninterrupted, monkeypatch, capsys
):
    import jaxslip._scans._store as store_module

    out = tmp_path / "scan.nc"
    store = store_path(out)
    real = store_module.write_atomically
    monkeypatch.setattr(store_module, "write_atomically", _fill_the_disk_at(real, 3, []))
    with pytest.raises(DiskFullError) as info:
        scan(
            KILL_GRID,
            chain=CHAIN,
            **KILL_RUN,
            keep_events=True,
            statistics=STATS,
            batching=ScanBatching(members_per_task=2),
            out=out,
            executor=None,
        )
    message = str(info.value)
    assert message.startswith(f"no space left on the device of {store} to write task-00002.npz")
    assert f"the 2 finished task(s) of 6 are kept in {store}: run the same command again" in message
    assert info.value.errno == errno.ENOSPC and not out.exists()
    # the task being written left nothing, the earlier ones are intact
    assert sorted(p.name for p in store.iterdir()) == [
        "manifest.json",
        "task-00000.npz",
        "task-00001.npz",
    ]
    # the command line says the same in one line (status 2)
    monkeypatch.setattr(store_module, "write_atomically", _fill_the_disk_at(real, 1, []))
    assert main([*KILL_ARGV, "--out", str(out)]) == 2
    assert "no space left on the device" in one_error_line(capsys)
    # the final file cannot be written: every task is kept, nothing runs again
    monkeypatch.setattr(store_module, "write_atomically", real)

    def full_netcdf(self, path, **kwargs):
        Path(path).write_bytes(b"\x89HDF" + bytes(100))
        raise OSError(errno.ENOSPC, "No space left on device")

    with monkeypatch.context() as patch:
        patch.setattr(xr.Dataset, "to_netcdf", full_netcdf)
        with pytest.raises(
            DiskFullError,
            match="the 6 finished task.s. of 6 are kept.*only the file is left to write",
        ):
            scan(
                KILL_GRID,
                chain=CHAIN,
                **KILL_RUN,
                keep_events=True,
                statistics=STATS,
                batching=ScanBatching(members_per_task=2),
                out=out,
                executor=None,
            )
    assert not out.exists() and not list(tmp_path.glob(".scan.nc.*.tmp"))
    assert len(list(store.glob("task-*.npz"))) == 6
    # space is back: the same call writes the uninterrupted scan's file
    resumed = scan(
        KILL_GRID,
        chain=CHAIN,
        **KILL_RUN,
        keep_events=True,
        statistics=STATS,
        batching=ScanBatching(members_per_task=2),
        out=out,
        executor=None,
    )
    assert json.loads(resumed.attrs["run_info"])["tasks_resumed"] == 6
    xr.testing.assert_identical(without_run_info(resumed), without_run_info(uninterrupted))
    assert not store.exists()


def _fails_at_task_3(task):
    if task.index == 3:
        raise FloatingPointError("something went wrong\non two lines")
    return _tasks.run_task(task)


def test_a_task_that_raises_names_its_points_and_keeps_every_finished_task(
    tmp_path, uninterrupted, monkeypatch, capsys
):
    import jaxslip._scans._executor as executor

    out = tmp_path / "scan.nc"
    monkeypatch.setattr(executor, "run_task", _fails_at_task_3)
    with (
        concurrent.futures.ThreadPoolExecutor(max_workers=1) as pool,
        pytest.raises(ScanTaskError) as info,
    ):
        scan(
            KILL_GRID,
            chain=CHAIN,
            **KILL_RUN,
            keep_events=True,
            statistics=STATS,
            batching=ScanBatching(members_per_task=2),
            out=out,
            executor=pool,
        )
    # Tasks 0-2 finished before; task 4 too if the pool's thread had taken it already (a task
    # running when another fails is awaited and kept), 5 was cancelled.
    kept = sorted(p.name for p in store_path(out).glob("task-*.npz"))
    assert kept in (
        [f"task-0000{i}.npz" for i in (0, 1, 2)],
        [f"task-0000{i}.npz" for i in (0, 1, 2, 4)],
    )
    assert str(info.value) == (
        "task 3 of 6 (scan point(s) 3 (k=300, gamma=4)) failed: FloatingPointError: something "
        f"went wrong on two lines; the {len(kept)} finished task(s) of 6 are kept in "
        f"{store_path(out)}: run the same command again to resume (the failed task runs again)"
    )
    assert isinstance(info.value.__cause__, FloatingPointError)
    # in this process too, and from the command line as one line with status 1
    assert main([*KILL_ARGV, "--out", str(out)]) == 1
    line = one_error_line(capsys)
    assert "task 3 of 6 (scan point(s) 3 (k=300, gamma=4)" in line and "resume" in line
    monkeypatch.undo()
    resumed = scan(
        KILL_GRID,
        chain=CHAIN,
        **KILL_RUN,
        keep_events=True,
        statistics=STATS,
        batching=ScanBatching(members_per_task=2),
        out=out,
        executor=None,
    )
    assert json.loads(resumed.attrs["run_info"])["tasks_resumed"] >= len(kept)
    xr.testing.assert_identical(without_run_info(resumed), without_run_info(uninterrupted))


# ---------------------------------------------------------------------------------------------
# Executors


def test_ctrl_c_with_an_executor_lets_the_result_being_kept_finish_and_keeps_what_came_back(
    monkeypatch,
):
    # Ctrl-C (a real SIGINT to this process) while the first result is being stored: the store
    # is not cut short, every result that had come back is kept, then KeyboardInterrupt; Python's
    # own handler is back afterwards.
    import jaxslip._scans._executor as executor

    previous = signal.signal(signal.SIGINT, signal.default_int_handler)  # whatever the runner set
    monkeypatch.setattr(executor, "run_task", lambda task: {"index": task})
    started, kept = [], []

    def keep(result):
        started.append(result["index"])
        if len(started) == 1:
            signal.raise_signal(signal.SIGINT)
        time.sleep(0.05)  # storing: a KeyboardInterrupt raised here would cut it short
        kept.append(result["index"])

    try:
        with concurrent.futures.ThreadPoolExecutor(2) as pool, pytest.raises(KeyboardInterrupt):
            executor.run_tasks(range(6), pool, keep)
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, previous)
    assert started == kept  # no store was cut short (and none repeated)
    assert sorted(kept) == list(range(6))  # the tasks are instant: all had come back


def test_dask_cluster_started_by_hand_survives_losing_a_worker(tmp_path, uninterrupted):
    # As a user would: `dask scheduler` and two `dask worker` processes on loopback, found
    # through a scheduler file, and `jaxslip scan --scheduler-file`. The first worker to reach
    # task 1 is held there (the test hook, preloaded) and killed with SIGKILL: Dask gives the
    # lost task to a worker again, and the scan is the undisturbed one.
    pytest.importorskip("distributed")
    dask = shutil.which("dask", path=os.path.dirname(sys.executable)) or shutil.which("dask")
    assert dask is not None, "dask[distributed] installs the dask command"
    env = write_hook(tmp_path, "1")
    env["JAXSLIP_CPU_DEVICES"] = "1"
    scheduler_file = tmp_path / "scheduler.json"
    quiet = dict(stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    cluster = [
        subprocess.Popen(
            [
                dask,
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                "0",
                "--no-dashboard",
                "--scheduler-file",
                str(scheduler_file),
            ],
            **quiet,
        )
    ]
    try:
        wait_for(scheduler_file.is_file, "the scheduler file", cluster[0], timeout=60)
        for _ in range(2):
            cluster.append(
                subprocess.Popen(
                    [
                        dask,
                        "worker",
                        "--scheduler-file",
                        str(scheduler_file),
                        "--host",
                        "127.0.0.1",
                        "--nthreads",
                        "1",
                        "--no-dashboard",
                        "--preload",
                        str(tmp_path / "jaxslip_test_hook.py"),
                    ],
                    **quiet,
                )
            )
        out = tmp_path / "scan.nc"
        scan_process = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "jaxslip",
                *KILL_ARGV,
                "--scheduler-file",
                str(scheduler_file),
                "--out",
                str(out),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        cluster.append(scan_process)
        os.kill(held_pid(tmp_path, 1, scan_process), signal.SIGKILL)
        printed, err = scan_process.communicate(timeout=300)
        assert scan_process.returncode == 0, err
        assert f"wrote {out}" in printed
        # The same cluster by its address (`--scheduler`), as a user who started it elsewhere
        # would give it: the same scan again (the held task now runs: the hook holds only a
        # task's first arrival).
        address = json.loads(scheduler_file.read_text())["address"]
        by_address = tmp_path / "scan_by_address.nc"
        again = subprocess.run(
            [
                sys.executable,
                "-m",
                "jaxslip",
                *KILL_ARGV,
                "--scheduler",
                address,
                "--out",
                str(by_address),
            ],
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert again.returncode == 0, again.stderr
    finally:
        for process in reversed(cluster):
            process.kill()
            process.wait(timeout=30)
    for path in (out, by_address):
        with xr.open_dataset(path) as opened:
            ds = opened.load()
        assert json.loads(ds.attrs["run_info"])["executor"] == "distributed.Client"
        assert_same_scan_on_other_devices(ds, uninterrupted)


def _kill_own_worker(task):
    """Run the task, unless this is task 1's first (or, with KILL_TWICE, second) arrival: then
    the worker process is killed with SIGKILL, as the out-of-memory killer would."""
    if task.index == 1:
        marks = Path(os.environ["JAXSLIP_TEST_HOOK_DIR"])
        arrivals = len(list(marks.glob("arrival-*")))
        (marks / f"arrival-{arrivals}").touch()
        if arrivals < int(os.environ["JAXSLIP_TEST_KILLS"]):
            os.kill(os.getpid(), signal.SIGKILL)
    return _tasks.run_task(task)


def test_cpu_workers_retry_a_task_whose_worker_was_killed_once_then_say_so(
    tmp_path, on_workers, uninterrupted, monkeypatch
):
    import jaxslip._scans._executor as executor

    monkeypatch.setattr(executor, "run_task", _kill_own_worker)
    monkeypatch.setenv("JAXSLIP_TEST_HOOK_DIR", str(tmp_path))
    monkeypatch.setenv("JAXSLIP_TEST_KILLS", "1")
    with jaxslip.CpuWorkers(2) as pool:
        ds = scan(
            KILL_GRID,
            chain=CHAIN,
            **KILL_RUN,
            keep_events=True,
            statistics=STATS,
            batching=ScanBatching(members_per_task=2),
            executor=pool,
        )
        assert len(list(tmp_path.glob("arrival-*"))) == 2  # killed, then run again
        xr.testing.assert_identical(without_run_info(ds), without_run_info(on_workers))
        # killed on each of its two tries: a clear error, and the pool still works after it
        monkeypatch.setenv("JAXSLIP_TEST_KILLS", "2")
        for mark in tmp_path.glob("arrival-*"):
            mark.unlink()
        pool.terminate()  # new workers, which see the new environment
        out = tmp_path / "scan.nc"
        with pytest.raises(ScanTaskError) as info:
            scan(
                {"k": [250.0, 300.0]},
                chain=CHAIN,
                **KILL_RUN,
                statistics=STATS,
                batching=ScanBatching(members_per_task=2),
                executor=pool,
                out=out,
            )
        assert str(info.value).startswith(
            "task 1 of 2 (scan point(s) 1 (k=300)) failed: WorkerLostError: the worker "
            "process running this call was killed by SIGKILL (from outside: the out-of-memory "
            "killer, or kill -9), 2 time(s) (retried 1 time(s))"
        )
        assert "are kept in" in str(info.value)
        assert pool.submit(os.getpid).result() in pool.worker_pids()


def _slow_square(x, seconds):
    time.sleep(seconds)
    return x * x


def _kill_self():
    os.kill(os.getpid(), signal.SIGKILL)


def test_cpu_workers_resend_the_calls_beside_a_lost_worker_and_terminate_at_once(tmp_path):
    with jaxslip.CpuWorkers(2, retries=0) as pool:
        assert pool.submit(_slow_square, 3, 0).result() == 9
        slow = pool.submit(_slow_square, 4, 2.0)
        lost = pool.submit(_kill_self)
        with pytest.raises(WorkerLostError, match=r"killed by SIGKILL .*1 time\(s\) \(retried 0"):
            lost.result(timeout=120)
        assert slow.result(timeout=120) == 16  # its worker was stopped with the pool: sent again
        running = [pool.submit(_slow_square, k, 600) for k in range(3)]
        wait_for(lambda: len(pool.worker_pids()) == 2, "two workers")
        pids = pool.worker_pids()
        begin = time.monotonic()
        pool.terminate()
        assert time.monotonic() - begin < 30
        for future in running:  # two were running (they fail), one waited (it is cancelled)
            with pytest.raises(concurrent.futures.CancelledError):
                future.result(timeout=5)
        assert sum(future.cancelled() for future in running) == 1
        assert not [
            pid
            for pid in pids
            if psutil.pid_exists(pid) and psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
        ]
        assert pool.submit(_slow_square, 5, 0).result() == 25  # new workers
    with pytest.raises(ValueError, match="n_workers must be at least 1"):
        jaxslip.CpuWorkers(0)
    with pytest.raises(ValueError, match="retries=-1 must be >= 0"):
        jaxslip.CpuWorkers(retries=-1)


CLI_SCRIPT = """
import faulthandler, signal, sys, time
import jaxslip._scans._executor as executor
import jaxslip._scans._store as store
import jaxslip_test_hook
from jaxslip._cli import main

real_write = store.ScanStore.write


def slow_write(self, result):  # the parent is still storing task 3 when it is stopped
    if int(result["index"]) == 3:
        time.sleep(2.0)
    return real_write(self, result)


if __name__ == "__main__":  # worker processes are spawned: they import this file
    faulthandler.register(signal.SIGUSR1, all_threads=True)  # the test's view if it hangs
    executor.run_task = jaxslip_test_hook.run_task
    store.ScanStore.write = slow_write
    sys.exit(main(sys.argv[1:]))
"""


def test_cli_on_workers_killed_or_interrupted_leaves_no_orphans_and_resumes_identically(
    tmp_path, on_workers
):
    # The command (the parent of the workers) is stopped while both workers are held in tasks:
    # first killed with SIGKILL in tasks 2 and 3 (0 and 1 stored), then, started again, stopped
    # with SIGINT in tasks 4 and 5 (2 and 3 stored too). Then the same command finishes it.
    # Storing task 3 takes 2 s here, so that the SIGINT comes while the parent is still
    # storing task 3, whose worker has gone on to task 5: a result that came back is kept.
    out = tmp_path / "scan.nc"
    argv = [*KILL_ARGV, "--workers", "2", "--out", str(out)]
    script = tmp_path / "cli.py"
    script.write_text(CLI_SCRIPT)
    for stop, held in ((signal.SIGKILL, (2, 3)), (signal.SIGINT, (4, 5))):
        process = subprocess.Popen(
            [sys.executable, str(script), *argv],
            env=write_hook(tmp_path, ",".join(map(str, held))),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        workers = {held_pid(tmp_path, task, process) for task in held}
        children = psutil.Process(process.pid).children(recursive=True)
        assert workers <= {child.pid for child in children}
        if stop == signal.SIGKILL:  # nothing can be kept after a SIGKILL: let it store 0 and 1
            wait_for(
                lambda: all(
                    (store_path(out) / f"task-0000{i}.npz").is_file() for i in range(held[0])
                ),
                "tasks 0 and 1 to be stored",
                process,
            )
        process.send_signal(stop)
        try:
            _, err = process.communicate(timeout=120)
        except subprocess.TimeoutExpired:  # say where it hangs: every thread's stack
            process.send_signal(signal.SIGUSR1)
            time.sleep(2.0)
            process.kill()
            _, err = process.communicate()
            raise AssertionError(f"still running 120 s after {stop.name}:\n{err}") from None
        if stop == signal.SIGINT:
            assert process.returncode == 130, err
            assert err.strip().splitlines() == [
                f"jaxslip: interrupted; the finished points are kept in {store_path(out)}: run "
                "the same command again to resume"
            ]
        else:
            assert process.returncode == -signal.SIGKILL
        _, alive = psutil.wait_procs(children, timeout=15)  # workers, multiprocessing's helper
        assert not alive, f"orphaned processes after {stop.name}: {alive}"
        assert sorted(p.name for p in store_path(out).glob("task-*.npz")) == [
            f"task-0000{i}.npz" for i in range(held[0])
        ]
    assert main(argv) == 0  # the same command
    with xr.open_dataset(out) as ds:
        xr.testing.assert_identical(without_run_info(ds.load()), without_run_info(on_workers))


def test_cpu_workers_equal_local_and_default_to_one_task_per_worker(on_workers, uninterrupted):
    # One pinned worker process per core, one device each (jaxslip.CpuWorkers).
    with jaxslip.CpuWorkers(2) as pool:
        pids = {pool.submit(os.getpid).result() for _ in range(4)}
        pinned = pool.submit(os.sched_getaffinity, 0).result()
        devices = pool.submit(_device_count).result()
        default = scan(GRID, chain=CHAIN, **RUN, executor=pool)
    assert os.getpid() not in pids and len(pinned) == 1 and devices == 1
    info = json.loads(on_workers.attrs["run_info"])
    assert info["executor"] == "jaxslip.CpuWorkers(2 workers x 1 CPU device)"
    assert_same_scan_on_other_devices(on_workers, uninterrupted)
    # Without members_per_task, a task holds 64 chains (one worker's device), not 64 per device
    # of this process.
    layout = json.loads(default.attrs["run_info"])["task_layout"]
    assert [len(task) for task in layout] == [4]  # 4 points x 2 realizations < 64


def _device_count():
    import jax

    return jax.local_device_count()


def test_concurrent_futures_executor_equals_local(uninterrupted):
    with concurrent.futures.ThreadPoolExecutor(max_workers=1) as pool:
        ds = scan(
            KILL_GRID,
            chain=CHAIN,
            **KILL_RUN,
            keep_events=True,
            statistics=STATS,
            batching=ScanBatching(members_per_task=2),
            executor=pool,
        )
    xr.testing.assert_identical(without_run_info(ds), without_run_info(uninterrupted))
    with pytest.raises(ValueError, match="neither a concurrent.futures.Executor"):
        scan(GRID, chain=CHAIN, **RUN, executor="localhost:8786")


def test_scan_refuses_bad_input():
    with pytest.raises(ValueError, match="cannot scan 'delta'"):
        scan({"delta": [0.1]}, chain=CHAIN, **RUN)
    with pytest.raises(ValueError, match="repeat"):
        scan({"k": [250, 250]}, chain=CHAIN, **RUN)
    with pytest.raises(ValueError, match="grid= .* or points="):
        scan(GRID, points=[{"k": 1.0}], chain=CHAIN, **RUN)
    with pytest.raises(ValueError, match="point 1 lacks gamma"):
        scan(points=[{"k": 250, "gamma": 3}, {"k": 300}], chain=CHAIN, **RUN)
    with pytest.raises(
        ValueError,
        match=r"scan point 1 \(k=2500\): dt=0.1 is above the "
        "stability limit",
    ):
        scan({"k": [250.0, 2500.0]}, chain=CHAIN, **RUN, integrator=jaxslip.Integrator(dt=0.1))
    with pytest.raises(ValueError, match="params must hold one parameter set"):
        scan(GRID, params=jaxslip.Params(k=[250.0, 300.0]), chain=CHAIN, **RUN)


# ---------------------------------------------------------------------------------------------
# Command line

TINY = ["--N", "8", "--steps", "3000", "--burn-steps", "500", "--n-bootstrap", "20", "--quiet"]


def test_cli_scan_is_the_product_of_the_lists_and_plots(tmp_path, capsys):
    out = tmp_path / "scan.nc"
    argv = [
        "scan",
        *TINY,
        "--k",
        "250,300",
        "--gamma",
        "3,4,5",
        "--s1",
        "30",
        "--realizations",
        "2",
        "--seed",
        "3",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    with xr.open_dataset(out) as ds:
        assert ds.n_events.dims == ("k", "gamma")
        assert ds.k.values.tolist() == [250.0, 300.0]
        assert ds.gamma.values.tolist() == [3.0, 4.0, 5.0]
        settings = json.loads(ds.attrs["settings"])
        assert settings["base"]["s1"] == 30.0 and settings["seed"] == 3  # single value: set
        assert settings["grid"] == {"k": [250.0, 300.0], "gamma": [3.0, 4.0, 5.0]}
        api = scan(
            {"k": [250.0, 300.0], "gamma": [3.0, 4.0, 5.0]},
            params=jaxslip.Params(s1=30.0),
            chain=CHAIN,
            steps=3000,
            burn_steps=500,
            seed=3,
            realizations=2,
            statistics=STATS,
        )
        xr.testing.assert_identical(without_run_info(ds.load()), without_run_info(api))
    # The same scan on two pinned worker processes: the same events, statistics to rounding.
    on_workers = tmp_path / "workers.nc"
    assert main(argv[:-1] + [str(on_workers), "--workers", "2", "--quiet"]) == 0
    assert f"wrote {on_workers}" in capsys.readouterr().out
    with xr.open_dataset(on_workers) as ds, xr.open_dataset(out) as here:
        assert "CpuWorkers(2 workers" in json.loads(ds.attrs["run_info"])["executor"]
        np.testing.assert_array_equal(ds.n_events.values, here.n_events.values)
        xr.testing.assert_allclose(
            without_run_info(ds.load()), without_run_info(here.load()), rtol=1e-9
        )
    figure = tmp_path / "phase.png"
    assert main(["plot-scan", str(out), "--x", "k", "--y", "gamma", "--out", str(figure)]) == 0
    assert capsys.readouterr().out.strip() == str(figure)
    assert figure.stat().st_size > 10_000


@pytest.mark.parametrize(
    "argv, message",
    [
        (["scan", "--k", "250,,300"], "not a comma-separated list"),
        (["scan", "--k", "250,abc"], "'abc' in '250,abc' is not a number"),
        (["scan", "--gamma", "3,3"], "repeats a value"),
        (["scan", "--N", "8,9.5"], "is not an integer"),
        (["scan", "--realizations", "0"], "--realizations 0 must be a positive integer"),
        (["scan", "--k", "250", "--workers", "-1"], "--workers -1: give a number of worker"),
        (["scan", "--k", "250", "--out", "/nonexistent/folder/scan.nc"], "does not exist"),
        (["plot-scan", "missing.nc", "--x", "k", "--y", "gamma"], "no scan file at missing.nc"),
    ],
)
def test_cli_errors_are_one_line_with_status_2(argv, message, capsys):
    assert main(argv) == 2
    assert message in one_error_line(capsys)


def test_cli_plot_scan_and_resume_errors(tmp_path, capsys):
    out = tmp_path / "scan.nc"
    assert main(["scan", *TINY, "--k", "250,300", "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["plot-scan", str(out), "--x", "k", "--y", "gamma"]) == 2
    assert "'gamma' is not a parameter of this scan; it scans k" in one_error_line(capsys)
    not_a_scan = tmp_path / "other.nc"
    xr.Dataset({"a": ("x", [1.0])}).to_netcdf(not_a_scan, engine="h5netcdf")
    assert main(["plot-scan", str(not_a_scan), "--x", "k", "--y", "gamma"]) == 2
    assert "not a jaxslip scan" in one_error_line(capsys)
    # a partial scan of other settings refuses to resume, in one line
    partial = tmp_path / "partial.nc"
    store = store_path(partial)
    store.mkdir()
    (store / "manifest.json").write_text(
        json.dumps(
            {
                "format": "jaxslip.scan-store",
                "format_version": 1,
                "config_hash": "0" * 32,
                "settings": {"seed": 99},
                "layout": [[0]],
            }
        )
    )
    assert main(["scan", *TINY, "--k", "250,300", "--out", str(partial)]) == 2
    line = one_error_line(capsys)
    assert "different configuration" in line and "seed (99 there, 0 now)" in line
