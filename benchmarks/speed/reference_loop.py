"""Plain compiled reference for the stick-slip chain: numba RK4 loops and a NumPy peer.

This is the baseline the JAX simulator is benchmarked against, written the way one would write a
fast plain loop: scalar loops over blocks, preallocated stage buffers, no temporaries in the step.
It implements paper Eq. 5 for N unit-mass blocks (block j of a 0-based array is i = j + 1):

    x_i'' = s1 (x_{i+1} - 2 x_i + x_{i-1}) + s2 (v t - (x_i - i))
            - k sum_l R_l (x_i - l) exp(-d (x_i - l)^2) - gamma x_i'

- Free ends: no spring beyond an end block. The springs have rest length 1 (the paper's
  "equilibrium spacing between two blocks to be unity", and x_i = i is "every block in its
  equilibrium position"), so "the missing neighbour is the block itself" is applied to the
  deviations x_i - i: the end block's missing-spring term is zero and the end block feels
  s1 (x_2 - x_1 - 1). Read literally in absolute coordinates (x_0 = x_1) the end blocks would feel
  an unbalanced pull s1 (x_2 - x_1) ~ s1 = 60 and x_i = i would not be at rest: that reading is
  the option `literal=True` of every function below (jaxslip.FreeLiteral(); the end block feels
  s1 (x_2 - x_1), the last s1 (x_{N-1} - x_N)). The default `literal=False` is the reading above.
  Periodic ends: x_0 = x_N - N and x_{N+1} = x_1 + N.
- The sum over wells keeps the two nearest sites, l = floor(x) and floor(x) + 1; every neglected
  term is below k exp(-d) in magnitude (about 5e-20 for the standard k = 250, d = 50).
  `R[l]` is the depth of site l = 0 .. L-1; a site outside that range counts as absent (R = 0),
  so pass an R long enough for the run (the chain moves about v t sites).
- Classical RK4 with a constant step; the time of step n is t0 + n dt (not accumulated).
  `default_dt(v)` is the project default 0.0002 / v.
- Spring terms are formed as s1 ((x_{i+1} - x_i) + (x_{i-1} - x_i)): differences of nearby absolute
  positions are exact, so chains that have travelled far do not lose digits in the Laplacian.

Public functions (all float64, absolute coordinates):
- `rk4_run(x0, v0, R, s1, s2, k, d, v, gamma, dt, n_steps, t0=0.0, periodic=False,
  literal=False) -> (x, vel)`
- `rk4_trajectory(...)` the same arguments, returns positions at every step, shape (n_steps+1, N).
- `rk4_batch(x0s, v0s, Rs, ..., n_steps, t0=0.0, periodic=False, literal=False) -> (xs, vels)`,
  x0s (B, N),
  Rs (B, L); `numba.prange` over the batch, honours `numba.set_num_threads(n)` at call time.
- `numpy_rk4_run(...)` the "NumPy loop" peer: vectorized over blocks, Python loop over steps.

Validation (a scratch script, not committed; rerun it after changing this file):
- k = 0 (linear chain) against scipy `solve_ivp` (DOP853, rtol 1e-10, atol 1e-12) and against the
  exact affine solution (matrix exponential), N = 4, 2000 steps of dt = 0.0002/0.015:
  from rest at x_i = i, t0 = 0: max |rk4 - solve_ivp| 4.1e-10 (free) and 4.1e-10 (periodic);
  max |solve_ivp - exact| 1e-11. From a perturbed state (x_i = i + 0.1 (U - 0.5), random v0) the
  stiff modes (omega up to sqrt(4 s1 + s2) = 16, omega dt = 0.21) ring and RK4's own error is
  2.1e-6 (free) and 2.5e-6 (periodic), falling 16.1x per halving of dt (order 4, as it must).
- numba against NumPy, standard parameters (k = 250), N = 50, 5000 steps from a random state
  (blocks slip up to 1.05 sites): max |difference| 3.8e-13 (free), 2.7e-13 (periodic), from the
  last-bit differences of NumPy's and libm's exp.
- The two-well sum against the full sum over all sites, 400 random states: 2.8e-14 (rounding).
- `rk4_batch` equals a Python loop of `rk4_run` bit for bit (B = 8, 1 and 2 threads).
- `rk4_trajectory(...)[-1]` equals `rk4_run(...)[0]` bit for bit.

Measured by `python reference_loop.py` (block-steps per second, N = 50, 20,000 steps, float64,
median of 3 after a warm-up compile). CPU: "Intel(R) Xeon(R) Processor" (lscpu Model name),
2 cores shared with other workers, numba 0.68.1, omp threading layer. Two runs taken when the
load average was below 0.5 (under load from other workers figures fell to 8-12 M and two threads
gave no gain, so read ratios from one quiet run):
    one chain, rk4_run:                       15.9 M   18.1 M
    batch of 64, rk4_batch, 1 thread:         17.8 M   15.0 M
    batch of 64, rk4_batch, 2 threads:        34.9 M   34.2 M
    one chain, numpy_rk4_run (2000 steps):     0.40 M   0.40 M   (about 45x slower)
"""

