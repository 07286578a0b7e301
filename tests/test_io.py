"""Results files: save -> load roundtrip, replay from the file alone, refusal of bad files."""

import dataclasses
import json
import os
import zipfile

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxslip
from jaxslip import _jax_configuration, _io
from reference_statistics import automatic_window, least_squares_b, maximum_likelihood_b

EVENT_FIELDS = (
    "moment",
    "step_start",
    "duration",
    "n_points",
    "first_block",
    "last_block",
    "n_blocks",
)
META_KEYS = (
    "format_version",
    "params",
    "param_sets",
    "N",
    "boundary",
    "initial",
    "seed",
    "solver",
    "controller",
    "dt",
    "sample_every",
    "precision",
    "potential_tolerance",
    "wells_per_side",
    "threshold_factor",
    "connectivity",
    "steps",
    "burn_steps",
    "realizations",
    "n_param_sets",
    "status",
    "message",
    "wall_time",
    "versions",
)


@pytest.fixture(scope="module")
def single_run():
    """One chain with saved positions (N=8, 3000 steps after a short burn-in)."""
    run = jaxslip.simulate(
        jaxslip.Params(),
        jaxslip.Chain(n_blocks=8),
        steps=3000,
        burn_steps=200,
        seed=3,
        save_positions=True,
    )
    assert len(run.events) > 0  # else the roundtrip below would compare empty arrays
    return run


@pytest.fixture(scope="module")
def ensemble_run():
    """Two realizations, periodic ends, random initial offsets."""
    chain = jaxslip.Chain(
        n_blocks=8, boundary=jaxslip.Periodic(), initial=jaxslip.RandomOffsets(0.1)
    )
    run = jaxslip.simulate(
        jaxslip.Params(), chain, steps=3000, burn_steps=100, seed=11, realizations=2
    )
    assert len(np.unique(run.member)) == 2
    return run


def assert_same_events(a, b):
    for name in EVENT_FIELDS:
        np.testing.assert_array_equal(
            getattr(a.events, name), getattr(b.events, name), err_msg=name
        )
    np.testing.assert_array_equal(a.member, b.member)


def test_roundtrip_every_array_and_meta(single_run, tmp_path):
    path = jaxslip.save_run(single_run, tmp_path / "run.npz")
    saved = jaxslip.load_run(path)
    run = single_run
    for name in EVENT_FIELDS:
        np.testing.assert_array_equal(getattr(saved, name), getattr(run.events, name))
        np.testing.assert_array_equal(getattr(saved.events, name), getattr(run.events, name))
    np.testing.assert_array_equal(saved.mu, run.mu)
    np.testing.assert_array_equal(saved.member, run.member)
    np.testing.assert_array_equal(saved.realization, run.realization)
    np.testing.assert_array_equal(saved.param_index, run.param_index)
    np.testing.assert_array_equal(saved.depths, run.plan.depths)
    np.testing.assert_array_equal(saved.initial_offsets, run.plan.initial_offsets)
    np.testing.assert_array_equal(saved.final_positions, run.final_positions)
    np.testing.assert_array_equal(saved.final_velocities, run.final_velocities)
    np.testing.assert_array_equal(saved.n_solver_steps, run.n_solver_steps)
    np.testing.assert_array_equal(saved.positions, run.positions)
    assert saved.positions.shape == (run.plan.steps + 1, 8)
    assert saved.meta == json.loads(json.dumps(_io.run_meta(run)))
    for key in META_KEYS:
        assert key in saved.meta, key
    meta = saved.meta
    assert meta["params"] == jaxslip.Params.standard().as_dict()
    assert (meta["N"], meta["boundary"], meta["initial"]) == (8, "free", {"kind": "uniform"})
    assert (meta["seed"], meta["steps"], meta["burn_steps"], meta["realizations"]) == (
        3,
        3000,
        200,
        1,
    )
    assert (meta["solver"], meta["controller"], meta["precision"]) == (
        "rk4",
        {"kind": "constant"},
        "float64",
    )
    assert meta["dt"] == run.plan.dt and meta["format_version"] == _io.FORMAT_VERSION
    assert meta["versions"]["jaxslip"] == jaxslip.__version__
    assert meta["execution"] == {
        "cpu_devices": jax.local_device_count(),
        "whole_loops": _jax_configuration.whole_loops(),
        "vector_bits": _jax_configuration.vector_bits(),
    }
    # The raw file holds the documented arrays under their names.
    with np.load(path) as raw:
        assert set(raw.files) >= {
            *EVENT_FIELDS,
            "mu",
            "member",
            "realization",
            "param_index",
            "depths",
            "initial_offsets",
            "final_positions",
            "final_velocities",
            "positions",
            "meta",
        }


