"""Plain event-driven numba reference for the Carlson-Langer (Burridge-Knopoff) chain (issue 17).

The independent implementation that jaxslip's JAX version of this model is validated against. It
implements, in float64, the dimensionless model of Carlson & Langer (1989) and Carlson, Langer,
Shaw & Tang (1991), for N unit blocks (0-based j here):

    U_j'' = f_j - phi(2 alpha U_j')   while block j slips,   U_j' = 0 while it is stuck,
    f_j = l^2 (U_{j+1} - 2 U_j + U_{j-1}) + (P - U_j)     (the spring force),

free ends U_{-1} = U_0, U_N = U_{N-1} (no spring beyond an end; `periodic=True`: a ring).
Closed forms used to validate it: `carlson_langer_analytics.md` beside this file.

Friction laws (`law=`):
- "1991": a block is stuck while f_j < 1 (static friction takes any value <= 1: no backward slip);
  slipping friction phi(y) = (1 - sigma) / (1 + y / (1 - sigma)), y = 2 alpha U' > 0. A block
  starts when f_j reaches 1 (in practice 1 - ftol, ftol = 1e-12, so that two blocks tied at
  threshold by symmetry start together); its initial acceleration is f - (1 - sigma) >= sigma.
- "1989": stuck while -1 < f_j < 1; slipping friction sgn(U') / (1 + |y|); a block starts forward
  at f_j = 1 and backward at f_j = -1 (exact thresholds: the start has zero acceleration, f - 1 >= 0
  on the side committed to) and needs nu > 0 (refused otherwise).
  Inside an RK4 stage, phi is evaluated at y = 2 alpha d U' (d = +-1 the slip direction) without
  taking |.|, i.e. continued smoothly to small y < 0 (clamped at y >= -(1 - sigma)/2, resp. -1/2,
  far from any root), so that trial steps that overshoot a velocity zero stay smooth and the zero
  is located to the order of the method.

Integration (constant step dt, lattice row n = [n dt, (n + 1) dt) for nu > 0):
- Slipping blocks: classical RK4. Stuck blocks are never touched: their U is bitwise unchanged and
  U' = 0 exactly (their force is evaluated from their fixed U).
- Transitions are located inside the step. Each (sub-)step from s to dt is first tried whole; if a
  slipping block's velocity crossed zero, or a candidate stuck block's force crossed threshold
  (candidates: stuck neighbours of slipping blocks; for nu > 0 also the most loaded other stuck
  block, whose force grows like every other far block's, at rate nu), the earliest crossing is
  located on the sub-step length: each iteration is one RK4 trial from s, aimed just past the root
  of the cubic Hermite interpolant of the event function (its value and exact time derivative at
  both ends of the bracket: d U' and d U'' for a slipping block, the gap and -df/dt for a stuck
  one), which converges quadratically (4.4 trials per transition, 8.7 with plain Illinois regula
  falsi), until the crossed end of the bracket is within 1e-13 dt of the root. The step is
  committed to that crossed end, every block crossed there switches mode (simultaneous
  transitions, e.g. by symmetry, switch together), and the remainder of the step continues from
  there. So the event moments keep 4th order (measured below). The friction power and (nu > 0)
  the plate power are integrated with the same RK4 stages (energy budget).
- Rule at a velocity zero: the block's mode becomes the mode "at rest" for its force there:
  stuck if inside the static range (f < 1; |f| < 1 for 1989), otherwise it slips on at once from
  U' = 0 in the direction of f ("restart"; for 1989 at f <= -1 a "reversal" to backward slip). In
  the 1991 law a forward zero crossing has U'' = f - (1 - sigma) <= 0, so f <= 1 - sigma there and
  the block always sticks (restarts are 0 in every run); 1989 reversals occur (17% of stops at
  alpha = 2.5, N = 100). A block that has just (re)started at rest is watched for its velocity
  turning strictly negative (located the same way from its zero start): impossible in the 1991
  law (a block slips at least pi/omega), rare in the 1989 law.
- A stuck block found at or past threshold at the start of a sub-step (after a skip, or by
  rounding between the end of one sub-step and the start of the next) starts there, in zero time.
- nu -> 0 (nu = 0; the usual 1991 case): the plate is frozen during events. When every block is
  stuck at the end of a row, one quiet row is counted (no slipping cell: consecutive episodes are
  separate in the lattice), then the plate is moved exactly until the most loaded block reaches
  threshold, P += 1 - max f_j (a segment tree over f_j - P finds it in O(log N)), which takes no
  dynamic time, and that block starts at the beginning of the next row. Plate work of the loading:
  dP sum_j (P - U_j) + N dP^2/2, exact.
- nu > 0: P = nu t, t = n dt + s. When every block is stuck at the end of row n, f_j grows like
  nu t, so the k = floor((1 - ftol - max f)/(nu dt)) whole rows before the next onset are skipped
  exactly (counted as one quiet row of the lattice, k steps of time); the onset then falls inside
  the next row and is located like any other.

Events (both streamed, nothing per step is stored unless `record_rows`):
- Lattice reading (jaxslip's): a cell (row n, block j) slips iff block j slips during a positive
  part of row n; an event is a 4-connected cluster of slipping cells (same row, neighbouring
  blocks, ring neighbours with periodic ends; same block, consecutive rows), found by union-find
  over the open clusters of the previous row; a cluster with no cell in the current row is
  emitted. moment M = sum over its cells of U_j(end of row) - U_j(start of row) (stuck blocks do not
  move, so this is the summed slip of its blocks: no loading in the moment), mu = ln M. Also start
  row, duration (rows), first/last block (min/max index: for a cluster across a periodic seam, 0
  and N - 1), n_points (cells). A rows counter, not time, for nu -> 0 (quiet rows take no time).
- Carlson-Langer reading (`events_cl`): each slip segment of a block (onset to the velocity zero
  where it sticks; restarts and reversals continue the segment) belongs to one event. A block that
  starts while a neighbour is slipping (slipping at that instant, counting neighbours that stop at
  the same commit point) joins that neighbour's event; if its two neighbours belong to different
  events the events merge; a block that starts with no slipping neighbour opens a new event. An
  event closes when its last slipping block sticks. M = sum of segment slips; start = row of the
  first onset, duration = row of the last stop - start + 1, n_points = sum over segments of the
  rows they touch (a cell shared by two consecutive segments of a block in the same event counted
  once). For nu -> 0 the two readings agree event for event (analytics note, section 6; tested);
  for nu > 0 they differ by a fraction of a percent of the events (1989 law).
- Initial state: at rest, U_j = -u_scale r_j, r_j uniform [0, 1) from
  numpy.random.default_rng(seed) (u_scale = 1e-3: forces O(l^2 u_scale), all below threshold, in
  random order), P = 0. Burn-in: until the plate has moved burn_travel, then collection starts at
  the next moment with every block stuck (after the quiet row for nu -> 0; for nu > 0 the
  detector is flushed there). Collection ends at the first all-stuck moment once max_events
  events, collect_travel plate travel or max_rows rows are reached. A seed reproduces a run bit
  for bit; `simulate_batch` equals separate `simulate` calls bit for bit.

Public functions (float64):
- `simulate(n_blocks, l, alpha, sigma=0.01, *, law="1991", nu=0.0, dt=0.02, seed=0,
  u_scale=1e-3, u_init=None, burn_travel=0.0, collect_travel=inf, max_events=100_000,
  max_rows=10**12, periodic=False, record_rows=0, ftol=1e-12) -> Run`:
  `Run.events`, `Run.events_cl`: `Events` (moment, mu, start_step, duration, first_block,
  last_block, n_points); `Run.diagnostics`: plate_work, dissipation, energy_start, energy_end
  (springs + kinetic), plate_travel, plate_final, time_final, all over the collection;
  `Run.block_travel` (displacement of each block over the collection); `Run.counts` (events,
  rows, quiet_rows, cells, substeps, trials, onsets, stops, restarts, reversals,
  unlocated_stops, truncated, ...); final state `Run.U, V, mode`; with `record_rows=R > 0`,
  `Run.record` = {step, mask, dU, U} for the first R collected rows (U at the end of each row).
- `simulate_batch(seeds, n_blocks, l, alpha, ...) -> list[Run]`: numba.prange over the seeds,
  honours numba.set_num_threads.
- `single_event_moment(u_init, l, alpha, sigma, dt=...)`: the first event from a given state at
  rest (nu -> 0, 1991 law), for the closed-form checks.
- `initial_state(n_blocks, seed, u_scale)`, `log_histogram_slope(mu, window, bin_width=0.25)`
  (least squares on ln P, paper normalization), `truncated_exponential_mle(mu, window)`.
- `python carlson_langer_reference.py [speed | b --alpha A --N N --window lo,hi ...]`.

Validation (`tests/test_carlson_langer_reference.py`, 30 tests, 40 s of one core, 70 s wall at
load average 3, most of it numba compiling the engine):
- alpha = 0, l = 6, sigma = 0.01: single interior block slips 2 sigma/(2 l^2 + 1) = 2.7397e-4 and
  an end block 2 sigma/(l^2 + 1) within 2 pi (omega dt)^5/144 (measured 2.8e-7 relative at
  dt = 0.02, end block); finite alpha against (sigma/omega^2)(1 + e^{alpha pi/W}) within the
  bound of the analytics note; 1989 law single block against its closed form to 1e-4.
- Few-block events (2-6 blocks, up to 11 transitions, alpha = 0) against the exact piecewise
  modal solution: relative error 1.3e-9 to 5.6e-7 at dt = 0.02, falling 16-40x per halving;
  2-block closed forms 4 sigma, 2 sigma/(l^2 + 1), -> 4 sigma/(l^2 + 1) at the trigger threshold
  (the factor-2 jump) and the interior trigger threshold g_c = 2 sigma l^2/(2 l^2 + 1).
- Convergence order of an event moment (6 blocks, alpha = 3, 6 onsets and 6 stops, dt = 0.08 ...
  0.005): successive differences fall by 13.6, 14.8, 15.7, 15.5 (order 3.8-3.96).
- Energy budget: |W - D - dE| / D = 0.009 (omega dt)^4 (1991, alpha = 3: 1.3e-4 at dt = 0.04,
  7e-6 at 0.02, 3.9e-7 at 0.01; ~20x per halving); 1989 law, l = 10, nu = 0.01:
  0.002 (omega dt)^4 (9.7e-6 at dt = 0.02, 8.2e-7 at 0.01).
- Moment budget: sum of event moments = sum of block travels to rounding, 1e-14 (both readings);
  each block's travel within 3% of the plate's after 200 plate units (N = 24; 1989 law too).
- Stuck blocks bitwise at rest; the lattice detector equals scipy.ndimage.label (4-connected) on
  the saved slip mask of a run (start, duration, first/last block, n_points exactly, moments to
  1e-12), for the 1991 law (nu -> 0) and the 1989 law (nu > 0, skipped rows); the readings agree
  event for event for nu -> 0.

Choice of dt = 0.02: the fast scale is a slipping block's frequency omega = sqrt(2 l^2 + 1)
(8.5 at l = 6, 14.2 at l = 10, 17 at l = 12); omega dt = 0.17 at l = 6 resolves a single-block
event (18 steps) with a slip error of ~1e-6 and an energy imbalance of ~1e-5 of the dissipation;
transitions are located, so the cost is dominated by RK4 trials at transitions, not by the rows
(dt = 0.04 is only ~1.2x faster at N = 1000). For l = 12 keep omega dt <= 0.35 (dt <= 0.02).

Measured on the project VM (CPU "AMD EPYC" per lscpu, 2 cores shared with other workers: load
average 2-3 during all runs below, so absolute rates are low by up to ~2x; read ratios), numba
0.68.1, one thread unless stated, float64, dt = 0.02.

Speed (`python carlson_langer_reference.py speed`; 1991 law, N = 1000, l = 6, alpha = 3,
sigma = 0.01, nu -> 0, after 20 plate units of burn-in, 20,000 events; load average 2.3-2.9
from other workers):
    collection: 20,000 events, 3.12e6 slipping block-steps, 7.96e5 rows, 1.67e6 RK4 trials
    (79,497 onsets and stops) in 1.79-1.99 s: 1.6-1.75 M slipping block-steps/s,
    0.89-0.99 s per 10^4 events (whole run with burn-in: 1.7 M/s);
    simulate_batch, 4 chains (burn-in + 5000 events each): 2.0 M/s on 1 thread, 1.75-0.59 M/s
    on 2 threads (no gain: the second core was busy with other workers' jobs; rerun on a quiet
    machine before quoting a 2-core figure).
The cost is set by the transitions, not the rows: 1.16 sub-steps per row on average (at most
9 in a row), 4.4 RK4 trials per transition, each trial over all slipping blocks (a 1000-block
event has hundreds slipping at once). In the long runs below: 0.7-0.9 M slipping block-steps/s
(l = 6-12, under load).

b, the slope of ln P(mu) = a - b mu for small events (`python carlson_langer_reference.py b
--alpha A --l L --N 1000 --burn 100 --travel T --window lo,hi`): least squares on the log
histogram (bins of 0.25, P = count/(n_total 0.25), empty bins left out; the paper's and the
published value's method), with the maximum-likelihood b of an exponential truncated to the
window beside it. Magnitude mu = ln M, M = the summed slip of the event's blocks, in the model's
dimensionless displacement (the literature's definition; stuck blocks do not move and the loading
moves no block, so M contains no loading). The small-event window starts above the single-block
spike and the comb of few-block magnitudes (mu_1 + 1.5 to mu_1 + 6.5 for the 1991 law, mu_1 the
single-block magnitude, section 3 of the analytics note; mu_1 + 4.5 to mu_1 + 9.5 for the 1989
law, whose comb is wider):

    run (plate units collected)   events  1-block  mu_1    window     b (LS)         b (MLE)
    1991 law, sigma = 0.01, nu -> 0, N = 1000:
    alpha = 3, l = 6   (2500)     2.02e6    85%   -7.46   [-6, -1)   0.915 +- 0.02   1.03
    alpha = 3, l = 6   (7000) *   5.69e6    85%   -7.46   [-6, -1)   0.908 +- 0.02   1.03
    alpha = 3, l = 8   (3000)     2.76e6    83%   -8.26   [-7, -2)   0.957 +- 0.01   0.98
    alpha = 3, l = 12  (1500)     1.62e6    81%   -9.26   [-8, -3)   0.918 +- 0.01   0.90
    alpha = 1, l = 6   (1800) *   5.27e6    58%   -8.00   [-3.5, 1)  0.364 +- 0.002  0.364
    1989 law, l = 10, (alpha, nu, N):
    (2.5, 0.01, 100)   (2000)     1.43e6    94%  -10.56   [-6, -1)   0.915 +- 0.03   0.88
    (2.5, 0.001, 100)  (600)      4.59e6    95%  -12.86   [-8, -3)   1.04 +- 0.04    1.05
    (2.5, 0.001, 400)  (150)      2.73e6    96%  -12.86   [-8, -3)   1.02 +- 0.05    1.04
    (1, 0.001, 100)    (500)      2.65e6    96%  -12.98   [-8, -3)   0.24 +- 0.05    0.28
                                                          [-5, 1)    0.31 +- 0.01    0.30
    (4, 0.01, 100)     (2000)     1.50e6    87%  -10.37   [-6, -1)   0.96 +- 0.07    1.05
(* run with the Illinois root finder this file used before the Hermite one: same model and
detector, transition times differing by < 1e-13 dt, a statistically equivalent trajectory.
(+- is the least-squares standard error from the scatter about the line, not a sampling error:
the comb of few-block magnitudes makes ln P wavy; moving a window edge by 0.5 moves b by ~0.05.)
So the published values are reproduced: b = 0.91-0.96 at alpha = 3 for l = 6, 8 and 12 (published
0.92, least squares), each with the crossover at mu_0 = 1.4-1.9 (minimum of P) and the rising
branch above it (slope +0.99 at l = 6, +1.07 at l = 8 over [mu_0, mu_0 + 2.75); paper: b' ~ -1)
to the peak of system-size events at mu ~ 5-6; at alpha = 1 a single scaling, b = 0.364 over
[-3.5, 1) (published 0.35), but not a pure exponential: the local slope falls from 0.5 near the
spike to 0.36 and rises again above mu = 1 (0.42 over [-7, 2)). The 1989 sets: b near 1 at
alpha = 2.5 and 4, and 0.24-0.31 at alpha = 1 (published ~0.35: lower here, and window
dependent). The least-squares fit weights every bin alike; the MLE, dominated by the populous
low end of the window, is higher (1.03 at l = 6). The two event readings agree event for event
for the 1991 law (nu -> 0) and give the same b to 0.01 for the 1989 law, where the
Carlson-Langer reading has 0.2-0.4% more events (a lattice cluster that contains two
Carlson-Langer events touching at one step, and the reverse).

For the JAX implementation (what this reference shows it must get right):
- Transitions inside a step: up to 9 sub-steps in one row at N = 1000 (1.15 per row on average),
  each transition located with ~4 RK4 trials of the whole slipping set. Under vmap a
  data-dependent number of splits per step runs at the pace of the worst lane; a fixed cap on
  splits per step must be reported when hit, not silently taken at the step end (that drops the
  order to 1 and, at the 2-block trigger threshold, halves the moment: analytics section 2).
- Commit to the crossed side of each root (a 1989 block starts with f >= 1 exactly, else its
  velocity turns negative at once) and evaluate phi at y = 2 alpha d U' without |.| inside the
  stages, so that trial steps past a velocity zero stay smooth.
- nu -> 0: the quiet row is one lattice row per lane in which that lane loads (P += 1 - max f)
  instead of integrating; lanes then have different row counts and different P. The trigger
  starts at the start of the next row; only stuck neighbours of slipping blocks can start.
  With nu > 0 every stuck block's force grows at rate nu: check all, or the most loaded far one.
- Absolute U grows like the plate travel (10^3-10^4 in these runs): float32 needs co-moving
  coordinates u = U - P (f = l^2 Lap u - u is unchanged; a loading shifts every u by -dP).
- 85% of events (1991, alpha = 3) are single-block events at one magnitude mu_1: a fit window
  that includes that spike or the few-block comb does not measure b.
- Dissipation integrated with the RK4 stages gives an energy check good to 0.01 (omega dt)^4.
"""

