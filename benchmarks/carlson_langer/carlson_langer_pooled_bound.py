"""A lower bound for a pooled-slot design of the Carlson-Langer stepping (issue 17, item 6): what
one lockstep iteration costs on XLA CPU when it does nothing but one RK4 step of S slots.

Each slot is a (chain, block) pair of a pool shared by the chains of one device. One iteration
gathers every slot's displacement, velocity and the neighbours' stage displacements from the
whole chains (4 chains of 1024 blocks), evaluates the 1991 law's spring and friction forces
four times, stops the slots whose velocity turned negative and scatters the results back. It
has none of what the real iteration (`jaxslip._integration._stick_slip`) also needs: the event
functions at both ends of the trial, the located onset and stop (the Hermite root), the
transitions, the row's emission, the plate's loading. So its time per iteration is a floor for
any pooled design, and its time per slot says what the rest may cost.

`--variant trial` times a fuller iteration of `--chains` chains sharing the pool: the same RK4
step over each chain's own span (the aim of its trial), the event functions of every slot at
both ends (a slipping slot's velocity, a stuck slot's distance to the threshold, and their time
derivatives), the earliest secant root per chain (two segment minima), the cubic Hermite root of
that one function per chain by 48 bisections (as `jaxslip._integration._stick_slip._locate`;
`--root newton`: 8 Newton steps from the secant root instead),
the commit of the chains whose trial converged (their slots scattered back, the crossed ones
switching between stuck and slipping), the next span per chain, and a compaction of the pool
(the slots that stopped moved to its end by a cumsum permutation). Still left out: the row's
emission, the plate's loading, and refilling the pool with the blocks that start next to a
slipping one (a gather of neighbours per new slot). So it too is a floor, closer to the real one.

Prints, per S, the best of `--repeats` timings of `--iterations` iterations in one
`lax.fori_loop` (compilation excluded): microseconds per iteration and nanoseconds per slot.

Usage: `python -m benchmarks.carlson_langer.carlson_langer_pooled_bound [--variant bare|trial]
[--slots 8,16,...,512] [--chains 4] [--root bisection|newton] [--iterations 2000]
[--repeats 3] [--name NAME]` (writes `results/carlson_langer_pooled_bound.json`, or
`..._trial_ROOT.json` with `--variant trial`, or `results/NAME.json`).
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks import _common
from jaxslip._integration._stick_slip._locate import hermite_root

jax.config.update("jax_enable_x64", True)
CHAINS, N = 4, 1024
L2, TWO_ALPHA, SIGMA, DT = 36.0, 6.0, 0.01, 0.02


def _friction(y):
    return (1 - SIGMA) / (1 + y / (1 - SIGMA))


def _stepper(iterations: int):
    def body(_, carry):
        u_all, v_all, chain, block = carry
        left_of, right_of = jnp.maximum(block - 1, 0), jnp.minimum(block + 1, N - 1)
        u0, v0 = u_all[chain, block], v_all[chain, block]
        drag = _friction(TWO_ALPHA * jnp.maximum(v0, 0.0))

        def acceleration(u, whole):
            springs = whole[chain, left_of] - 2 * u + whole[chain, right_of]
            return L2 * springs - u - drag  # the plate frozen at P = 0 during an event

        a1 = acceleration(u0, u_all)
        u1 = u0 + 0.5 * DT * v0
        v1 = v0 + 0.5 * DT * a1
        a2 = acceleration(u1, u_all.at[chain, block].set(u1))
        u2 = u0 + 0.5 * DT * v1
        v2 = v0 + 0.5 * DT * a2
        a3 = acceleration(u2, u_all.at[chain, block].set(u2))
        u3 = u0 + DT * v2
        v3 = v0 + DT * a3
        a4 = acceleration(u3, u_all.at[chain, block].set(u3))
        u_new = u0 + DT / 6 * (v0 + 2 * v1 + 2 * v2 + v3)
        v_new = v0 + DT / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
        v_new = jnp.where(v_new < 0, 0.0, v_new)
        return (u_all.at[chain, block].set(u_new), v_all.at[chain, block].set(v_new), chain, block)

    @jax.jit
    def run(u_all, v_all, chain, block):
        return jax.lax.fori_loop(0, iterations, body, (u_all, v_all, chain, block))

    return run


def _pool(rng, slots: int, chains: int):
    """A pool of `slots` (chain, block) slots in runs of 2-8 neighbouring blocks (an event's
    slipping blocks and margins), sorted by chain and block, and the slot of each slot's left
    and right neighbour in the pool, or -1."""
    chain, block, n = [], [], 0
    while n < slots:
        length = min(int(rng.integers(2, 9)), slots - n)
        start = int(rng.integers(0, N - length))
        chain += [int(rng.integers(0, chains))] * length
        block += list(range(start, start + length))
        n += length
    chain, block = np.asarray(chain), np.asarray(block)
    order = np.lexsort((block, chain))
    chain, block = chain[order], block[order]
    same = (chain[1:] == chain[:-1]) & (block[1:] == block[:-1] + 1)
    index = np.arange(chain.size)
    left = np.where(np.r_[False, same], index - 1, -1)
    right = np.where(np.r_[same, False], index + 1, -1)
    return jnp.asarray(chain), jnp.asarray(block), jnp.asarray(left), jnp.asarray(right)


def _newton_root(span, fa, fpa, fb, fpb, steps: int = 8):
    """The same root by Newton steps on the cubic from the secant root, kept in [0, 1]."""
    t = jnp.clip(fa / jnp.where(fa > fb, fa - fb, 1.0), 0.0, 1.0)
    for _ in range(steps):
        t2 = t * t
        t3 = t2 * t
        p = (
            fa * (2 * t3 - 3 * t2 + 1)
            + span * fpa * (t3 - 2 * t2 + t)
            + fb * (-2 * t3 + 3 * t2)
            + span * fpb * (t3 - t2)
        )
        dp = (
            fa * (6 * t2 - 6 * t)
            + span * fpa * (3 * t2 - 4 * t + 1)
            + fb * (-6 * t2 + 6 * t)
            + span * fpb * (3 * t2 - 2 * t)
        )
        t = jnp.clip(t - p / jnp.where(dp != 0, dp, 1.0), 0.0, 1.0)
    return span * t


def _trial_stepper(iterations: int, chains: int, root: str = "bisection"):
    tol = 1e-13 * DT

    def body(_, carry):
        u_all, v_all, chain, block, stuck, aim, left, right = carry
        slots = chain.shape[0]
        left_of, right_of = jnp.maximum(block - 1, 0), jnp.minimum(block + 1, N - 1)
        h = aim[chain]
        u0, v0 = u_all[chain, block], v_all[chain, block]
        ul, ur = u_all[chain, left_of], u_all[chain, right_of]  # neighbours outside the pool
        vl, vr = v_all[chain, left_of], v_all[chain, right_of]
        has_left, has_right = left >= 0, right >= 0
        left_slot, right_slot = jnp.maximum(left, 0), jnp.maximum(right, 0)
        moving = ~stuck

        def force(u):  # neighbours inside the pool at the same stage
            return (
                L2
                * (
                    jnp.where(has_left, u[left_slot], ul)
                    - 2 * u
                    + jnp.where(has_right, u[right_slot], ur)
                )
                - u
            )

        def acceleration(u, v):
            return jnp.where(moving, force(u) - _friction(TWO_ALPHA * jnp.maximum(v, 0.0)), 0.0)

        a1 = acceleration(u0, v0)
        u2, v2 = jnp.where(moving, u0 + 0.5 * h * v0, u0), v0 + 0.5 * h * a1
        a2 = acceleration(u2, v2)
        u3, v3 = jnp.where(moving, u0 + 0.5 * h * v2, u0), v0 + 0.5 * h * a2
        a3 = acceleration(u3, v3)
        u4, v4 = jnp.where(moving, u0 + h * v3, u0), v0 + h * a3
        a4 = acceleration(u4, v4)
        u1 = jnp.where(moving, u0 + h / 6 * (v0 + 2 * v2 + 2 * v3 + v4), u0)
        v1 = jnp.where(moving, v0 + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4), 0.0)

        def event(u, v):  # (g, g'): the velocity of a slipping slot, the gap of a stuck one
            f = force(u)
            rate = (
                L2
                * (
                    jnp.where(has_left, v[left_slot], vl)
                    - 2 * v
                    + jnp.where(has_right, v[right_slot], vr)
                )
                - v
            )
            return (
                jnp.where(moving, v, 1.0 - f),
                jnp.where(moving, f - _friction(TWO_ALPHA * jnp.maximum(v, 0.0)), -rate),
            )

        ga, gpa = event(u0, v0)
        gb, gpb = event(u1, v1)
        hit = gb < 0
        fall = ga - gb
        secant = jnp.where(hit, h * ga / jnp.where(fall > 0, fall, 1.0), jnp.inf)
        earliest = jax.ops.segment_min(secant, chain, num_segments=chains)
        index = jnp.arange(slots)
        pick = jax.ops.segment_min(
            jnp.where(secant == earliest[chain], index, slots), chain, num_segments=chains
        )
        pick = jnp.minimum(pick, slots - 1)
        found = jnp.isfinite(earliest)
        if root == "bisection":  # jaxslip's own root
            best = hermite_root(jnp.zeros_like(aim), aim, ga[pick], gpa[pick], gb[pick], gpb[pick])
        else:
            best = _newton_root(aim, ga[pick], gpa[pick], gb[pick], gpb[pick])
        converged = ~found | (aim - best <= tol)
        commit = converged[chain]
        switch = commit & hit
        stuck = jnp.where(switch, ~stuck, stuck)
        v1 = jnp.where(switch & moving, 0.0, v1)
        u_all = u_all.at[chain, block].set(jnp.where(commit, u1, u0))
        v_all = v_all.at[chain, block].set(jnp.where(commit, v1, v0))
        aim = jnp.where(converged, DT, jnp.where(found, best + 0.5 * tol, aim))
        keep = ~(switch & moving)
        kept = jnp.cumsum(keep)
        place = jnp.where(keep, kept - 1, kept[-1] + jnp.cumsum(~keep) - 1)
        left, right = (jnp.where(x >= 0, place[jnp.maximum(x, 0)], -1) for x in (left, right))
        chain, block, stuck, left, right = (
            jnp.zeros_like(x).at[place].set(x) for x in (chain, block, stuck, left, right)
        )
        return u_all, v_all, chain, block, stuck, aim, left, right

    @jax.jit
    def run(*carry):
        return jax.lax.fori_loop(0, iterations, body, carry)

    return run


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variant", choices=("bare", "trial"), default="bare")
    parser.add_argument("--slots", default="8,16,32,64,128,256,512")
    parser.add_argument("--chains", type=int, default=CHAINS, help="chains sharing the pool")
    parser.add_argument(
        "--root",
        choices=("bisection", "newton"),
        default="bisection",
        help="--variant trial: the Hermite root by 48 bisections (jaxslip's) "
        "or by 8 Newton steps from the secant root",
    )
    parser.add_argument("--iterations", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--name",
        default=None,
        help="the results file's name (default: carlson_langer_pooled_bound[_trial_ROOT])",
    )
    args = parser.parse_args(argv)
    machine = _common.machine()
    rows = []
    for slots in (int(s) for s in args.slots.split(",")):
        rng = np.random.default_rng(0)
        if args.variant == "bare":
            chain = jnp.asarray(rng.integers(0, args.chains, slots))
            block = jnp.asarray(rng.choice(N, slots, replace=False))
        else:
            chain, block, left, right = _pool(rng, slots, args.chains)
        u_all = jnp.asarray(rng.normal(size=(args.chains, N)) * 0.01)
        v_all = jnp.full((args.chains, N), 1e-3)
        if args.variant == "bare":
            run = _stepper(args.iterations)
            arguments = (u_all, v_all, chain, block)
        else:
            run = _trial_stepper(args.iterations, args.chains, args.root)
            stuck = jnp.asarray(rng.random(slots) < 0.4)
            arguments = (u_all, v_all, chain, block, stuck, jnp.full(args.chains, DT), left, right)
        jax.block_until_ready(run(*arguments))
        best = min(_timed(run, *arguments) for _ in range(args.repeats))
        per_iteration = best / args.iterations
        rows.append(
            {
                "slots": slots,
                "us_per_iteration": per_iteration * 1e6,
                "ns_per_slot": per_iteration / slots * 1e9,
            }
        )
        print(
            f"S = {slots:4d}: {per_iteration * 1e6:6.2f} us per iteration, "
            f"{per_iteration / slots * 1e9:6.1f} ns per slot",
            flush=True,
        )
    name = args.name or "carlson_langer_pooled_bound" + (
        "" if args.variant == "bare" else f"_trial_{args.root}"
    )
    path = _common.save_json(name, {"machine": machine, "settings": vars(args), "rows": rows})
    print(f"wrote {path}")


def _timed(run, *arguments) -> float:
    start = time.perf_counter()
    jax.block_until_ready(run(*arguments))
    return time.perf_counter() - start


if __name__ == "__main__":
    main()
