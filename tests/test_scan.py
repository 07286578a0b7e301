"""Parameter scans: equal to separate runs, netCDF round trip, resume after kills, Dask, CLI."""

import concurrent.futures
import json
import os
import random
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
import xarray as xr

import jaxslip
from jaxslip._cli import main
from jaxslip._scans._scan import scan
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
    expected = {"mu_max": summary.mu_max, "fraction_positive": summary.fraction_positive,
                "b_maximum_likelihood": summary.maximum_likelihood.b,
                "b_least_squares": summary.least_squares.b, "mu_0": summary.crossover.mu_0,
                "b_maximum_likelihood_stderr": summary.maximum_likelihood.stderr}
    for name, value in expected.items():
        np.testing.assert_allclose(float(point[name]), value, rtol=1e-9, equal_nan=True,
                                   err_msg=name)


def test_scan_equals_separate_simulate_runs_per_point():
    ds = scan(GRID, chain=CHAIN, **RUN, statistics=STATS, keep_events=True,
              batching=ScanBatching(members_per_task=4))
    assert ds.n_events.dims == ("k", "gamma") and ds.sizes["realization"] == 2
    assert json.loads(ds.attrs["run_info"])["tasks"] == 2  # 2 points x 2 realizations per task
    for k in GRID["k"]:
        for gamma in GRID["gamma"]:
            run = jaxslip.simulate(jaxslip.Params(k=k, gamma=gamma), CHAIN, **RUN)
            point = ds.sel(k=k, gamma=gamma)
            mine = (ds.event_k.values == k) & (ds.event_gamma.values == gamma)
            assert_point_equals_run(point, ds.isel(event=np.flatnonzero(mine)), run)
            np.testing.assert_array_equal(point.n_events_realization.values,
                                          np.bincount(run.realization, minlength=2))
    # common random numbers: every point has the same potentials, so they differ by k, gamma only
    assert len(set(ds.n_events.values.ravel().tolist())) > 1


def test_list_of_points_groups_by_shape_and_equals_separate_runs():
    points = [{"N": 8, "threshold_factor": 2.0, "s2": 20.0},
              {"N": 10, "threshold_factor": 1.5, "s2": 40.0}]
    ds = scan(points=points, **RUN, statistics=STATS, keep_events=True)
    assert ds.n_events.dims == ("point",)
    assert ds.N.values.tolist() == [8, 10] and ds.threshold_factor.values.tolist() == [2.0, 1.5]
    for index, point in enumerate(points):
        run = jaxslip.simulate(jaxslip.Params(s2=point["s2"]),
                               jaxslip.Chain(n_blocks=point["N"]), **RUN,
                               events=jaxslip.EventOptions(threshold_factor=point["threshold_factor"]))
        mine = ds.isel(event=np.flatnonzero(ds.event_point.values == index))
        assert_point_equals_run(ds.isel(point=index), mine, run)


def test_dataset_round_trip_through_netcdf_with_xarray_alone(tmp_path):
    out = tmp_path / "scan.nc"
    ds = scan({"k": [250.0, 300.0]}, chain=CHAIN, **RUN, statistics=STATS, keep_events=True,
              out=out)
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
    printed = json.loads(subprocess.run([sys.executable, "-c", code], capture_output=True,
                                        text=True, check=True).stdout)
    assert printed["dims"]["k"] == 2 and printed["dims"]["event"] == int(ds.n_events.sum())
    assert printed["seed"] == 5 and printed["k"] == [250.0, 300.0]
    assert printed["n"] == ds.n_events.values.tolist() and printed["status"] == ["ok", "ok"]
    assert printed["flags"] == "bool" and printed["versions"] == jaxslip.__version__
    assert printed["length"] == {"steps": 4000, "cycles": None, "burn_steps": 1000,
                                 "burn_cycles": None}
    # the same call again finds the finished file and runs nothing
    again = scan({"k": [250.0, 300.0]}, chain=CHAIN, **RUN, statistics=STATS, keep_events=True,
                 out=out)
    assert json.loads(again.attrs["run_info"]) == json.loads(ds.attrs["run_info"])


# ---------------------------------------------------------------------------------------------
# Resuming

