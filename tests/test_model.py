"""Physics of the model itself: the vector field, the energy budget, the linear limit, the ring's
symmetry and the truncation of the well sum.

Trajectories with velocities come from the library's own pieces (`ChainField.acceleration`
stepped by `tableau_step` with the RK4 tableau); positions-only checks go through `simulate`.
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import cumulative_simpson
from scipy.linalg import expm

import jaxslip
from reference_clusters import scipy_clusters
from jaxslip._model import well_force
from jaxslip._integration import tableau_step
from jaxslip._model import ChainField, Frame

STANDARD = dict(s1=60.0, s2=20.0, k=250.0, d=50.0, v=0.015, gamma=3.0)
PAPER_DT = 0.0002 / 0.015


class UWField(eqx.Module):
    """`(u, w) -> (w, u'')` over `ChainField.acceleration`: a tuple state for test-side stepping
    that does not depend on how the integrator packs its state."""

    field: ChainField

    def __call__(self, tau, y, frame):
        u, w = y
        return w, self.field.acceleration(tau, u, w, frame)


@eqx.filter_jit
def rk4_states(field, y0, frame, h, n_steps: int):
    """(u, w) at every step 0..n_steps of the library's RK4 tableau."""
    tableau = jaxslip.RK4.tableau

    def body(y, s):
        y1 = tableau_step(tableau, field, s * h, y, frame, h)
        return y1, y1

    _, ys = jax.lax.scan(body, y0, jnp.arange(n_steps))
    return jax.tree.map(lambda a, b: jnp.concatenate([a[None], b]), y0, ys)


def make_frame(params: dict, depths, n_blocks, shift=0, frac=0.0):
    return Frame(
        params=jaxslip.Params(**params),
        depths=jnp.asarray(depths, float),
        base=jnp.arange(1, n_blocks + 1, dtype=jnp.int32) + shift,
        frac=jnp.asarray(frac, float),
    )


def brute_force(x, depths, k, d):
    """-k sum_l R_l (x - l) exp(-d (x - l)^2) over every site of the realization."""
    z = np.asarray(x, float)[..., None] - np.arange(len(depths))
    return -k * np.sum(depths * z * np.exp(-d * z * z), axis=-1)


# ------------------------------------------------------------------------------ energy budget


def energy_budget(u, w, h, depths, periodic, p):
    """Running residual W(t) - D(t) - (E(t) - E(0)) of paper Eq. 4-5, and D(T).

    W: work of the drivers on the pulling springs, int s2 v sum_i (v t - (x_i - i)) dt.
    D: viscous dissipation, int gamma sum_i x_i'^2 dt. E: kinetic + chain springs + pulling
    springs + G(x_i) with G(x) = -(k / 2d) sum_l R_l exp(-d (x - l)^2) over every site.
    """
    n_blocks = u.shape[1]
    t = h * np.arange(u.shape[0])
    x = np.arange(1, n_blocks + 1) + u + p["v"] * t[:, None]
    velocity = w + p["v"]
    bonds = np.diff(u, axis=1)  # x_{i+1} - x_i - 1: springs of rest length 1
    if periodic:
        bonds = np.concatenate([bonds, u[:, :1] - u[:, -1:]], axis=1)
    z = x[..., None] - np.arange(len(depths))
    potential = -(p["k"] / (2 * p["d"])) * np.sum(depths * np.exp(-p["d"] * z * z), axis=(1, 2))
    energy = (
        0.5 * np.sum(velocity**2, axis=1)
        + 0.5 * p["s1"] * np.sum(bonds**2, axis=1)
        + 0.5 * p["s2"] * np.sum(u**2, axis=1)
        + potential
    )
    work = cumulative_simpson(-p["s2"] * p["v"] * np.sum(u, axis=1), x=t, initial=0.0)
    dissipated = cumulative_simpson(p["gamma"] * np.sum(velocity**2, axis=1), x=t, initial=0.0)
    residual = work - dissipated - (energy - energy[0])
    return residual, dissipated[-1], np.ptp(potential)