def test_loaded_run_is_read_only(single_run, tmp_path):
    saved = jaxslip.load_run(jaxslip.save_run(single_run, tmp_path / "run.npz"))
    with pytest.raises(ValueError):
        saved.moment[0] = 1.0
    with pytest.raises(ValueError):
        saved.depths[0, 0] = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        saved.meta = {}


def test_replay_reproduces_the_run(single_run, tmp_path):
    path = jaxslip.save_run(single_run, tmp_path / "run.npz")
    again = jaxslip.replay(path)
    assert_same_events(again, single_run)
    np.testing.assert_array_equal(again.positions, single_run.positions)
    np.testing.assert_array_equal(again.final_positions, single_run.final_positions)
    np.testing.assert_array_equal(again.final_velocities, single_run.final_velocities)


def test_replay_two_realizations(ensemble_run, tmp_path):
    path = jaxslip.save_run(ensemble_run, tmp_path / "ensemble.npz")
    saved = jaxslip.load_run(path)
    assert saved.positions is None and "positions" not in np.load(path).files
    assert saved.meta["initial"] == {"kind": "random", "delta": 0.1}
    assert saved.meta["boundary"] == "periodic"
    again = jaxslip.replay(path)
    assert again.plan.realizations == 2
    assert_same_events(again, ensemble_run)
    np.testing.assert_array_equal(again.final_positions, ensemble_run.final_positions)
    # The saved run's statistics are the run's (same bootstrap groups: the realizations) ...
    summary = saved.summary(n_bootstrap=20)
    assert str(summary) == str(ensemble_run.summary(n_bootstrap=20))
    # ... and they are those of the file's raw magnitudes, computed here (numpy, scipy).
    with np.load(path) as raw:
        mu, realization = raw["mu"], raw["realization"]
    lo, hi = automatic_window(mu)
    assert summary.window == pytest.approx((lo, hi), abs=1e-12)
    b, _, used = maximum_likelihood_b(mu, lo, hi)
    ml = summary.maximum_likelihood
    assert ml.b == pytest.approx(b, abs=1e-7) and ml.n_used == used
    assert summary.least_squares.b == pytest.approx(least_squares_b(mu, lo, hi)[0], rel=1e-9)
    assert summary.n_events == mu.size and summary.n_groups == np.unique(realization).size == 2


