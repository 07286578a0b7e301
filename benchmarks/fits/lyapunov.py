"""Why the pathwise gradient fails (issue 30, item 4): Lyapunov exponents and finite perturbations.

At the paper's standard set (s1 = 60, s2 = 20, k = 250, d = 50, v = 0.015, gamma = 3; N = 50,
free ends, RK4, dt = 0.0002 / v) after the paper's burn-in (5e5 steps, 100 loading cycles):

- `check`: `jaxslip.lyapunov_exponents` on a damped linear chain (k = 0) against the real parts
  of its eigenvalues (NumPy), before it is trusted on the model.
- `spectrum`: the 8 leading exponents of several realizations by the QR (Benettin) method, their
  running estimates (convergence) and where in the cycle the tangent grows.
- `full`: the whole spectrum (2N = 100 exponents) of two realizations: its sum against -N gamma
  and its pairing about -gamma / 2 (conformal symplecticity).
- `finite`: perturbations of the state of size 1e-12 ... 1e-1 started at phases across the cycle,
  against the linearized (tangent) perturbation: does any grow while the tangent decays (stable
  chaos), and at which size?
- `smooth`: the pathwise (tangent) derivative of two smooth statistics of the trajectory (the
  blocks' mean lag behind the driver, the power dissipated) against central finite differences
  of spans 1e-6 ... 1e-1 with common random numbers, over windows of 0.25 ... 4 cycles.
- `b`: the same for b (maximum likelihood on mu in [-5.5, -1]): `PathwiseForward` against
  central differences of the same finite windows.
- `window`: the pathwise rows of docs/gradients.md's window table (validate_gradients.py's
  growth ensemble), reproduced, with the phase of the drive at which the events happen.
- `fig5a`: the leading exponents at validate_gradients.py's second point, k = 320, gamma = 5.

Writes benchmarks/results/lyapunov.json (numbers, machine, command) and the figures under
docs/gradients/. Usage, from the repository root:

    python -m benchmarks.fits.lyapunov [--quick] [--only PART ...]

The full run takes about 45 minutes on 2 shared cores (`--quick`: N = 16, small ensembles, a
smoke test of the pipeline). `--only` reruns some parts and keeps the others' results.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import jaxslip
from benchmarks._common import RESULTS, _plain, load_average, machine
from jaxslip._gradients._ensemble import Ensemble
from jaxslip._gradients._ensemble_run import Snapshot
from jaxslip._gradients._ensemble_statistics import MaximumLikelihoodB
from jaxslip._gradients._estimators._base import bootstrap_picks, parameter_sets, resampled_totals
from jaxslip._gradients._estimators._pathwise import PathwiseForward
from jaxslip._gradients._lyapunov import tangent_run
from jaxslip._gradients._window import over_windows, params_with, window_geometry
from jaxslip._integration import tableau_step
from jaxslip._model import ChainField, Frame

ROOT = Path(__file__).resolve().parents[2]
FIGURES = ROOT / "docs" / "gradients"
PARTS = ("check", "spectrum", "full", "window", "finite", "b", "smooth", "fig5a")
B_WINDOW = (-5.5, -1.0)

FULL = {
    "n_blocks": 50,
    "burn_cycles": 100.0,  # the paper's 5e5 steps
    "spectrum_realizations": 8,
    "spectrum_exponents": 8,
    "spectrum_cycles": 20.0,
    "full_realizations": 2,
    "full_cycles": 3.0,
    "finite_realizations": 8,
    "finite_phases": tuple(np.round(np.arange(0.0, 1.0, 0.05), 2)),
    "finite_cycles": 1.0,
    "finite_sizes": (1e-12, 1e-10, 1e-8, 1e-6, 1e-4, 1e-3, 1e-2, 3e-2, 1e-1),
    "smooth_realizations": 16,
    "smooth_windows": (0.25, 0.5, 1.0, 2.0, 4.0),
    "spans": (1e-6, 1e-4, 1e-3, 1e-2, 3e-2, 1e-1),
    "b_realizations": 16,
    "b_windows": (1.0, 2.0, 4.0),
    "window_lengths": (0.05, 0.1, 0.25, 0.5, 1.0),
    "every": 50,
}
QUICK = {
    **FULL,
    "n_blocks": 16,
    "burn_cycles": 3.0,
    "spectrum_realizations": 2,
    "spectrum_exponents": 4,
    "spectrum_cycles": 2.0,
    "full_cycles": 1.0,
    "finite_realizations": 2,
    "finite_phases": (0.0, 0.5),
    "finite_sizes": (1e-8, 1e-3, 1e-1),
    "smooth_realizations": 4,
    "smooth_windows": (0.5, 1.0),
    "spans": (1e-6, 1e-2),
    "b_realizations": 4,
    "b_windows": (1.0,),
    "window_lengths": (0.25, 0.5),
}


def log(message: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {message}", flush=True)


def subset(ensemble: Ensemble, n: int) -> Ensemble:
    """The first n realizations of an ensemble (same potentials, same snapshot)."""
    plan = dataclasses.replace(
        ensemble.plan,
        depths=ensemble.plan.depths[:n],
        initial_offsets=ensemble.plan.initial_offsets[:n],
    )
    snap = ensemble.snapshot
    return dataclasses.replace(
        ensemble, plan=plan, snapshot=Snapshot(snap.u[:n], snap.w[:n], snap.step)
    )


def states_of(ensemble: Ensemble) -> np.ndarray:
    return np.stack([ensemble.snapshot.u, ensemble.snapshot.w], axis=1)


# ---------------------------------------------------------------------------------------------
# check: a damped linear chain


def linear_chain_spectrum(n: int, s1: float, s2: float, gamma: float) -> np.ndarray:
    """Real parts of the eigenvalues of u'' = s1 L u - s2 u - gamma u' (free ends), descending."""
    lap = np.diag(-2.0 * np.ones(n)) + np.diag(np.ones(n - 1), 1) + np.diag(np.ones(n - 1), -1)
    lap[0, 0] = lap[-1, -1] = -1.0
    system = np.block(
        [[np.zeros((n, n)), np.eye(n)], [s1 * lap - s2 * np.eye(n), -gamma * np.eye(n)]]
    )
    return np.sort(np.linalg.eigvals(system).real)[::-1]