import argparse
import dataclasses
import math
import os
import time

import numba
import numpy as np

LAWS = {"1991": 0, "1989": 1}

# Integer diagnostics (Run.counts keys, in this order).
_COUNT_NAMES = (
    "events",
    "events_cl",
    "rows",
    "quiet_rows",
    "cells",
    "substeps",
    "trials",
    "onsets",
    "stops",
    "unlocated_stops",
    "restarts",
    "truncated",
    "rows_total",
    "cells_total",
    "locate_failures",
    "reversals",
    "max_substeps_per_row",
)
# Float diagnostics (Run.diagnostics keys, in this order).
_DIAG_NAMES = (
    "plate_work",
    "dissipation",
    "energy_start",
    "energy_end",
    "plate_travel",
    "plate_final",
    "time_final",
)


# ------------------------------------------------------------------------------ model pieces


@numba.njit(inline="always")
def _left(j, N, periodic):
    if j > 0:
        return j - 1
    if periodic and N > 1:
        return N - 1
    return -1


@numba.njit(inline="always")
def _right(j, N, periodic):
    if j < N - 1:
        return j + 1
    if periodic and N > 1:
        return 0
    return -1


@numba.njit(inline="always")
def _force(j, U, P, l2, N, periodic):
    """Spring force on block j: l^2 (U_{j+1} - 2 U_j + U_{j-1}) + (P - U_j), free end U_0 = U_1."""
    uj = U[j]
    jl = _left(j, N, periodic)
    jr = _right(j, N, periodic)
    dl = U[jl] - uj if jl >= 0 else 0.0
    dr = U[jr] - uj if jr >= 0 else 0.0
    return l2 * (dl + dr) + (P - uj)


