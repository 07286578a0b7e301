"""The integrator: measured convergence orders, the tableau fast path against diffrax's own step,
vmap against a Python loop, no retracing, and chunking."""

import dataclasses
import os

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxslip
from conftest import unregister_duration_listener
import jaxslip._integration._chunk
from jaxslip._integration import has_tableau_fast_path, tableau_step
from jaxslip._model import ChainField, Frame
from jaxslip._simulation._layout import chunk_layout

N_BLOCKS = 6
HORIZON = 1.0
CHECKPOINTS = 20


class UWField(eqx.Module):
    """`(u, w) -> (w, u'')` over `ChainField.acceleration` (a tuple state for test-side stepping,
    independent of how the integrator packs its state)."""

    field: ChainField

    def __call__(self, tau, y, frame):
        u, w = y
        return w, self.field.acceleration(tau, u, w, frame)


@eqx.filter_jit
def checkpoint_states(field, solver, y0, frame, h, steps_between, n_checkpoints: int):
    """Constant steps of `solver`'s tableau through `tableau_step`, the state every
    `steps_between` steps (h and steps_between are traced: one compilation per solver)."""

    def segment(y, c):
        def one(s, y):
            return tableau_step(solver.tableau, field, (c * steps_between + s) * h, y, frame, h)

        y = jax.lax.fori_loop(0, steps_between, one, y)
        return y, y

    _, ys = jax.lax.scan(segment, y0, jnp.arange(n_checkpoints))
    return jnp.concatenate(ys, axis=-1)  # (checkpoints, 2N): u then w


@pytest.fixture(scope="module")
def k250_problem():
    """Standard parameters (k = 250): blocks start at rest up to 0.2 off their wells' bottoms."""
    rng = np.random.default_rng(20240611)
    depths = rng.random(N_BLOCKS + 20)
    u0 = rng.uniform(-0.2, 0.2, N_BLOCKS)
    frame = Frame(
        params=jaxslip.Params.standard(),
        depths=jnp.asarray(depths),
        base=jnp.arange(1, N_BLOCKS + 1, dtype=jnp.int32),
        frac=jnp.asarray(0.0),
    )
    field = UWField(ChainField(jaxslip.Free(), 1))
    y0 = (jnp.asarray(u0), jnp.full(N_BLOCKS, -0.015))  # at rest: w = x' - v = -v
    return field, y0, frame, depths, u0


