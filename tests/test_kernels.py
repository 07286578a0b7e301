"""The fast paths of the integrator: the arithmetic exponential and the blocks-major kernel.

Both exist only for speed (benchmarks/HISTORY.md, "Throughput"); these tests hold them to the
plain versions they replace: `jnp.exp`/NumPy for the exponential, the vmapped one-chain
integration for the kernel (including the rerun of a chunk in which a block left its window).
"""

import dataclasses
import json
import os
import subprocess
import sys
from typing import ClassVar

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxslip
from jaxslip import _jax_configuration
from jaxslip._integration import _blocks_major, _chunk
from jaxslip._model import Free, FreeLiteral, Periodic
from jaxslip._model import _fastexp
from jaxslip._model._fastexp import exp as fast_exp
from jaxslip._model._random_potential import _potential
from jaxslip._model._random_potential._potential import DepthWindow, well_force, window_force
from jaxslip._integration._solvers import is_sequential, sequential_step, tableau_step
from jaxslip._integration import Carry, Stepping, advance
from jaxslip._integration._chunk import _advance_vmapped
from jaxslip._model import wells_per_side
from jaxslip._integration import RK4
from jaxslip._model import ChainField, Frame


@pytest.mark.parametrize(
    "dtype, lowest, ulp", [(np.float64, -708.0, 2.0**-52), (np.float32, -87.0, 2.0**-23)]
)
def test_fast_exp_matches_numpy(dtype, lowest, ulp, rng):
    x = np.concatenate(
        [
            np.linspace(lowest, 0.0, 200_001),
            rng.uniform(-60.0, 0.0, 100_000),
            np.linspace(0.0, 80.0, 10_001),
        ]
    ).astype(dtype)
    got = np.asarray(jax.jit(fast_exp)(jnp.asarray(x)), np.float64)
    want = np.exp(x.astype(np.float64))
    rel = np.abs(got / want - 1.0)
    assert rel.max() <= 4 * ulp, f"max relative error {rel.max():.3g} = {rel.max() / ulp:.1f} ulp"
    assert got[x == 0][0] == 1.0


def test_fast_exp_clamps_instead_of_overflowing_the_exponent():
    got = np.asarray(fast_exp(jnp.asarray([-1000.0, -745.0, -709.0])))
    assert np.all(np.isfinite(got)) and np.all(got >= 0) and np.all(got < 1e-300)


def test_fast_exp_derivative_is_exp(rng):
    x = jnp.asarray(rng.uniform(-50.0, 0.0, 1000))
    grad = jax.grad(lambda a: jnp.sum(fast_exp(a)))(x)
    np.testing.assert_array_equal(grad, fast_exp(x))  # exactly the value, not a polynomial
    np.testing.assert_allclose(grad, np.exp(np.asarray(x)), rtol=4 * 2.0**-52, atol=0)
    _, tangent = jax.jvp(fast_exp, (x,), (jnp.ones_like(x),))
    np.testing.assert_array_equal(tangent, fast_exp(x))


@pytest.mark.parametrize(
    "dtype, lowest, highest", [(np.float64, -1022, 1023), (np.float32, -126, 127)]
)
def test_fast_exp_scale_is_two_to_the_n_exactly(dtype, lowest, highest):
    # 2^n is built from the bits of n + 1.5 2^p + bias, with no float-to-integer conversion;
    # it must be exactly 2^n (np.ldexp) over the whole normal range the exponential reaches.
    n = np.arange(lowest, highest + 1).astype(dtype)
    got = np.asarray(jax.jit(_fastexp._two_to_the)(jnp.asarray(n)))
    assert got.dtype == dtype
    np.testing.assert_array_equal(got, np.ldexp(np.ones_like(n), n.astype(int)))