@numba.njit(inline="always")
def _phi(law, y, sigma):
    """Slipping friction for y = 2 alpha |U'| (continued smoothly to small y < 0, see docstring)."""
    if law == 0:
        s1 = 1.0 - sigma
        y = max(y, -0.5 * s1)
        return s1 / (1.0 + y / s1)
    y = max(y, -0.5)
    return 1.0 / (1.0 + y)


@numba.njit(inline="always")
def _gap(law, f, ftol):
    """Onset event function of a stuck block: > 0 while stuck, <= 0 once it must start."""
    if law == 0:
        return (1.0 - ftol) - f
    return 1.0 - abs(f)


@numba.njit(inline="always")
def _mode_at_rest(law, f, ftol):
    """Mode of a block at rest with force f: 0 stuck, +1 / -1 slipping forward / backward."""
    if law == 0:
        return 1 if f >= 1.0 - ftol else 0
    if f >= 1.0:
        return 1
    if f <= -1.0:
        return -1
    return 0


@numba.njit
def _energy(U, V, P, l2, N, periodic):
    """Stored energy: plate springs + chain springs + kinetic."""
    e = 0.0
    for j in range(N):
        d = P - U[j]
        e += 0.5 * d * d + 0.5 * V[j] * V[j]
    for j in range(N - 1):
        d = U[j + 1] - U[j]
        e += 0.5 * l2 * d * d
    if periodic and N > 2:
        d = U[0] - U[N - 1]
        e += 0.5 * l2 * d * d
    elif periodic and N == 2:
        d = U[0] - U[1]
        e += 0.5 * l2 * d * d
    return e


@numba.njit
def _trial(
    h,
    P0,
    nu,
    act,
    nact,
    U,
    V,
    mode,
    Ust,
    Vst,
    a1,
    accU,
    accV,
    Unew,
    Vnew,
    law,
    l2,
    alpha2,
    sigma,
    N,
    periodic,
    sumU,
):
    """Classical RK4 over the slipping blocks for a sub-step h (stuck blocks held at rest).

    Writes Unew/Vnew for the slipping blocks and leaves Ust = Unew for them (so stuck
    neighbours' forces can be evaluated at the end point). Returns (friction dissipation, plate
    work) over the sub-step, integrated with the same RK4 weights."""
    h2 = 0.5 * h
    for i in range(nact):
        k = act[i]
        Ust[k] = U[k]
    # stage 1
    sD = 0.0
    for i in range(nact):
        k = act[i]
        d = mode[k]
        ph = _phi(law, alpha2 * d * V[k], sigma)
        a = _force(k, U, P0, l2, N, periodic) - d * ph
        a1[k] = a
        accU[k] = V[k]
        accV[k] = a
        sD += ph * d * V[k]
    dD = sD
    dW = 0.0
    if nu != 0.0:
        dW = nu * (N * P0 - sumU)
    for i in range(nact):
        k = act[i]
        Ust[k] = U[k] + h2 * V[k]
        Vst[k] = V[k] + h2 * a1[k]
    # stages 2 and 3 (at the midpoint)
    Pm = P0 + nu * h2
    for stage in range(2):
        sD = 0.0
        sU = 0.0
        for i in range(nact):
            k = act[i]
            d = mode[k]
            ph = _phi(law, alpha2 * d * Vst[k], sigma)
            a = _force(k, Ust, Pm, l2, N, periodic) - d * ph
            a1[k] = a
            accU[k] += 2.0 * Vst[k]
            accV[k] += 2.0 * a
            sD += ph * d * Vst[k]
            sU += Ust[k] - U[k]
        dD += 2.0 * sD
        if nu != 0.0:
            dW += 2.0 * nu * (N * Pm - (sumU + sU))
        c = h2 if stage == 0 else h
        for i in range(nact):
            k = act[i]
            Ust[k] = U[k] + c * Vst[k]
            Vst[k] = V[k] + c * a1[k]
    # stage 4
    P1 = P0 + nu * h
    sD = 0.0
    sU = 0.0
    for i in range(nact):
        k = act[i]
        d = mode[k]
        ph = _phi(law, alpha2 * d * Vst[k], sigma)
        a1[k] = _force(k, Ust, P1, l2, N, periodic) - d * ph
        sD += ph * d * Vst[k]
        sU += Ust[k] - U[k]
    dD += sD
    if nu != 0.0:
        dW += nu * (N * P1 - (sumU + sU))
    h6 = h / 6.0
    for i in range(nact):
        k = act[i]
        Unew[k] = U[k] + h6 * (accU[k] + Vst[k])
        Vnew[k] = V[k] + h6 * (accV[k] + a1[k])
    for i in range(nact):
        k = act[i]
        Ust[k] = Unew[k]
    return h6 * dD, h6 * dW


@numba.njit
def _eval_cands(
    cand, ctyp, nc, g, gp, mode, Vc, Uc, P1, law, l2, alpha2, sigma, nu, N, periodic, ftol
):
    """Event functions and their time derivatives at a state (Uc, Vc; Vc is 0 for stuck blocks):
    slipping candidates g = d U', g' = d U''; onset candidates g = gap(f), g' = -(df/dt) sgn f."""
    for c in range(nc):
        j = cand[c]
        if ctyp[c] != 1:
            d = mode[j]
            g[c] = d * Vc[j]
            gp[c] = d * _force(j, Uc, P1, l2, N, periodic) - _phi(law, alpha2 * d * Vc[j], sigma)
        else:
            f = _force(j, Uc, P1, l2, N, periodic)
            g[c] = _gap(law, f, ftol)
            jl = _left(j, N, periodic)
            jr = _right(j, N, periodic)
            df = nu
            if jl >= 0:
                df += l2 * Vc[jl]
            if jr >= 0:
                df += l2 * Vc[jr]
            gp[c] = -df if (law == 0 or f >= 0.0) else df


@numba.njit(inline="always")
def _hermite_root(a, b, fa, fpa, fb, fpb):
    """First sign change (fa >= 0 >= fb) of the cubic Hermite interpolant on [a, b] (bisection)."""
    H = b - a
    lo = 0.0
    hi = 1.0
    for _ in range(48):
        t = 0.5 * (lo + hi)
        t2 = t * t
        t3 = t2 * t
        p = (
            fa * (2 * t3 - 3 * t2 + 1)
            + H * fpa * (t3 - 2 * t2 + t)
            + fb * (-2 * t3 + 3 * t2)
            + H * fpb * (t3 - t2)
        )
        if p > 0.0:
            lo = t
        else:
            hi = t
    return a + H * hi


# ----------------------------------------------------------------------- union-find helpers


@numba.njit(inline="always")
def _find(parent, i):
    r = i
    while parent[r] != r:
        r = parent[r]
    while parent[i] != r:
        nxt = parent[i]
        parent[i] = r
        i = nxt
    return r


@numba.njit(inline="always")
def _merge(parent, fM, iA, a, b, cl):
    """Merge root b into root a. iA columns: n_points, start, last, first block, last block
    [, active segments (Carlson-Langer pool only)]."""
    parent[b] = a
    fM[a] += fM[b]
    iA[a, 0] += iA[b, 0]
    iA[a, 1] = min(iA[a, 1], iA[b, 1])
    iA[a, 2] = max(iA[a, 2], iA[b, 2])
    iA[a, 3] = min(iA[a, 3], iA[b, 3])
    iA[a, 4] = max(iA[a, 4], iA[b, 4])
    if cl:
        iA[a, 5] += iA[b, 5]
    return a


@numba.njit(inline="always")
def _emit(r, fM, iA, outM, outI, cnt, ci, collecting, cnt_flag):
    if not collecting:
        return
    k = cnt[ci]
    if k >= outM.shape[0]:
        cnt[cnt_flag] = 1
        return
    outM[k] = fM[r]
    outI[k, 0] = iA[r, 1]
    outI[k, 1] = iA[r, 2] - iA[r, 1] + 1
    outI[k, 2] = iA[r, 3]
    outI[k, 3] = iA[r, 4]
    outI[k, 4] = iA[r, 0]
    cnt[ci] = k + 1