def run_steps(problem, solver, n_steps):
    field, y0, frame, *_ = problem
    h = HORIZON / n_steps
    return np.asarray(
        checkpoint_states(
            field,
            solver,
            y0,
            frame,
            jnp.asarray(h),
            jnp.asarray(n_steps // CHECKPOINTS),
            CHECKPOINTS,
        )
    )


@pytest.fixture(scope="module")
def reference_states(k250_problem):
    # Tsit5 at h = 1/6400 (omega h = 0.0035): its error is ~1e-17, below the rounding floor.
    return run_steps(k250_problem, diffrax.Tsit5(), 6400)


# Steps per unit time for each solver: errors from ~1e-3 down to ~1e-13, in the asymptotic
# range and above rounding. The error is the largest deviation over 20 checkpoints (a final-time
# error alone can cancel and make single slopes noisy).
ORDER_CASES = [
    (jaxslip.RK4(), 4, [40, 80, 160, 320], 0.3),
    (diffrax.Heun(), 2, [100, 200, 400, 800], 0.2),
    (diffrax.Midpoint(), 2, [100, 200, 400, 800], 0.2),
    # Tsit5's fifth-order error constant is small, so sixth-order terms still show at these
    # steps (measured slopes 5.1-5.3 for several seeds): a window of 0.4 around 5.
    (diffrax.Tsit5(), 5, [200, 400, 800, 1600], 0.4),
]


@pytest.mark.parametrize(
    "solver,order,steps,tolerance",
    ORDER_CASES,
    ids=lambda v: type(v).__name__ if isinstance(v, diffrax.AbstractSolver) else None,
)
def test_measured_convergence_order(
    k250_problem, reference_states, solver, order, steps, tolerance
):
    assert has_tableau_fast_path(solver)  # what the integrator uses for constant steps
    errors = [np.max(np.abs(run_steps(k250_problem, solver, n) - reference_states)) for n in steps]
    slope = np.polyfit(np.log(HORIZON / np.asarray(steps)), np.log(errors), 1)[0]
    assert abs(slope - order) < tolerance, (errors, slope)
    assert errors[-1] > 1e-14  # the finest step is still above the rounding floor


@pytest.mark.parametrize(
    "solver",
    [jaxslip.RK4(), diffrax.Heun(), diffrax.Midpoint(), diffrax.Tsit5()],
    ids=lambda s: type(s).__name__,
)
def test_integrator_fast_path_follows_the_tableau(k250_problem, solver):
    # `simulate` with this solver gives the same trajectory as the tableau stepped above (which
    # showed the solver's order): the integrator does not quietly run another method.
    _, _, _, depths, u0 = k250_problem
    n_steps = 400
    x0 = np.arange(1, N_BLOCKS + 1) + u0
    run = jaxslip.simulate(
        chain=jaxslip.Chain(N_BLOCKS, jaxslip.Free(), jaxslip.Given(x0)),
        potential=jaxslip.Potential(depths),
        steps=n_steps,
        burn_steps=0,
        seed=0,
        save_positions=True,
        integrator=jaxslip.Integrator(solver=solver, dt=HORIZON / n_steps),
    )
    states = run_steps(k250_problem, solver, n_steps)
    every = n_steps // CHECKPOINTS
    t = HORIZON * np.arange(1, CHECKPOINTS + 1) / CHECKPOINTS
    expected = np.arange(1, N_BLOCKS + 1) + states[:, :N_BLOCKS] + 0.015 * t[:, None]
    assert np.max(np.abs(run.positions[every::every] - expected)) < 1e-12


@pytest.mark.parametrize(
    "solver", [jaxslip.RK4(), diffrax.Tsit5(), diffrax.Dopri5()], ids=lambda s: type(s).__name__
)
def test_tableau_step_equals_diffrax_step(solver, rng):
    n_blocks = 8
    depths = rng.random(n_blocks + 20)
    frame = Frame(
        params=jaxslip.Params.standard(),
        depths=jnp.asarray(depths),
        base=jnp.arange(1, n_blocks + 1, dtype=jnp.int32) + 3,
        frac=jnp.asarray(0.37),
    )
    field = UWField(ChainField(jaxslip.Periodic(), 1))
    y0 = (jnp.asarray(rng.uniform(-0.4, 0.4, n_blocks)), jnp.asarray(rng.normal(0, 1, n_blocks)))
    tau, h = jnp.asarray(0.8), jnp.asarray(0.02)
    term = diffrax.ODETerm(field)
    state = solver.init(term, tau, tau + h, y0, frame)
    expected, *_ = solver.step(term, tau, tau + h, y0, frame, state, made_jump=False)
    got = tableau_step(solver.tableau, field, tau, y0, frame, h)
    for a, b in zip(got, expected):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-13)
    # The step moved the state by far more than the tolerance.
    assert np.max(np.abs(np.asarray(got[1]) - np.asarray(y0[1]))) > 1e-2


# ------------------------------------------------------------------------ vmap equals a loop


def event_fields(events):
    return {f.name: np.asarray(getattr(events, f.name)) for f in dataclasses.fields(events)}


def assert_same_events(a, b):
    """Equal events: every integer field exactly, the moments to rounding."""
    fa, fb = event_fields(a), event_fields(b)
    assert fa.keys() == fb.keys()
    assert len(a) > 0
    for name in fa:
        assert fa[name].shape == fb[name].shape, name
        if np.issubdtype(fa[name].dtype, np.integer):
            np.testing.assert_array_equal(fa[name], fb[name], err_msg=name)
        else:
            # Same arithmetic, but XLA may fuse a vmapped or re-chunked program differently:
            # the moments agree to the last few bits (measured 4e-16), not always bit for bit.
            np.testing.assert_allclose(fa[name], fb[name], rtol=1e-12, atol=1e-14, err_msg=name)