def test_plan_roundtrip_of_every_option(tmp_path):
    """Options the small runs above leave at their defaults: rebuilt from the file, not executed."""
    base, _ = jaxslip.Params.grid(k=[250.0, 300.0], gamma=[3.0, 4.5])
    params = jaxslip.Params(
        **{**base.as_dict(), "s1": 55.0, "s2": 21.0, "d": 12.0, "v": 0.02}
    )  # every parameter off the standard set (d = 12: two wells per side)
    x0 = np.arange(1, 7) + np.array([0.01, -0.02, 0.0, 0.03, 0.0, -0.01])
    chain = jaxslip.Chain(n_blocks=6, boundary=jaxslip.Periodic(), initial=jaxslip.Given(x0))
    integrator = jaxslip.Integrator(
        solver=diffrax.Tsit5(),
        stepsize_controller=diffrax.PIDController(rtol=1e-5, atol=1e-8),
        dt=0.01,
        sample_every=2,
        dtype=jnp.float32,
        potential_tolerance=1e-10,
        chunk_samples=300,
        check_stability=False,
        on_unstable_dt=jaxslip.OnUnstableDt.WARN,
        max_steps=5000,
    )
    events = jaxslip.EventOptions(threshold_factor=1.5, connectivity=8)
    plan = jaxslip.make_plan(
        params,
        chain,
        steps=400,
        burn_steps=20,
        seed=5,
        realizations=3,
        integrator=integrator,
        events=events,
    )
    run = jaxslip.Run(
        events=jaxslip.Events.empty(),
        member=np.zeros(0, np.int64),
        plan=plan,
        final_positions=np.zeros((12, 6)),
        final_velocities=np.ones((12, 6)),
        positions=None,
        status="ok",
        message="",
        n_solver_steps=np.zeros(12, int),
        wall_time=0.5,
    )
    saved = jaxslip.load_run(jaxslip.save_run(run, tmp_path / "options.npz"))
    assert len(saved.events) == 0 and saved.meta["n_param_sets"] == 4
    assert [p["k"] for p in saved.meta["param_sets"]] == [250.0, 250.0, 300.0, 300.0]
    rebuilt = saved.plan()
    for name in ("s1", "s2", "k", "d", "v", "gamma"):
        np.testing.assert_array_equal(getattr(rebuilt.params, name), getattr(plan.params, name))
    assert rebuilt.chain.n_blocks == 6 and isinstance(rebuilt.chain.boundary, jaxslip.Periodic)
    np.testing.assert_array_equal(rebuilt.chain.initial.positions, x0)
    got, want = rebuilt.integrator, plan.integrator
    assert type(got.solver) is diffrax.Tsit5
    assert isinstance(got.stepsize_controller, diffrax.PIDController)
    assert (got.stepsize_controller.rtol, got.stepsize_controller.atol) == (1e-5, 1e-8)
    for name in (
        "dt",
        "sample_every",
        "potential_tolerance",
        "chunk_samples",
        "max_steps",
        "check_stability",
    ):
        assert getattr(got, name) == getattr(want, name), name
    assert jnp.dtype(got.dtype) == jnp.float32
    assert rebuilt.event_options.threshold_factor == 1.5
    assert rebuilt.event_options.connectivity == 8
    for name in (
        "dt",
        "steps",
        "burn_steps",
        "wells_per_side",
        "seed",
        "n_param_sets",
        "stable_dt",
        "realizations",
        "batch",
    ):
        assert getattr(rebuilt, name) == getattr(plan, name), name
    np.testing.assert_array_equal(rebuilt.depths, plan.depths)
    np.testing.assert_array_equal(rebuilt.initial_offsets, plan.initial_offsets)
    # The lists whole: every field of the plan, of its integrator, event options and chain is
    # away from its default here (so a field the file dropped could not pass as the default
    # rebuilt), and comes back from the file.
    default = jaxslip.make_plan(steps=1000, burn_steps=0)
    exempt = {
        # the random potential has one reading (the Carlson-Langer chain's is tested with it)
        ("event_options", "reading"),
    }
    for owner, got_of, want_of, default_of in (
        ("plan", rebuilt, plan, default),
        ("integrator", rebuilt.integrator, plan.integrator, default.integrator),
        ("event_options", rebuilt.event_options, plan.event_options, default.event_options),
        ("chain", rebuilt.chain, plan.chain, default.chain),
    ):
        for field in dataclasses.fields(want_of):
            if (owner, field.name) in exempt or field.name in ("integrator", "event_options"):
                continue
            want = getattr(want_of, field.name)
            assert not _same(want, getattr(default_of, field.name)), (owner, field.name)
            assert _same(getattr(got_of, field.name), want), (owner, field.name)


def _same(a, b) -> bool:
    """Equal settings: arrays element-wise, parameters by value, dtypes as dtypes, chains,
    solvers and controllers field by field."""
    if isinstance(a, jaxslip.Params) or isinstance(b, jaxslip.Params):
        return type(a) is type(b) and a.as_dict() == b.as_dict()
    if isinstance(a, jaxslip.Chain) or isinstance(b, jaxslip.Chain):
        return type(a) is type(b) and all(
            _same(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a)
        )
    if isinstance(a, jaxslip.Given) or isinstance(b, jaxslip.Given):
        return type(a) is type(b) and np.array_equal(a.positions, b.positions)
    if isinstance(a, (np.ndarray, jax.Array)) or isinstance(b, (np.ndarray, jax.Array)):
        return np.shape(a) == np.shape(b) and np.array_equal(a, b)
    if isinstance(a, type) or isinstance(b, type):
        return jnp.dtype(a) == jnp.dtype(b)
    if type(a).__module__.startswith("diffrax") or type(b).__module__.startswith("diffrax"):
        return type(a) is type(b) and all(
            _same(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a)
        )
    numbers = (int, float, np.integer, np.floating)
    if isinstance(a, numbers) and isinstance(b, numbers) and not isinstance(a, bool):
        return not isinstance(b, bool) and a == b  # 0 and 0.0 (diffrax's own defaults) alike
    return type(a) is type(b) and a == b


