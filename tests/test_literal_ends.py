"""The literal reading of the free ends (`jaxslip.FreeLiteral()`, issue 16): Eq. 5 with
x_0 = x_1 and x_{N+1} = x_N in absolute coordinates.

Reference values are written in absolute coordinates (the paper's form), independently of the
library's co-moving offsets u_i = x_i - i - v t, in which the literal ends are the natural-length
Laplacian plus a constant. The kernels (vmapped, blocks-major, one chain with the Laplacian as a
matrix) are compared with FreeLiteral in `tests/test_kernels.py`.
"""

import importlib.util
import math
import pathlib

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.ndimage
import xarray as xr
from scipy.integrate import cumulative_simpson

import jaxslip
from jaxslip._cli import main
from jaxslip._integration import RK4, tableau_step
from jaxslip._io import boundary_from_name
from jaxslip._model import ChainField, Frame

STANDARD = dict(s1=60.0, s2=20.0, k=250.0, d=50.0, v=0.015, gamma=3.0)
PAPER_DT = 0.0002 / 0.015
REFERENCE_FILE = pathlib.Path(__file__).parents[1] / "benchmarks" / "speed" / "reference_loop.py"


def make_frame(params: dict, depths, n_blocks, shift=0, frac=0.0):
    return Frame(
        params=jaxslip.Params(**params),
        depths=jnp.asarray(depths, float),
        base=jnp.arange(1, n_blocks + 1, dtype=jnp.int32) + shift,
        frac=jnp.asarray(frac, float),
    )


def literal_coupling(x):
    """x_{i+1} - 2 x_i + x_{i-1} with x_0 = x_1 and x_{N+1} = x_N (absolute positions)."""
    padded = np.concatenate([x[:1], x, x[-1:]])
    return padded[2:] - 2 * x + padded[:-2]


def brute_force(x, depths, k, d):
    """-k sum_l R_l (x - l) exp(-d (x - l)^2) over every site of the realization."""
    z = np.asarray(x, float)[..., None] - np.arange(len(depths))
    return -k * np.sum(depths * z * np.exp(-d * z * z), axis=-1)


def eq5(t, x, velocity, p, depths):
    """Paper Eq. 5 with the literal free ends, block by block in absolute coordinates."""
    site = np.arange(1, len(x) + 1)
    return (
        p["s1"] * literal_coupling(x)
        + p["s2"] * (p["v"] * t - (x - site))
        + brute_force(x, depths, p["k"], p["d"])
        - p["gamma"] * velocity
    )


# ------------------------------------------------------------------------------ the force law


@pytest.mark.parametrize("n_blocks", [2, 3, 7])
def test_force_at_rest_is_an_inward_pull_s1_on_the_end_blocks(n_blocks):
    # At rest at x_i = i (u = 0, x' = 0: w = -v) with the potential switched off (k = 0), the only
    # force is the literal ends' pull: +s1 on block 1, -s1 on block N, zero in the interior.
    p = dict(STANDARD, k=0.0, s1=37.0)
    frame = make_frame(p, np.ones(n_blocks + 20), n_blocks)
    u, w = jnp.zeros(n_blocks), jnp.full(n_blocks, -p["v"])
    expected = np.zeros(n_blocks)
    expected[0], expected[-1] = 37.0, -37.0
    np.testing.assert_array_equal(
        eq5(0.0, np.arange(1.0, n_blocks + 1), 0.0, p, np.ones(30)), expected
    )  # the reference formula says so too
    for matrix in (False, True):  # shifted slices, or the (N, N) matrix plus the constant
        field = ChainField(jaxslip.FreeLiteral(), 1, matrix_laplacian=matrix)
        np.testing.assert_array_equal(field.acceleration(0.0, u, w, frame), expected)
        free = ChainField(jaxslip.Free(), 1, matrix_laplacian=matrix)
        np.testing.assert_array_equal(free.acceleration(0.0, u, w, frame), 0.0)
    # Blocks-major layout (N, B): the constant broadcasts over the chains of the batch.
    boundary = jaxslip.FreeLiteral()
    u_batch = jnp.asarray(np.random.default_rng(0).normal(size=(n_blocks, 5)))
    coupling = boundary.laplacian(u_batch) + boundary.laplacian_offset(u_batch)
    x_batch = np.asarray(u_batch) + np.arange(1, n_blocks + 1)[:, None] + 0.3
    want = np.stack([literal_coupling(x_batch[:, b]) for b in range(5)], axis=1)
    np.testing.assert_allclose(coupling, want, rtol=0, atol=1e-13)
    assert jaxslip.Free().laplacian_offset(u_batch) is None
    assert jaxslip.Periodic().laplacian_offset(u_batch) is None