def single_run(params, depths, offsets, steps, boundary):
    n_blocks = len(offsets)
    x0 = np.arange(1, n_blocks + 1) + offsets
    return jaxslip.simulate(
        params,
        jaxslip.Chain(n_blocks, boundary, jaxslip.Given(x0)),
        potential=jaxslip.Potential(depths),
        steps=steps,
        burn_steps=0,
        seed=0,
    )


def test_realizations_batch_equals_loop(rng):
    # Three realizations on the suite's two CPU devices (conftest sets JAXSLIP_CPU_DEVICES=2,
    # whatever the machine's core count): the batch is padded to four, which must not leak.
    devices = jax.local_device_count()
    assert devices == int(os.environ["JAXSLIP_CPU_DEVICES"])
    n_blocks, steps = 8, 3000
    depths = rng.random((3, 40))
    chain = jaxslip.Chain(n_blocks, jaxslip.Free(), jaxslip.RandomOffsets(0.1))
    batch = jaxslip.simulate(
        chain=chain, potential=jaxslip.Potential(depths), steps=steps, burn_steps=0, seed=5
    )
    assert batch.plan.batch == 3
    if devices == 2:
        assert chunk_layout(batch.plan).n_padded == 4  # one padding member was integrated
    for b in range(3):
        single = single_run(None, depths[b], batch.plan.initial_offsets[b], steps, jaxslip.Free())
        assert_same_events(batch.events_of(b), single.events)
        np.testing.assert_allclose(
            batch.final_positions[b], single.final_positions[0], rtol=0, atol=1e-12
        )
    # The members really differ (different potentials): the comparison is not of one run.
    assert not np.allclose(batch.final_positions[0], batch.final_positions[1], atol=1e-6)


def test_parameter_batch_equals_loop(rng):
    # Two values of k times three realizations: member = param_index * 3 + realization.
    n_blocks, steps, ks = 8, 3000, [200.0, 300.0]
    depths = rng.random((3, 40))
    params = jaxslip.Params(k=np.array(ks))
    chain = jaxslip.Chain(n_blocks, jaxslip.Periodic(), jaxslip.RandomOffsets(0.1))
    batch = jaxslip.simulate(
        params, chain, potential=jaxslip.Potential(depths), steps=steps, burn_steps=0, seed=7
    )
    assert batch.plan.batch == 6
    for p, k in enumerate(ks):
        for r in range(3):
            member = p * 3 + r
            single = single_run(
                jaxslip.Params(k=k),
                depths[r],
                batch.plan.initial_offsets[r],
                steps,
                jaxslip.Periodic(),
            )
            assert_same_events(batch.events_of(member), single.events)
            np.testing.assert_allclose(
                batch.final_positions[member], single.final_positions[0], rtol=0, atol=1e-12
            )
    assert not np.allclose(batch.final_positions[0], batch.final_positions[3], atol=1e-6)


def test_wide_batch_on_blocks_major_kernel_equals_loop(monkeypatch):
    # 32 realizations on two devices: 16 chains per device, so the batch runs on the blocks-major
    # kernel (_blocks_major.py), while each member alone is made to run on the vmapped path.
    # Their arithmetic differs only in fused multiply-adds; over 4000 steps (measured: over 50000
    # steps of N = 50 too) the positions agree to ~1e-14 and the events are the same.
    from jaxslip._integration import _blocks_major, _chunk

    calls = []
    real = _blocks_major.advance_blocks_major

    def counted(*args, **kwargs):
        calls.append(args[2].u.shape[0])  # chains in the chunk
        return real(*args, **kwargs)

    monkeypatch.setattr(_blocks_major, "advance_blocks_major", counted)
    n_blocks, steps = 12, 4000
    chain = jaxslip.Chain(n_blocks, jaxslip.Free(), jaxslip.RandomOffsets(0.1))
    reruns = len(_chunk.WINDOW_RERUNS)
    batch = jaxslip.simulate(chain=chain, steps=steps, burn_steps=0, realizations=32, seed=11)
    assert calls and all(width >= 16 for width in calls), "the kernel should have run"
    assert len(_chunk.WINDOW_RERUNS) == reruns, "the kernel should not have fallen back"
    calls.clear()
    monkeypatch.setattr(_blocks_major, "applies", lambda *args: False)
    for b in (0, 13, 31):
        single = single_run(
            None, batch.plan.depths[b], batch.plan.initial_offsets[b], steps, jaxslip.Free()
        )
        assert_same_events(batch.events_of(b), single.events)
        np.testing.assert_allclose(
            batch.final_positions[b], single.final_positions[0], rtol=0, atol=1e-11
        )
    assert not calls  # the single runs took the vmapped path