def part_check(settings) -> dict:
    n, s1, s2, gamma = 8, 2.0, 1.0, 4.0
    ensemble = Ensemble.prepare(
        jaxslip.Params(s1=s1, s2=s2, k=0.0, gamma=gamma),
        jaxslip.Chain(n_blocks=n),
        realizations=2,
        burn_cycles=0.1,
        cycles=1,
    )
    result = jaxslip.lyapunov_exponents(ensemble, 2 * n, cycles=4.0)
    expected = linear_chain_spectrum(n, s1, s2, gamma)
    error = np.abs(result.exponents - expected[None])
    log(f"check: linear chain N={n}, largest error {error.max():.2g} per unit time")
    return {
        "chain": {"n_blocks": n, "s1": s1, "s2": s2, "k": 0.0, "gamma": gamma},
        "cycles": 4.0,
        "transient_cycles": 1.0,
        "expected": expected,
        "measured": result.exponents,
        "max_error": float(error.max()),
    }


# ---------------------------------------------------------------------------------------------
# spectrum and full: the exponents of the standard set


def part_spectrum(settings, ensemble) -> dict:
    ens = subset(ensemble, settings["spectrum_realizations"])
    start = time.perf_counter()
    result = jaxslip.lyapunov_exponents(
        ens,
        settings["spectrum_exponents"],
        cycles=settings["spectrum_cycles"],
        orthonormalize_every=settings["every"],
    )
    wall = time.perf_counter() - start
    rates = result.log_growth / result.interval_time  # local rates per interval
    speed = result.slip_speed
    v = float(np.asarray(ens.params.v))
    quiet = speed < 2 * v  # every block at most twice the drive's speed: stuck or creeping
    large = speed > 1.0
    running = result.running
    thin = max(1, running.shape[1] // 100)
    log(
        f"spectrum: lambda_1 = {result.mean[0]:.4f} +/- {result.stderr[0]:.4f} per unit time "
        f"({result.mean[0] * result.cycle_time:.1f} per cycle), {wall:.0f} s"
    )
    return {
        "realizations": ens.realizations,
        "cycles": settings["spectrum_cycles"],
        "transient_cycles": 1.0,
        "orthonormalize_every": settings["every"],
        "exponents": result.exponents,
        "mean": result.mean,
        "stderr": result.stderr,
        "per_cycle_mean": result.mean * result.cycle_time,
        "cycle_time": result.cycle_time,
        "time_cycles": result.time[::thin],
        "running": np.round(running[:, ::thin], 5),
        "quiet_fraction": float(quiet.mean()),
        "quiet_rate_mean": rates[quiet].mean(axis=0),
        "large_slip_fraction": float(large.mean()),
        "large_slip_rate_mean": rates[large].mean(axis=0),
        "positive_rate_fraction": float((rates[..., 0] > 0).mean()),
        "max_local_rate": float(rates[..., 0].max()),
        "wall_time": wall,
    }


def part_full(settings, ensemble) -> dict:
    ens = subset(ensemble, settings["full_realizations"])
    n_dim = 2 * ens.plan.chain.n_blocks
    start = time.perf_counter()
    result = jaxslip.lyapunov_exponents(
        ens, n_dim, cycles=settings["full_cycles"], orthonormalize_every=settings["every"]
    )
    wall = time.perf_counter() - start
    gamma = result.gamma
    n_blocks = ens.plan.chain.n_blocks
    spectrum = result.exponents
    pairing = spectrum + spectrum[:, ::-1] + gamma
    log(
        f"full: sum {spectrum.sum(axis=1)} (expected {-n_blocks * gamma}), largest pairing "
        f"defect {np.abs(pairing).max():.3g}, {wall:.0f} s"
    )
    return {
        "realizations": ens.realizations,
        "cycles": settings["full_cycles"],
        "exponents": spectrum,
        "sum": spectrum.sum(axis=1),
        "expected_sum": -n_blocks * gamma,
        "gamma": gamma,
        "pairing_defect_max": float(np.abs(pairing).max()),
        "positive": int((spectrum > 0).sum()),
        "wall_time": wall,
    }


# ---------------------------------------------------------------------------------------------
# finite: perturbations of the state of finite size against the tangent


def part_finite(settings, ensemble) -> dict:
    ens = subset(ensemble, settings["finite_realizations"])
    plan, every = ens.plan, settings["every"]
    r, n = ens.realizations, plan.chain.n_blocks
    per_cycle = round(ens.cycle_steps / every)
    n_intervals = round(settings["finite_cycles"] * per_cycle)
    rng = np.random.default_rng(7)
    direction = rng.standard_normal((r, 1, 2, n))
    direction /= np.linalg.norm(direction.reshape(r, -1), axis=1)[:, None, None, None]
    # The reference over one cycle, for the states at each phase.
    ref = tangent_run(
        plan, ens.params, plan.depths, states_of(ens), direction, per_cycle, every,
        step0=ens.snapshot.step, states=True,
    )  # fmt: skip
    sizes = np.asarray(settings["finite_sizes"])
    rows, example = [], None
    for phase in settings["finite_phases"]:
        j = round(phase * per_cycle)
        y0 = states_of(ens) if j == 0 else ref.states[:, j - 1]
        starts = np.concatenate([y0] + [y0 + e * direction[:, 0] for e in sizes])
        run = tangent_run(
            plan,
            ens.params,
            np.tile(plan.depths, (len(sizes) + 1, 1)),
            starts,
            np.tile(direction, (len(sizes) + 1, 1, 1, 1)),
            n_intervals,
            every,
            step0=ens.snapshot.step + j * every,
            states=True,
        )
        st = run.states.reshape(len(sizes) + 1, r, n_intervals, 2, n)
        distance = np.linalg.norm((st[1:] - st[0]).reshape(len(sizes), r, n_intervals, -1), axis=-1)
        block_shift = np.abs(st[1:, :, :, 0] - st[0, :, :, 0]).max(axis=-1)  # (E, R, t)
        tangent = np.exp(np.cumsum(run.log_growth[:r, :, 0], axis=1))  # ||xi(t)|| / ||xi(0)||
        linear = sizes[:, None, None] * tangent[None]
        resolved = distance > 1e-12  # above the rounding of the two runs' states
        ratio = np.where(resolved, distance / linear, 1.0)
        large = tangent[None] > 1e-3  # the perturbation still above 1e-3 of its first size
        row = {
            "phase": float(phase),
            "tangent_peak": float(tangent.max()),
            # per size: the largest ||delta y(t)|| / eps along the cycle (growth of the finite one)
            "finite_peak": (distance / sizes[:, None, None]).max(axis=(1, 2)),
            # per size: largest finite / linear while the perturbation is above 1e-3 of its size
            "max_ratio_while_large": np.where(large & resolved, ratio, 1.0).max(axis=(1, 2)),
            "tangent_end": float(tangent[:, -1].max()),
            "max_ratio": ratio.max(axis=(1, 2)),  # per size: largest finite / linear
            "min_ratio": ratio.min(axis=(1, 2)),
            "flipped": (block_shift.max(axis=2) > 0.05).sum(axis=1),  # a block half a well off
            "persisting": (block_shift[:, :, -1] > 1e-6).sum(axis=1),
            "max_block_shift": block_shift.max(axis=(1, 2)),
        }
        rows.append(row)
        log(
            f"finite: phase {phase:.2f}, tangent peak {row['tangent_peak']:.3g}, flipped "
            f"{row['flipped'].tolist()} of {r}, max ratio {np.round(row['max_ratio'], 3).tolist()}"
        )
        # The example drawn: the run whose largest perturbation departs most from the tangent.
        k = int(np.argmax(ratio[-1].max(axis=1)))
        if example is None or ratio[-1, k].max() > example["max_ratio"]:
            example = {
                "phase": float(phase),
                "realization": k,
                "max_ratio": float(ratio[-1, k].max()),
                "time_cycles": np.arange(1, n_intervals + 1) / per_cycle,
                "tangent": tangent[k],
                "distance_over_size": distance[:, k] / sizes[:, None],
                "slip_speed": run.slip_speed[k],
            }
    return {
        "realizations": r,
        "cycles": settings["finite_cycles"],
        "sizes": sizes,
        "flip_threshold": 0.05,
        "rows": rows,
        "example": example,
    }


# ---------------------------------------------------------------------------------------------
# smooth: pathwise against finite differences for smooth statistics of the trajectory


class _Window(eqx.Module):
    field: ChainField
    tableau: object = eqx.field(static=True)
    dt: float = eqx.field(static=True)
    every: int = eqx.field(static=True)
    names: tuple = eqx.field(static=True)


def _interval_sums(window, base_params, theta0, log_theta, depth, y0, base, frac):
    """Per interval of `every` steps, the sums over steps of the blocks' mean lag u and of the
    power dissipated per block, gamma (w + v)^2, at theta0 exp(log_theta)."""
    params = params_with(base_params, window.names, theta0 * jnp.exp(log_theta))
    h = jnp.asarray(window.dt, y0.dtype)

    def interval(y, xs):
        b, fr = xs
        frame = Frame(params=params, depths=depth, base=b, frac=fr)

        def step(j, carry):
            y, sums = carry
            y1 = tableau_step(window.tableau, window.field, j.astype(h.dtype) * h, y, frame, h)
            power = params.gamma * jnp.mean((y1[1] + params.v) ** 2)
            return y1, sums + jnp.stack([jnp.mean(y1[0]), power])

        return jax.lax.fori_loop(0, window.every, step, (y, jnp.zeros(2, y.dtype)))

    return jax.lax.scan(interval, y0, (base, frac))[1]  # (intervals, 2)


@eqx.filter_jit
def _primal_sums(window, base_params, theta0, log_thetas, depths, y0s, base, frac):
    def one(log_theta, depth, y0):
        return _interval_sums(window, base_params, theta0, log_theta, depth, y0, base, frac)

    return over_windows(one, y0s.shape[0])(log_thetas, depths, y0s)


@eqx.filter_jit
def _tangent_sums(window, base_params, theta0, depths, y0s, base, frac):
    def one(depth, y0):
        def f(log_theta):
            return _interval_sums(window, base_params, theta0, log_theta, depth, y0, base, frac)

        return jax.jacfwd(f)(jnp.zeros_like(theta0))  # (intervals, 2, P)

    return over_windows(one, y0s.shape[0])(depths, y0s)


def part_smooth(settings, ensemble) -> dict:
    ens = subset(ensemble, settings["smooth_realizations"])
    plan = ens.plan
    names = ("k", "gamma")
    every = 250
    per_cycle = round(ens.cycle_steps / every)
    windows = np.asarray(settings["smooth_windows"])
    n_intervals = round(windows.max() * per_cycle)
    steps = ens.snapshot.step + every * np.arange(n_intervals)
    base, frac = window_geometry(plan, float(np.asarray(ens.params.v)), steps)
    window = _Window(
        ChainField(plan.chain.boundary, plan.wells_per_side, arithmetic_exp=False),
        plan.integrator.solver.tableau,
        plan.dt,
        every,
        names,
    )
    theta0 = jnp.asarray([float(np.asarray(getattr(ens.params, p))) for p in names])
    r = ens.realizations
    y0 = jnp.asarray(states_of(ens))
    depths = jnp.asarray(plan.depths)
    geometry = (jnp.asarray(base), jnp.asarray(frac))
    start = time.perf_counter()
    tangent = np.asarray(_tangent_sums(window, ens.params, theta0, depths, y0, *geometry))
    log(f"smooth: tangents ({time.perf_counter() - start:.0f} s)")
    spans = np.asarray(settings["spans"])
    offsets = []
    for h in spans:
        for p in range(len(names)):
            for sign in (1.0, -1.0):
                e = np.zeros(len(names))
                e[p] = sign * np.log1p(h) if sign > 0 else np.log1p(-h)
                offsets.append(e)
    offsets = np.asarray(offsets)  # theta (1 +/- h): log offsets
    log_thetas = jnp.asarray(np.repeat(offsets, r, axis=0))
    values = np.asarray(
        _primal_sums(
            window,
            ens.params,
            theta0,
            log_thetas,
            jnp.tile(depths, (len(offsets), 1)),
            jnp.tile(y0, (len(offsets), 1, 1)),
            *geometry,
        )
    ).reshape(len(spans), len(names), 2, r, n_intervals, 2)
    log(f"smooth: finite differences ({time.perf_counter() - start:.0f} s)")
    rows = []
    for length in windows:
        m = round(length * per_cycle)
        path = tangent[:, :m].sum(axis=1) / (m * every)  # (R, stat, P), d S / d ln theta
        row = {
            "cycles": float(length),
            "pathwise": path.mean(axis=0),
            "pathwise_se": path.std(axis=0, ddof=1) / np.sqrt(r),
            "fd": [],
            "fd_se": [],
            "agree_fraction": [],
            "difference_in_se": [],
        }
        for i, h in enumerate(spans):
            s = values[i, :, :, :, :m].sum(axis=-2) / (m * every)  # (P, sign, R, stat)
            fd = np.moveaxis((s[:, 0] - s[:, 1]) / (2 * h), 0, -1)  # (R, stat, P)
            diff = fd - path
            row["fd"].append(fd.mean(axis=0))
            row["fd_se"].append(fd.std(axis=0, ddof=1) / np.sqrt(r))
            # agreement of each realization's difference quotient with its tangent to 1e-3
            row["agree_fraction"].append(
                np.mean(np.abs(diff) <= 1e-3 * np.abs(path) + 1e-12, axis=0)
            )
            # mean FD - mean pathwise in units of the pathwise mean's standard error (the
            # realization noise of the derivative itself)
            row["difference_in_se"].append(diff.mean(axis=0) / row["pathwise_se"])
        rows.append(row)
    return {
        "realizations": r,
        "names": names,
        "statistics": ("mean lag u", "dissipated power per block"),
        "spans": spans,
        "rows": rows,
        "wall_time": time.perf_counter() - start,
    }


# ---------------------------------------------------------------------------------------------
# b: pathwise against finite differences of the same windows


def _event_keys(run, member):
    ev = run.events
    sel = run.member == member
    return set(
        zip(
            ev.step_start[sel].tolist(),
            ev.first_block[sel].tolist(),
            ev.last_block[sel].tolist(),
            ev.n_points[sel].tolist(),
        )
    )


def part_b(settings, ensemble) -> dict:
    ens = subset(ensemble, settings["b_realizations"])
    statistic = MaximumLikelihoodB(window=B_WINDOW)
    names = ("k", "gamma")
    theta0 = np.array([float(np.asarray(getattr(ens.params, p))) for p in names])
    windows = np.asarray(settings["b_windows"])
    longest = ens.with_lengths(relax_cycles=0.0, cycles=float(windows.max()))
    spans = np.asarray(settings["spans"])
    thetas = [theta0]
    for h in spans:
        for p in range(len(names)):
            for sign in (1.0, -1.0):
                t = theta0.copy()
                t[p] *= 1.0 + sign * h
                thetas.append(t)
    thetas = np.asarray(thetas)
    start = time.perf_counter()
    run = longest.run(parameter_sets(longest, names, thetas))
    log(f"b: {len(thetas)} sets run ({time.perf_counter() - start:.0f} s)")
    r = ens.realizations
    picks = bootstrap_picks(np.random.default_rng(0), 200, r)
    rows = []
    for length in windows:
        limit = length * ens.cycle_steps
        groups = []
        for member in range(len(thetas) * r):
            sel = (run.member == member) & (run.events.step_start < limit)
            groups.append(run.events.mu[sel])
        summaries = statistic.group_summaries(groups, length).reshape(len(thetas), r, -1)
        values = statistic.finalize_many(summaries.sum(axis=1))
        boot = statistic.finalize_many(resampled_totals(summaries, picks))  # (B, S)
        est = PathwiseForward(window_cycles=float(length)).estimate(
            statistic, ens.with_lengths(relax_cycles=0.0, cycles=float(length)), names
        )
        g, s = est.relative()
        row = {
            "cycles": float(length),
            "b": float(values[0]),
            "events": int(sum(len(x) for x in groups[:r])),
            "pathwise": np.ravel(g),
            "pathwise_se": np.ravel(s),
            "pathwise_cut_fraction": est.diagnostics["cut_fraction"],
            "fd": [],
            "fd_se": [],
            "changed_realizations": [],
        }
        for i, h in enumerate(spans):
            fd, se, changed = [], [], []
            for p in range(len(names)):
                plus, minus = 1 + 4 * i + 2 * p, 2 + 4 * i + 2 * p
                fd.append((values[plus] - values[minus]) / (2 * h))  # d b / d ln theta
                se.append(float(np.std((boot[:, plus] - boot[:, minus]) / (2 * h), ddof=1)))
                n_changed = 0
                for k in range(r):
                    a = {e for e in _event_keys(run, plus * r + k) if e[0] < limit}
                    b = {e for e in _event_keys(run, minus * r + k) if e[0] < limit}
                    n_changed += a != b
                changed.append(n_changed)
            row["fd"].append(fd)
            row["fd_se"].append(se)
            row["changed_realizations"].append(changed)
        rows.append(row)
        log(
            f"b: T = {length:g} cycles, pathwise {np.round(row['pathwise'], 3).tolist()}, fd "
            f"{np.round(np.asarray(row['fd'], float), 3).tolist()}"
        )
    return {
        "realizations": r,
        "names": names,
        "spans": spans,
        "window": B_WINDOW,
        "rows": rows,
        "wall_time": time.perf_counter() - start,
    }


# ---------------------------------------------------------------------------------------------
# window: docs/gradients.md's window table, reproduced


def part_window(settings) -> dict:
    """validate_gradients.py's growth ensemble: 4 realizations burnt in 15 cycles, relaxed 1.5,
    1 cycle collected (seed 3000), windows started at phase 0.5 of the drive; then the same
    ensemble relaxed 1.2 cycles, windows started at phase 0.2, so that the edges of the 0.25- and
    0.5-cycle windows fall in the part of the cycle where the blocks slip."""
    statistic = MaximumLikelihoodB(window=B_WINDOW)
    names = ("s1", "s2", "k", "gamma")
    base = Ensemble.prepare(
        jaxslip.Params(s1=60.0, s2=20.0, k=250.0, gamma=3.0),
        jaxslip.Chain(n_blocks=settings["n_blocks"]),
        realizations=4,
        burn_cycles=15.0,
        relax_cycles=1.5,
        cycles=1.0,
        seed=3000,
        horizon_cycles=50.0,
    )
    out = {}
    for relax in (1.5, 1.2):
        ens = base.with_lengths(relax_cycles=relax, cycles=1.0)
        rows, phases = [], None
        for length in settings["window_lengths"]:
            est = PathwiseForward(window_cycles=float(length)).estimate(statistic, ens, names)
            g, s = est.relative()
            rows.append(
                {
                    "window_cycles": float(length),
                    "gradient": np.ravel(g),
                    "stderr": np.ravel(s),
                    "n_windows": est.diagnostics["n_windows"],
                    "cut_fraction": est.diagnostics["cut_fraction"],
                }
            )
            if phases is None:
                run = est.run
                begin = run.start_step + run.relax_steps + run.events.step_start
                inside = (run.events.mu > B_WINDOW[0]) & (run.events.mu < B_WINDOW[1])
                phases = np.histogram(
                    (begin[inside] / ens.cycle_steps) % 1.0, bins=20, range=(0, 1)
                )[0]
        start_phase = ((base.snapshot.step + ens.relax_steps) / ens.cycle_steps) % 1.0
        out[f"relax_{relax:g}"] = {"start_phase": start_phase, "rows": rows, "phases": phases}
        log(
            f"window: relax {relax:g} (start at phase {start_phase:.2f}): "
            + "; ".join(
                f"{r['window_cycles']:g}: {np.round(r['gradient'], 3).tolist()}" for r in rows
            )
        )
    return out


def part_fig5a(settings) -> dict:
    """The 4 leading exponents at k = 320, gamma = 5 (paper Fig. 5a, open circles)."""
    ensemble = Ensemble.prepare(
        jaxslip.Params(k=320.0, gamma=5.0),
        jaxslip.Chain(n_blocks=settings["n_blocks"]),
        realizations=4,
        burn_cycles=settings["burn_cycles"],
        cycles=1.0,
        seed=12,
        horizon_cycles=30.0,
    )
    cycles = settings["spectrum_cycles"] / 2
    result = jaxslip.lyapunov_exponents(ensemble, 4, cycles=cycles)
    log(f"fig5a: lambda = {np.round(result.mean, 4).tolist()} +/- {np.round(result.stderr, 4)}")
    return {
        "params": {"k": 320.0, "gamma": 5.0},
        "realizations": 4,
        "cycles": cycles,
        "exponents": result.exponents,
        "mean": result.mean,
        "stderr": result.stderr,
        "per_cycle_mean": result.mean * result.cycle_time,
    }


# ---------------------------------------------------------------------------------------------
# figures


def draw(results: dict, figures: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figures.mkdir(parents=True, exist_ok=True)
    written = []
    if "spectrum" in results:
        sp = results["spectrum"]
        fig, axes = plt.subplots(1, 2 if "full" in results else 1, figsize=(11, 4.2), squeeze=False)
        ax = axes[0, 0]
        running = np.asarray(sp["running"], float)
        t = np.asarray(sp["time_cycles"], float)
        for k in range(running.shape[2]):
            for r in range(running.shape[0]):
                ax.plot(t, running[r, :, k], lw=0.8, color=f"C{k}", alpha=0.7,
                        label=f"$\\lambda_{k + 1}$" if r == 0 else None)  # fmt: skip
        ax.axhline(-1.5, color="k", ls="--", lw=0.8, label="$-\\gamma/2$")
        ax.set_xlabel("time (loading cycles 1/v)")
        ax.set_ylabel("running estimate (per unit time)")
        ax.set_title(f"{running.shape[2]} leading exponents, {running.shape[0]} realizations")
        ax.set_ylim(-1.6, -1.1)
        ax.legend(fontsize=7, ncol=3)
        if "full" in results:
            ax = axes[0, 1]
            spectrum = np.asarray(results["full"]["exponents"], float)
            i = np.arange(1, spectrum.shape[1] + 1)
            for r in range(spectrum.shape[0]):
                ax.plot(i, spectrum[r], ".", ms=3, color=f"C{r}", label=f"realization {r}")
                gamma = results["full"]["gamma"]
                ax.plot(i, -gamma - spectrum[r, ::-1], "-", lw=0.6, color=f"C{r}")
            ax.axhline(0.0, color="k", lw=0.6)
            ax.set_xlabel("i")
            ax.set_ylabel("$\\lambda_i$ (points); $-\\gamma - \\lambda_{2N+1-i}$ (lines)")
            ax.set_title("whole spectrum, 2N = 100")
            ax.legend(fontsize=7)
        fig.tight_layout()
        path = figures / "lyapunov_convergence.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(str(path.relative_to(ROOT)))
    if "finite" in results:
        fin = results["finite"]
        ex = fin["example"]
        sizes = np.asarray(fin["sizes"], float)
        fig, axes = plt.subplots(2, 2, figsize=(11, 6), gridspec_kw={"height_ratios": [3, 1]})
        ax = axes[0, 0]
        t = np.asarray(ex["time_cycles"], float) + ex["phase"]
        dist = np.asarray(ex["distance_over_size"], float)
        for e, d in zip(sizes, dist):
            # only where the two runs' states differ by more than their rounding
            ax.semilogy(
                t, np.where(d * e > 1e-13, d, np.nan), lw=0.9, label=f"$\\epsilon$ = {e:.0e}"
            )
        ax.semilogy(t, ex["tangent"], "k--", lw=1.2, label="tangent $\\|\\xi(t)\\|$")
        ax.set_ylabel("$\\|\\delta y(t)\\| / \\epsilon$")
        ax.set_xlim(t[0] - 0.01, t[0] + 0.4)
        ax.set_ylim(1e-8, 1e2)
        ax.set_title(f"perturbation at phase {ex['phase']:.2f}, realization {ex['realization']}")
        ax.legend(fontsize=6, ncol=2)
        axes[1, 0].plot(t, ex["slip_speed"], "C3", lw=0.8)
        axes[1, 0].set_yscale("log")
        axes[1, 0].set_ylabel("largest block speed")
        axes[1, 0].set_xlim(t[0] - 0.01, t[0] + 0.4)
        axes[1, 0].set_xlabel("time (cycles; the phase of the drive is its fractional part)")
        ax = axes[0, 1]
        flipped = np.array([row["flipped"] for row in fin["rows"]], float).sum(axis=0)
        tries = fin["realizations"] * len(fin["rows"])
        ax.semilogx(sizes, flipped / tries, "o-")
        ax.set_xlabel("perturbation size $\\epsilon$")
        ax.set_ylabel("fraction with a block moved > 0.05")
        ax.set_title(f"{tries} perturbations ({len(fin['rows'])} phases)")
        ratio = np.array([row["max_ratio"] for row in fin["rows"]], float).max(axis=0)
        axes[1, 1].loglog(sizes, ratio, "s-", color="C2", label="whole cycle")
        if "max_ratio_while_large" in fin["rows"][0]:
            early = [row["max_ratio_while_large"] for row in fin["rows"]]
            axes[1, 1].loglog(
                sizes, np.array(early, float).max(axis=0), "o-", color="C1",
                label="while above 1e-3 of its size",
            )  # fmt: skip
        axes[1, 1].legend(fontsize=7)
        axes[1, 1].set_ylabel("max finite / linear")
        axes[1, 1].set_xlabel("$\\epsilon$")
        fig.tight_layout()
        path = figures / "finite_perturbations.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(str(path.relative_to(ROOT)))
    if "smooth" in results or "b" in results:
        fig, axes = plt.subplots(1, 3, figsize=(13, 4))
        slots = []
        if "smooth" in results:
            slots += [
                ("smooth", 0, 0, "mean lag u, d/d ln k"),
                ("smooth", 1, 1, "dissipation, d/d ln gamma"),
            ]
        if "b" in results:
            slots += [("b", None, 0, "b, d/d ln k")]
        for ax, (key, stat, p, title) in zip(axes, slots):
            res = results[key]
            spans = np.asarray(res["spans"], float)
            for j, row in enumerate(res["rows"]):
                fd = np.asarray(row["fd"], float)
                se = np.asarray(row["fd_se"], float)
                pw = np.asarray(row["pathwise"], float)
                pws = np.asarray(row["pathwise_se"], float)
                if key == "smooth":
                    fd, se, pw, pws = fd[:, stat, p], se[:, stat, p], pw[stat, p], pws[stat, p]
                else:
                    fd, se, pw, pws = fd[:, p], se[:, p], pw[p], pws[p]
                ax.errorbar(
                    spans, fd, se, fmt="o-", ms=3, color=f"C{j}", label=f"FD, T = {row['cycles']:g}"
                )
                ax.axhspan(pw - pws, pw + pws, color=f"C{j}", alpha=0.15)
                ax.axhline(pw, color=f"C{j}", ls="--", lw=0.8)
            ax.set_xscale("log")
            ax.set_xlabel("relative span h")
            ax.set_title(title + " (dashed: pathwise)")
            ax.legend(fontsize=7)
        fig.tight_layout()
        path = figures / "pathwise_against_finite_differences.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(str(path.relative_to(ROOT)))
    return written


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="N = 16, small ensembles (smoke test)")
    parser.add_argument("--only", nargs="+", choices=PARTS, help="run these parts only")
    parser.add_argument("--json", default=None, help="results file (default benchmarks/results/)")
    parser.add_argument("--figures", default=str(FIGURES), help="folder of the figures")
    args = parser.parse_args(argv)
    settings = QUICK if args.quick else FULL
    name = "lyapunov_quick" if args.quick else "lyapunov"
    path = Path(args.json) if args.json else RESULTS / f"{name}.json"
    parts = args.only or PARTS
    results = json.loads(path.read_text())["results"] if args.only and path.exists() else {}
    start = time.perf_counter()
    info = machine()
    ensemble = None
    if set(parts) & {"spectrum", "full", "finite", "smooth", "b"}:
        n_max = max(
            settings[f"{p}_realizations"] for p in ("spectrum", "full", "finite", "smooth", "b")
        )
        ensemble = Ensemble.prepare(
            jaxslip.Params(),
            jaxslip.Chain(n_blocks=settings["n_blocks"]),
            realizations=n_max,
            burn_cycles=settings["burn_cycles"],
            relax_cycles=0.0,
            cycles=1.0,
            seed=11,
            horizon_cycles=60.0,
        )
        log(f"burnt in {n_max} realizations for {settings['burn_cycles']:g} cycles")
    command = "python -m benchmarks.fits.lyapunov " + " ".join(
        sys.argv[1:] if argv is None else argv
    )
    for part in parts:
        if part in ("check", "fig5a", "window"):
            results[part] = globals()[f"part_{part}"](settings)
        else:
            results[part] = globals()[f"part_{part}"](settings, ensemble)
        # Each part says which command measured it and when (--only reruns some parts).
        results[part]["measured_by"] = {
            "command": command,
            "date": info["date"],
            "load_start": info["load_start"],
        }
        # Written after every part: a long run that stops keeps what it has measured.
        payload = {
            "command": command,
            "machine": info,
            "settings": settings,
            "wall_time": time.perf_counter() - start,
            "figures": [] if args.quick else draw(results, Path(args.figures)),
            "results": results,
        }
        data = dict(payload)
        data["machine"] = {**info, "load_end": load_average()}
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(_plain(data), indent=1))
    log(f"wrote {path} ({(time.perf_counter() - start) / 60:.1f} min)")


if __name__ == "__main__":
    main()