@pytest.mark.parametrize("rows, d", [(8, 50.0), (12, 50.0), (16, 50.0), (16, 8.0)])
def test_window_force_looks_up_the_depths_well_force_gathers(rows, d, rng):
    # The window's binary search of compares must pick, for every well of every block at every
    # row it may sit in, the depth `well_force` gathers from the whole realization (d = 8: two
    # wells per side).
    k, m = 250.0, wells_per_side(250.0, d)
    n_blocks, batch = 40, 3
    depths = rng.random(64)
    base = rng.integers(m + 4, 30, (n_blocks, batch))
    offset = rng.integers(-m - 1, 1, (n_blocks, batch))  # window row 0 is site base + offset
    # Positions over every row whose wells all lie inside the window: floor(q) - offset in
    # m - 1 .. rows - 1 - m.
    row = rng.integers(m - 1, rows - m, (n_blocks, batch))
    assert len(np.unique(row)) == rows - 2 * m + 1
    q = (offset + row) + rng.random((n_blocks, batch))
    sites = (base + offset)[None] + np.arange(rows)[:, None, None]
    window = DepthWindow(depths=jnp.asarray(depths[sites]), offset=jnp.asarray(offset, jnp.int32))
    wells = range(-(m - 1), m + 1)
    lists = [[window.depths[min(max(i + j, 0), rows - 1)] for i in range(rows)] for j in wells]
    picked = _potential._select_rows(lists, jnp.asarray(np.floor(q) - offset), 0, rows)
    for j, depth in zip(wells, picked):  # a selection: exact, no arithmetic
        np.testing.assert_array_equal(depth, depths[base + np.floor(q).astype(int) + j])
    got = jax.jit(lambda q, w: window_force(q, w, k, d, m))(jnp.asarray(q), window)
    want = jax.vmap(
        lambda q, b: well_force(q, b, jnp.asarray(depths), k, d, m), in_axes=1, out_axes=1
    )(jnp.asarray(q), jnp.asarray(base, jnp.int32))
    # The same terms; two compiled programs may fuse different multiply-adds (measured: up to
    # 2.5 ulp of the force). A wrong depth would be off by O(1) of a term.
    scale = float(np.max(np.abs(want)))
    np.testing.assert_allclose(got, want, rtol=0, atol=8 * 2.0**-52 * scale)


class _NextNearest(jaxslip.AbstractBoundary):
    """A boundary of another form (free ends plus a next-nearest-neighbour coupling), which
    ghost rows cannot express: the kernel must see that and step the stacked state."""

    periodic: ClassVar[bool] = False
    end_pull: ClassVar[float] = 0.0

    def laplacian(self, u):
        return Free().laplacian(u) + 0.25 * (jnp.roll(u, 2, axis=0) - u)


@pytest.mark.parametrize("boundary", [Free(), FreeLiteral(), Periodic()])
@pytest.mark.parametrize("n_blocks", [1, 2, 5, 12])
def test_ghost_rows_give_the_boundary_laplacian(boundary, n_blocks, rng):
    assert boundary.ghost_rows_apply(n_blocks)
    u = jnp.asarray(rng.normal(size=(n_blocks, 3)))
    ghosts = boundary.with_ghost_rows(u)
    assert ghosts.shape == (n_blocks + 2, 3)
    np.testing.assert_array_equal((ghosts[:-2] + ghosts[2:]) - 2 * u, boundary.laplacian(u))


def test_ghost_rows_refuse_a_laplacian_of_another_form():
    assert not _NextNearest().ghost_rows_apply(12)


@pytest.mark.parametrize(
    "flags, bits",
    [
        ("--xla_cpu_max_isa=SSE4_2", 128),
        ("--foo=1 --xla_cpu_max_isa=AVX2", 256),
        ("--xla_cpu_max_isa=AVX", 256),
        ("--xla_cpu_max_isa=AVX512", 512),
    ],
)
def test_vector_bits_follow_xla_cap(flags, bits, monkeypatch):
    monkeypatch.setenv("XLA_FLAGS", flags)
    assert _jax_configuration.vector_bits() == bits


