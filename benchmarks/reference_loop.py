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
  an unbalanced pull s1 (x_2 - x_1) ~ s1 = 60 and x_i = i would not be at rest.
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
- `rk4_run(x0, v0, R, s1, s2, k, d, v, gamma, dt, n_steps, t0=0.0, periodic=False) -> (x, vel)`
- `rk4_trajectory(...)` the same arguments, returns positions at every step, shape (n_steps+1, N).
- `rk4_batch(x0s, v0s, Rs, ..., n_steps, t0=0.0, periodic=False) -> (xs, vels)`, x0s (B, N),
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
import time

import numba
import numpy as np


def default_dt(v):
    """The project's default step, 0.0002 / v (5000 steps per loading cycle 1/v)."""
    return 0.0002 / v


@numba.njit(cache=False, fastmath=False)
def _accel(x, u, t, R, s1, s2, k, d, v, gamma, periodic, a):
    """Write the accelerations of Eq. 5 at (x, u, t) into a."""
    N = x.shape[0]
    L = R.shape[0]
    vt = v * t
    for j in range(N):
        xj = x[j]
        # Spring differences to each neighbour; a free end's missing spring pulls with zero force.
        if j > 0:
            dl = x[j - 1] - xj
        elif periodic:
            dl = (x[N - 1] - N) - xj
        else:
            dl = -1.0
        if j < N - 1:
            dr = x[j + 1] - xj
        elif periodic:
            dr = (x[0] + N) - xj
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
        a[j] = (s1 * (dr + dl) + s2 * (vt - (xj - (j + 1.0)))
                - k * pot - gamma * u[j])


@numba.njit(cache=False, fastmath=False)
def _rk4_step(x, u, t, dt, R, s1, s2, k, d, v, gamma, periodic, xs, us, a, accx, accu):
    """One classical RK4 step of (x, u) in place; xs, us, a, accx, accu are scratch of length N."""
    N = x.shape[0]
    h2 = 0.5 * dt
    _accel(x, u, t, R, s1, s2, k, d, v, gamma, periodic, a)
    for j in range(N):
        accx[j] = u[j]
        accu[j] = a[j]
        xs[j] = x[j] + h2 * u[j]
        us[j] = u[j] + h2 * a[j]
    _accel(xs, us, t + h2, R, s1, s2, k, d, v, gamma, periodic, a)
    for j in range(N):
        accx[j] += 2.0 * us[j]
        accu[j] += 2.0 * a[j]
        xs[j] = x[j] + h2 * us[j]
        us[j] = u[j] + h2 * a[j]
    _accel(xs, us, t + h2, R, s1, s2, k, d, v, gamma, periodic, a)
    for j in range(N):
        accx[j] += 2.0 * us[j]
        accu[j] += 2.0 * a[j]
        xs[j] = x[j] + dt * us[j]
        us[j] = u[j] + dt * a[j]
    _accel(xs, us, t + dt, R, s1, s2, k, d, v, gamma, periodic, a)
    h6 = dt / 6.0
    for j in range(N):
        x[j] += h6 * (accx[j] + us[j])
        u[j] += h6 * (accu[j] + a[j])


@numba.njit(cache=False, fastmath=False)
def _run_into(x, u, R, s1, s2, k, d, v, gamma, dt, n_steps, t0, periodic):
    N = x.shape[0]
    xs = np.empty(N)
    us = np.empty(N)
    a = np.empty(N)
    accx = np.empty(N)
    accu = np.empty(N)
    for n in range(n_steps):
        _rk4_step(x, u, t0 + n * dt, dt, R, s1, s2, k, d, v, gamma, periodic,
                  xs, us, a, accx, accu)


@numba.njit(cache=False, fastmath=False)
def rk4_run(x0, v0, R, s1, s2, k, d, v, gamma, dt, n_steps, t0=0.0, periodic=False):
    """Final (x, vel) after n_steps RK4 steps of Eq. 5 from (x0, v0) at time t0."""
    N = x0.shape[0]
    x = np.empty(N)
    u = np.empty(N)
    x[:] = x0
    u[:] = v0
    _run_into(x, u, R, s1, s2, k, d, v, gamma, dt, n_steps, t0, periodic)
    return x, u