@numba.njit
def _lat_row(
    n,
    cells,
    ncell,
    dUc,
    N,
    periodic,
    parent,
    fM,
    iA,
    free,
    inuse,
    flag_alive,
    flag_done,
    cur_lab,
    prev_lab,
    prev_cells,
    lst,
    outM,
    outI,
    cnt,
    collecting,
):
    """Streaming 4-connected labelling of one lattice row (step n) of slipping cells.

    lst: [n_free, n_prev, n_inuse]. A cluster with no cell in this row is closed and emitted."""
    for c in range(ncell):
        j = cells[c]
        lab = -1
        for side in range(3):
            if side == 0:
                jn = _left(j, N, periodic)
                src = cur_lab
            elif side == 1:
                jn = _right(j, N, periodic)
                src = cur_lab
            else:
                jn = j
                src = prev_lab
            if jn < 0 or src[jn] < 0:
                continue
            r = _find(parent, src[jn])
            if lab < 0:
                lab = r
            elif r != lab:
                lab = _merge(parent, fM, iA, lab, r, False)
        if lab < 0:
            lst[0] -= 1
            lab = free[lst[0]]
            parent[lab] = lab
            fM[lab] = 0.0
            iA[lab, 0] = 0
            iA[lab, 1] = n
            iA[lab, 2] = n
            iA[lab, 3] = j
            iA[lab, 4] = j
            inuse[lst[2]] = lab
            lst[2] += 1
        cur_lab[j] = lab
        fM[lab] += dUc[c]
        iA[lab, 0] += 1
        iA[lab, 2] = max(iA[lab, 2], n)
        iA[lab, 3] = min(iA[lab, 3], j)
        iA[lab, 4] = max(iA[lab, 4], j)
    for c in range(ncell):
        j = cells[c]
        r = _find(parent, cur_lab[j])
        cur_lab[j] = r
        flag_alive[r] = True
    for p in range(lst[1]):
        j = prev_cells[p]
        r = _find(parent, prev_lab[j])
        if not flag_alive[r] and not flag_done[r]:
            flag_done[r] = True
            _emit(r, fM, iA, outM, outI, cnt, 0, collecting, 11)
    keep = 0
    for q in range(lst[2]):
        idx = inuse[q]
        if parent[idx] == idx and flag_alive[idx] and not flag_done[idx]:
            inuse[keep] = idx
            keep += 1
        else:
            free[lst[0]] = idx
            lst[0] += 1
        flag_alive[idx] = False
        flag_done[idx] = False
    lst[2] = keep
    for p in range(lst[1]):
        prev_lab[prev_cells[p]] = -1
    for c in range(ncell):
        j = cells[c]
        prev_lab[j] = cur_lab[j]
        cur_lab[j] = -1
        prev_cells[c] = j
    lst[1] = ncell


@numba.njit
def _cl_onset(
    j,
    n,
    U,
    mode,
    seg_id,
    seg_U0,
    seg_n0,
    seg_ovl,
    last_step,
    last_id,
    N,
    periodic,
    cpar,
    cM,
    cI,
    cfree,
    cinuse,
    clst,
    cnt,
):
    """Carlson-Langer reading: block j starts; it joins the event(s) of its slipping neighbours."""
    root = -1
    for side in range(2):
        jn = _left(j, N, periodic) if side == 0 else _right(j, N, periodic)
        if jn < 0 or mode[jn] == 0 or seg_id[jn] < 0:
            continue
        r = _find(cpar, seg_id[jn])
        if root < 0:
            root = r
        elif r != root:
            root = _merge(cpar, cM, cI, root, r, True)
    if root < 0:
        if clst[0] == 0:
            cnt[14] += 1  # pool exhausted (never seen); the event is dropped
            seg_id[j] = -1
            return
        clst[0] -= 1
        root = cfree[clst[0]]
        cpar[root] = root
        cM[root] = 0.0
        cI[root, 0] = 0
        cI[root, 1] = n
        cI[root, 2] = n
        cI[root, 3] = j
        cI[root, 4] = j
        cI[root, 5] = 0
        cinuse[clst[1]] = root
        clst[1] += 1
    cI[root, 5] += 1
    cI[root, 3] = min(cI[root, 3], j)
    cI[root, 4] = max(cI[root, 4], j)
    seg_ovl[j] = 1 if (last_step[j] == n and _find(cpar, last_id[j]) == root) else 0
    seg_id[j] = root
    seg_U0[j] = U[j]
    seg_n0[j] = n


@numba.njit
def _cl_stop(
    j,
    n,
    U,
    seg_id,
    seg_U0,
    seg_n0,
    seg_ovl,
    last_step,
    last_id,
    cpar,
    cM,
    cI,
    outM,
    outI,
    cnt,
    collecting,
):
    """Carlson-Langer reading: block j sticks; its segment is added to its event."""
    if seg_id[j] < 0:
        return
    r = _find(cpar, seg_id[j])
    cM[r] += U[j] - seg_U0[j]
    cI[r, 0] += n - seg_n0[j] + 1 - seg_ovl[j]
    cI[r, 2] = max(cI[r, 2], n)
    cI[r, 5] -= 1
    last_step[j] = n
    last_id[j] = r
    seg_id[j] = -1
    if cI[r, 5] == 0:
        _emit(r, cM, cI, outM, outI, cnt, 1, collecting, 11)


@numba.njit
def _cl_row_end(act, nact, seg_id, cpar, cI, cfree, cinuse, clst):
    """Free the Carlson-Langer ids no longer referenced (closed events and merged children)."""
    for i in range(nact):
        k = act[i]
        if seg_id[k] >= 0:
            seg_id[k] = _find(cpar, seg_id[k])
    keep = 0
    for q in range(clst[1]):
        idx = cinuse[q]
        if cpar[idx] == idx and cI[idx, 5] > 0:
            cinuse[keep] = idx
            keep += 1
        else:
            cfree[clst[0]] = idx
            clst[0] += 1
    clst[1] = keep


# --------------------------------------------------------------------------- segment tree


@numba.njit(inline="always")
def _tree_set(tree, size, j, val):
    i = size + j
    tree[i] = val
    i >>= 1
    while i >= 1:
        a = tree[2 * i]
        b = tree[2 * i + 1]
        tree[i] = max(a, b)
        i >>= 1


@numba.njit(inline="always")
def _tree_argmax(tree, size):
    i = 1
    while i < size:
        i = 2 * i if tree[2 * i] >= tree[2 * i + 1] else 2 * i + 1
    return i - size


# ------------------------------------------------------------------------------ the engine