# ------------------------------------------------------------------------------ no retracing


@pytest.mark.parametrize("kernel", ["blocks-major", "vmapped"])
def test_second_call_does_not_retrace(monkeypatch, kernel):
    # `advance` traces its kernel once per compilation (a single chain runs on the blocks-major
    # kernel; an adaptive-ready solver path, forced here by ruling the kernel out, on the vmapped
    # one). The process's jit caches are cleared first, so the first call must trace whatever
    # other tests ran before in this process; a second call with new data (seed, dt: the step is
    # an array leaf) or a new run length (a runtime count of samples in a chunk of fixed length)
    # must not; a new chunk length (static) must, which shows the counter sees a retrace.
    jax.clear_caches()
    if kernel == "vmapped":
        monkeypatch.setattr(jaxslip._integration._blocks_major, "applies", lambda *args: False)
        module, name = jaxslip._integration._chunk, "_advance_one"
    else:
        module, name = jaxslip._integration._blocks_major, "_kernel"
    limited = eqx.debug.assert_max_traces(getattr(module, name), max_traces=1)
    monkeypatch.setattr(module, name, limited)
    chain = jaxslip.Chain(7, jaxslip.Free(), jaxslip.RandomOffsets(0.1))
    compiles = []

    def listener(event, duration, **kwargs):
        if event == "/jax/core/compile/backend_compile_duration":
            compiles.append(event)

    first = jaxslip.simulate(chain=chain, steps=2000, burn_steps=0, seed=1)
    assert eqx.debug.get_num_traces(limited) == 1
    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        second = jaxslip.simulate(
            chain=chain, steps=2000, burn_steps=0, seed=2, integrator=jaxslip.Integrator(dt=0.01)
        )
    finally:
        unregister_duration_listener(listener)
    assert eqx.debug.get_num_traces(limited) == 1
    assert compiles == []  # nothing at all was compiled again
    assert not np.allclose(first.final_positions, second.final_positions)
    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        third = jaxslip.simulate(chain=chain, steps=1234, burn_steps=0, seed=2)
    finally:
        unregister_duration_listener(listener)
    assert eqx.debug.get_num_traces(limited) == 1 and compiles == []
    assert third.n_solver_steps.tolist() == [1234]
    with pytest.raises(RuntimeError, match="can only be traced 1 times"):
        jaxslip.simulate(
            chain=chain,
            steps=1000,
            burn_steps=0,
            seed=2,
            integrator=jaxslip.Integrator(chunk_samples=300),
        )


# --------------------------------------------------------------------------------- chunking


@pytest.mark.parametrize(
    "boundary",
    [jaxslip.Free(), jaxslip.Periodic(), jaxslip.FreeLiteral()],
    ids=["free", "periodic", "free-literal"],
)
def test_chunking_does_not_change_events(boundary, rng):
    # 97-sample chunks (burn-in 2 chunks, collection 30 chunks and a remainder of 90) against
    # one chunk each: the frame offsets, the carry and the event stitching across chunk
    # boundaries must leave the events unchanged.
    depths = rng.random(40)
    chain = jaxslip.Chain(8, boundary, jaxslip.RandomOffsets(0.1))
    runs = [
        jaxslip.simulate(
            chain=chain,
            potential=jaxslip.Potential(depths),
            steps=3000,
            burn_steps=194,
            seed=3,
            integrator=jaxslip.Integrator(chunk_samples=chunk),
        )
        for chunk in (97, 5000)
    ]
    assert_same_events(runs[0].events, runs[1].events)
    np.testing.assert_allclose(runs[0].final_positions, runs[1].final_positions, rtol=0, atol=1e-12)
    events = runs[1].events
    last = events.step_start + events.duration - 1
    # Some events straddle a chunk boundary of the chunked run, so the stitching is exercised.
    assert np.any(events.step_start // 97 != last // 97)