def test_three_blocks_by_hand():
    # s1 = 1, s2 = 2, gamma = 0.5, v = 0.1, u = (0.1, -0.2, 0.3), w = (0.1, 0, -0.1), k = 0, at
    # v t = 4 + 0.25 + 0.1 * 0.7 = 4.32: x = (5.42, 6.12, 7.62). Worked out on paper:
    # coupling (x2 - x1, x1 - 2 x2 + x3, x2 - x3) = (0.7, 0.8, -1.5); - s2 u = (-0.2, 0.4, -0.6);
    # - gamma x' = -0.5 (0.2, 0.1, 0.0).
    p = dict(s1=1.0, s2=2.0, k=0.0, d=50.0, v=0.1, gamma=0.5)
    u = jnp.array([0.1, -0.2, 0.3])
    w = jnp.array([0.1, 0.0, -0.1])
    frame = make_frame(p, np.ones(20), 3, shift=4, frac=0.25)
    got = ChainField(jaxslip.FreeLiteral(), 1).acceleration(0.7, u, w, frame)
    np.testing.assert_allclose(
        got, [0.7 - 0.2 - 0.1, 0.8 + 0.4 - 0.05, -1.5 - 0.6 - 0.0], rtol=0, atol=1e-14
    )


class _UWField(eqx.Module):
    field: ChainField

    def __call__(self, tau, y, frame):
        u, w = y
        return w, self.field.acceleration(tau, u, w, frame)


def test_one_rk4_step_of_three_blocks_in_absolute_coordinates():
    # One RK4 step of the full model (potential on, blocks near wells and between them) written
    # out in absolute positions, against the library's step in co-moving offsets.
    p = dict(s1=60.0, s2=20.0, k=40.0, d=5.0, v=0.015, gamma=3.0)
    shift, frac, tau, h = 6, 0.4, 2.0, 0.05
    u = np.array([-0.75, 0.1, 0.55])
    w = np.array([0.2, -0.3, 0.05])
    depths = np.linspace(0.1, 0.9, 20) ** 2
    t = shift + frac + p["v"] * tau  # v t, then t itself
    t = t / p["v"]
    x = np.arange(1, 4) + u + p["v"] * t
    vel = w + p["v"]
    f = lambda s, xs, vs: (vs, eq5(s, xs, vs, p, depths))  # noqa: E731
    k1 = f(t, x, vel)
    k2 = f(t + h / 2, x + h / 2 * k1[0], vel + h / 2 * k1[1])
    k3 = f(t + h / 2, x + h / 2 * k2[0], vel + h / 2 * k2[1])
    k4 = f(t + h, x + h * k3[0], vel + h * k3[1])
    x1 = x + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
    v1 = vel + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])

    frame = make_frame(p, depths, 3, shift=shift, frac=frac)
    field = _UWField(ChainField(jaxslip.FreeLiteral(), 3))
    u1, w1 = tableau_step(
        RK4.tableau,
        field,
        jnp.asarray(tau),
        (jnp.asarray(u), jnp.asarray(w)),
        frame,
        jnp.asarray(h),
    )
    np.testing.assert_allclose(
        np.asarray(u1) + np.arange(1, 4) + p["v"] * (t + h), x1, rtol=0, atol=1e-13
    )
    np.testing.assert_allclose(np.asarray(w1) + p["v"], v1, rtol=0, atol=1e-13)
    # The end rule matters at this size: natural-length ends move the end blocks differently.
    free = _UWField(ChainField(jaxslip.Free(), 3))
    u_free, _ = tableau_step(
        RK4.tableau, free, jnp.asarray(tau), (jnp.asarray(u), jnp.asarray(w)), frame, jnp.asarray(h)
    )
    assert np.abs(np.asarray(u_free) - np.asarray(u1))[[0, 2]].min() > 1e-2