KILL_GRID = {"k": [250.0, 300.0, 350.0], "gamma": [3.0, 4.0]}
KILL_RUN = dict(steps=6000, burn_steps=500, seed=11, realizations=2)
SCRIPT = """
import io, os, signal, sys, time
import jaxslip
import jaxslip._scans._executor as executor
import jaxslip._scans._store as store
from jaxslip._atomic import temporary_name
from jaxslip._scans._scan import scan
from jaxslip._scans._options import ScanBatching, ScanStatistics

real_task, real_write, writes = executor.run_task, store.write_atomically, []


def slow_task(task):  # tasks this small finish too fast to be killed at random moments
    time.sleep(0.25)
    return real_task(task)


def torn_write(path, write):  # the kill in the middle of writing the n-th task file
    writes.append(path)
    if len(writes) == int(sys.argv[2]):
        buffer = io.BytesIO()
        write(buffer)
        with open(temporary_name(path), "wb") as file:
            file.write(buffer.getvalue()[: len(buffer.getvalue()) // 2])
        os.kill(os.getpid(), signal.SIGKILL)
    return real_write(path, write)


executor.run_task, store.write_atomically = slow_task, torn_write
scan({grid!r}, chain=jaxslip.Chain(n_blocks=8), **{run!r}, keep_events=True,
     statistics=ScanStatistics(n_bootstrap=20), batching=ScanBatching(members_per_task=2),
     out=sys.argv[1])
"""


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("reference") / "scan.nc"
    return scan(KILL_GRID, chain=CHAIN, **KILL_RUN, keep_events=True, statistics=STATS,
                batching=ScanBatching(members_per_task=2), out=out)