def test_missing_truncated_and_corrupt_files(single_run, tmp_path):
    with pytest.raises(ValueError, match="no results file"):
        jaxslip.load_run(tmp_path / "absent.npz")
    path = jaxslip.save_run(single_run, tmp_path / "run.npz")
    data = path.read_bytes()
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="truncated or corrupt"):
        jaxslip.load_run(truncated)
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"not a results file at all")
    with pytest.raises(ValueError, match="truncated or corrupt"):
        jaxslip.load_run(garbage)
    single = tmp_path / "array.npy"
    np.save(single, np.zeros(3))
    with pytest.raises(ValueError, match="not an .npz"):
        jaxslip.load_run(single)
    partial = tmp_path / "partial.npz"
    np.savez(partial, moment=np.ones(2))
    with pytest.raises(ValueError, match="missing arrays"):
        jaxslip.load_run(partial)
    # A flipped byte inside a stored array: the archive's checksum catches it.
    flipped = bytearray(data)
    with zipfile.ZipFile(path) as archive:
        info = archive.getinfo("depths.npy")
    at = info.header_offset + 30 + len(info.filename) + info.compress_size // 2
    flipped[at] ^= 0xFF
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(bytes(flipped))
    with pytest.raises(ValueError, match="truncated or corrupt"):
        jaxslip.load_run(corrupt)


def _rewrite_meta(path, out, change):
    with np.load(path) as data:
        arrays = {name: data[name] for name in data.files}
    meta = json.loads(str(arrays["meta"]))
    change(meta)
    arrays["meta"] = np.asarray(json.dumps(meta))
    np.savez(out, **arrays)


def test_newer_format_version_is_refused(single_run, tmp_path):
    path = jaxslip.save_run(single_run, tmp_path / "run.npz")
    newer = tmp_path / "newer.npz"
    _rewrite_meta(path, newer, lambda m: m.update(format_version=_io.FORMAT_VERSION + 1))
    with pytest.raises(ValueError, match="newer"):
        jaxslip.load_run(newer)
    foreign = tmp_path / "foreign.npz"
    _rewrite_meta(path, foreign, lambda m: m.update(format="something else"))
    with pytest.raises(ValueError, match="not describe a jaxslip run"):
        jaxslip.load_run(foreign)


def test_interrupted_save_keeps_the_old_file(single_run, tmp_path, monkeypatch):
    path = jaxslip.save_run(single_run, tmp_path / "run.npz")
    before = path.read_bytes()

    def interrupted(file, arrays):
        file.write(b"PK\x03\x04 half an archive")
        raise KeyboardInterrupt

    from jaxslip._io import _save as save_module

    monkeypatch.setattr(save_module, "_write_npz", interrupted)
    with pytest.raises(KeyboardInterrupt):
        jaxslip.save_run(single_run, path)
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["run.npz"]  # no temporary file left behind


def test_a_full_disk_keeps_the_old_file_and_says_so(single_run, tmp_path, monkeypatch, capsys):
    import errno

    from jaxslip._atomic import DiskFullError
    from jaxslip._io import _save as save_module

    path = jaxslip.save_run(single_run, tmp_path / "run.npz")
    before = path.read_bytes()

    def full(file, arrays):
        file.write(b"PK\x03\x04 part of an archive")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(save_module, "_write_npz", full)
    with pytest.raises(
        DiskFullError,
        match=f"no space left on the device of {tmp_path} to "
        f"write run.npz .*{path} was left as it was",
    ):
        jaxslip.save_run(single_run, path)
    assert path.read_bytes() == before and os.listdir(tmp_path) == ["run.npz"]