# ----------------------------------------------------------------------------- energy budget


@eqx.filter_jit
def _rk4_states(field, y0, frame, h, n_steps: int):
    def body(y, s):
        y1 = tableau_step(RK4.tableau, field, s * h, y, frame, h)
        return y1, y1

    _, ys = jax.lax.scan(body, y0, jnp.arange(n_steps))
    return jax.tree.map(lambda a, b: jnp.concatenate([a[None], b]), y0, ys)


def _budget(u, w, h, depths, p, rest_length):
    """W - D - (E(t) - E(0)) with the chain springs' energy 0.5 s1 sum (x_{i+1} - x_i - l)^2:
    l = 0 is the literal ends' energy (its force on block 1 is s1 (x_2 - x_1)), l = 1 the
    natural-length ends'."""
    n_blocks = u.shape[1]
    t = h * np.arange(u.shape[0])
    x = np.arange(1, n_blocks + 1) + u + p["v"] * t[:, None]
    velocity = w + p["v"]
    bonds = np.diff(x, axis=1) - rest_length
    z = x[..., None] - np.arange(len(depths))
    potential = -(p["k"] / (2 * p["d"])) * np.sum(depths * np.exp(-p["d"] * z * z), axis=(1, 2))
    pulling = p["s2"] * (p["v"] * t[:, None] - (x - np.arange(1, n_blocks + 1)))
    energy = (
        0.5 * np.sum(velocity**2, axis=1)
        + 0.5 * p["s1"] * np.sum(bonds**2, axis=1)
        + 0.5 / p["s2"] * np.sum(pulling**2, axis=1)
        + potential
    )
    work = cumulative_simpson(p["v"] * np.sum(pulling, axis=1), x=t, initial=0.0)
    dissipated = cumulative_simpson(p["gamma"] * np.sum(velocity**2, axis=1), x=t, initial=0.0)
    return work - dissipated - (energy - energy[0]), dissipated[-1]


def test_energy_budget_with_literal_ends(rng):
    # Work of the drivers = dissipated + change of the stored energy, whose chain springs have
    # zero rest length (Eq. 5 read literally). The ends' pull moves the end blocks by most of a
    # site, so the end springs' energy is a large term; the budget of natural-length springs
    # (rest length 1) fails on the same trajectory.
    n_blocks, horizon = 8, 40.0
    depths = rng.random(n_blocks + 24)
    u0 = 0.5 + rng.uniform(-0.15, 0.15, n_blocks)
    frame = make_frame(STANDARD, depths, n_blocks)
    field = _UWField(ChainField(jaxslip.FreeLiteral(), 1))
    y0 = (jnp.asarray(u0), jnp.full(n_blocks, -STANDARD["v"]))
    worst = {}
    for h in (PAPER_DT, PAPER_DT / 2):
        u, w = map(
            np.asarray, _rk4_states(field, y0, frame, jnp.asarray(h), int(round(horizon / h)))
        )
        residual, dissipated = _budget(u, w, h, depths, STANDARD, rest_length=0.0)
        worst[h] = np.max(np.abs(residual)) / dissipated
        if h == PAPER_DT:
            states = (u, w)
    assert np.ptp(states[0][:, 0]) > 0.5  # the end block was pulled in by most of a site
    # RK4 and Simpson, both O(dt^4): about 16x smaller at half the step.
    assert worst[PAPER_DT] < 1e-4
    assert worst[PAPER_DT / 2] < worst[PAPER_DT] / 8
    residual, dissipated = _budget(*states, PAPER_DT, depths, STANDARD, rest_length=1.0)
    assert np.max(np.abs(residual)) / dissipated > 100 * worst[PAPER_DT]


