"""Checkpoints of long single runs: resumed after SIGKILL (mid-write, and between chunks) or a full
disk = uninterrupted."""

import errno
import io
import os
import pickle
import signal
import subprocess
import sys

import numpy as np
import pytest

import jaxslip
import jaxslip._simulation._checkpoint
from jaxslip._atomic import DiskFullError
from jaxslip._simulation._checkpoint import CheckpointError

CHAIN = jaxslip.Chain(n_blocks=8, initial=jaxslip.RandomOffsets(0.1))
RUN = dict(
    steps=40_000,
    burn_steps=2_000,
    realizations=2,
    seed=21,
    integrator=jaxslip.Integrator(chunk_samples=500),
)
SCRIPT = """
import io, os, signal, sys
import numpy as np
import jaxslip
import jaxslip._simulation._checkpoint as checkpoint
from jaxslip._atomic import temporary_name

real_write, saves = checkpoint.write_atomically, []
tear_at, kill_after = int(sys.argv[2]), int(sys.argv[3])


def stopping_write(path, write):  # killed at a chosen save: in the middle of it, or just after
    saves.append(path)
    if len(saves) == tear_at:  # die in the middle of writing this checkpoint
        buffer = io.BytesIO()
        write(buffer)
        with open(temporary_name(path), "wb") as file:
            file.write(buffer.getvalue()[: len(buffer.getvalue()) // 2])
        os.kill(os.getpid(), signal.SIGKILL)
    written = real_write(path, write)
    if len(saves) == kill_after:  # die between two chunks, the checkpoint complete
        os.kill(os.getpid(), signal.SIGKILL)
    return written


checkpoint.write_atomically = stopping_write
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

    def run_until_killed(tear_at, kill_after):
        process = subprocess.run(
            [sys.executable, str(script), str(path), str(tear_at), str(kill_after)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            timeout=240,
        )
        assert process.returncode == -signal.SIGKILL, process.stderr

    # 1. killed while writing its 5th checkpoint: the 4th stays intact beside a torn temporary
    run_until_killed(tear_at=5, kill_after=0)
    assert path.is_file() and len(list(tmp_path.glob(".run.ckpt.*.tmp"))) == 1
    assert load_state(path).next_chunk == 4
    # 2. resumed from it, then killed between two chunks, after 3 more checkpoints
    run_until_killed(tear_at=0, kill_after=3)
    assert not list(tmp_path.glob(".run.ckpt.*.tmp"))  # the restart cleared the torn file
    assert load_state(path).next_chunk == 7
    # 3. the same call again: the uninterrupted result, bit for bit
    resumed = jaxslip.simulate(jaxslip.Params(), CHAIN, **RUN, checkpoint=path, checkpoint_every=0)
    same_run(resumed, reference)
    assert not path.exists()


def load_state(path):
    with open(path, "rb") as file:
        return pickle.load(file)["state"]


def test_a_full_disk_stops_the_run_keeps_the_last_checkpoint_and_resumes(
    tmp_path, reference, monkeypatch
):
    path = tmp_path / "run.ckpt"
    real, saves = jaxslip._simulation._checkpoint.write_atomically, []

    def full_at_the_third(target, write):
        saves.append(target)
        if len(saves) < 3:
            return real(target, write)

        def half_then_full(file):
            buffer = io.BytesIO()
            write(buffer)
            file.write(buffer.getvalue()[: len(buffer.getvalue()) // 2])
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

        return real(target, half_then_full)

    monkeypatch.setattr(jaxslip._simulation._checkpoint, "write_atomically", full_at_the_third)
    with pytest.raises(DiskFullError) as info:
        jaxslip.simulate(jaxslip.Params(), CHAIN, **RUN, checkpoint=path, checkpoint_every=0)
    assert str(info.value).startswith(
        f"no space left on the device of {tmp_path} to write run.ckpt ("
    )
    assert str(info.value).endswith(
        "the run stopped after 3 chunk(s); the checkpoint of its first 2 chunk(s) is intact: "
        "free some space and make the same call again to resume from it"
    )
    assert load_state(path).next_chunk == 2 and not list(tmp_path.glob(".run.ckpt.*.tmp"))
    monkeypatch.undo()  # space is back
    resumed = jaxslip.simulate(jaxslip.Params(), CHAIN, **RUN, checkpoint=path, checkpoint_every=0)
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
        jaxslip.simulate(
            jaxslip.Params(), CHAIN, **short, checkpoint=tmp_path / "x.ckpt", checkpoint_every=-1
        )
    with pytest.raises(ValueError, match="is a folder"):
        jaxslip.simulate(jaxslip.Params(), CHAIN, **short, checkpoint=tmp_path)
