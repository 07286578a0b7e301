"""Time to a result: what is compiled when, the persistent compilation cache, cheap imports.

Compilations are counted with JAX's own monitoring events: `backend_compile_duration` is
recorded for every program XLA builds (or loads from the persistent cache), in memory hits of
the jit cache record nothing.
"""

import json
import os
import subprocess
import sys
import textwrap

import jax
import numpy as np
import pytest

from conftest import unregister_duration_listener
import jaxslip
from jaxslip._simulation import member_bucket, site_bucket

COMPILE_EVENT = "/jax/core/compile/backend_compile_duration"


class CompileCounter:
    def __init__(self):
        self.count = 0

    def __call__(self, event, duration, **kwargs):
        if event == COMPILE_EVENT:
            self.count += 1

    def __enter__(self):
        jax.monitoring.register_event_duration_secs_listener(self)
        return self

    def __exit__(self, *exc):
        unregister_duration_listener(self)


def _events_equal(a, b):
    for name in ("moment", "step_start", "duration", "first_block", "last_block", "n_points"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def test_buckets():
    assert [member_bucket(n) for n in (1, 2, 3, 4, 5, 8, 9, 12, 13, 17, 25, 33, 100)] == [
        1,
        2,
        4,
        4,
        8,
        8,
        12,
        12,
        16,
        24,
        32,
        48,
        128,
    ]
    for n in range(1, 300):
        bucket = member_bucket(n)
        assert bucket >= n and member_bucket(bucket) == bucket
        assert n <= 8 or bucket - n <= bucket / 3  # padding: at most a third of the work
    assert [site_bucket(n) for n in (5, 256, 257, 2200)] == [256, 256, 512, 4096]


def test_run_lengths_do_not_compile_again():
    # With the process's jit caches cleared (whatever other tests ran before in this process),
    # the first calls compile (or load from the persistent cache) the collecting and the burn-in
    # chunk programs, then no run length does.
    jax.clear_caches()
    chain = jaxslip.Chain(11, jaxslip.Free(), jaxslip.RandomOffsets(0.1))
    with CompileCounter() as first:
        jaxslip.simulate(chain=chain, steps=1500, burn_steps=700, seed=1)
    assert first.count > 0
    with CompileCounter() as later:
        runs = [
            jaxslip.simulate(chain=chain, steps=steps, burn_steps=burn, seed=seed)
            for steps, burn, seed in ((1500, 700, 2), (2999, 0, 3), (20_001, 12_345, 4), (1, 1, 5))
        ]
        run = jaxslip.simulate(chain=chain, cycles=1.3, burn_cycles=0.7, seed=6)
    assert later.count == 0
    assert [r.n_solver_steps.tolist() for r in runs] == [[2200], [2999], [32_346], [2]]
    assert run.n_solver_steps.tolist() == [int(round(1.3 * 5000)) + int(round(0.7 * 5000))]


def test_batch_counts_in_a_bucket_share_a_program_and_padding_changes_no_event():
    devices = jax.local_device_count()
    # Two counts in one bucket of chains per device, the larger one without padding.
    full = member_bucket(3) * devices
    fewer = full - 1
    assert member_bucket(-(-fewer // min(devices, fewer))) * min(devices, fewer) == full
    chain = jaxslip.Chain(13, jaxslip.Free(), jaxslip.RandomOffsets(0.1))
    reference = jaxslip.simulate(chain=chain, steps=3000, burn_steps=500, seed=7, realizations=full)
    with CompileCounter() as counter:
        padded = jaxslip.simulate(
            chain=chain, steps=3000, burn_steps=500, seed=7, realizations=fewer
        )
    assert counter.count == 0
    # The same seed draws the same first potentials whatever the count (common random
    # numbers), so the padded batch's members are the full batch's first ones, event for event.
    np.testing.assert_array_equal(padded.plan.depths, reference.plan.depths[:fewer])
    assert len(padded.events) > 0
    for member in range(fewer):
        _events_equal(padded.events_of(member), reference.events_of(member))
    np.testing.assert_array_equal(padded.final_positions, reference.final_positions[:fewer])
    assert padded.member.max() == fewer - 1  # no event of a padding member


def test_drawn_potential_is_the_plain_uniform_draw():
    key = jax.random.key(5)
    for shape in ((300,), (3, 300), (7, 1111)):
        realizations = None if len(shape) == 1 else shape[0]
        drawn = jaxslip.Potential.draw(key, shape[-1], realizations)
        np.testing.assert_array_equal(
            np.asarray(drawn.depths), np.asarray(jax.random.uniform(key, shape))
        )


def _python(code: str, env: dict, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        env=env,
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=600,
        check=True,
    )


def _clean_env(**extra) -> dict:
    env = {
        k: v
        for k, v in os.environ.items()
        if not k.startswith("JAXSLIP_CACHE") and k != "JAX_COMPILATION_CACHE_DIR"
    }
    env.update(extra)
    return env


CACHE_PROBE = """
    import json, jax, jaxslip
    from jaxslip import _jax_configuration as _config
    counts = {"hits": 0, "misses": 0}
    def listener(event, **kwargs):
        if event == "/jax/compilation_cache/cache_hits":
            counts["hits"] += 1
        if event == "/jax/compilation_cache/cache_misses":
            counts["misses"] += 1
    jax.monitoring.register_event_listener(listener)
    if _config.cache_dir() is not None:
        jaxslip.simulate(chain=jaxslip.Chain(6), steps=500, burn_steps=100, seed=0)
    print(json.dumps({"dir": _config.cache_dir(), **counts}))
"""


def test_a_second_process_loads_its_programs_from_the_cache(tmp_path):
    env = _clean_env(JAXSLIP_CACHE_DIR=str(tmp_path / "cache"))
    first = json.loads(_python(CACHE_PROBE, env).stdout.splitlines()[-1])
    second = json.loads(_python(CACHE_PROBE, env).stdout.splitlines()[-1])
    assert first["dir"] == second["dir"] == str(tmp_path / "cache")
    # Every program the first process looked up, the second finds (jax < 0.8 compiles one of
    # them twice in the first process, the second time from the cache: a hit there).
    assert first["misses"] > 0 and first["hits"] <= 1
    assert second["misses"] == 0 and second["hits"] == first["misses"] + first["hits"]
    assert any((tmp_path / "cache").iterdir())


def test_cache_folder_is_per_user_and_can_be_moved_or_turned_off(tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    default = json.loads(
        _python(
            CACHE_PROBE, _clean_env(XDG_CACHE_HOME=str(tmp_path / "xdg")), cwd=work
        ).stdout.splitlines()[-1]
    )
    assert default["dir"] == str(tmp_path / "xdg" / "jaxslip" / "xla")
    assert not any(work.iterdir())  # nothing in the user's working directory
    for off in ("off", "0", ""):
        probe = json.loads(
            _python(CACHE_PROBE, _clean_env(JAXSLIP_CACHE_DIR=off), cwd=work).stdout.splitlines()[
                -1
            ]
        )
        assert probe["dir"] is None and probe["hits"] == probe["misses"] == 0
    # A cache the user gave JAX directly is left alone.
    theirs = _clean_env(
        JAX_COMPILATION_CACHE_DIR=str(tmp_path / "theirs"), JAXSLIP_CACHE_DIR=str(tmp_path / "ours")
    )
    probe = json.loads(_python(CACHE_PROBE, theirs).stdout.splitlines()[-1])
    assert probe["dir"] == str(tmp_path / "theirs")


@pytest.mark.parametrize(
    "module", ["matplotlib", "scipy.stats", "xarray", "optax", "tqdm", "h5netcdf"]
)
def test_import_does_not_load_heavy_modules(module):
    done = _python(
        f"""
        import sys, jaxslip
        jaxslip.Params, jaxslip.scan, jaxslip.fit  # public names resolve without loading them
        print({module!r} in sys.modules)
    """,
        _clean_env(),
    )
    assert done.stdout.strip().splitlines()[-1] == "False"


def test_command_line_start_loads_no_scipy_or_plotting():
    # What `jaxslip run` imports before its first step: no SciPy (the run path does not use it
    # at all, next test), matplotlib and xarray load when first used; nor the catalogs, fits
    # and gradients that other commands use (0.2 s of CPU on a 2-core Zen 3, issue 31).
    done = _python(
        """
        import sys
        import jaxslip._cli._main
        print(sorted(m for m in ("scipy", "matplotlib", "xarray", "h5netcdf",
                                 "jaxslip._catalogs", "jaxslip._fit", "jaxslip._gradients")
                     if m in sys.modules))
    """,
        _clean_env(),
    )
    assert done.stdout.strip().splitlines()[-1] == "[]"


def test_a_whole_run_and_its_summary_load_no_scipy(tmp_path):
    # The detector's graphs and the maximum-likelihood b are jaxslip's own (0.1-0.25 s of every
    # command otherwise, issue 12): a run of the random-potential chain and its summary load no
    # SciPy (nor matplotlib, xarray) from start to end.
    done = _python(
        f"""
        import sys
        from jaxslip._cli._main import main
        for argv in (["run", "--realizations", "2", "--cycles", "2", "--burn-cycles", "0",
                      "--N", "16", "--out", {str(tmp_path / "run.npz")!r}],
                     ["summary", {str(tmp_path / "run.npz")!r}]):
            try:
                main(argv)
            except SystemExit as stop:
                assert not stop.code, stop.code
        print(sorted(m for m in ("scipy", "matplotlib", "xarray") if m in sys.modules))
    """,
        _clean_env(),
    )
    assert done.stdout.strip().splitlines()[-1] == "[]"


def test_the_suite_does_not_use_the_users_compilation_cache():
    # tests/conftest.py gives the session a temporary cache of its own (or the one
    # JAXSLIP_TEST_CACHE_DIR names): never ~/.cache/jaxslip/xla nor the shell's JAXSLIP_CACHE_DIR.
    import jaxslip._jax_configuration as configuration

    kept = os.environ.get("JAXSLIP_TEST_CACHE_DIR")
    folder = configuration.cache_dir()
    if kept is None:
        assert folder == os.environ["_JAXSLIP_TEST_CACHE"]
        assert os.path.basename(folder).startswith("jaxslip-test-xla-")
    elif kept.strip().lower() not in ("off", "0", "none", "false", "no", ""):
        assert folder == os.path.abspath(os.path.expanduser(kept.strip()))
    home_cache = os.path.join(os.path.expanduser("~"), ".cache", "jaxslip", "xla")
    assert folder is None or os.path.abspath(folder) != os.path.abspath(home_cache)