@numba.njit(cache=False, fastmath=False)
def rk4_trajectory(x0, v0, R, s1, s2, k, d, v, gamma, dt, n_steps, t0=0.0, periodic=False):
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
        _rk4_step(x, u, t0 + n * dt, dt, R, s1, s2, k, d, v, gamma, periodic,
                  xs, us, a, accx, accu)
        out[n + 1, :] = x
    return out


@numba.njit(cache=False, fastmath=False, parallel=True)
def rk4_batch(x0s, v0s, Rs, s1, s2, k, d, v, gamma, dt, n_steps, t0=0.0, periodic=False):
    """`rk4_run` over a batch: x0s, v0s (B, N), Rs (B, L) -> (xs, vels) (B, N); prange over B."""
    B, N = x0s.shape
    xs = np.empty((B, N))
    us = np.empty((B, N))
    for b in numba.prange(B):
        x = np.empty(N)
        u = np.empty(N)
        x[:] = x0s[b]
        u[:] = v0s[b]
        _run_into(x, u, Rs[b], s1, s2, k, d, v, gamma, dt, n_steps, t0, periodic)
        xs[b] = x
        us[b] = u
    return xs, us


def _numpy_accel(x, u, t, R, s1, s2, k, d, v, gamma, periodic, site):
    N = x.shape[0]
    L = R.shape[0]
    step = x[1:] - x[:-1]
    if periodic:
        dl = np.concatenate((((x[-1] - N) - x[0],), -step))
        dr = np.concatenate((step, ((x[0] + N) - x[-1],)))
    else:
        dl = np.concatenate(((-1.0,), -step))
        dr = np.concatenate((step, (1.0,)))
    fl = np.floor(x)
    l0 = fl.astype(np.int64)
    l1 = l0 + 1
    r0 = np.where((l0 >= 0) & (l0 < L), R[np.clip(l0, 0, L - 1)], 0.0)
    r1 = np.where((l1 >= 0) & (l1 < L), R[np.clip(l1, 0, L - 1)], 0.0)
    y0 = x - fl
    y1 = x - (fl + 1.0)
    pot = r0 * y0 * np.exp(-d * y0 * y0) + r1 * y1 * np.exp(-d * y1 * y1)
    return (s1 * (dr + dl) + s2 * (v * t - (x - site))
            - k * pot - gamma * u)


def numpy_rk4_run(x0, v0, R, s1, s2, k, d, v, gamma, dt, n_steps, t0=0.0, periodic=False):
    """The "NumPy loop" peer of `rk4_run`: same arithmetic, vectorized over blocks."""
    x = np.array(x0, dtype=np.float64)
    u = np.array(v0, dtype=np.float64)
    R = np.asarray(R, dtype=np.float64)
    site = np.arange(1, x.shape[0] + 1, dtype=np.float64)
    h2 = 0.5 * dt
    h6 = dt / 6.0
    args = (R, s1, s2, k, d, v, gamma, periodic, site)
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


def _median_time(fn, repeats=3):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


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
    print(f"numba {numba.__version__}, threading layer {numba.threading_layer()}, "
          f"NUMBA_NUM_THREADS {numba.config.NUMBA_NUM_THREADS}; N={N}, {n_steps} steps, float64")
    sec = _median_time(lambda: rk4_run(x0, v0, R, *par, n_steps))
    print(f"one chain, rk4_run:            {N * n_steps / sec / 1e6:7.2f} M block-steps/s")
    for threads in (1, 2):
        if threads > numba.config.NUMBA_NUM_THREADS:
            continue
        numba.set_num_threads(threads)
        sec = _median_time(lambda: rk4_batch(x0s, v0s, Rs, *par, n_steps))
        print(f"batch {B}, rk4_batch, {threads} thread(s): "
              f"{B * N * n_steps / sec / 1e6:7.2f} M block-steps/s")
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    np_steps = n_steps // 10
    sec = _median_time(lambda: numpy_rk4_run(x0, v0, R, *par, np_steps))
    print(f"one chain, numpy_rk4_run ({np_steps} steps): "
          f"{N * np_steps / sec / 1e6:7.2f} M block-steps/s")


if __name__ == "__main__":
    main()