def test_vector_bits_without_a_cap_are_the_cpus(monkeypatch):
    monkeypatch.setenv("XLA_FLAGS", "--xla_backend_extra_options=x")
    flags = set()
    if os.path.exists("/proc/cpuinfo"):
        for line in open("/proc/cpuinfo"):
            if line.startswith("flags"):
                flags = set(line.split(":", 1)[1].split())
                break
    if not flags:
        pytest.skip("no /proc/cpuinfo flags to compare with")
    want = 512 if "avx512f" in flags else 256 if "avx" in flags else 128
    assert _jax_configuration.vector_bits() == want


@pytest.mark.parametrize(
    "solver, sequential",
    [(RK4(), True), (diffrax.Midpoint(), True), (diffrax.Heun(), True), (diffrax.Tsit5(), False)],
)
def test_sequential_step_is_tableau_step_to_rounding(solver, sequential, rng):
    # One step of u and w apart, the stages in a loop, against the stacked tableau step: the
    # same terms in the same order, so only fused multiply-adds may differ (last bits of one
    # step: a relative 1e-14 of the state's scale fails on any wrong coefficient or order).
    assert is_sequential(solver.tableau) == sequential
    if not sequential:
        return
    field, _, carry, frame = _chunk_inputs(rng, 1, 12, Free())
    frame = jax.tree.map(lambda a: a[0], frame)
    u, w = carry.u[0], carry.w[0]
    h = 0.0002 / 0.015
    got = jax.jit(lambda u, w: sequential_step(solver.tableau, field, 0.3, u, w, frame, h))(u, w)
    want = tableau_step(solver.tableau, field, 0.3, jnp.stack([u, w]), frame, h)
    for a, b in zip(got, want):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-14 * float(jnp.max(jnp.abs(b))))
    assert not np.allclose(np.asarray(want[0]), np.asarray(u), rtol=0, atol=1e-6)


def _end_compression(boundary, n_blocks, s1, s2):
    """The offsets at which the springs balance the pulling springs alone (k = 0):
    s1 (L u + c) - s2 u = 0, with L and c the boundary's Laplacian and its constant part."""
    c = np.zeros(n_blocks)
    c[0], c[-1] = boundary.end_pull, -boundary.end_pull
    matrix = s1 * boundary.laplacian_matrix(n_blocks) - s2 * np.eye(n_blocks)
    return np.linalg.solve(matrix, -s1 * c)


def _chunk_inputs(rng, batch, n_blocks, boundary, d=50.0, sample_every=1):
    params = jaxslip.Params.standard()
    params = jaxslip.Params(
        s1=params.s1, s2=params.s2, k=params.k, d=d, v=params.v, gamma=params.gamma
    )
    m = wells_per_side(float(params.k), d)
    leaves = jax.tree.map(lambda a: jnp.full((batch,), a), params)
    base = np.arange(1, n_blocks + 1)[None, :] + 3 + m + rng.integers(0, 5, (batch, 1))
    frame = Frame(
        params=leaves,
        depths=jnp.asarray(rng.random((batch, 3 * n_blocks + 40))),
        base=jnp.asarray(base, jnp.int32),
        frac=jnp.asarray(rng.random(batch)),
    )
    # A state in the middle of slipping: offsets of a tenth of a site, velocities ~ the driver's,
    # about the static compression of the chain's ends by the literal free ends' pull (without
    # it their end blocks would travel ~1.3 sites, out of the kernel's window, forcing a rerun).
    carry = Carry(
        jnp.asarray(
            rng.normal(0.0, 0.1, (batch, n_blocks))
            + _end_compression(boundary, n_blocks, float(params.s1), float(params.s2))
        ),
        jnp.asarray(rng.normal(0.0, 0.05, (batch, n_blocks))),
    )
    field = ChainField(boundary, m)
    stepping = Stepping(
        RK4(), diffrax.ConstantStepSize(), jnp.asarray(0.0002 / 0.015), sample_every, 10**6
    )
    return field, stepping, carry, frame


