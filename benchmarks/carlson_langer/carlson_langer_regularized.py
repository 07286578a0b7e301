"""A smooth regularized friction as a cross-check of the stick-slip stepping (issue 17, item 2):
what it costs and where it fails, on the smallest event of the 1991 law.

    python -m benchmarks.carlson_langer.carlson_langer_regularized [--json FILE]

The event: a free chain of 3 blocks (l = 6, sigma = 0.01, alpha = 0 or 3), the middle one at its
threshold f = 1, its neighbours at f = 0.9. In the stick-slip model (jaxslip) the neighbours stay
stuck and the middle block slips by exactly 2 sigma / (2 l^2 + 1) = 2.740e-4 at alpha = 0
(`carlson_langer_analytics.md`, section 1), by the linearized
(sigma / omega^2)(1 + e^{alpha pi / W}) at alpha > 0 (section 3, 1% high at alpha = 3).

The regularized model has no stuck state: every block obeys U'' = f - phi_r(U') with

    phi_r(v) = tanh(v / v_s) (phi(v) + sigma exp(-v / v_w)),   v_w = 100 v_s,

phi the 1991 law's slipping friction. Below v_s it is a steep viscous law (a block under a force
f < 1 creeps at about v_s atanh(f)); between v_s and v_w the friction falls from about 1 to
1 - sigma (the static-to-dynamic drop, spread over v_w); above, it is the 1991 law. The smallest
events slip at about sigma / omega = 1.2e-3, so v_w must be far below that, and v_s below v_w: the
stiffness 1 / v_s then forces an implicit solver (Kvaerno5 with a PID controller here, rtol
1e-9). The slip is the middle block's displacement after 3 pi / omega (it has stopped; its
creep afterwards, ~v_s per unit time, is left in); the neighbours' creep is printed beside it.
The cost is the solver's accepted + rejected steps and the wall time (compiled beforehand); the
stick-slip run of the same event costs its RK4 trials at dt = 0.02 (jaxslip).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

import jaxslip

jax.config.update("jax_enable_x64", True)
L, SIGMA = 6.0, 0.01
FORCES = np.array([0.9, 1.0, 0.9])


def _stiffness(n=3, l=L):
    lap = np.diag(np.full(n, 2.0)) - np.diag(np.ones(n - 1), 1) - np.diag(np.ones(n - 1), -1)
    lap[0, 0] = lap[-1, -1] = 1.0  # free ends U_0 = U_1
    return l * l * lap + np.eye(n)


def initial_displacements():
    """U with f = P - K U = FORCES at P = 0."""
    return np.linalg.solve(_stiffness(), -FORCES)


def phi_1991(v, alpha):
    return (1 - SIGMA) / (1 + 2 * alpha * v / (1 - SIGMA))


def regularized(v_s, alpha, t_end, rtol=1e-9):
    k = jnp.asarray(_stiffness())
    v_w = 100.0 * v_s

    def field(t, y, args):
        u, v = y[:3], y[3:]
        a = jnp.abs(v)
        phi = jnp.tanh(v / v_s) * (phi_1991(a, alpha) + SIGMA * jnp.exp(-a / v_w))
        return jnp.concatenate([v, -k @ u - phi])

    y0 = jnp.concatenate([jnp.asarray(initial_displacements()), jnp.zeros(3)])

    @jax.jit
    def solve(y0):
        return diffrax.diffeqsolve(
            diffrax.ODETerm(field),
            diffrax.Kvaerno5(),
            0.0,
            t_end,
            1e-6,
            y0,
            stepsize_controller=diffrax.PIDController(rtol=rtol, atol=1e-14),
            max_steps=2_000_000,
            saveat=diffrax.SaveAt(t1=True),
        )

    solve(y0)  # compile
    start = time.perf_counter()
    sol = solve(y0)
    jax.block_until_ready(sol.ys)
    wall = time.perf_counter() - start
    y = np.asarray(sol.ys[-1])
    du = y[:3] - np.asarray(y0[:3])
    return {
        "slip": float(du[1]),
        "neighbour_creep": float(max(abs(du[0]), abs(du[2]))),
        "steps": int(sol.stats["num_steps"]),
        "rejected": int(sol.stats["num_rejected_steps"]),
        "wall": wall,
        "ok": bool(sol.result == diffrax.RESULTS.successful),
    }


def stick_slip(alpha):
    n = 3
    u0 = initial_displacements()
    params = jaxslip.CarlsonLangerParams(l=L, alpha=alpha, sigma=SIGMA, nu=0.0)
    chain = jaxslip.Chain(n_blocks=n, initial=jaxslip.Given(np.arange(1, n + 1) + u0))
    import dataclasses

    from jaxslip._simulation import execute_plan

    plan = jaxslip.make_plan(
        params,
        chain,
        steps=1,
        burn_cycles=0,
        integrator=jaxslip.Integrator(dt=0.02, chunk_samples=64),
    )
    plan = dataclasses.replace(plan, initial_offsets=np.asarray(u0, float)[None])
    execute_plan(plan)  # compile
    start = time.perf_counter()
    run = execute_plan(plan)
    return {
        "slip": float(run.events.moment[0]),
        "trials": int(run.diagnostics["trials"][0]),
        "wall": time.perf_counter() - start,
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", default=None)
    parser.add_argument("--scales", default="1e-4,1e-5,1e-6,1e-7,1e-8")
    args = parser.parse_args()
    omega2 = 2 * L * L + 1
    out = {}
    for alpha in (0.0, 3.0):
        w = math.sqrt(omega2 - alpha * alpha)
        exact = SIGMA / omega2 * (1 + math.exp(alpha * math.pi / w))
        t_end = 3 * math.pi / math.sqrt(omega2)
        ss = stick_slip(alpha)
        print(
            f"alpha = {alpha:g}: closed form {exact:.4e}"
            f"{' (linearized)' if alpha else ''}; stick-slip (jaxslip, dt = 0.02) "
            f"{ss['slip']:.4e} (rel. {ss['slip'] / exact - 1:+.1e}), {ss['trials']} RK4 "
            f"trials, {ss['wall'] * 1e3:.0f} ms"
        )
        print("| v_s | v_w | slip | rel. error | neighbour creep | steps (rejected) | wall s |")
        print("| --- | --- | --- | --- | --- | --- | --- |")
        rows = []
        for v_s in (float(x) for x in args.scales.split(",")):
            r = regularized(v_s, alpha, t_end)
            r.update(v_s=v_s, error=r["slip"] / exact - 1)
            rows.append(r)
            print(
                f"| {v_s:.0e} | {100 * v_s:.0e} | {r['slip']:.4e} | {r['error']:+.1e} | "
                f"{r['neighbour_creep']:.1e} | {r['steps']} ({r['rejected']}) | "
                f"{r['wall']:.2f}{'' if r['ok'] else ' FAILED'} |",
                flush=True,
            )
        out[str(alpha)] = {"exact": exact, "stick_slip": ss, "regularized": rows}
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