import math
import os
import time

import numba
import numpy as np

# numba's on-disk cache of the compiled loops, for whole-process timings with a warm cache
# (benchmarks/speed/time_to_result.py sets it); off by default: a module loaded from its file path, as
# the tests load this one, cannot reload its cached functions.
_CACHE = os.environ.get("REFERENCE_LOOP_CACHE") == "1"


def default_dt(v):
    """The project's default step, 0.0002 / v (5000 steps per loading cycle 1/v)."""
    return 0.0002 / v


@numba.njit(cache=_CACHE, fastmath=False)
def _accel(x, u, t, R, s1, s2, k, d, v, gamma, periodic, literal, a):
    """Write the accelerations of Eq. 5 at (x, u, t) into a."""
    N = x.shape[0]
    L = R.shape[0]
    vt = v * t
    for j in range(N):
        xj = x[j]
        # Spring differences to each neighbour; a free end's missing spring pulls with zero force
        # (its neighbour one spacing away), or literally x_0 = x_1 and x_{N+1} = x_N.
        if j > 0:
            dl = x[j - 1] - xj
        elif periodic:
            dl = (x[N - 1] - N) - xj
        elif literal:
            dl = 0.0
        else:
            dl = -1.0
        if j < N - 1:
            dr = x[j + 1] - xj
        elif periodic:
            dr = (x[0] + N) - xj
        elif literal:
            dr = 0.0
        else:
            dr = 1.0
        # Two nearest wells; a site outside 0..L-1 is absent.
        fl = math.floor(xj)
        l0 = int(fl)
        y0 = xj - fl
        y1 = xj - (fl + 1.0)
        r0 = R[l0] if 0 <= l0 < L else 0.0
        r1 = R[l0 + 1] if 0 <= l0 + 1 < L else 0.0
        pot = r0 * y0 * math.exp(-d * y0 * y0) + r1 * y1 * math.exp(-d * y1 * y1)
        a[j] = s1 * (dr + dl) + s2 * (vt - (xj - (j + 1.0))) - k * pot - gamma * u[j]


@numba.njit(cache=_CACHE, fastmath=False)
def _rk4_step(x, u, t, dt, R, s1, s2, k, d, v, gamma, periodic, literal, xs, us, a, accx, accu):
    """One classical RK4 step of (x, u) in place; xs, us, a, accx, accu are scratch of length N."""
    N = x.shape[0]
    h2 = 0.5 * dt
    _accel(x, u, t, R, s1, s2, k, d, v, gamma, periodic, literal, a)
    for j in range(N):
        accx[j] = u[j]
        accu[j] = a[j]
        xs[j] = x[j] + h2 * u[j]
        us[j] = u[j] + h2 * a[j]
    _accel(xs, us, t + h2, R, s1, s2, k, d, v, gamma, periodic, literal, a)
    for j in range(N):
        accx[j] += 2.0 * us[j]
        accu[j] += 2.0 * a[j]
        xs[j] = x[j] + h2 * us[j]
        us[j] = u[j] + h2 * a[j]
    _accel(xs, us, t + h2, R, s1, s2, k, d, v, gamma, periodic, literal, a)
    for j in range(N):
        accx[j] += 2.0 * us[j]
        accu[j] += 2.0 * a[j]
        xs[j] = x[j] + dt * us[j]
        us[j] = u[j] + dt * a[j]
    _accel(xs, us, t + dt, R, s1, s2, k, d, v, gamma, periodic, literal, a)
    h6 = dt / 6.0
    for j in range(N):
        x[j] += h6 * (accx[j] + us[j])
        u[j] += h6 * (accu[j] + a[j])


