"""Checkpoints of long single runs: resumed after SIGKILL (also mid-write) = uninterrupted."""

import os
import random
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import jaxslip
import jaxslip._simulation._checkpoint
from jaxslip._simulation._checkpoint import CheckpointError

CHAIN = jaxslip.Chain(n_blocks=8, initial=jaxslip.RandomOffsets(0.1))
RUN = dict(steps=40_000, burn_steps=2_000, realizations=2, seed=21,
           integrator=jaxslip.Integrator(chunk_samples=500))
SCRIPT = """
import io, os, signal, sys, time
import numpy as np
import jaxslip
import jaxslip._simulation._checkpoint as checkpoint
from jaxslip._atomic import temporary_name

real_write, saves = checkpoint.write_atomically, []


def slow_write(path, write):  # a chunk of this run takes milliseconds: slow it to be killable
    saves.append(path)
    if len(saves) == int(sys.argv[2]):  # die in the middle of writing this checkpoint
        buffer = io.BytesIO()
        write(buffer)
        with open(temporary_name(path), "wb") as file:
            file.write(buffer.getvalue()[: len(buffer.getvalue()) // 2])
        os.kill(os.getpid(), signal.SIGKILL)
    time.sleep(0.05)
    return real_write(path, write)


checkpoint.write_atomically = slow_write
jaxslip.simulate(jaxslip.Params(), jaxslip.Chain(n_blocks=8, initial=jaxslip.RandomOffsets(0.1)),
                 steps=40_000, burn_steps=2_000, realizations=2, seed=21,
                 integrator=jaxslip.Integrator(chunk_samples=500), checkpoint=sys.argv[1],
                 checkpoint_every=0)
"""


def same_run(a, b):
    for name in ("moment", "step_start", "duration", "first_block", "last_block", "n_points"):
        np.testing.assert_array_equal(getattr(a.events, name), getattr(b.events, name), name)
    np.testing.assert_array_equal(a.member, b.member)
    np.testing.assert_array_equal(a.final_positions, b.final_positions)
    np.testing.assert_array_equal(a.final_velocities, b.final_velocities)
    np.testing.assert_array_equal(a.n_solver_steps, b.n_solver_steps)


@pytest.fixture(scope="module")
def reference():
    return jaxslip.simulate(jaxslip.Params(), CHAIN, **RUN)


def test_checkpointed_run_equals_plain_run_and_removes_its_file(tmp_path, reference):
    path = tmp_path / "run.ckpt"
    run = jaxslip.simulate(jaxslip.Params(), CHAIN, **RUN, checkpoint=path, checkpoint_every=0)
    same_run(run, reference)
    assert len(reference.events) > 20 and not path.exists()


def test_resume_after_sigkill_equals_uninterrupted(tmp_path, reference):
    script = tmp_path / "long_run.py"
    script.write_text(SCRIPT)
    path = tmp_path / "run.ckpt"

    def start(tear_at):
        return subprocess.Popen([sys.executable, str(script), str(path), str(tear_at)],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)

    # 1. killed while writing its 5th checkpoint: the 4th stays intact beside a torn temporary
    process = start(5)
    assert process.wait(timeout=180) == -signal.SIGKILL, process.stderr.read()
    assert path.is_file() and len(list(tmp_path.glob(".run.ckpt.*.tmp"))) == 1
    # 2. killed at a random moment of a later stretch
    before = path.stat().st_mtime_ns
    process = start(0)
    deadline = time.monotonic() + 180
    while path.stat().st_mtime_ns == before and time.monotonic() < deadline:
        assert process.poll() is None, process.stderr.read()
        time.sleep(0.01)
    assert not list(tmp_path.glob(".run.ckpt.*.tmp"))  # the restart cleared the torn file
    time.sleep(random.Random(int(os.environ.get("JAXSLIP_TEST_SEED", "1234"))).uniform(0, 0.5))
    process.send_signal(signal.SIGKILL)
    assert process.wait(timeout=60) == -signal.SIGKILL, "the run ended before the kill"
    assert path.is_file()
    # 3. the same call again: the uninterrupted result, bit for bit
    resumed = jaxslip.simulate(jaxslip.Params(), CHAIN, **RUN, checkpoint=path,
                               checkpoint_every=0)
    same_run(resumed, reference)
    assert not path.exists()


def test_checkpoint_of_another_run_or_unreadable_is_refused(tmp_path, monkeypatch):
    path = tmp_path / "run.ckpt"
    short = dict(RUN, steps=4_000)
    with monkeypatch.context() as patch:  # keep the last checkpoint of a finished run
        patch.setattr(jaxslip._simulation._checkpoint.Checkpoint, "remove", lambda self: None)
        jaxslip.simulate(jaxslip.Params(), CHAIN, **short, checkpoint=path, checkpoint_every=0)
    assert path.is_file()
    with pytest.raises(CheckpointError, match="belongs to another run"):
        jaxslip.simulate(jaxslip.Params(k=300.0), CHAIN, **short, checkpoint=path)
    path.write_bytes(path.read_bytes()[:100])  # a damaged file is refused, not silently dropped
    with pytest.raises(CheckpointError, match="unreadable.*delete it"):
        jaxslip.simulate(jaxslip.Params(), CHAIN, **short, checkpoint=path)
    with pytest.raises(ValueError, match="checkpoint_every=-1.0 must be"):
        jaxslip.simulate(jaxslip.Params(), CHAIN, **short, checkpoint=tmp_path / "x.ckpt",
                         checkpoint_every=-1)
    with pytest.raises(ValueError, match="is a folder"):
        jaxslip.simulate(jaxslip.Params(), CHAIN, **short, checkpoint=tmp_path)