@numba.njit
def _core(
    U,
    law,
    l,
    alpha,
    sigma,
    nu,
    dt,
    periodic,
    burn_travel,
    collect_travel,
    max_events,
    max_rows_total,
    ftol,
    evM,
    evI,
    clM,
    clI,
    rec_mask,
    rec_dU,
    rec_U,
    rec_step,
    diag,
    cnt,
    travel,
    final_V,
    final_mode,
):
    """Run one chain from rest at U (modified in place). See the module docstring."""
    N = U.shape[0]
    l2 = l * l
    alpha2 = 2.0 * alpha
    V = np.zeros(N)
    mode = np.zeros(N, np.int64)
    fresh = np.zeros(N, np.bool_)
    act = np.empty(N, np.int64)
    pos = np.full(N, -1, np.int64)
    nact = 0
    Ust = U.copy()
    Vst = np.zeros(N)
    a1 = np.zeros(N)
    accU = np.zeros(N)
    accV = np.zeros(N)
    Unew = U.copy()
    Vnew = np.zeros(N)
    # candidates of the current sub-step
    ncap = 2 * N + 2
    cand = np.empty(ncap, np.int64)
    ctyp = np.empty(ncap, np.int64)
    g0 = np.empty(ncap)
    ga = np.empty(ncap)
    gb = np.empty(ncap)
    gs = np.empty(ncap)
    gp0 = np.empty(ncap)
    gpa = np.empty(ncap)
    gpb = np.empty(ncap)
    gps = np.empty(ncap)
    cmark = np.zeros(N, np.bool_)
    started = np.empty(4 * N + 4, np.int64)
    stopped = np.empty(N, np.int64)
    # lattice row
    in_row = np.zeros(N, np.bool_)
    row_cells = np.empty(N, np.int64)
    U0row = np.zeros(N)
    dUc = np.zeros(N)
    # lattice detector
    lcap = 2 * N + 8
    lpar = np.arange(lcap)
    lM = np.zeros(lcap)
    lI = np.zeros((lcap, 5), np.int64)
    lfree = np.arange(lcap)[::-1].copy()
    linuse = np.empty(lcap, np.int64)
    lalive = np.zeros(lcap, np.bool_)
    ldone = np.zeros(lcap, np.bool_)
    cur_lab = np.full(N, -1, np.int64)
    prev_lab = np.full(N, -1, np.int64)
    prev_cells = np.empty(N, np.int64)
    lst = np.array([lcap, 0, 0], np.int64)
    # Carlson-Langer detector
    ccap = 4 * N + 64
    cpar = np.arange(ccap)
    cM = np.zeros(ccap)
    cI = np.zeros((ccap, 6), np.int64)
    cfree = np.arange(ccap)[::-1].copy()
    cinuse = np.empty(ccap, np.int64)
    clst = np.array([ccap, 0], np.int64)
    seg_id = np.full(N, -1, np.int64)
    seg_U0 = np.zeros(N)
    seg_n0 = np.zeros(N, np.int64)
    seg_ovl = np.zeros(N, np.int64)
    last_step = np.full(N, -1, np.int64)
    last_id = np.zeros(N, np.int64)
    # loading (nu = 0): segment tree over c_j = f_j - P
    size = 1
    while size < N:
        size *= 2
    tree = np.full(2 * size, -np.inf)
    touched = np.zeros(N, np.bool_)
    tlist = np.empty(N, np.int64)
    ntouch = 0
    if nu == 0.0:
        for j in range(N):
            tree[size + j] = _force(j, U, 0.0, l2, N, periodic)
        for i in range(size - 1, 0, -1):
            a = tree[2 * i]
            b = tree[2 * i + 1]
            tree[i] = max(a, b)
    ftol_law = ftol if law == 0 else 0.0
    for q in range(cnt.shape[0]):
        cnt[q] = 0

    n = 0  # lattice row (step) index
    P = 0.0
    sumU = 0.0
    for j in range(N):
        sumU += U[j]
    P_run0 = 0.0
    collecting = False
    Wk = 0.0
    Dk = 0.0
    E0 = 0.0
    Pc0 = 0.0
    Uc0 = U.copy()
    rows_c = 0
    rec_n = 0
    tol_s = 1e-13 * dt
    max_sub = 64 + 16 * N

    while True:
        # ------------------------------------------------------ all blocks stuck: load / skip
        if nact == 0:
            if nu == 0.0:
                for i in range(ntouch):
                    k = tlist[i]
                    touched[k] = False
                    for jn in (_left(k, N, periodic), k, _right(k, N, periodic)):
                        if jn >= 0:
                            _tree_set(tree, size, jn, _force(jn, U, 0.0, l2, N, periodic))
                ntouch = 0
                # the quiet row of the loading (closes every open cluster)
                _lat_row(
                    n,
                    row_cells,
                    0,
                    dUc,
                    N,
                    periodic,
                    lpar,
                    lM,
                    lI,
                    lfree,
                    linuse,
                    lalive,
                    ldone,
                    cur_lab,
                    prev_lab,
                    prev_cells,
                    lst,
                    evM,
                    evI,
                    cnt,
                    collecting,
                )
                if collecting:
                    cnt[3] += 1
                    rows_c += 1
                    if rec_n < rec_mask.shape[0]:
                        rec_step[rec_n] = n
                        for j in range(N):
                            rec_U[rec_n, j] = U[j]
                        rec_n += 1
                n += 1
            else:
                fmax = -np.inf
                for j in range(N):
                    f = _force(j, U, P, l2, N, periodic)
                    fmax = max(fmax, f)
                kq = math.floor(((1.0 - ftol_law) - fmax) / (nu * dt))
                if kq >= 1:
                    _lat_row(
                        n,
                        row_cells,
                        0,
                        dUc,
                        N,
                        periodic,
                        lpar,
                        lM,
                        lI,
                        lfree,
                        linuse,
                        lalive,
                        ldone,
                        cur_lab,
                        prev_lab,
                        prev_cells,
                        lst,
                        evM,
                        evI,
                        cnt,
                        collecting,
                    )
                    P1 = nu * ((n + kq) * dt)
                    if collecting:
                        Wk += (P1 - P) * (N * P - sumU) + 0.5 * N * (P1 - P) * (P1 - P)
                        cnt[3] += 1
                        rows_c += kq
                        if rec_n < rec_mask.shape[0]:
                            rec_step[rec_n] = n
                            for j in range(N):
                                rec_U[rec_n, j] = U[j]
                            rec_n += 1
                    n += kq
                    P = P1
            # collection boundaries (only here, with every block stuck)
            if not collecting and P - P_run0 >= burn_travel:
                _lat_row(
                    n,
                    row_cells,
                    0,
                    dUc,
                    N,
                    periodic,
                    lpar,
                    lM,
                    lI,
                    lfree,
                    linuse,
                    lalive,
                    ldone,
                    cur_lab,
                    prev_lab,
                    prev_cells,
                    lst,
                    evM,
                    evI,
                    cnt,
                    collecting,
                )
                collecting = True
                for q in range(cnt.shape[0]):
                    if q != 12 and q != 13:  # rows_total and cells_total span the whole run
                        cnt[q] = 0
                E0 = _energy(U, V, P, l2, N, periodic)
                Pc0 = P
                Uc0[:] = U
                Wk = 0.0
                Dk = 0.0
                rows_c = 0
            elif collecting and (
                cnt[0] >= max_events
                or P - Pc0 >= collect_travel
                or rows_c >= max_rows_total
                or cnt[11] != 0
            ):
                break
            if n >= max_rows_total and not collecting:
                cnt[11] = 2
                break
            if nu == 0.0:
                # move the plate until the most loaded block reaches threshold; it starts
                jm = _tree_argmax(tree, size)
                fm = _force(jm, U, P, l2, N, periodic)
                dP = 1.0 - fm
                if collecting:
                    Wk += dP * (N * P - sumU) + 0.5 * N * dP * dP
                P += dP
                d0 = 1
                if law == 1 and fm <= -1.0:
                    d0 = -1
                mode[jm] = d0
                fresh[jm] = True
                act[nact] = jm
                pos[jm] = nact
                nact += 1
                _cl_onset(
                    jm,
                    n,
                    U,
                    mode,
                    seg_id,
                    seg_U0,
                    seg_n0,
                    seg_ovl,
                    last_step,
                    last_id,
                    N,
                    periodic,
                    cpar,
                    cM,
                    cI,
                    cfree,
                    cinuse,
                    clst,
                    cnt,
                )
                cnt[7] += 1
                if not touched[jm]:
                    touched[jm] = True
                    tlist[ntouch] = jm
                    ntouch += 1
                # neighbours tied at threshold start with it (cascade)
                nst = 1
                started[0] = jm
                q = 0
                while q < nst:
                    k = started[q]
                    q += 1
                    for jn in (_left(k, N, periodic), _right(k, N, periodic)):
                        if jn >= 0 and mode[jn] == 0:
                            f = _force(jn, U, P, l2, N, periodic)
                            if _gap(law, f, ftol_law) <= 0.0:
                                mode[jn] = 1 if f > 0 else -1
                                fresh[jn] = True
                                act[nact] = jn
                                pos[jn] = nact
                                nact += 1
                                _cl_onset(
                                    jn,
                                    n,
                                    U,
                                    mode,
                                    seg_id,
                                    seg_U0,
                                    seg_n0,
                                    seg_ovl,
                                    last_step,
                                    last_id,
                                    N,
                                    periodic,
                                    cpar,
                                    cM,
                                    cI,
                                    cfree,
                                    cinuse,
                                    clst,
                                    cnt,
                                )
                                cnt[7] += 1
                                if not touched[jn]:
                                    touched[jn] = True
                                    tlist[ntouch] = jn
                                    ntouch += 1
                                if nst < started.shape[0]:
                                    started[nst] = jn
                                    nst += 1

        if n >= max_rows_total:
            cnt[11] = 2
            break

        # -------------------------------------------------------------- one lattice row (step)
        ncell = 0
        for i in range(nact):
            k = act[i]
            in_row[k] = True
            row_cells[ncell] = k
            ncell += 1
            U0row[k] = U[k]
        s = 0.0
        nsub = 0
        while s < dt:
            nsub += 1
            if nsub > max_sub:
                cnt[11] = 3
                break
            cnt[5] += 1
            h = dt - s
            P0 = P if nu == 0.0 else nu * (n * dt + s)
            # candidates: 0 stop (slipping, velocity > 0 at s), 2 fresh (slipping, started at
            # rest: crosses when its velocity turns strictly negative), 1 onset (stuck neighbours
            # of slipping blocks; with nu > 0 also the most loaded of the other stuck blocks)
            nc = 0
            for i in range(nact):
                k = act[i]
                cand[nc] = k
                ctyp[nc] = 2 if fresh[k] else 0
                g0[nc] = mode[k] * V[k]
                nc += 1
            for i in range(nact):
                k = act[i]
                for jn in (_left(k, N, periodic), _right(k, N, periodic)):
                    if jn >= 0 and mode[jn] == 0 and not cmark[jn]:
                        cmark[jn] = True
                        cand[nc] = jn
                        ctyp[nc] = 1
                        g0[nc] = _gap(law, _force(jn, U, P0, l2, N, periodic), ftol_law)
                        nc += 1
            if nu != 0.0:
                jf = -1
                ff = -np.inf
                for j in range(N):
                    if mode[j] == 0 and not cmark[j]:
                        f = _force(j, U, P0, l2, N, periodic)
                        if f > ff:
                            ff = f
                            jf = j
                if jf >= 0:
                    cand[nc] = jf
                    ctyp[nc] = 1
                    g0[nc] = _gap(law, ff, ftol_law)
                    nc += 1
            for c in range(nc):
                if ctyp[c] == 1:
                    cmark[cand[c]] = False
            # a stuck block already at threshold here (a step that starts exactly at an onset
            # after a skip, or rounding between the end of one sub-step and the start of the
            # next) starts now, in zero time
            nst = 0
            for c in range(nc):
                if ctyp[c] == 1 and g0[c] <= 0.0:
                    j = cand[c]
                    f = _force(j, U, P0, l2, N, periodic)
                    mode[j] = 1 if (law == 0 or f > 0) else -1
                    fresh[j] = True
                    V[j] = 0.0
                    act[nact] = j
                    pos[j] = nact
                    nact += 1
                    started[nst] = j
                    nst += 1
            if nst > 0:
                for q in range(nst):
                    j = started[q]
                    cnt[7] += 1
                    _cl_onset(
                        j,
                        n,
                        U,
                        mode,
                        seg_id,
                        seg_U0,
                        seg_n0,
                        seg_ovl,
                        last_step,
                        last_id,
                        N,
                        periodic,
                        cpar,
                        cM,
                        cI,
                        cfree,
                        cinuse,
                        clst,
                        cnt,
                    )
                    if nu == 0.0 and not touched[j]:
                        touched[j] = True
                        tlist[ntouch] = j
                        ntouch += 1
                    if not in_row[j]:
                        in_row[j] = True
                        row_cells[ncell] = j
                        ncell += 1
                        U0row[j] = U[j]
                continue

            _eval_cands(
                cand,
                ctyp,
                nc,
                g0,
                gp0,
                mode,
                V,
                U,
                P0,
                law,
                l2,
                alpha2,
                sigma,
                nu,
                N,
                periodic,
                ftol_law,
            )
            dD, dW = _trial(
                h,
                P0,
                nu,
                act,
                nact,
                U,
                V,
                mode,
                Ust,
                Vst,
                a1,
                accU,
                accV,
                Unew,
                Vnew,
                law,
                l2,
                alpha2,
                sigma,
                N,
                periodic,
                sumU,
            )
            cnt[6] += 1
            _eval_cands(
                cand,
                ctyp,
                nc,
                gb,
                gpb,
                mode,
                Vnew,
                Ust,
                P0 + nu * h,
                law,
                l2,
                alpha2,
                sigma,
                nu,
                N,
                periodic,
                ftol_law,
            )
            target = -1
            for c in range(nc):
                if gb[c] < 0.0 or (gb[c] == 0.0 and ctyp[c] != 2):
                    target = c
                    break
            b = h
            if target >= 0:
                # locate the earliest transition in (0, h]: the root of the target's cubic
                # Hermite interpolant (values and time derivatives at both ends of the bracket),
                # aimed a little past it, until the crossed end is within tol_s of the root
                a = 0.0
                for c in range(nc):
                    ga[c] = g0[c]
                    gpa[c] = gp0[c]
                last = h
                it = 0
                while it < 100:
                    target = -1
                    best = np.inf
                    for c in range(nc):
                        if gb[c] < 0.0 or (gb[c] == 0.0 and ctyp[c] != 2):
                            r = _hermite_root(a, b, ga[c], gpa[c], gb[c], gpb[c])
                            if r < best:
                                best = r
                                target = c
                    if b - best <= tol_s or b - a <= tol_s:
                        break
                    it += 1
                    sn = best + 0.5 * tol_s
                    if not (sn > a and sn < b):
                        sn = 0.5 * (a + b)
                    if it > 8 and it % 2 == 0:
                        sn = 0.5 * (a + b)  # safeguard: bisect every other try if slow
                    dD, dW = _trial(
                        sn,
                        P0,
                        nu,
                        act,
                        nact,
                        U,
                        V,
                        mode,
                        Ust,
                        Vst,
                        a1,
                        accU,
                        accV,
                        Unew,
                        Vnew,
                        law,
                        l2,
                        alpha2,
                        sigma,
                        N,
                        periodic,
                        sumU,
                    )
                    cnt[6] += 1
                    last = sn
                    _eval_cands(
                        cand,
                        ctyp,
                        nc,
                        gs,
                        gps,
                        mode,
                        Vnew,
                        Ust,
                        P0 + nu * sn,
                        law,
                        l2,
                        alpha2,
                        sigma,
                        nu,
                        N,
                        periodic,
                        ftol_law,
                    )
                    crossed = False
                    for c in range(nc):
                        if gs[c] < 0.0 or (gs[c] == 0.0 and ctyp[c] != 2):
                            crossed = True
                            break
                    if crossed:
                        b = sn
                        for c in range(nc):
                            gb[c] = gs[c]
                            gpb[c] = gps[c]
                    else:
                        a = sn
                        for c in range(nc):
                            ga[c] = gs[c]
                            gpa[c] = gps[c]
                if it >= 100:
                    cnt[14] += 1
                if last != b:
                    dD, dW = _trial(
                        b,
                        P0,
                        nu,
                        act,
                        nact,
                        U,
                        V,
                        mode,
                        Ust,
                        Vst,
                        a1,
                        accU,
                        accV,
                        Unew,
                        Vnew,
                        law,
                        l2,
                        alpha2,
                        sigma,
                        N,
                        periodic,
                        sumU,
                    )
                    cnt[6] += 1
                    _eval_cands(
                        cand,
                        ctyp,
                        nc,
                        gb,
                        gpb,
                        mode,
                        Vnew,
                        Ust,
                        P0 + nu * b,
                        law,
                        l2,
                        alpha2,
                        sigma,
                        nu,
                        N,
                        periodic,
                        ftol_law,
                    )
            # commit the sub-step [s, s + b]
            for i in range(nact):
                k = act[i]
                sumU += Unew[k] - U[k]
                U[k] = Unew[k]
                V[k] = Vnew[k]
                Ust[k] = U[k]
            if collecting:
                Dk += dD
                Wk += dW
            s = dt if b == h else s + b
            Pn = P if nu == 0.0 else nu * (n * dt + s)
            # transitions at the commit point; onsets first (Carlson-Langer membership sees the
            # neighbours that slipped up to this instant), then stops
            nstop = 0
            nst = 0
            for c in range(nc):
                if ctyp[c] == 2:
                    dv = gb[c] if target >= 0 else mode[cand[c]] * V[cand[c]]
                    if dv > 0.0:
                        fresh[cand[c]] = False
                    elif dv < 0.0:
                        stopped[nstop] = cand[c]
                        nstop += 1
                        if target < 0 or c != target:
                            cnt[9] += 1  # a fresh block turned back unlocated (not seen)
            if target >= 0:
                for c in range(nc):
                    if gb[c] <= 0.0 and ctyp[c] != 2:
                        j = cand[c]
                        if ctyp[c] == 0:
                            stopped[nstop] = j
                            nstop += 1
                        elif mode[j] == 0:
                            f = _force(j, U, Pn, l2, N, periodic)
                            mode[j] = 1 if (law == 0 or f > 0) else -1
                            fresh[j] = True
                            V[j] = 0.0
                            act[nact] = j
                            pos[j] = nact
                            nact += 1
                            started[nst] = j
                            nst += 1
                q = 0
                while q < nst:
                    k = started[q]
                    q += 1
                    for jn in (_left(k, N, periodic), _right(k, N, periodic)):
                        if jn >= 0 and mode[jn] == 0:
                            f = _force(jn, U, Pn, l2, N, periodic)
                            if _gap(law, f, ftol_law) <= 0.0:
                                mode[jn] = 1 if (law == 0 or f > 0) else -1
                                fresh[jn] = True
                                act[nact] = jn
                                pos[jn] = nact
                                nact += 1
                                if nst < started.shape[0]:
                                    started[nst] = jn
                                    nst += 1
                for q in range(nst):
                    k = started[q]
                    cnt[7] += 1
                    _cl_onset(
                        k,
                        n,
                        U,
                        mode,
                        seg_id,
                        seg_U0,
                        seg_n0,
                        seg_ovl,
                        last_step,
                        last_id,
                        N,
                        periodic,
                        cpar,
                        cM,
                        cI,
                        cfree,
                        cinuse,
                        clst,
                        cnt,
                    )
                    if nu == 0.0 and not touched[k]:
                        touched[k] = True
                        tlist[ntouch] = k
                        ntouch += 1
                    if s < dt and not in_row[k]:
                        in_row[k] = True
                        row_cells[ncell] = k
                        ncell += 1
                        U0row[k] = U[k]
            for q in range(nstop):
                k = stopped[q]
                if mode[k] == 0:
                    continue
                f = _force(k, U, Pn, l2, N, periodic)
                m = _mode_at_rest(law, f, ftol_law)
                V[k] = 0.0
                if m == 0:
                    cnt[8] += 1
                    mode[k] = 0
                    Vnew[k] = 0.0
                    fresh[k] = False
                    i = pos[k]
                    nact -= 1
                    kk = act[nact]
                    act[i] = kk
                    pos[kk] = i
                    pos[k] = -1
                    _cl_stop(
                        k,
                        n,
                        U,
                        seg_id,
                        seg_U0,
                        seg_n0,
                        seg_ovl,
                        last_step,
                        last_id,
                        cpar,
                        cM,
                        cI,
                        clM,
                        clI,
                        cnt,
                        collecting,
                    )
                else:
                    cnt[10 if m == mode[k] else 15] += 1
                    mode[k] = m
                    fresh[k] = True
        # ---------------------------------------------------------------------- row done
        cnt[16] = max(cnt[16], nsub)
        for c in range(ncell):
            k = row_cells[c]
            dUc[c] = U[k] - U0row[k]
            in_row[k] = False
        _lat_row(
            n,
            row_cells,
            ncell,
            dUc,
            N,
            periodic,
            lpar,
            lM,
            lI,
            lfree,
            linuse,
            lalive,
            ldone,
            cur_lab,
            prev_lab,
            prev_cells,
            lst,
            evM,
            evI,
            cnt,
            collecting,
        )
        _cl_row_end(act, nact, seg_id, cpar, cI, cfree, cinuse, clst)
        cnt[13] += ncell
        cnt[12] += 1
        if collecting:
            cnt[4] += ncell
            rows_c += 1
            if rec_n < rec_mask.shape[0]:
                rec_step[rec_n] = n
                for c in range(ncell):
                    k = row_cells[c]
                    rec_mask[rec_n, k] = True
                    rec_dU[rec_n, k] = dUc[c]
                for j in range(N):
                    rec_U[rec_n, j] = U[j]
                rec_n += 1
        n += 1
        if cnt[11] == 3:
            break
        if nu != 0.0:
            P = nu * (n * dt)
        if collecting and cnt[11] == 1 and nact == 0:
            break

    # flush the detector (emits clusters still open), final diagnostics
    _lat_row(
        n,
        row_cells,
        0,
        dUc,
        N,
        periodic,
        lpar,
        lM,
        lI,
        lfree,
        linuse,
        lalive,
        ldone,
        cur_lab,
        prev_lab,
        prev_cells,
        lst,
        evM,
        evI,
        cnt,
        collecting,
    )
    diag[0] = Wk
    diag[1] = Dk
    diag[2] = E0
    diag[3] = _energy(U, V, P, l2, N, periodic)
    diag[4] = P - Pc0
    diag[5] = P
    diag[6] = n * dt if nu != 0.0 else 0.0
    cnt[2] = rows_c
    for j in range(N):
        travel[j] = U[j] - Uc0[j]
        final_V[j] = V[j]
        final_mode[j] = mode[j]
    return rec_n