@numba.njit(cache=_CACHE, fastmath=False)
def _run_into(x, u, R, s1, s2, k, d, v, gamma, dt, n_steps, t0, periodic, literal):
    N = x.shape[0]
    xs = np.empty(N)
    us = np.empty(N)
    a = np.empty(N)
    accx = np.empty(N)
    accu = np.empty(N)
    for n in range(n_steps):
        _rk4_step(
            x,
            u,
            t0 + n * dt,
            dt,
            R,
            s1,
            s2,
            k,
            d,
            v,
            gamma,
            periodic,
            literal,
            xs,
            us,
            a,
            accx,
            accu,
        )


@numba.njit(cache=_CACHE, fastmath=False)
def rk4_run(x0, v0, R, s1, s2, k, d, v, gamma, dt, n_steps, t0=0.0, periodic=False, literal=False):
    """Final (x, vel) after n_steps RK4 steps of Eq. 5 from (x0, v0) at time t0."""
    N = x0.shape[0]
    x = np.empty(N)
    u = np.empty(N)
    x[:] = x0
    u[:] = v0
    _run_into(x, u, R, s1, s2, k, d, v, gamma, dt, n_steps, t0, periodic, literal)
    return x, u


@numba.njit(cache=_CACHE, fastmath=False)
def rk4_trajectory(
    x0, v0, R, s1, s2, k, d, v, gamma, dt, n_steps, t0=0.0, periodic=False, literal=False
):
    """Positions at every step, shape (n_steps + 1, N); row n is time t0 + n dt."""
    N = x0.shape[0]
    x = np.empty(N)
    u = np.empty(N)
    x[:] = x0
    u[:] = v0
    xs = np.empty(N)
    us = np.empty(N)
    a = np.empty(N)
    accx = np.empty(N)
    accu = np.empty(N)
    out = np.empty((n_steps + 1, N))
    out[0, :] = x
    for n in range(n_steps):
        _rk4_step(
            x,
            u,
            t0 + n * dt,
            dt,
            R,
            s1,
            s2,
            k,
            d,
            v,
            gamma,
            periodic,
            literal,
            xs,
            us,
            a,
            accx,
            accu,
        )
        out[n + 1, :] = x
    return out


@numba.njit(cache=_CACHE, fastmath=False, parallel=True)
def rk4_batch(
    x0s, v0s, Rs, s1, s2, k, d, v, gamma, dt, n_steps, t0=0.0, periodic=False, literal=False
):
    """`rk4_run` over a batch: x0s, v0s (B, N), Rs (B, L) -> (xs, vels) (B, N); prange over B."""
    B, N = x0s.shape
    xs = np.empty((B, N))
    us = np.empty((B, N))
    for b in numba.prange(B):
        x = np.empty(N)
        u = np.empty(N)
        x[:] = x0s[b]
        u[:] = v0s[b]
        _run_into(x, u, Rs[b], s1, s2, k, d, v, gamma, dt, n_steps, t0, periodic, literal)
        xs[b] = x
        us[b] = u
    return xs, us


def _numpy_accel(x, u, t, R, s1, s2, k, d, v, gamma, periodic, literal, site):
    N = x.shape[0]
    L = R.shape[0]
    step = x[1:] - x[:-1]
    if periodic:
        dl = np.concatenate((((x[-1] - N) - x[0],), -step))
        dr = np.concatenate((step, ((x[0] + N) - x[-1],)))
    else:
        end = 0.0 if literal else 1.0
        dl = np.concatenate(((-end,), -step))
        dr = np.concatenate((step, (end,)))
    fl = np.floor(x)
    l0 = fl.astype(np.int64)
    l1 = l0 + 1
    r0 = np.where((l0 >= 0) & (l0 < L), R[np.clip(l0, 0, L - 1)], 0.0)
    r1 = np.where((l1 >= 0) & (l1 < L), R[np.clip(l1, 0, L - 1)], 0.0)
    y0 = x - fl
    y1 = x - (fl + 1.0)
    pot = r0 * y0 * np.exp(-d * y0 * y0) + r1 * y1 * np.exp(-d * y1 * y1)
    return s1 * (dr + dl) + s2 * (v * t - (x - site)) - k * pot - gamma * u