def _assert_outputs_close(a, b, atol):
    for name in ("u_samples", "dx_samples", "u_min", "u_max"):
        np.testing.assert_allclose(
            getattr(a, name), getattr(b, name), rtol=0, atol=atol, err_msg=name
        )
    np.testing.assert_allclose(a.carry.u, b.carry.u, rtol=0, atol=atol)
    np.testing.assert_allclose(a.carry.w, b.carry.w, rtol=0, atol=atol)
    np.testing.assert_array_equal(a.n_steps, b.n_steps)


@pytest.mark.parametrize(
    "boundary, d, every, solver",
    [
        (Free(), 50.0, 1, RK4()),
        (Periodic(), 50.0, 1, RK4()),
        (FreeLiteral(), 50.0, 1, RK4()),
        (Free(), 8.0, 1, RK4()),
        (Free(), 50.0, 3, RK4()),
        # The kernel's other forms: a sequential tableau other than RK4; a tableau whose stages
        # use several earlier ones, and a boundary without ghost rows (both stacked).
        (Periodic(), 50.0, 1, diffrax.Midpoint()),
        (Free(), 50.0, 1, diffrax.Tsit5()),
        (_NextNearest(), 50.0, 1, RK4()),
    ],
)
@pytest.mark.parametrize("bits", [128, 256])
def test_blocks_major_kernel_equals_vmapped_path(
    boundary, d, every, solver, bits, rng, monkeypatch
):
    # 32 chains on one device: the blocks-major kernel applies (>= 16 chains per device). At
    # 128 bits it steps sequentially where it can (`steps_sequentially`), else stacked.
    monkeypatch.setattr(_jax_configuration, "vector_bits", lambda: bits)
    field, stepping, carry, frame = _chunk_inputs(rng, 32, 12, boundary, d, every)
    stepping = dataclasses.replace(stepping, solver=solver)
    sequential = bits == 128 and is_sequential(solver.tableau)
    sequential = sequential and not isinstance(boundary, _NextNearest)
    assert _blocks_major.steps_sequentially(field, stepping, 12) == sequential
    assert _blocks_major.applies(stepping, 32, 1, 12)
    n_before = len(_chunk.WINDOW_RERUNS)
    fast = advance(field, stepping, carry, frame, 600 // every, True, 1)
    assert len(_chunk.WINDOW_RERUNS) == n_before, "no chunk should have needed a rerun"
    assert fast.window_ok is not None and np.all(np.asarray(fast.window_ok) == 1)
    plain = _advance_vmapped(field, stepping, carry, frame, 600 // every, True, 1)
    assert plain.window_ok is None
    # Same arithmetic; only fused multiply-adds may differ (last bits), over 600 steps.
    _assert_outputs_close(fast, plain, atol=1e-12)
    moved = np.abs(np.asarray(plain.carry.u) - np.asarray(carry.u)).max()
    assert moved > 0.05, "the chains should have moved (a test of a resting state proves little)"


@pytest.mark.parametrize("boundary", [Free(), Periodic(), FreeLiteral()])
@pytest.mark.parametrize("whole, bits", [(True, 256), (True, 128), (False, 128)])
def test_single_chain_kernel_equals_vmapped_path(boundary, whole, bits, rng, monkeypatch):
    # One chain on one device: blocks-major, with shifted slices when the loop is compiled whole
    # and the Laplacian as a matrix product otherwise (plus the constant end pull of the literal
    # free ends, which no matrix holds).
    monkeypatch.setattr(_jax_configuration, "whole_loops", lambda: whole)
    monkeypatch.setattr(_jax_configuration, "vector_bits", lambda: bits)
    field, stepping, carry, frame = _chunk_inputs(rng, 1, 20, boundary)
    assert _blocks_major.kernel_field(field, 1, 1).matrix_laplacian == (not whole)
    kernel = _blocks_major.kernel_field(field, 1, 1)
    assert _blocks_major.steps_sequentially(kernel, stepping, 20) == (whole and bits == 128)
    assert _blocks_major.applies(stepping, 1, 1, 20)
    np.testing.assert_array_equal(
        boundary.laplacian_matrix(20) @ np.arange(20.0) ** 2,
        boundary.laplacian(jnp.arange(20.0) ** 2),
    )
    n_before = len(_chunk.WINDOW_RERUNS)
    fast = advance(field, stepping, carry, frame, 2000, True, 1)
    assert len(_chunk.WINDOW_RERUNS) == n_before
    assert fast.window_ok is not None
    plain = _advance_vmapped(field, stepping, carry, frame, 2000, True, 1)
    _assert_outputs_close(fast, plain, atol=1e-12)


def test_chunk_whose_block_leaves_the_window_is_rerun(rng, monkeypatch):
    field, stepping, carry, frame = _chunk_inputs(rng, 16, 10, Free())
    # A stage margin of 10 sites puts every block "outside" its window: every chain must be
    # rerun on the vmapped path, whose result is then returned unchanged.
    monkeypatch.setattr(_blocks_major, "STAGE_MARGIN", 10.0)
    n_before = len(_chunk.WINDOW_RERUNS)
    out = advance(field, stepping, carry, frame, 200, True, 1)
    assert _chunk.WINDOW_RERUNS[n_before:] == [16]
    plain = _advance_vmapped(field, stepping, carry, frame, 200, True, 1)
    _assert_outputs_close(out, plain, atol=0)


def test_blocks_stuck_in_their_wells_while_the_driver_travels_stay_on_the_kernel(rng):
    # Deep wells hold every block while the driver moves 1.6 sites in one chunk: u falls by as
    # much, yet no block leaves its window. The check is on the position the wells are looked up
    # at (u + v tau), so the chunk is not rerun (a check on min u rejected it).
    field, stepping, carry, frame = _chunk_inputs(rng, 1, 10, Free())
    frame = Frame(
        params=jaxslip.Params(
            s1=frame.params.s1,
            s2=frame.params.s2,
            k=jnp.full(1, 5000.0),
            d=frame.params.d,
            v=frame.params.v,
            gamma=frame.params.gamma,
        ),
        depths=jnp.ones_like(frame.depths),
        base=frame.base,
        frac=frame.frac,
    )
    carry = Carry(jnp.zeros((1, 10)) - frame.frac[:, None], jnp.zeros((1, 10)))  # at rest
    n_before = len(_chunk.WINDOW_RERUNS)
    out = advance(field, stepping, carry, frame, 8192, True, 1)
    assert len(_chunk.WINDOW_RERUNS) == n_before, "no block left its window"
    fell = np.asarray(out.u_min - carry.u).min()
    assert fell < -1.5, f"u should fall with the driver's travel (fell {fell:.2f} sites)"
    q = (
        np.asarray(out.u_samples)[0]
        + float(frame.params.v[0]) * float(stepping.dt) * np.arange(1, 8193)[:, None]
    )
    assert np.ptp(q) < 0.2, "the blocks should have stayed in their wells"
    _assert_outputs_close(
        out, _advance_vmapped(field, stepping, carry, frame, 8192, True, 1), atol=1e-12
    )


def test_block_that_travels_out_of_its_window_is_caught(rng):
    # Blocks launched at 30 sites per time unit (damped at gamma = 3: about 10 sites of travel):
    # the check must see it, and the chunk comes from the vmapped path.
    field, stepping, carry, frame = _chunk_inputs(rng, 16, 10, Free())
    carry = Carry(carry.u, carry.w + 30.0)
    n_before = len(_chunk.WINDOW_RERUNS)
    out = advance(field, stepping, carry, frame, 600, True, 1)
    assert _chunk.WINDOW_RERUNS[n_before:] == [16]
    assert np.asarray(out.u_max - carry.u).max() > 3.0
    _assert_outputs_close(
        out, _advance_vmapped(field, stepping, carry, frame, 600, True, 1), atol=0
    )


@pytest.mark.parametrize("whole", [True, False])
def test_narrow_batches_and_adaptive_steps_use_the_vmapped_path(whole, monkeypatch):
    monkeypatch.setattr(_jax_configuration, "whole_loops", lambda: whole)
    fewest = _blocks_major.min_chains_per_device()
    assert fewest == (4 if whole else 16)
    stepping = Stepping(RK4(), diffrax.ConstantStepSize(), jnp.asarray(0.01), 1, 10)
    assert not _blocks_major.applies(stepping, fewest - 1, 1, 50)
    assert _blocks_major.applies(stepping, fewest, 1, 50)
    assert not _blocks_major.applies(stepping, 4 * (fewest - 1), 4, 50)
    assert _blocks_major.applies(stepping, 1, 1, 50)  # one chain
    # As a sequence of kernels, one chain's Laplacian is an (N, N) product up to N = 128.
    assert _blocks_major.applies(stepping, 1, 1, 129) == whole
    adaptive = Stepping(
        diffrax.Tsit5(), diffrax.PIDController(rtol=1e-6, atol=1e-8), jnp.asarray(0.01), 1, 10
    )
    assert not _blocks_major.applies(adaptive, 64, 1, 50)
    implicit = Stepping(diffrax.Euler(), diffrax.ConstantStepSize(), jnp.asarray(0.01), 1, 10)
    assert not _blocks_major.applies(implicit, 64, 1, 50)


def _host_summary(dx, threshold):
    """The slip summary in plain NumPy loops: bits per row, and per slipping point the sum of dx
    along its run in time so far (0 where not slipping)."""
    n_chains, n_rows, n_blocks = dx.shape
    words = np.zeros((n_chains, n_rows, -(-n_blocks // 64)), np.uint64)
    sums = np.zeros_like(dx)
    for b in range(n_chains):
        for i in range(n_blocks):
            total = 0.0
            for t in range(n_rows):
                if dx[b, t, i] > threshold[b]:
                    words[b, t, i // 64] |= np.uint64(1) << np.uint64(i % 64)
                    total += dx[b, t, i]
                else:
                    total = 0.0
                sums[b, t, i] = total
    return words, sums


@pytest.mark.parametrize(
    "batch, n_blocks, path",
    [(32, 12, "blocks-major"), (1, 20, "one chain"), (3, 70, "vmapped"), (2, 9, "adaptive")],
)
def test_slip_summary_on_the_device_gives_the_same_events(batch, n_blocks, path, rng):
    # Each integration path records the slip summary (collect="runs") of the displacements it
    # would otherwise return; the host detector reading it finds the same events as from the
    # displacements themselves. 70 blocks take two words per row.
    field, stepping, carry, frame = _chunk_inputs(rng, batch, n_blocks, Free())
    if path == "adaptive":
        stepping = Stepping(
            diffrax.Tsit5(),
            diffrax.PIDController(rtol=1e-8, atol=1e-10),
            jnp.asarray(0.01),
            1,
            100_000,
        )
    dx_out = advance(field, stepping, carry, frame, 400, "dx", 1)
    dx = np.asarray(dx_out.dx_samples)
    # A threshold per chain at the 80th percentile of its displacements: many runs and gaps.
    threshold = np.quantile(dx.reshape(batch, -1), 0.8, axis=1)
    frame = Frame(
        params=frame.params,
        depths=frame.depths,
        base=frame.base,
        frac=frame.frac,
        threshold=jnp.asarray(threshold),
    )
    out = advance(field, stepping, carry, frame, 400, "runs", 1)
    assert out.dx_samples is None and out.u_samples is None
    assert (out.window_ok is not None) == (path in ("blocks-major", "one chain"))
    words, sums = _host_summary(dx, threshold)
    np.testing.assert_array_equal(np.asarray(out.slip_words), words)
    np.testing.assert_allclose(np.asarray(out.run_sums), sums, rtol=1e-13, atol=0)

    def events(push):
        detector = jaxslip.EnsembleEventDetector(batch, n_blocks)
        found = [push(detector), detector.finish()]
        return (
            jaxslip.Events.concatenate([e for e, _ in found]),
            np.concatenate([m for _, m in found]),
        )

    want, want_member = events(lambda det: det.push(dx, threshold))
    got, got_member = events(lambda det: det.push_summary(out.slip_words, out.run_sums))
    assert len(want) > 10 * batch
    np.testing.assert_array_equal(got_member, want_member)
    for name in ("step_start", "duration", "first_block", "last_block", "n_blocks", "n_points"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), name)
    np.testing.assert_allclose(got.moment, want.moment, rtol=1e-12)
    if batch > 2:
        # The run sums as consecutive groups of members read in place (the lanes' outputs, the
        # last one with a padding member beyond the batch): the same events, moments included.
        sums = np.asarray(out.run_sums)
        groups = [sums[:2], np.concatenate([sums[2:], sums[-1:]])]
        split, split_member = events(lambda det: det.push_summary(out.slip_words, groups))
        np.testing.assert_array_equal(split_member, got_member)
        np.testing.assert_array_equal(split.moment, got.moment)
        np.testing.assert_array_equal(split.step_start, got.step_start)


_RUN_EVENTS = """
import json, sys
import numpy as np
import jaxslip
from jaxslip import _jax_configuration
out = {"whole": _jax_configuration.whole_loops()}
for batch in (1, 8):
    run = jaxslip.simulate(steps=20000, burn_steps=2000, realizations=batch, seed=3)
    out[batch] = [run.events.step_start.tolist(), run.member.tolist(),
                  run.events.moment.tolist(), run.final_positions.ravel().tolist()]
print(json.dumps(out))
"""


def _events_in_subprocess(whole: str) -> dict:
    env = dict(os.environ, JAXSLIP_WHOLE_LOOPS=whole)
    env.pop("XLA_FLAGS", None)
    done = subprocess.run(
        [sys.executable, "-c", _RUN_EVENTS],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
        check=True,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_loops_compiled_whole_give_the_same_runs_as_a_sequence_of_kernels():
    # The same runs (one chain, and a batch of 8 on both devices) with XLA's default loop
    # compilation and with loops compiled whole: each picks its own kernels (matrix Laplacian or
    # shifted slices; blocks-major or vmapped for 4 chains per device), and the events and the
    # final state agree (up to fused multiply-adds in the last bits of positions).
    whole, kernels = _events_in_subprocess("1"), _events_in_subprocess("0")
    assert whole["whole"] is True and kernels["whole"] is False
    for batch in ("1", "8"):
        start, member, moment, final = whole[batch]
        start0, member0, moment0, final0 = kernels[batch]
        assert len(start) > 20 * int(batch)
        assert start == start0 and member == member0
        np.testing.assert_allclose(moment, moment0, rtol=1e-9)
        np.testing.assert_allclose(final, final0, rtol=0, atol=1e-9)


def test_whole_loop_flag_is_added_to_xla_flags_and_checked():
    option = f"{_jax_configuration.LOOP_OPTION}={_jax_configuration.LOOP_BYTES}"
    assert _jax_configuration.with_whole_loops("") == f"--xla_backend_extra_options={option}"
    assert (
        _jax_configuration.with_whole_loops("--xla_cpu_enable_fast_math=false")
        == f"--xla_cpu_enable_fast_math=false --xla_backend_extra_options={option}"
    )
    # Other backend options are kept; a threshold the user set is left alone.
    assert (
        _jax_configuration.with_whole_loops("--xla_backend_extra_options=a=1 --b")
        == f"--xla_backend_extra_options=a=1,{option} --b"
    )
    mine = f"--xla_backend_extra_options={_jax_configuration.LOOP_OPTION}=5"
    assert _jax_configuration.with_whole_loops(mine) == mine
    env = dict(os.environ, JAXSLIP_WHOLE_LOOPS="yes")
    done = subprocess.run(
        [sys.executable, "-c", "import jaxslip"],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert done.returncode != 0 and "JAXSLIP_WHOLE_LOOPS='yes' must be 1" in done.stderr