@numba.njit(parallel=True)
def _core_batch(
    U0s,
    law,
    l,
    alpha,
    sigma,
    nu,
    dt,
    periodic,
    burn_travel,
    collect_travel,
    max_events,
    max_rows_total,
    ftol,
    evM,
    evI,
    clM,
    clI,
    diag,
    cnt,
    travel,
    final_V,
    final_mode,
):
    B, N = U0s.shape
    for b in numba.prange(B):
        U = U0s[b].copy()
        rec_mask = np.zeros((0, N), np.bool_)
        rec_dU = np.zeros((0, N))
        rec_U = np.zeros((0, N))
        rec_step = np.zeros(0, np.int64)
        _core(
            U,
            law,
            l,
            alpha,
            sigma,
            nu,
            dt,
            periodic,
            burn_travel,
            collect_travel,
            max_events,
            max_rows_total,
            ftol,
            evM[b],
            evI[b],
            clM[b],
            clI[b],
            rec_mask,
            rec_dU,
            rec_U,
            rec_step,
            diag[b],
            cnt[b],
            travel[b],
            final_V[b],
            final_mode[b],
        )


# ------------------------------------------------------------------------------ Python API


@dataclasses.dataclass
class Events:
    """Events of one run, in the order they closed. moment M = sum of block slips, mu = ln M."""

    moment: np.ndarray
    start_step: np.ndarray
    duration: np.ndarray
    first_block: np.ndarray
    last_block: np.ndarray
    n_points: np.ndarray

    @property
    def mu(self):
        return np.log(self.moment)

    def __len__(self):
        return len(self.moment)

    def sorted(self):
        """The events ordered by (start step, first block): a canonical order for comparisons."""
        order = np.lexsort((self.first_block, self.start_step))
        return Events(*(getattr(self, f.name)[order] for f in dataclasses.fields(self)))