def numpy_rk4_run(
    x0, v0, R, s1, s2, k, d, v, gamma, dt, n_steps, t0=0.0, periodic=False, literal=False
):
    """The "NumPy loop" peer of `rk4_run`: same arithmetic, vectorized over blocks."""
    x = np.array(x0, dtype=np.float64)
    u = np.array(v0, dtype=np.float64)
    R = np.asarray(R, dtype=np.float64)
    site = np.arange(1, x.shape[0] + 1, dtype=np.float64)
    h2 = 0.5 * dt
    h6 = dt / 6.0
    args = (R, s1, s2, k, d, v, gamma, periodic, literal, site)
    for n in range(n_steps):
        t = t0 + n * dt
        a1 = _numpy_accel(x, u, t, *args)
        accx = u.copy()
        accu = a1.copy()
        xs = x + h2 * u
        us = u + h2 * a1
        a2 = _numpy_accel(xs, us, t + h2, *args)
        accx += 2.0 * us
        accu += 2.0 * a2
        xs = x + h2 * us
        us = u + h2 * a2
        a3 = _numpy_accel(xs, us, t + h2, *args)
        accx += 2.0 * us
        accu += 2.0 * a3
        xs = x + dt * us
        us = u + dt * a3
        a4 = _numpy_accel(xs, us, t + dt, *args)
        x = x + h6 * (accx + us)
        u = u + h6 * (accu + a4)
    return x, u


# ---------------------------------------------------------------------------------------------
# Streaming events: the run a user wants from the plain loop (integrate, detect, keep events)

# Cluster table: `info[:, c]` = (parent, first step, last step, points, lowest block, highest
# block) of cluster c, its moment in `moment[c]`; points = -1 once emitted.


@numba.njit(cache=_CACHE)
def _find(parent, i):
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@numba.njit(cache=_CACHE)
def _union(info, moment, a, b):
    """Merge the clusters of a and b (indices into info's columns); returns the root."""
    ra, rb = _find(info[0], a), _find(info[0], b)
    if ra == rb:
        return ra
    info[0, ra] = rb
    moment[rb] += moment[ra]
    info[1, rb] = min(info[1, rb], info[1, ra])
    info[2, rb] = max(info[2, rb], info[2, ra])
    info[3, rb] += info[3, ra]
    info[4, rb] = min(info[4, rb], info[4, ra])
    info[5, rb] = max(info[5, rb], info[5, ra])
    return rb


@numba.njit(cache=_CACHE)
def _emit(out, out_m, n_out, info, moment, r):
    if n_out == out.shape[1]:
        grown = np.empty((out.shape[0], 2 * out.shape[1]), np.int64)
        grown[:, :n_out] = out
        grown_m = np.empty(2 * out.shape[1])
        grown_m[:n_out] = out_m
        out, out_m = grown, grown_m
    out_m[n_out] = moment[r]
    out[0, n_out] = info[1, r]
    out[1, n_out] = info[2, r] - info[1, r] + 1
    out[2, n_out] = info[3, r]
    out[3, n_out] = info[4, r]
    out[4, n_out] = info[5, r]
    info[3, r] = -1  # emitted
    return out, out_m, n_out + 1