@pytest.mark.parametrize("boundary", [jaxslip.Free(), jaxslip.Periodic()])
def test_energy_budget(boundary, rng):
    # Blocks start at rest between wells (G ~ 0), fall in (G changes by ~10, comparable to the
    # dissipated energy), are loaded and slip out again before t = 40: every term of the budget
    # matters, so a 1% error in any force constant moves the residual far above the tolerance.
    n_blocks, horizon = 8, 40.0
    depths = rng.random(n_blocks + 24)
    u0 = 0.5 + rng.uniform(-0.15, 0.15, n_blocks)
    frame = make_frame(STANDARD, depths, n_blocks)
    field = UWField(ChainField(boundary, 1))
    y0 = (jnp.asarray(u0), jnp.full(n_blocks, -STANDARD["v"]))  # at rest: w = x' - v
    periodic = boundary.periodic

    worst = {}
    for h in (PAPER_DT, PAPER_DT / 2):
        u, w = rk4_states(field, y0, frame, jnp.asarray(h), int(round(horizon / h)))
        u, w = np.asarray(u), np.asarray(w)
        residual, dissipated, potential_range = energy_budget(u, w, h, depths, periodic, STANDARD)
        worst[h] = np.max(np.abs(residual)) / dissipated
        if h == PAPER_DT:
            states = (u, w)
            assert potential_range > 0.1 * dissipated  # the potential term is not negligible
            assert np.ptp(u[-1] - u0) > 0.1  # and the blocks did move between wells
    # Measured: 2.5e-5 at the paper's dt, 1.6e-6 at half of it (RK4 and Simpson, both O(dt^4)).
    assert worst[PAPER_DT] < 1e-4
    assert worst[PAPER_DT / 2] < worst[PAPER_DT] / 8

    # The same bookkeeping with one force constant 1% off gives residuals of 2e-3 (k, s1) to
    # 1e-2 (gamma): the tolerance above separates a right force from a wrong one.
    u, w = states
    for name in ("k", "s1", "s2", "gamma"):
        wrong = dict(STANDARD, **{name: 1.01 * STANDARD[name]})
        residual, dissipated, _ = energy_budget(u, w, PAPER_DT, depths, periodic, wrong)
        assert np.max(np.abs(residual)) / dissipated > 5e-4, name


# ------------------------------------------------------------------ analytic linear chain (k = 0)


def exact_linear_positions(x0, p, periodic, dt, n_steps):
    """x(t_n) of the k = 0 chain from rest, by the matrix exponential of the affine system.

    State z = (x, x', t, 1): x'' = s1 (A x + c) + s2 (v t - x + i) - gamma x', where A is the
    Laplacian with the boundary's ends and c its constant part (rest length 1 springs).
    """
    n = len(x0)
    site = np.arange(1, n + 1.0)
    lap = -2 * np.eye(n) + np.eye(n, k=1) + np.eye(n, k=-1)
    c = np.zeros(n)
    if periodic:
        lap[0, -1] += 1
        lap[-1, 0] += 1
        c[0], c[-1] = -n, n  # x_0 = x_N - N, x_{N+1} = x_1 + N
    else:
        lap[0, 0] = lap[-1, -1] = -1
        c[0], c[-1] = -1.0, 1.0  # the one spring of an end block, at rest length 1
    m = np.zeros((2 * n + 2, 2 * n + 2))
    m[:n, n : 2 * n] = np.eye(n)
    m[n : 2 * n, :n] = p["s1"] * lap - p["s2"] * np.eye(n)
    m[n : 2 * n, n : 2 * n] = -p["gamma"] * np.eye(n)
    m[n : 2 * n, 2 * n] = p["s2"] * p["v"]
    m[n : 2 * n, 2 * n + 1] = p["s1"] * c + p["s2"] * site
    m[2 * n, 2 * n + 1] = 1.0
    z = np.concatenate([x0, np.zeros(n), [0.0, 1.0]])
    propagator = expm(m * dt)  # exact over one step; powers of it accumulate only rounding
    out = [z[:n]]
    for _ in range(n_steps):
        z = propagator @ z
        out.append(z[:n])
    return np.stack(out)