@dataclasses.dataclass
class Run:
    events: Events  # 4-connected clusters of the (step, block) lattice
    events_cl: Events  # Carlson-Langer reading
    diagnostics: dict  # plate_work, dissipation, energy_start/end, plate_travel, ...
    counts: dict  # events, rows, cells, onsets, stops, unlocated_stops, truncated, ...
    block_travel: np.ndarray  # displacement of each block over the collection
    U: np.ndarray  # final state
    V: np.ndarray
    mode: np.ndarray
    record: dict | None  # with record_rows > 0: step, mask, dU, U (one row per lattice row)
    params: dict


def initial_state(n_blocks, seed, u_scale=1e-3):
    """U_j = -u_scale * r_j, r_j uniform in [0, 1) from numpy.random.default_rng(seed); at rest."""
    rng = np.random.default_rng(seed)
    return -u_scale * rng.random(n_blocks)


def _events(M, I):
    return Events(
        M.copy(), I[:, 0].copy(), I[:, 1].copy(), I[:, 2].copy(), I[:, 3].copy(), I[:, 4].copy()
    )


def _check(law, nu, dt):
    if law not in LAWS:
        raise ValueError(f"law={law!r}: use '1991' or '1989'")
    if LAWS[law] == 1 and not nu > 0.0:
        raise ValueError("the 1989 law needs nu > 0 (a block at f = 1 has zero acceleration)")
    if not (nu >= 0.0 and dt > 0.0):
        raise ValueError("need nu >= 0 and dt > 0")


def simulate(
    n_blocks,
    l,
    alpha,
    sigma=0.01,
    *,
    law="1991",
    nu=0.0,
    dt=0.02,
    seed=0,
    u_scale=1e-3,
    u_init=None,
    burn_travel=0.0,
    collect_travel=np.inf,
    max_events=100_000,
    max_rows=10**12,
    periodic=False,
    record_rows=0,
    ftol=1e-12,
):
    """One run. burn_travel / collect_travel are plate travels; collection ends at the first
    moment with every block stuck once max_events events, collect_travel or max_rows (lattice
    rows collected) is reached. Returns a `Run`."""
    _check(law, nu, dt)
    U = np.array(
        initial_state(n_blocks, seed, u_scale) if u_init is None else u_init, dtype=np.float64
    )
    N = U.shape[0]
    cap = int(max_events) + 4 * N + 16
    evM, clM = np.zeros(cap), np.zeros(cap)
    evI, clI = np.zeros((cap, 5), np.int64), np.zeros((cap, 5), np.int64)
    R = int(record_rows)
    rec = (np.zeros((R, N), np.bool_), np.zeros((R, N)), np.zeros((R, N)), np.zeros(R, np.int64))
    diag = np.zeros(len(_DIAG_NAMES))
    cnt = np.zeros(len(_COUNT_NAMES), np.int64)
    travel, fV, fmode = np.zeros(N), np.zeros(N), np.zeros(N, np.int64)
    rec_n = _core(
        U,
        LAWS[law],
        float(l),
        float(alpha),
        float(sigma),
        float(nu),
        float(dt),
        bool(periodic),
        float(burn_travel),
        float(collect_travel),
        int(max_events),
        int(max_rows),
        float(ftol),
        evM,
        evI,
        clM,
        clI,
        *rec,
        diag,
        cnt,
        travel,
        fV,
        fmode,
    )
    record = None
    if R:
        record = {
            "step": rec[3][:rec_n],
            "mask": rec[0][:rec_n],
            "dU": rec[1][:rec_n],
            "U": rec[2][:rec_n],
        }
    params = {
        "n_blocks": N,
        "l": l,
        "alpha": alpha,
        "sigma": sigma,
        "law": law,
        "nu": nu,
        "dt": dt,
        "seed": seed,
        "u_scale": u_scale,
        "burn_travel": burn_travel,
        "periodic": periodic,
        "ftol": ftol,
    }
    return Run(
        _events(evM[: cnt[0]], evI[: cnt[0]]),
        _events(clM[: cnt[1]], clI[: cnt[1]]),
        dict(zip(_DIAG_NAMES, diag.tolist())),
        dict(zip(_COUNT_NAMES, cnt.tolist())),
        travel,
        U,
        fV,
        fmode,
        record,
        params,
    )


def simulate_batch(
    seeds,
    n_blocks,
    l,
    alpha,
    sigma=0.01,
    *,
    law="1991",
    nu=0.0,
    dt=0.02,
    u_scale=1e-3,
    burn_travel=0.0,
    collect_travel=np.inf,
    max_events=100_000,
    max_rows=10**12,
    periodic=False,
    ftol=1e-12,
    dtype=np.float64,
):
    """`simulate` for several seeds at once, numba.prange over the batch (honours
    numba.set_num_threads). Returns a list of `Run` (record None), equal to separate
    `simulate` calls bit for bit. `dtype=np.float32` stores the positions U in float32 (the
    arithmetic stays float64, as numba promotes): what absolute float32 positions do
    (benchmarks/accuracy/float32.py)."""
    _check(law, nu, dt)
    seeds = list(seeds)
    B, N = len(seeds), int(n_blocks)
    U0s = np.stack([initial_state(N, s, u_scale) for s in seeds]).astype(dtype)
    cap = int(max_events) + 4 * N + 16
    evM, clM = np.zeros((B, cap)), np.zeros((B, cap))
    evI, clI = np.zeros((B, cap, 5), np.int64), np.zeros((B, cap, 5), np.int64)
    diag = np.zeros((B, len(_DIAG_NAMES)))
    cnt = np.zeros((B, len(_COUNT_NAMES)), np.int64)
    travel, fV, fmode = np.zeros((B, N)), np.zeros((B, N)), np.zeros((B, N), np.int64)
    _core_batch(
        U0s,
        LAWS[law],
        float(l),
        float(alpha),
        float(sigma),
        float(nu),
        float(dt),
        bool(periodic),
        float(burn_travel),
        float(collect_travel),
        int(max_events),
        int(max_rows),
        float(ftol),
        evM,
        evI,
        clM,
        clI,
        diag,
        cnt,
        travel,
        fV,
        fmode,
    )
    runs = []
    for b in range(B):
        c = cnt[b]
        params = {
            "n_blocks": N,
            "l": l,
            "alpha": alpha,
            "sigma": sigma,
            "law": law,
            "nu": nu,
            "dt": dt,
            "seed": seeds[b],
            "u_scale": u_scale,
            "burn_travel": burn_travel,
            "periodic": periodic,
            "ftol": ftol,
        }
        runs.append(
            Run(
                _events(evM[b, : c[0]], evI[b, : c[0]]),
                _events(clM[b, : c[1]], clI[b, : c[1]]),
                dict(zip(_DIAG_NAMES, diag[b].tolist())),
                dict(zip(_COUNT_NAMES, c.tolist())),
                travel[b],
                None,
                fV[b],
                fmode[b],
                None,
                params,
            )
        )
    return runs