@numba.njit(cache=_CACHE)
def rk4_events(
    x0,
    v0,
    R,
    s1,
    s2,
    k,
    d,
    v,
    gamma,
    dt,
    n_steps,
    t0,
    periodic,
    threshold,
    burn_steps,
    literal=False,
):
    """Integrate `burn_steps + n_steps` RK4 steps and return the slip events of the last
    `n_steps`, found while integrating (no trajectory is kept).

    A lattice point (step n, block j) slips when `x_j(t_{n+1}) - x_j(t_n) > threshold`; an event
    is a 4-connected cluster (neighbouring blocks at one step, one block at consecutive steps;
    with `periodic`, blocks 0 and N-1 are neighbours), found by union-find over the clusters
    of the previous row; the cluster table is compacted to the live clusters when it fills.
    Returns `(moment, step_start, duration, n_points, first_block, last_block, x, vel)`: per
    event, in order of completion; `step_start` counted from the end of burn-in; first and last
    block are the lowest and highest block index (no wrap across a periodic seam).
    """
    N = x0.shape[0]
    x = x0.copy()
    u = v0.copy()
    old = np.empty(N)
    xs = np.empty(N)
    us = np.empty(N)
    a = np.empty(N)
    accx = np.empty(N)
    accu = np.empty(N)
    prev = np.full(N, -1, np.int64)  # cluster of each block's point in the previous row
    row = np.full(N, -1, np.int64)
    cap = 64 * N
    info = np.empty((6, cap), np.int64)
    moment = np.empty(cap)
    spare = np.empty((6, cap), np.int64)
    spare_m = np.empty(cap)
    remap = np.full(cap, -1, np.int64)
    n_clusters = 0
    out = np.empty((5, 1024), np.int64)
    out_m = np.empty(1024)
    n_out = 0
    for n in range(burn_steps + n_steps):
        old[:] = x
        _rk4_step(
            x,
            u,
            t0 + n * dt,
            dt,
            R,
            s1,
            s2,
            k,
            d,
            v,
            gamma,
            periodic,
            literal,
            xs,
            us,
            a,
            accx,
            accu,
        )
        if n < burn_steps:
            continue
        step = n - burn_steps
        if n_clusters + N > cap:  # compact: keep the previous row's clusters only
            n_live = 0
            for j in range(N):
                if prev[j] < 0:
                    continue
                r = _find(info[0], prev[j])
                if remap[r] < 0:
                    remap[r] = n_live
                    spare[:, n_live] = info[:, r]
                    spare[0, n_live] = n_live
                    spare_m[n_live] = moment[r]
                    n_live += 1
                prev[j] = remap[r]
            remap[:] = -1
            info, spare = spare, info
            moment, spare_m = spare_m, moment
            n_clusters = n_live
        for j in range(N):
            row[j] = -1
            dx = x[j] - old[j]
            if dx <= threshold:
                continue
            c = n_clusters
            n_clusters += 1
            info[0, c] = c
            info[1, c] = step
            info[2, c] = step
            info[3, c] = 1
            info[4, c] = j
            info[5, c] = j
            moment[c] = dx
            row[j] = c
            if j > 0 and row[j - 1] >= 0:
                _union(info, moment, c, row[j - 1])
            if prev[j] >= 0:
                _union(info, moment, c, prev[j])
        if periodic and N > 1 and row[0] >= 0 and row[N - 1] >= 0:
            _union(info, moment, row[0], row[N - 1])
        for j in range(N):
            if row[j] >= 0:
                info[2, _find(info[0], row[j])] = step
        # Clusters of the previous row that this row did not reach are complete.
        for j in range(N):
            if prev[j] < 0:
                continue
            r = _find(info[0], prev[j])
            if info[2, r] != step and info[3, r] >= 0:
                out, out_m, n_out = _emit(out, out_m, n_out, info, moment, r)
        prev[:] = row
    for j in range(N):  # the clusters still open at the end are complete
        if prev[j] >= 0:
            r = _find(info[0], prev[j])
            if info[3, r] >= 0:
                out, out_m, n_out = _emit(out, out_m, n_out, info, moment, r)
    return (
        out_m[:n_out],
        out[0, :n_out],
        out[1, :n_out],
        out[2, :n_out],
        out[3, :n_out],
        out[4, :n_out],
        x,
        u,
    )


def _median_time(fn, repeats=3):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def _realization_events(args):
    """Events of one realization (run in a worker process): `rk4_events` from rest at x_i = i
    over a potential drawn from `numpy.random.default_rng(seed)`; the standard set except for
    k and gamma."""
    seed, n_blocks, cycles, burn_cycles, k, gamma, literal = args
    s1, s2, d, v = 60.0, 20.0, 50.0, 0.015
    dt = default_dt(v)
    steps, burn = int(round(cycles / (v * dt))), int(round(burn_cycles / (v * dt)))
    rng = np.random.default_rng(seed)
    R = rng.random(n_blocks + math.ceil(v * dt * (steps + burn)) + 20)
    x0 = np.arange(1, n_blocks + 1, dtype=np.float64)
    out = rk4_events(
        x0,
        np.zeros(n_blocks),
        R,
        s1,
        s2,
        k,
        d,
        v,
        gamma,
        dt,
        steps,
        0.0,
        False,
        2.0 * v * dt,
        burn,
        literal,
    )
    return out[0]