@pytest.mark.parametrize(
    "n_blocks,boundary",
    [(2, jaxslip.Free()), (5, jaxslip.Periodic()), (8, jaxslip.Free()), (8, jaxslip.Periodic())],
)
def test_linear_chain_matches_matrix_exponential(n_blocks, boundary, rng):
    # Random offsets (delta = 0.1) ring every mode, up to omega = sqrt(4 s1 + s2) = 16. At dt/8
    # RK4's own error is ~1e-10 over these 2000 steps; a 1e-3 error in any spring constant or
    # a wrong end rule would move the blocks by more than 1e-6.
    p = dict(STANDARD, k=0.0)
    dt, n_steps = PAPER_DT / 8, 2000
    x0 = np.arange(1, n_blocks + 1) + (rng.random(n_blocks) - 0.5) * 0.1
    run = jaxslip.simulate(
        jaxslip.Params(**p),
        jaxslip.Chain(n_blocks, boundary, jaxslip.Given(x0)),
        steps=n_steps,
        burn_steps=0,
        seed=0,
        integrator=jaxslip.Integrator(dt=dt),
        save_positions=True,
    )
    exact = exact_linear_positions(x0, p, boundary.periodic, dt, n_steps)
    assert run.positions.shape == exact.shape
    assert np.max(np.abs(run.positions - exact)) < 1e-9
    # The comparison has something to see: the blocks moved relative to each other.
    assert np.ptp(np.diff(exact, axis=1)) > 0.05


# --------------------------------------------------------------- hand-checked tiny chain (N = 3)


def test_accelerations_by_hand_without_potential():
    # s1 = 1, s2 = 2, gamma = 0.5, v = 0.1, u = (0.1, -0.2, 0.3), w = (0.1, 0, -0.1):
    # u'' = s1 Lap(u) - s2 u - gamma (w + v), with Lap worked out on paper for each end rule.
    p = dict(s1=1.0, s2=2.0, k=0.0, d=50.0, v=0.1, gamma=0.5)
    u = jnp.array([0.1, -0.2, 0.3])
    w = jnp.array([0.1, 0.0, -0.1])
    frame = make_frame(p, np.ones(20), 3, shift=4, frac=0.25)
    # Free: Lap = (u2 - u1, u1 - 2 u2 + u3, u2 - u3) = (-0.3, 0.8, -0.5)
    free = ChainField(jaxslip.Free(), 1).acceleration(0.7, u, w, frame)
    np.testing.assert_allclose(
        free, [-0.3 - 0.2 - 0.1, 0.8 + 0.4 - 0.05, -0.5 - 0.6 - 0.0], rtol=0, atol=1e-14
    )
    # Periodic: Lap = (u3 - 2 u1 + u2, 0.8, u2 - 2 u3 + u1) = (-0.1, 0.8, -0.7)
    ring = ChainField(jaxslip.Periodic(), 1).acceleration(0.7, u, w, frame)
    np.testing.assert_allclose(
        ring, [-0.1 - 0.2 - 0.1, 0.8 + 0.4 - 0.05, -0.7 - 0.6 - 0.0], rtol=0, atol=1e-14
    )


@pytest.mark.parametrize("periodic", [False, True])
def test_accelerations_by_hand_with_potential(periodic):
    # Absolute coordinates, written out block by block (paper Eq. 5): the frame's time
    # v t = shift + frac + v tau, and x_i = i + u_i + v t.
    s1, s2, k, d, v, gamma = 60.0, 20.0, 40.0, 5.0, 0.015, 3.0
    shift, frac, tau = 6, 0.4, 2.0
    u = np.array([-0.75, 0.1, 0.55])  # block 1 sits behind its site: q = u + frac + v tau < 0
    w = np.array([0.2, -0.3, 0.05])
    depths = np.linspace(0.1, 0.9, 20) ** 2
    vt = shift + frac + v * tau
    x1, x2, x3 = 1 + u[0] + vt, 2 + u[1] + vt, 3 + u[2] + vt
    dx1, dx2, dx3 = w + v
    if periodic:
        left1, right3 = x3 - 3, x1 + 3  # x_0 = x_N - N, x_{N+1} = x_1 + N
    else:
        left1, right3 = x1 - 1, x3 + 1  # the missing neighbour at rest length: no force
    g1, g2, g3 = brute_force([x1, x2, x3], depths, k, d)
    expected = [
        s1 * (x2 - 2 * x1 + left1) + s2 * (vt - (x1 - 1)) + g1 - gamma * dx1,
        s1 * (x3 - 2 * x2 + x1) + s2 * (vt - (x2 - 2)) + g2 - gamma * dx2,
        s1 * (right3 - 2 * x3 + x2) + s2 * (vt - (x3 - 3)) + g3 - gamma * dx3,
    ]
    m = jaxslip.wells_per_side(k, d)
    boundary = jaxslip.Periodic() if periodic else jaxslip.Free()
    p = dict(s1=s1, s2=s2, k=k, d=d, v=v, gamma=gamma)
    frame = make_frame(p, depths, 3, shift=shift, frac=frac)
    got = ChainField(boundary, m).acceleration(tau, jnp.asarray(u), jnp.asarray(w), frame)
    # Each term is O(10): agreement to 1e-11 leaves no room for a wrong sign or constant.
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-11)
    assert abs(g1) > 0.5  # the potential really acts on the block behind its site