# --------------------------------------------------------- the compressed ends (k = 0, static)


def test_driven_linear_chain_settles_into_the_compressed_state():
    # k = 0: after the transients (damped as exp(-gamma t / 2), e^-45 at t = 30) the chain moves
    # at v with x = x_s + v t, where (s1 A - s2) x_s = gamma v - s2 i and A is the absolute
    # Laplacian of the literal ends (rows (-1, 1), (1, -2, 1), ..., (1, -1); no constant).
    p = dict(STANDARD, k=0.0)
    n_blocks, steps = 30, 2250
    run = jaxslip.simulate(
        jaxslip.Params(**p),
        jaxslip.Chain(n_blocks, jaxslip.FreeLiteral()),
        steps=steps,
        burn_steps=0,
        seed=0,
    )
    lap = -2 * np.eye(n_blocks) + np.eye(n_blocks, k=1) + np.eye(n_blocks, k=-1)
    lap[0, 0] = lap[-1, -1] = -1.0
    site = np.arange(1, n_blocks + 1.0)
    static = np.linalg.solve(
        p["s1"] * lap - p["s2"] * np.eye(n_blocks), p["gamma"] * p["v"] - p["s2"] * site
    )
    t_end = steps * run.plan.dt
    np.testing.assert_allclose(run.final_positions[0] - p["v"] * t_end, static, rtol=0, atol=1e-9)
    # The numbers of the docstring of FreeLiteral: the compression decays as r^(i-1) with
    # r + 1/r = 2 + s2/s1, and the end block sits s1 / (s1 (1 - r) + s2) = 1.30 sites inward.
    r = 1 + p["s2"] / (2 * p["s1"]) - math.sqrt((1 + p["s2"] / (2 * p["s1"])) ** 2 - 1)
    inward = p["s1"] / (p["s1"] * (1 - r) + p["s2"])
    offset = static - site + p["gamma"] * p["v"] / p["s2"]  # the interior lags by gamma v / s2
    assert offset[0] == pytest.approx(inward, abs=1e-6)  # up to the other end's r^29 ~ 7e-8
    assert inward == pytest.approx(1.30, abs=5e-3)
    assert offset[-1] == pytest.approx(-inward, abs=1e-6)
    assert offset[1] / offset[0] == pytest.approx(r, abs=1e-6)
    assert -1 / math.log(r) == pytest.approx(math.sqrt(p["s1"] / p["s2"]), rel=0.02)


# ------------------------------------------------------------- an independent implementation