def _maximum_likelihood_b(mu, lo, hi):
    """b of ln P = a - b mu for mu truncated to [lo, hi] (bisection on the score equation)."""
    mu = mu[(mu >= lo) & (mu <= hi)]
    mean, width = mu.mean() - lo, hi - lo

    def score(b):  # mean of the truncated exponential minus the sample mean
        if abs(b * width) < 1e-8:
            return width / 2 - mean
        return 1 / b - width / math.expm1(b * width) - mean

    a, c = -50.0 / width, 50.0 / width
    for _ in range(200):
        m = 0.5 * (a + c)
        if score(m) > 0:
            a = m
        else:
            c = m
    return 0.5 * (a + c), mu.size


def run_command(argv):
    """`python reference_loop.py run ...`: the run a user wants from a plain loop, as one whole
    process (for benchmarks/speed/time_to_result.py): integrate, detect events streaming, print b."""
    import argparse
    import multiprocessing

    parser = argparse.ArgumentParser(prog="reference_loop.py run")
    parser.add_argument("--N", type=int, default=50)
    parser.add_argument("--cycles", type=float, default=200.0)
    parser.add_argument("--burn-cycles", type=float, default=0.0)
    parser.add_argument("--realizations", type=int, default=1)
    parser.add_argument("--processes", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--k", type=float, default=250.0)
    parser.add_argument("--gamma", type=float, default=3.0)
    parser.add_argument(
        "--literal",
        action="store_true",
        help="free ends read literally, x_0 = x_1 (jaxslip.FreeLiteral())",
    )
    args = parser.parse_args(argv)
    start = time.perf_counter()
    jobs = [
        (args.seed + r, args.N, args.cycles, args.burn_cycles, args.k, args.gamma, args.literal)
        for r in range(args.realizations)
    ]
    if args.processes > 1:
        with multiprocessing.get_context("spawn").Pool(args.processes) as pool:
            moments = pool.map(_realization_events, jobs)
    else:
        moments = [_realization_events(job) for job in jobs]
    mu = np.log(np.concatenate(moments))
    b, used = _maximum_likelihood_b(mu, -6.0, -1.0)
    print(
        f"{mu.size} events; maximum likelihood b = {b:.3f} for mu in [-6, -1] ({used} events); "
        f"{time.perf_counter() - start:.1f} s"
    )


def main():
    s1, s2, k, d, v, gamma = 60.0, 20.0, 250.0, 50.0, 0.015, 3.0
    dt = default_dt(v)
    N, n_steps, B = 50, 20_000, 64
    L = N + int(v * dt * n_steps) + 10
    rng = np.random.default_rng(0)
    site = np.arange(1, N + 1, dtype=np.float64)
    x0 = site + (rng.random(N) - 0.5) * 0.1
    v0 = np.zeros(N)
    R = rng.random(L)
    x0s = site + (rng.random((B, N)) - 0.5) * 0.1
    v0s = np.zeros((B, N))
    Rs = rng.random((B, L))
    par = (s1, s2, k, d, v, gamma, dt)

    rk4_run(x0, v0, R, *par, 10)
    rk4_batch(x0s, v0s, Rs, *par, 10)
    print(
        f"numba {numba.__version__}, threading layer {numba.threading_layer()}, "
        f"NUMBA_NUM_THREADS {numba.config.NUMBA_NUM_THREADS}; N={N}, {n_steps} steps, float64"
    )
    sec = _median_time(lambda: rk4_run(x0, v0, R, *par, n_steps))
    print(f"one chain, rk4_run:            {N * n_steps / sec / 1e6:7.2f} M block-steps/s")
    for threads in (1, 2):
        if threads > numba.config.NUMBA_NUM_THREADS:
            continue
        numba.set_num_threads(threads)
        sec = _median_time(lambda: rk4_batch(x0s, v0s, Rs, *par, n_steps))
        print(
            f"batch {B}, rk4_batch, {threads} thread(s): "
            f"{B * N * n_steps / sec / 1e6:7.2f} M block-steps/s"
        )
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    np_steps = n_steps // 10
    sec = _median_time(lambda: numpy_rk4_run(x0, v0, R, *par, np_steps))
    print(
        f"one chain, numpy_rk4_run ({np_steps} steps): "
        f"{N * np_steps / sec / 1e6:7.2f} M block-steps/s"
    )


if __name__ == "__main__":
    import sys

    if sys.argv[1:2] == ["run"]:
        run_command(sys.argv[2:])
    else:
        main()