# ----------------------------------------------------------------------------- periodic ring


def test_ring_relabelling_invariance(rng):
    # A ring is unchanged if every block moves one site ahead and takes the label of the next
    # (x'_i = x_{i-1} + 1, x'_1 = x_N - N + 1) while the potential moves along (R'_l = R_{l-1}).
    # Block 1' then sits where block N sat, N sites back, so R must have period N. Free ends
    # break the symmetry, which the last assertion shows the check can see.
    n_blocks, steps = 6, 2000
    period = rng.random(n_blocks)
    original = np.tile(period, 7)
    shifted = np.tile(np.roll(period, 1), 7)  # R'_l = R_{l-1}
    x0 = np.arange(1, n_blocks + 1) + (rng.random(n_blocks) - 0.5) * 0.1
    x0_shifted = np.roll(x0, 1) + 1
    x0_shifted[0] -= n_blocks

    def run(boundary, x_start, r):
        return jaxslip.simulate(
            chain=jaxslip.Chain(n_blocks, boundary, jaxslip.Given(x_start)),
            potential=jaxslip.Potential(r),
            steps=steps,
            burn_steps=0,
            seed=0,
            save_positions=True,
        ).positions

    def relabel(x):
        y = np.roll(x, 1, axis=1) + 1
        y[:, 0] -= n_blocks
        return y

    ring, ring_shifted = (
        run(jaxslip.Periodic(), x0, original),
        run(jaxslip.Periodic(), x0_shifted, shifted),
    )
    assert np.max(np.abs(ring_shifted - relabel(ring))) < 1e-10
    assert np.ptp(ring[-1] - ring[0]) > 0.05  # blocks moved differently: a non-trivial motion
    free, free_shifted = run(jaxslip.Free(), x0, original), run(jaxslip.Free(), x0_shifted, shifted)
    assert np.max(np.abs(free_shifted - relabel(free))) > 1e-3


# ----------------------------------------------------------------------- potential truncation


@pytest.mark.parametrize("d", [50.0, 5.0, 1.0])
def test_truncated_force_within_bound(d, rng):
    k, n_sites = 250.0, 60
    depths = rng.random(n_sites)
    max_depth = float(depths.max())
    # Blocks at base + q with co-moving q in [-2.5, 3.5): q's floor moves the window of wells.
    base = rng.integers(20, 35, size=400)
    q = rng.uniform(-2.5, 3.5, size=400)
    exact = brute_force(base + q, depths, k, d)
    needed = jaxslip.wells_per_side(k, d, max_depth)
    roundoff = 1e-13 * k
    for m in range(max(1, math.ceil(1 / math.sqrt(2 * d))), needed + 1):
        force = np.asarray(
            well_force(jnp.asarray(q), jnp.asarray(base), jnp.asarray(depths), k, d, m)
        )
        bound = jaxslip.truncation_bound(k, d, max_depth, m)
        error = np.max(np.abs(force - exact))
        assert error <= bound * (1 + 1e-9) + roundoff, (m, error, bound)
    assert error <= 1e-12 + roundoff  # the default tolerance, at the chosen number of wells
    if d == 50.0:
        assert needed == 1  # the two nearest wells (docs/conventions.md)
    else:
        # A window shifted by one site (wells floor - m .. floor + m - 1) must break the bound:
        # the bound is tight enough to catch an off-by-one in the choice of wells.
        floor = np.floor(base + q)
        z = (base + q)[:, None] - (floor[:, None] + np.arange(-needed, needed))
        sites = (floor[:, None] + np.arange(-needed, needed)).astype(int)
        shifted = -k * np.sum(depths[sites] * z * np.exp(-d * z * z), axis=1)
        assert np.max(np.abs(shifted - exact)) > 10 * jaxslip.truncation_bound(
            k, d, max_depth, needed
        )