def _start(script, out, tear_at: int = 0):
    return subprocess.Popen([sys.executable, str(script), str(out), str(tear_at)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def test_resume_after_sigkill_equals_uninterrupted(tmp_path, uninterrupted):
    script = tmp_path / "scan_script.py"
    script.write_text(SCRIPT.format(grid=KILL_GRID, run=KILL_RUN))
    out = tmp_path / "killed.nc"
    store = store_path(out)
    # 1. killed in the middle of writing the second task file: a torn temporary file remains
    process = _start(script, out, tear_at=2)
    assert process.wait(timeout=180) == -signal.SIGKILL, process.stderr.read()
    assert [p.name for p in store.glob("task-*.npz")] == ["task-00000.npz"]
    assert len(list(store.glob(".task-00001.npz.*.tmp"))) == 1
    # 2. killed at a random moment once three tasks are stored (in a task, a write, or between)
    process = _start(script, out)
    rng = random.Random(int(os.environ.get("JAXSLIP_TEST_SEED", "1234")))
    deadline = time.monotonic() + 180
    while len(list(store.glob("task-*.npz"))) < 3 and time.monotonic() < deadline:
        assert process.poll() is None, process.stderr.read()
        time.sleep(0.01)
    time.sleep(rng.uniform(0.0, 0.5))
    process.send_signal(signal.SIGKILL)
    assert process.wait(timeout=60) == -signal.SIGKILL, "the scan ended before the kill"
    finished = len(list(store.glob("task-*.npz")))
    assert 3 <= finished < 6
    assert not list(store.glob(".task-00001.npz.*.tmp"))  # the second start cleared it
    # 3. the same call again finishes the scan: the dataset of an uninterrupted scan
    resumed = scan(KILL_GRID, chain=CHAIN, **KILL_RUN, keep_events=True, statistics=STATS,
                   batching=ScanBatching(members_per_task=2), out=out)
    assert json.loads(resumed.attrs["run_info"])["tasks_resumed"] == finished
    assert not store.exists()
    xr.testing.assert_identical(without_run_info(resumed), without_run_info(uninterrupted))
    with xr.open_dataset(out) as opened:
        xr.testing.assert_identical(without_run_info(opened.load()),
                                    without_run_info(uninterrupted))


def test_resume_ignores_a_corrupt_task_file_and_refuses_other_settings(tmp_path, uninterrupted,
                                                                        monkeypatch):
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
        scan(KILL_GRID, chain=CHAIN, **KILL_RUN, keep_events=True, statistics=STATS,
             batching=ScanBatching(members_per_task=2), out=out)
    monkeypatch.setattr(executor, "run_task", real)
    store = store_path(out)
    assert sorted(p.name for p in store.glob("task-*.npz")) == ["task-00000.npz",
                                                               "task-00001.npz"]
    # other settings are refused, naming what differs
    with pytest.raises(ScanConfigurationError, match=r"different configuration.*length\.steps"):
        scan(KILL_GRID, chain=CHAIN, **{**KILL_RUN, "steps": 5000}, keep_events=True,
             statistics=STATS, batching=ScanBatching(members_per_task=2), out=out)
    # a damaged task file (cut in half) is dropped with a warning and its task runs again
    damaged = store / "task-00001.npz"
    damaged.write_bytes(damaged.read_bytes()[: damaged.stat().st_size // 2])
    with pytest.warns(UserWarning, match="task-00001.npz"):
        resumed = scan(KILL_GRID, chain=CHAIN, **KILL_RUN, keep_events=True, statistics=STATS,
                       batching=ScanBatching(members_per_task=2), out=out)
    assert json.loads(resumed.attrs["run_info"])["tasks_resumed"] == 1
    xr.testing.assert_identical(without_run_info(resumed), without_run_info(uninterrupted))


# ---------------------------------------------------------------------------------------------
# Executors


def test_dask_local_cluster_equals_local(uninterrupted):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None,
                                  env={"JAXSLIP_CPU_DEVICES": "1"}) as cluster, \
            distributed.Client(cluster) as client:
        ds = scan(KILL_GRID, chain=CHAIN, **KILL_RUN, keep_events=True, statistics=STATS,
                  batching=ScanBatching(members_per_task=2), executor=client)
        ran_there = client.run(lambda: "jaxslip._scans._tasks" in sys.modules)
    info = json.loads(ds.attrs["run_info"])
    assert info["executor"] == "distributed.Client" and any(ran_there.values())
    # Workers use one device, this process two: the same events, moments to rounding.
    reference = without_run_info(uninterrupted)
    mine = without_run_info(ds)
    for name in ("n_events", "n_events_realization", "n_small", "n_large", "event_step_start",
                 "event_point", "event_realization", "status"):
        np.testing.assert_array_equal(mine[name].values, reference[name].values, err_msg=name)
    xr.testing.assert_allclose(mine, reference, rtol=1e-9)
    assert mine.attrs == reference.attrs


def test_cpu_workers_equal_local_and_default_to_one_task_per_worker(uninterrupted):
    # One pinned worker process per core, one device each (jaxslip.CpuWorkers).
    with jaxslip.CpuWorkers(2) as pool:
        ds = scan(KILL_GRID, chain=CHAIN, **KILL_RUN, keep_events=True, statistics=STATS,
                  batching=ScanBatching(members_per_task=2), executor=pool)
        pids = {pool.submit(os.getpid).result() for _ in range(4)}
        pinned = pool.submit(os.sched_getaffinity, 0).result()
        devices = pool.submit(_device_count).result()
        default = scan(GRID, chain=CHAIN, **RUN, executor=pool)
    assert os.getpid() not in pids and len(pinned) == 1 and devices == 1
    info = json.loads(ds.attrs["run_info"])
    assert info["executor"] == "jaxslip.CpuWorkers(2 workers x 1 CPU device)"
    reference, mine = without_run_info(uninterrupted), without_run_info(ds)
    for name in ("n_events", "n_events_realization", "event_step_start", "event_point"):
        np.testing.assert_array_equal(mine[name].values, reference[name].values, err_msg=name)
    xr.testing.assert_allclose(mine, reference, rtol=1e-9)
    # Without members_per_task, a task holds 64 chains (one worker's device), not 64 per device
    # of this process.
    layout = json.loads(default.attrs["run_info"])["task_layout"]
    assert [len(task) for task in layout] == [4]  # 4 points x 1 realization < 64
    with pytest.raises(ValueError, match="n_workers must be at least 1"):
        jaxslip.CpuWorkers(0)


def _device_count():
    import jax

    return jax.local_device_count()


def test_concurrent_futures_executor_equals_local(uninterrupted):
    with concurrent.futures.ThreadPoolExecutor(max_workers=1) as pool:
        ds = scan(KILL_GRID, chain=CHAIN, **KILL_RUN, keep_events=True, statistics=STATS,
                  batching=ScanBatching(members_per_task=2), executor=pool)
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
    with pytest.raises(ValueError, match=r"scan point 1 \(k=2500\): dt=0.1 is above the "
                                         "stability limit"):
        scan({"k": [250.0, 2500.0]}, chain=CHAIN, **RUN, integrator=jaxslip.Integrator(dt=0.1))
    with pytest.raises(ValueError, match="params must hold one parameter set"):
        scan(GRID, params=jaxslip.Params(k=[250.0, 300.0]), chain=CHAIN, **RUN)


# ---------------------------------------------------------------------------------------------
# Command line

TINY = ["--N", "8", "--steps", "3000", "--burn-steps", "500", "--n-bootstrap", "20", "--quiet"]


def one_error_line(capsys) -> str:
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("jaxslip: error: "), lines[0]
    assert "Traceback" not in captured.err + captured.out
    return lines[0]


def test_cli_scan_is_the_product_of_the_lists_and_plots(tmp_path, capsys):
    out = tmp_path / "scan.nc"
    argv = ["scan", *TINY, "--k", "250,300", "--gamma", "3,4,5", "--s1", "30",
            "--realizations", "2", "--seed", "3", "--out", str(out)]
    assert main(argv) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    with xr.open_dataset(out) as ds:
        assert ds.n_events.dims == ("k", "gamma")
        assert ds.k.values.tolist() == [250.0, 300.0]
        assert ds.gamma.values.tolist() == [3.0, 4.0, 5.0]
        settings = json.loads(ds.attrs["settings"])
        assert settings["base"]["s1"] == 30.0 and settings["seed"] == 3  # single value: set
        assert settings["grid"] == {"k": [250.0, 300.0], "gamma": [3.0, 4.0, 5.0]}
        api = scan({"k": [250.0, 300.0], "gamma": [3.0, 4.0, 5.0]},
                   params=jaxslip.Params(s1=30.0), chain=CHAIN, steps=3000, burn_steps=500,
                   seed=3, realizations=2, statistics=STATS)
        xr.testing.assert_identical(without_run_info(ds.load()), without_run_info(api))
    # The same scan on two pinned worker processes: the same events, statistics to rounding.
    on_workers = tmp_path / "workers.nc"
    assert main(argv[:-1] + [str(on_workers), "--workers", "2", "--quiet"]) == 0
    assert f"wrote {on_workers}" in capsys.readouterr().out
    with xr.open_dataset(on_workers) as ds, xr.open_dataset(out) as here:
        assert "CpuWorkers(2 workers" in json.loads(ds.attrs["run_info"])["executor"]
        np.testing.assert_array_equal(ds.n_events.values, here.n_events.values)
        xr.testing.assert_allclose(without_run_info(ds.load()), without_run_info(here.load()),
                                   rtol=1e-9)
    figure = tmp_path / "phase.png"
    assert main(["plot-scan", str(out), "--x", "k", "--y", "gamma", "--out", str(figure)]) == 0
    assert capsys.readouterr().out.strip() == str(figure)
    assert figure.stat().st_size > 10_000


@pytest.mark.parametrize("argv, message", [
    (["scan", "--k", "250,,300"], "not a comma-separated list"),
    (["scan", "--k", "250,abc"], "'abc' in '250,abc' is not a number"),
    (["scan", "--gamma", "3,3"], "repeats a value"),
    (["scan", "--N", "8,9.5"], "is not an integer"),
    (["scan", "--realizations", "0"], "--realizations 0 must be a positive integer"),
    (["scan", "--k", "250", "--workers", "-1"], "--workers -1: give a number of worker"),
    (["scan", "--k", "250", "--out", "/nonexistent/folder/scan.nc"], "does not exist"),
    (["plot-scan", "missing.nc", "--x", "k", "--y", "gamma"], "no scan file at missing.nc"),
])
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
    (store / "manifest.json").write_text(json.dumps({
        "format": "jaxslip.scan-store", "format_version": 1, "config_hash": "0" * 32,
        "settings": {"seed": 99}, "layout": [[0]]}))
    assert main(["scan", *TINY, "--k", "250,300", "--out", str(partial)]) == 2
    line = one_error_line(capsys)
    assert "different configuration" in line and "seed (99 there, 0 now)" in line


CLI_SCRIPT = """
import sys, time
import jaxslip._scans._executor as executor
from jaxslip._cli import main

real_task = executor.run_task


def slow_task(task):  # tasks this small finish too fast to be interrupted at random moments
    time.sleep(0.25)
    return real_task(task)


executor.run_task = slow_task
sys.exit(main(sys.argv[1:]))
"""


def test_cli_sigint_keeps_finished_points_and_the_same_command_resumes(tmp_path, uninterrupted):
    out = tmp_path / "scan.nc"
    argv = ["scan", "--N", "8", "--k", "250,300,350", "--gamma", "3,4", "--steps", "6000",
            "--burn-steps", "500", "--seed", "11", "--realizations", "2", "--n-bootstrap", "20",
            "--keep-events", "--members-per-task", "2", "--quiet", "--out", str(out)]
    script = tmp_path / "cli.py"
    script.write_text(CLI_SCRIPT)
    process = subprocess.Popen([sys.executable, str(script), *argv], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    store = store_path(out)
    deadline = time.monotonic() + 180
    while len(list(store.glob("task-*.npz"))) < 2 and time.monotonic() < deadline:
        assert process.poll() is None, process.communicate()
        time.sleep(0.01)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 130, err
    assert err.strip().splitlines()[-1] == (
        f"jaxslip: interrupted; the finished points are kept in {store}: run the same command "
        "again to resume")
    assert 2 <= len(list(store.glob("task-*.npz"))) < 6 and not out.exists()
    assert main(argv) == 0
    with xr.open_dataset(out) as ds:
        xr.testing.assert_identical(without_run_info(ds.load()), without_run_info(uninterrupted))