def single_event_moment(u_init, l, alpha, sigma=0.01, *, dt=0.02, periodic=False):
    """Load a chain at rest at u_init (nu -> 0, 1991 law) until its most loaded block reaches
    threshold and return the first event (lattice reading) and the run."""
    run = simulate(
        len(u_init), l, alpha, sigma, dt=dt, u_init=u_init, max_events=1, periodic=periodic
    )
    return run.events, run


# ----------------------------------------------------------------------------- statistics


def log_histogram_slope(mu, window, bin_width=0.25):
    """Least-squares slope b of ln P(mu) = a - b mu over the bins inside window (paper
    normalization P = count / (n_total * bin_width), empty bins left out). Returns (b, a,
    standard error of b, number of bins used, events in the window)."""
    mu = np.asarray(mu)
    lo, hi = window
    edges = np.arange(math.floor(lo / bin_width), math.ceil(hi / bin_width) + 1) * bin_width
    counts, _ = np.histogram(mu, bins=edges)
    centers = 0.5 * (edges[1:] + edges[:-1])
    keep = counts > 0
    x = centers[keep]
    y = np.log(counts[keep] / (len(mu) * bin_width))
    if len(x) < 3:
        raise ValueError(f"window {window}: {len(x)} non-empty bins, need at least 3")
    A = np.vstack([np.ones_like(x), x]).T
    coef, _res, *_ = np.linalg.lstsq(A, y, rcond=None)
    dof = max(len(x) - 2, 1)
    resid = y - A @ coef
    cov = np.linalg.inv(A.T @ A) * (resid @ resid) / dof
    return -coef[1], coef[0], math.sqrt(cov[1, 1]), int(keep.sum()), int(counts.sum())


def truncated_exponential_mle(mu, window):
    """Maximum-likelihood b of p(mu) ~ exp(-b mu) truncated to window (bisection on the score)."""
    mu = np.asarray(mu)
    lo, hi = window
    x = mu[(mu >= lo) & (mu < hi)] - lo
    L = hi - lo
    m = x.mean()

    def score(b):  # mean of the truncated exponential minus the sample mean
        if abs(b) < 1e-9:
            return L / 2 - m
        return 1.0 / b - L / math.expm1(b * L) - m

    a, c = -20.0, 20.0
    for _ in range(200):
        mid = 0.5 * (a + c)
        if score(mid) > 0:
            a = mid
        else:
            c = mid
    return 0.5 * (a + c), len(x)


# ------------------------------------------------------------------------------- measuring


def _loadavg():
    try:
        return os.getloadavg()[0]
    except OSError:
        return float("nan")


def _cli():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd")
    sp = sub.add_parser("speed")
    sp.add_argument("--N", type=int, default=1000)
    sp.add_argument("--dt", type=float, default=0.02)
    sp.add_argument("--events", type=int, default=20_000)
    sp.add_argument("--burn", type=float, default=20.0)
    sp.add_argument("--batch", type=int, default=4)
    sb = sub.add_parser("b")
    sb.add_argument("--alpha", type=float, default=3.0)
    sb.add_argument("--sigma", type=float, default=0.01)
    sb.add_argument("--l", type=float, default=6.0)
    sb.add_argument("--N", type=int, default=1000)
    sb.add_argument("--dt", type=float, default=0.02)
    sb.add_argument("--burn", type=float, default=20.0)
    sb.add_argument("--travel", type=float, default=np.inf)
    sb.add_argument("--events", type=int, default=10**6)
    sb.add_argument("--seed", type=int, default=1)
    sb.add_argument("--law", default="1991")
    sb.add_argument("--nu", type=float, default=0.0)
    sb.add_argument("--save", default="")
    sb.add_argument(
        "--window",
        action="append",
        default=[],
        help="lo,hi of a fit window in mu (repeatable), e.g. -6,-1",
    )
    return ap


def _speed(N, dt, events, burn, batch):
    par = {"n_blocks": N, "l": 6.0, "alpha": 3.0, "sigma": 0.01, "dt": dt}
    simulate(max_events=10, **{**par, "n_blocks": 8})
    # the same seed twice: burn-in alone, then burn-in + collection (identical prefix)
    t0 = time.perf_counter()
    simulate(seed=1, burn_travel=burn, max_events=1, **par)
    t1 = time.perf_counter()
    run = simulate(seed=1, burn_travel=burn, max_events=events, **par)
    t2 = time.perf_counter()
    wall = (t2 - t1) - (t1 - t0)
    c = run.counts
    print(
        f"1991 law, N={N}, l=6, alpha=3, sigma=0.01, nu->0, dt={dt}, after {burn} plate units "
        f"of burn-in: {c['events']} events, {c['cells']} slipping block-steps, {c['rows']} "
        f"rows, {c['trials']} RK4 trials ({c['onsets']} onsets, {c['stops']} stops), "
        f"{wall:.2f} s"
    )
    print(
        f"  slipping block-steps/s {c['cells'] / wall / 1e6:.2f} M (collection); "
        f"wall per 1e4 events {wall / c['events'] * 1e4:.3f} s; whole run incl. burn-in "
        f"{c['cells_total'] / (t2 - t1) / 1e6:.2f} M; at most {c['max_substeps_per_row']} "
        f"sub-steps in a row, {c['substeps'] / c['rows']:.2f} per row"
    )
    if batch:
        seeds = list(range(1, batch + 1))
        simulate_batch(seeds[:2], max_events=10, **{**par, "n_blocks": 8})
        for threads in (1, 2):
            if threads > numba.config.NUMBA_NUM_THREADS:
                continue
            numba.set_num_threads(threads)
            t0 = time.perf_counter()
            runs = simulate_batch(seeds, burn_travel=burn, max_events=events // batch, **par)
            wall = time.perf_counter() - t0
            cells = sum(r.counts["cells_total"] for r in runs)
            print(
                f"  batch of {batch} chains, burn-in + {events // batch} events each, "
                f"{threads} thread(s): {wall:.2f} s, {cells / wall / 1e6:.2f} M slipping "
                f"block-steps/s (burn-in included)"
            )
        numba.set_num_threads(1)


def main(argv=None):
    args = _cli().parse_args(argv)
    numba.set_num_threads(1)
    print(f"numba {numba.__version__}, threading layer default, load average {_loadavg():.2f}")
    if args.cmd in (None, "speed"):
        _speed(
            getattr(args, "N", 1000),
            getattr(args, "dt", 0.02),
            getattr(args, "events", 20_000),
            getattr(args, "burn", 20.0),
            getattr(args, "batch", 4),
        )
    if args.cmd == "b":
        t0 = time.perf_counter()
        run = simulate(
            args.N,
            args.l,
            args.alpha,
            args.sigma,
            law=args.law,
            nu=args.nu,
            dt=args.dt,
            seed=args.seed,
            burn_travel=args.burn,
            collect_travel=args.travel,
            max_events=args.events,
        )
        wall = time.perf_counter() - t0
        ev = run.events
        mu = ev.mu
        print(
            f"law {args.law}, N={args.N}, l={args.l}, alpha={args.alpha}, sigma={args.sigma}, "
            f"nu={args.nu}, dt={args.dt}, burn-in {args.burn} plate units: {len(mu)} events "
            f"in {wall:.1f} s, plate travel {run.diagnostics['plate_travel']:.1f}; "
            f"{run.counts['cells']} slipping block-steps"
        )
        print(f"  Carlson-Langer reading: {len(run.events_cl)} events")
        for window in args.window:
            lo, hi = (float(x) for x in window.split(","))
            for name, m in (("lattice", mu), ("Carlson-Langer", run.events_cl.mu)):
                b, _, se, nb, n_in = log_histogram_slope(m, (lo, hi))
                b_ml, _ = truncated_exponential_mle(m, (lo, hi))
                print(
                    f"  {name:14s} window [{lo}, {hi}): least-squares b = {b:.3f} +- {se:.3f} "
                    f"({nb} bins of 0.25, {n_in} events), truncated-exponential MLE "
                    f"b = {b_ml:.3f}"
                )
        print(f"  events of one block: {np.mean(ev.first_block == ev.last_block):.3f}")
        if args.save:
            np.savez(
                args.save,
                mu=mu,
                mu_cl=run.events_cl.mu,
                start=ev.start_step,
                npts=ev.n_points,
                dur=ev.duration,
                b0=ev.first_block,
                b1=ev.last_block,
                travel=run.block_travel,
                diag=np.array(list(run.diagnostics.values())),
            )


if __name__ == "__main__":
    main()