def test_no_wells_outside_the_realization(rng):
    # At d = 5 a block feels several wells per side, so blocks near site 0 (and near the last
    # site) reach beyond the realization: those sites carry no well, as in the reference loop,
    # so the truncated force must equal the full sum over the sites 0..L-1 that exist.
    k, d, n_sites = 250.0, 5.0, 30
    depths = rng.random(n_sites)
    m = jaxslip.wells_per_side(k, d, float(depths.max()))
    assert m >= 3
    base = np.concatenate([np.zeros(100, int), np.full(100, n_sites - 2)])
    q = rng.uniform(-0.5, 1.5, size=200)
    exact = brute_force(base + q, depths, k, d)
    force = np.asarray(well_force(jnp.asarray(q), jnp.asarray(base), jnp.asarray(depths), k, d, m))
    np.testing.assert_allclose(force, exact, rtol=0, atol=1e-12 + 1e-13 * k)


def full_sum_rk4(x0, depths, params, dt, n_steps):
    """Positions at every step of paper Eq. 5 by classical RK4 in NumPy, absolute coordinates,
    free ends, the well sum over every site 0..L-1 of the realization (no truncation; sites
    outside it carry no well)."""
    s1, s2, k, d, v, gamma = (params[n] for n in ("s1", "s2", "k", "d", "v", "gamma"))
    rest = np.arange(1, x0.size + 1, dtype=float)

    def acceleration(t, x, w):
        u = x - rest
        left, right = np.r_[u[0], u[:-1]], np.r_[u[1:], u[-1]]  # free ends: u_0 = u_1
        return (
            s1 * (left - 2 * u + right)
            + s2 * (v * t - u)
            + brute_force(x, depths, k, d)
            - (gamma * w)
        )

    x, w = np.array(x0, float), np.zeros(x0.size)
    out = [x.copy()]
    for n in range(n_steps):
        t = n * dt
        k1x, k1w = w, acceleration(t, x, w)
        k2x, k2w = w + dt / 2 * k1w, acceleration(t + dt / 2, x + dt / 2 * k1x, w + dt / 2 * k1w)
        k3x, k3w = w + dt / 2 * k2w, acceleration(t + dt / 2, x + dt / 2 * k2x, w + dt / 2 * k2w)
        k4x, k4w = w + dt * k3w, acceleration(t + dt, x + dt * k3x, w + dt * k3w)
        x = x + dt / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
        w = w + dt / 6 * (k1w + 2 * k2w + 2 * k3w + k4w)
        out.append(x.copy())
    return np.asarray(out)


@pytest.mark.parametrize("d", [8.0, 12.0])
def test_small_d_runs_from_site_zero(d):
    # Several wells per side: the first block's lower wells lie below site 0 from the start (a
    # run used to stop there with "left_potential"); now it runs, and its trajectory and events
    # are those of the full well sum over the realization's sites, stepped in NumPy here.
    run = jaxslip.simulate(
        jaxslip.Params(d=d),
        chain=jaxslip.Chain(8, initial=jaxslip.RandomOffsets(0.1)),
        steps=3000,
        burn_steps=0,
        seed=3,
        save_positions=True,
    )
    assert run.plan.wells_per_side >= 2 and run.status == "ok"
    x0 = np.arange(1, 9) + run.plan.initial_offsets[0]
    reference = full_sum_rk4(x0, run.plan.depths[0], {**STANDARD, "d": d}, run.plan.dt, 3000)
    # Same method and step; the library truncates the well sum at 1e-12 of the force and works
    # in co-moving coordinates, so only rounding separates the two: measured 5.3e-15 at both d.
    # Keeping the two nearest wells only (d = 50's truncation) is off by 1.4e-3 (d = 8) and
    # 2.4e-5 (d = 12) over these 3000 steps, so 1e-9 fails on a wrong number of wells.
    assert np.max(np.abs(run.positions - reference)) < 1e-9
    expected = scipy_clusters(np.diff(reference, axis=0), 2 * 0.015 * run.plan.dt, False)
    assert len(expected["moment"]) > 3  # the chain slipped: the wells were exercised
    order = np.lexsort((run.events.moment, run.events.first_block, run.events.step_start))
    for name in ("step_start", "duration", "first_block", "last_block", "n_points"):
        np.testing.assert_array_equal(getattr(run.events, name)[order], expected[name], name)
    np.testing.assert_allclose(run.events.moment[order], expected["moment"], rtol=1e-9)