@pytest.fixture(scope="module")
def reference_loop():
    """benchmarks/speed/reference_loop.py: plain numba RK4 in absolute coordinates."""
    spec = importlib.util.spec_from_file_location("reference_loop", REFERENCE_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_matches_numba_reference_with_literal_ends(reference_loop, rng):
    # Chunks with an integer shift after burn-in against the plain loop in absolute x: only
    # rounding separates them; the other end rule is 1e-1 or more away after 3000 steps.
    n_blocks, steps, burn_steps = 8, 3000, 1000
    depths = rng.random(40)
    x0 = np.arange(1, n_blocks + 1) + (rng.random(n_blocks) - 0.5) * 0.1
    run = jaxslip.simulate(
        chain=jaxslip.Chain(n_blocks, jaxslip.FreeLiteral(), jaxslip.Given(x0)),
        potential=jaxslip.Potential(depths),
        steps=steps,
        burn_steps=burn_steps,
        seed=0,
        save_positions=True,
    )
    args = (
        x0,
        np.zeros(n_blocks),
        depths,
        60.0,
        20.0,
        250.0,
        50.0,
        0.015,
        3.0,
        PAPER_DT,
        burn_steps + steps,
        0.0,
        False,
    )
    literal = reference_loop.rk4_trajectory(*args, True)[burn_steps:]
    natural = reference_loop.rk4_trajectory(*args)[burn_steps:]  # the default: natural length
    assert np.max(np.abs(run.positions - literal)) < 1e-9
    assert np.max(np.abs(run.positions - natural)) > 1e-1
    assert len(run.events) > 0


# -------------------------------------------------------------------- events, files, CLI, scans


def test_event_detector_treats_the_literal_ends_as_free():
    # The events of a run are the 4-connected clusters of its slip lattice without a wrap
    # between blocks 1 and N (scipy.ndimage.label), and steps on which both end blocks slip
    # (the literal ends pull both) are not linked.
    n_blocks = 8
    run = jaxslip.simulate(
        chain=jaxslip.Chain(n_blocks, jaxslip.FreeLiteral()),
        steps=6000,
        burn_steps=0,
        seed=7,
        save_positions=True,
    )
    dx = np.diff(run.positions, axis=0)
    threshold = 2 * 0.015 * run.plan.dt
    mask = dx > threshold
    labels, count = scipy.ndimage.label(mask)
    assert len(run.events) == count > 10
    moments = scipy.ndimage.sum_labels(dx, labels, np.arange(1, count + 1))
    np.testing.assert_allclose(np.sort(run.events.moment), np.sort(moments), rtol=1e-9)
    both_ends = mask[:, 0] & mask[:, -1] & (labels[:, 0] != labels[:, -1])
    assert both_ends.any()  # a wrap would have merged these clusters
    ring = jaxslip.detect_events(dx, threshold, periodic=True)
    assert len(ring) < count


def test_cli_results_file_and_replay(tmp_path, capsys):
    out = tmp_path / "literal.npz"
    argv = [
        "run",
        "--N",
        "8",
        "--steps",
        "3000",
        "--burn-steps",
        "500",
        "--realizations",
        "2",
        "--seed",
        "4",
        "--quiet",
        "--boundary",
        "free-literal",
    ]
    assert main([*argv, "--out", str(out)]) == 0
    assert "(free-literal ends)" in capsys.readouterr().out
    saved = jaxslip.load_run(out)
    assert saved.meta["boundary"] == "free-literal"
    assert isinstance(saved.plan().chain.boundary, jaxslip.FreeLiteral)
    again = jaxslip.replay(out)
    for name in ("step_start", "duration", "first_block", "last_block", "n_points"):
        np.testing.assert_array_equal(getattr(again.events, name), getattr(saved.events, name))
    np.testing.assert_array_equal(again.final_positions, saved.final_positions)
    api = jaxslip.simulate(
        chain=jaxslip.Chain(8, jaxslip.FreeLiteral()),
        steps=3000,
        burn_steps=500,
        realizations=2,
        seed=4,
    )
    np.testing.assert_array_equal(api.final_positions, saved.final_positions)
    natural = jaxslip.simulate(
        chain=jaxslip.Chain(8), steps=3000, burn_steps=500, realizations=2, seed=4
    )
    assert np.abs(natural.final_positions - saved.final_positions).max() > 0.1


def test_scan_with_literal_ends(tmp_path, capsys):
    out = tmp_path / "scan.nc"
    argv = [
        "scan",
        "--N",
        "8",
        "--steps",
        "3000",
        "--burn-steps",
        "500",
        "--n-bootstrap",
        "20",
        "--quiet",
        "--k",
        "250,320",
        "--realizations",
        "2",
        "--seed",
        "3",
        "--boundary",
        "free-literal",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    capsys.readouterr()
    with xr.open_dataset(out) as ds:
        assert '"free-literal"' in ds.attrs["settings"]
        for k in (250.0, 320.0):
            run = jaxslip.simulate(
                jaxslip.Params(k=k),
                jaxslip.Chain(8, jaxslip.FreeLiteral()),
                steps=3000,
                burn_steps=500,
                realizations=2,
                seed=3,
            )
            assert int(ds.n_events.sel(k=k)) == len(run.events)
            np.testing.assert_allclose(float(ds.mu_max.sel(k=k)), run.mu.max(), rtol=1e-12)


def test_unknown_boundary_name_lists_free_literal(capsys):
    assert main(["run", "--N", "8", "--steps", "10", "--boundary", "literal"]) == 2
    assert "free-literal" in capsys.readouterr().err
    with pytest.raises(ValueError, match="free, free-literal, periodic"):
        boundary_from_name("open")


# --------------------------------------------------------------------- the reproduction report


def _synthetic_curve(rng, b, label, realizations=6, per_realization=6000):
    """Small events with P ~ exp(-b mu) on [-6.5, -0.5] and big ones near mu = 2.5."""
    from jaxslip._events import Events
    from jaxslip._paper._curve import Curve

    mu, group = [], []
    for g in range(realizations):
        small = -6.5 - np.log1p(-rng.random(per_realization) * -np.expm1(-b * 6.0)) / b
        mu.append(np.concatenate([small, rng.normal(2.5, 0.15, per_realization // 20)]))
        group.append(np.full(mu[-1].size, g))
    mu, group = np.concatenate(mu), np.concatenate(group)
    n = mu.size
    events = Events(
        moment=np.exp(mu),
        step_start=np.arange(n),
        duration=np.full(n, 5),
        first_block=np.zeros(n),
        last_block=np.zeros(n),
        n_blocks=np.ones(n),
        n_points=np.full(n, 4),
    )
    return Curve(
        label=label,
        events=events,
        group=group,
        n_groups=realizations,
        cycle_steps=5000,
        cycles=40,
        params={},
    )


def test_sensitivity_and_claims_report_the_literal_ends(rng, monkeypatch):
    from jaxslip._paper import _report, _sensitivity

    # Fewer windows, estimators, local slopes and resamples than the report's.
    from jaxslip._paper import _magnitude_statistics

    monkeypatch.setattr(_magnitude_statistics, "N_BOOTSTRAP", 50)
    monkeypatch.setattr(
        _sensitivity, "WINDOWS", {"mode to -1 (default)": None, "[-4, -1]": (-4.0, -1.0)}
    )
    monkeypatch.setattr(
        _sensitivity,
        "ESTIMATORS",
        {"ML": ("maximum_likelihood", 0.25), "LS, bins 0.25": ("least_squares", 0.25)},
    )
    monkeypatch.setattr(_sensitivity, "LOCAL_CENTERS", (-4.0, -3.0))
    b = {
        "standard": 0.25,
        "k320_gamma5": 0.40,
        "standard_literal": 0.55,
        "k320_gamma5_literal": 0.45,
    }
    curves = {label: _synthetic_curve(rng, value, label) for label, value in b.items()}
    result = _sensitivity.sensitivity(curves)
    literal = _sensitivity.default_fit(result, _sensitivity.LITERAL_ENDS)
    # About 16,000 events per curve in the default window: standard errors of b ~0.007 (of a
    # shift ~0.01); the tolerances are 5 of them.
    assert literal.b_standard.value == pytest.approx(0.55, abs=0.035)
    assert literal.b_dissipative.value == pytest.approx(0.45, abs=0.035)
    rows = {
        c: (shift_std, shift_diss)
        for c, _, shift_std, shift_diss in _sensitivity.convention_shifts(result)
    }
    shift_std, shift_diss = rows[_sensitivity.LITERAL_ENDS]
    # A shift is a difference of two such b: error ~0.007 * sqrt(2) = 0.01, so 0.033 is 3.3 of
    # them (a correct code fails about once in a thousand seeds), and no shift at all (0.0 for
    # the dissipative set's 0.05) fails.
    assert shift_std.value == pytest.approx(0.30, abs=0.033)
    assert shift_diss.value == pytest.approx(0.05, abs=0.033)
    text = _sensitivity.render(result)
    assert f"| {_sensitivity.LITERAL_ENDS} | {literal.b_standard.format()} |" in text
    assert "lower at k=320, gamma=5, as in the paper" in _sensitivity.literal_ends_text(result)
    claims = {row.topic: row for row in _report.claim_rows(curves)}
    assert f"b = {literal.b_standard.format()}" in claims["b at the standard set"].explanation
    trend = claims["b at k=320, gamma=5 (stronger dissipation)"].explanation
    assert f"b = {literal.b_dissipative.format()}" in trend and "as in the paper" in trend
