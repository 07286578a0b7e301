"""Work-precision benchmark: cost against three accuracy measures, over diffrax solvers and steps.

Problem: the paper's standard parameters, N = 50 free blocks, the paper's sampling interval
Delta = 0.0002 / v (the event lattice). Every method is run through `jaxslip.simulate`.

- **Cost** (x axis): wall time per realization and loading cycle of the ensemble run below (compile
  excluded, median of the repeats), and vector-field evaluations per cycle (steps x stages; for
  adaptive methods the steps taken, with FSAL; for the implicit Kvaerno5 a lower bound, one
  evaluation per stage, Newton iterations not counted).
- **Trajectory error**: max over blocks and samples of |x - x_ref| over a short horizon (half a
  loading cycle) from a state taken after 10 cycles, against float64 Dopri8 with a PID controller
  at rtol = atol = 1e-12 (checked against Tsit5 at the same tolerance).
- **Statistics error**: an ensemble of independent potentials run for many cycles; the KS distance
  of its mu distribution from a reference ensemble (Dopri8 at Delta/2, same potentials) and
  |delta b| (maximum likelihood, fixed window). Noise floors, drawn on the chart: the same
  reference solver on *independent* potentials (realization noise), and on the same potentials
  with initial offsets of 1e-6 (the chaotic, dynamical part of it).
- **Energy-budget residual**: |E(T) - E(0) - W_drive + D_damping| / D_damping over one cycle from
  the same start state. E is kinetic + spring + pulling-spring + well energy; W and D are
  integrated alongside the state by the solver itself (an augmented state in `diffeqsolve`), so the
  residual measures the method, not a quadrature; for the two splitting solvers (which need the
  plain (2, N) state) W and D use the trapezoid rule on their own steps (second order, like Verlet).

A step finer than Delta samples every `m` steps (dt = Delta / m, `sample_every = m`); steps coarser
than Delta (trajectory and energy only) sample at their own step. Results go to
`benchmarks/results/work_precision.json` (one entry per configuration, written as it completes, so
an interrupted run resumes) and its charts are `benchmarks/results/work_precision_*.png`, drawn by `notebooks/speed_vs_accuracy.ipynb`.

The wall-time axis of the charts comes from `--only cost`, a separate pass that times every
method of the ensemble in turns (round robin, 5 rounds, median), so that the load of the shared
machine falls on all methods alike.

Usage: `python -m benchmarks.accuracy.work_precision [--quick] [--only trajectory,energy,statistics,cost]`
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import scipy.stats
from benchmarks._common import load_json, machine, median_time, save_json

import jaxslip
from jaxslip._integration import SymplecticEuler, VelocityVerlet
from jaxslip._model import ChainField, Frame

N = 50
PARAMS = jaxslip.Params.standard()
V = float(PARAMS.v)
DELTA = PARAMS.default_dt()  # the paper's step and the event lattice
CYCLE = round(1 / (V * DELTA))  # samples per loading cycle (5000)
START_CYCLES = 10  # the short-horizon start state is taken after this many cycles
TRAJECTORY_SAMPLES = CYCLE // 2
ENERGY_SAMPLES = CYCLE
B_WINDOW = None  # chosen from the reference ensemble (most populated bin to mu_0)
SEED = 11


@dataclasses.dataclass(frozen=True)
class Method:
    """One point of the chart: a solver, a controller and a step."""

    label: str  # solver name as charted
    solver: object
    stages: int  # vector-field evaluations per step
    m: int = 1  # steps per Delta (dt = Delta / m); 0 for adaptive
    coarse: int = 1  # Delta's per step (dt = coarse * Delta; trajectory/energy only)
    rtol: float | None = None  # adaptive: PID tolerance (atol = rtol * 1e-2)

    @property
    def adaptive(self) -> bool:
        return self.rtol is not None

    @property
    def dt(self) -> float:
        return DELTA if self.adaptive else DELTA * self.coarse / self.m

    @property
    def key(self) -> str:
        if self.adaptive:
            return f"{self.label} pid rtol={self.rtol:g}"
        step = (
            f"Delta/{self.m}"
            if self.m > 1
            else (f"{self.coarse} Delta" if self.coarse > 1 else "Delta")
        )
        return f"{self.label} dt={step}"

    def integrator(self, **options) -> jaxslip.Integrator:
        if self.adaptive:
            return jaxslip.Integrator(
                solver=self.solver,
                dt=DELTA,
                stepsize_controller=diffrax.PIDController(rtol=self.rtol, atol=1e-2 * self.rtol),
                **options,
            )
        return jaxslip.Integrator(solver=self.solver, dt=self.dt, sample_every=self.m, **options)


def methods(quick: bool = False) -> list[Method]:
    """The solvers and steps of the chart (explicit ones up to their stability limit)."""
    table = [
        ("euler", diffrax.Euler(), 1, (4, 8, 16)),
        ("heun", diffrax.Heun(), 2, (1, 2, 4)),
        ("midpoint", diffrax.Midpoint(), 2, (1, 2)),
        ("ralston", diffrax.Ralston(), 2, (1, 2)),
        ("rk4", jaxslip.RK4(), 4, (1, 2, 4)),
        ("bosh3", diffrax.Bosh3(), 4, (1, 2)),
        ("tsit5", diffrax.Tsit5(), 7, (1, 2)),
        ("dopri5", diffrax.Dopri5(), 7, (1, 2)),
        ("dopri8", diffrax.Dopri8(), 14, (1,)),
        ("symplectic_euler", SymplecticEuler(), 1, (1, 2, 4)),
        ("verlet", VelocityVerlet(), 1, (1, 2, 4)),
    ]
    out = []
    for label, solver, stages, ms in table:
        for m in ms[:1] if quick else ms:
            out.append(Method(label, solver, stages, m=m))
    for label, solver in (("tsit5", diffrax.Tsit5()), ("dopri5", diffrax.Dopri5())):
        for rtol in (1e-6,) if quick else (1e-4, 1e-6, 1e-8):
            out.append(Method(label, solver, 7, m=0, rtol=rtol))
    return out


def implicit_methods(quick: bool = False) -> list[Method]:
    """Kvaerno5 (ESDIRK, L-stable) with a PID controller: trajectory and energy only.

    With a constant step diffrax's Newton iteration reports "Nonlinear solve diverged" on this
    vector field from the first step (any tolerance tried, 1e-8 to 1e-5), so the implicit method
    runs adaptively, where a failed solve just shrinks the step. It costs about 100x RK4 per cycle
    (a dense 100x100 Jacobian and LU per step), too much for the ensemble."""
    return [
        Method("kvaerno5", diffrax.Kvaerno5(), 7, m=0, rtol=r)
        for r in ((1e-4,) if quick else (1e-4, 1e-6))
    ]


def coarse_methods() -> list[Method]:
    """Steps above Delta for the trajectory and energy charts (they cannot sample every Delta)."""
    return (
        [Method("rk4", jaxslip.RK4(), 4, coarse=c) for c in (2, 4, 8)]
        + [Method("dopri8", diffrax.Dopri8(), 14, coarse=c) for c in (2, 4, 8)]
        + [Method("verlet", VelocityVerlet(), 1, coarse=c) for c in (2, 4)]
    )


REFERENCE = Method("dopri8", diffrax.Dopri8(), 14, m=0, rtol=1e-12)
STATISTICS_REFERENCE = Method("dopri8", diffrax.Dopri8(), 14, m=2)


# ---------------------------------------------------------------------------------------------
# The start state of the short-horizon measures


@dataclasses.dataclass
class Start:
    positions: np.ndarray  # x_i at the start (relative to a potential shifted by START_CYCLES)
    depths: np.ndarray


def start_state() -> Start:
    """A chain after START_CYCLES cycles of the standard dynamics, shifted back to site 0.

    After an integer number of cycles the driver sits at an integer site (v t = START_CYCLES), so
    subtracting it from the positions and from the potential's site index leaves the forces
    unchanged; the velocities restart from rest (a jolt of v = 0.015, negligible)."""
    depths = np.asarray(jaxslip.Potential.draw(jax.random.key(SEED), 240).depths)
    run = jaxslip.simulate(
        PARAMS,
        jaxslip.Chain(n_blocks=N),
        steps=START_CYCLES * CYCLE * 4,
        burn_steps=0,
        seed=SEED,
        potential=jaxslip.Potential(depths),
        integrator=jaxslip.Integrator(dt=DELTA / 4, sample_every=4),
    )
    return Start(run.final_positions[0] - START_CYCLES, depths[START_CYCLES:])


# ---------------------------------------------------------------------------------------------
# Trajectory error


def trajectory(method: Method, start: Start, samples: int = TRAJECTORY_SAMPLES):
    """Positions at every sample (every Delta, or every step above Delta), and the steps taken."""
    chain = jaxslip.Chain(n_blocks=N, initial=jaxslip.Given(start.positions))
    steps = samples * method.m // method.coarse if not method.adaptive else samples
    run = jaxslip.simulate(
        PARAMS,
        chain,
        steps=max(steps, 1),
        burn_steps=0,
        seed=0,
        potential=jaxslip.Potential(start.depths),
        integrator=method.integrator(check_stability=False),
        throw=False,
        save_positions=True,
    )
    if run.status != "ok" or run.positions is None:
        return np.full((1, N), np.nan), math.nan
    return run.positions, float(run.n_solver_steps[0])


def trajectory_errors(start: Start, ms: list[Method], log) -> dict:
    reference, _ = trajectory(REFERENCE, start)
    check, _ = trajectory(Method("tsit5", diffrax.Tsit5(), 7, m=0, rtol=1e-12), start)
    out = {"reference_check": float(np.max(np.abs(check - reference)))}
    log(f"trajectory reference: dopri8 vs tsit5 at 1e-12 differ by {out['reference_check']:.2e}")
    for method in ms:
        x, steps = trajectory(method, start)
        ref = reference[:: method.coarse]
        error = float(np.max(np.abs(x - ref[: len(x)]))) if len(x) == len(ref) else math.inf
        # Cost of one chain over this horizon (per cycle), median of 3 after the first call.
        wall, _ = median_time(lambda: trajectory(method, start), 3, warmup=False)
        out[method.key] = {
            "error": error,
            "cost": wall / (TRAJECTORY_SAMPLES / CYCLE),
            "steps_per_cycle": steps / (TRAJECTORY_SAMPLES / CYCLE),
        }
        log(f"  trajectory {method.key:32s} {error:.3e}  {out[method.key]['cost']:.3g} s/cycle")
    return out


# ---------------------------------------------------------------------------------------------
# Energy budget


def _energy_parts(field: ChainField, frame: Frame, tau, y):
    p = frame.params
    u, w = y[0], y[1]
    velocity = w + p.v
    kinetic = 0.5 * jnp.sum(velocity**2)
    coupling = 0.5 * p.s1 * jnp.sum(jnp.diff(u) ** 2)  # free ends: N - 1 springs
    pulling = 0.5 * p.s2 * jnp.sum(u**2)
    q = u + frame.frac + p.v * tau
    floor_q = jnp.floor(q)
    r = q - floor_q
    site = frame.base + floor_q.astype(frame.base.dtype)
    offsets = range(-(field.wells_per_side - 1), field.wells_per_side + 1)
    z = jnp.stack([r - j for j in offsets])
    depth = jnp.stack([frame.depths[site + j] for j in offsets])
    wells = -p.k / (2 * p.d) * jnp.sum(depth * jnp.exp(-p.d * z * z))
    return kinetic + coupling + pulling + wells


def _rates(frame: Frame, y):
    p = frame.params
    return jnp.stack([-p.v * p.s2 * jnp.sum(y[0]), p.gamma * jnp.sum((y[1] + p.v) ** 2)])


def energy_residual(method: Method, start: Start, samples: int = ENERGY_SAMPLES) -> float:
    field = ChainField(jaxslip.Free(), 1)
    params = jax.tree.map(lambda a: jnp.asarray(a, jnp.float64), PARAMS)
    frame = Frame(
        params=params,
        depths=jnp.asarray(start.depths),
        base=jnp.arange(1, N + 1, dtype=jnp.int32),
        frac=jnp.zeros(()),
    )
    y0 = jnp.stack([jnp.asarray(start.positions - np.arange(1, N + 1)), jnp.full(N, -V)])
    t1 = samples * DELTA
    if isinstance(method.solver, (SymplecticEuler, VelocityVerlet)):
        budget = _splitting_budget(method, field, frame, y0, t1)
    else:
        budget = _augmented_budget(method, field, frame, y0, t1)
    if budget is None:
        return math.inf
    y1, (work, dissipated) = budget
    change = _energy_parts(field, frame, t1, y1) - _energy_parts(field, frame, 0.0, y0)
    residual = float(abs(change - work + dissipated) / dissipated)
    return residual if np.isfinite(residual) else math.inf


def _augmented_budget(method, field, frame, y0, t1):
    def augmented(t, state, args):
        y, _ = state
        return field(t, y, args), _rates(args, y)

    if method.adaptive:
        controller = diffrax.PIDController(rtol=method.rtol, atol=1e-2 * method.rtol)
    else:
        controller = diffrax.ConstantStepSize()
    n_steps = int(round(t1 / method.dt)) if not method.adaptive else 10_000_000
    sol = jax.jit(
        lambda y: diffrax.diffeqsolve(
            diffrax.ODETerm(augmented),
            method.solver,
            t0=0.0,
            t1=t1,
            dt0=method.dt,
            y0=(y, jnp.zeros(2)),
            args=frame,
            stepsize_controller=controller,
            saveat=diffrax.SaveAt(t1=True),
            max_steps=n_steps + 16,
            throw=False,
        )
    )(y0)
    if sol.result != diffrax.RESULTS.successful:
        return None
    y1, budget = jax.tree.map(lambda a: a[-1], sol.ys)
    return y1, budget


def _splitting_budget(method, field, frame, y0, t1):
    term = diffrax.ODETerm(field)
    n = int(round(t1 / method.dt))
    h = t1 / n
    solver = method.solver

    @jax.jit
    def go(y0):
        state = solver.init(term, 0.0, h, y0, frame)

        def one(carry, i):
            y, state, budget = carry
            t = i * h
            y1, _, _, state1, _ = solver.step(term, t, t + h, y, frame, state, False)
            budget = budget + 0.5 * h * (_rates(frame, y) + _rates(frame, y1))
            return (y1, state1, budget), None

        (y, _, budget), _ = jax.lax.scan(one, (y0, state, jnp.zeros(2)), jnp.arange(n))
        return y, budget

    y1, budget = go(y0)
    return y1, budget


# ---------------------------------------------------------------------------------------------
# Event statistics of an ensemble


@dataclasses.dataclass
class EnsembleSpec:
    realizations: int = 8
    burn_cycles: int = 5
    cycles: int = 25
    chunk: int = 5000  # samples per chunk (a cycle)


def ensemble_depths(spec: EnsembleSpec, seed: int) -> np.ndarray:
    sites = N + 1 + spec.burn_cycles + spec.cycles + 2 + 8 + 2
    return np.asarray(jaxslip.Potential.draw(jax.random.key(seed), sites, spec.realizations).depths)


def run_ensemble(
    method: Method,
    spec: EnsembleSpec,
    depths: np.ndarray,
    *,
    cost_repeats: int = 3,
    initial=None,
    dtype=jnp.float64,
    sample_every: int | None = None,
    potential_tolerance: float | None = None,
    dt: float | None = None,
) -> dict:
    """Run the ensemble after an untimed warm-up that compiles the same shapes.

    `cost` is the median over `cost_repeats` timed runs of one burn and one collect chunk, in
    seconds per realization and cycle (end to end: integration and event detection); `wall` is the
    single timed long run."""
    options = dict(check_stability=False, chunk_samples=spec.chunk, dtype=dtype)
    if potential_tolerance is not None:
        options["potential_tolerance"] = potential_tolerance
    integrator = method.integrator(**options)
    if sample_every is not None or dt is not None:  # the economy study: a coarser lattice
        integrator = dataclasses.replace(
            integrator, sample_every=sample_every or 1, dt=dt or integrator.dt
        )
    m = integrator.sample_every
    lattice = integrator.dt * m
    chain = jaxslip.Chain(n_blocks=N, initial=initial or jaxslip.Uniform())
    samples_per_cycle = round(1 / (V * lattice))
    per_chunk = spec.chunk * m

    def go(burn, collect):
        return jaxslip.simulate(
            PARAMS,
            chain,
            steps=collect,
            burn_steps=burn,
            seed=SEED,
            potential=jaxslip.Potential(depths),
            integrator=integrator,
            throw=False,
        )

    go(per_chunk, per_chunk)  # compile the burn and collect chunks
    cost_walls = []
    for _ in range(cost_repeats):  # cost: two cycles (a burn chunk and a collect chunk)
        start = time.perf_counter()
        go(per_chunk, per_chunk)
        cost_walls.append(time.perf_counter() - start)
    burn = spec.burn_cycles * samples_per_cycle * m
    collect = spec.cycles * samples_per_cycle * m
    start = time.perf_counter()
    run = go(burn, collect)
    wall = time.perf_counter() - start
    steps = np.asarray(run.n_solver_steps, float)
    cycles_per_chunk = spec.chunk / samples_per_cycle
    return {
        "run": run,
        "wall": wall,
        "status": run.status,
        "cost": float(np.median(cost_walls)) / (2 * cycles_per_chunk * spec.realizations)
        if cost_walls
        else math.nan,
        "cost_walls": cost_walls,
        "steps_per_cycle": float(steps.mean() / (spec.burn_cycles + spec.cycles)),
        "lattice": lattice,
    }


def b_window(mu: np.ndarray) -> tuple[float, float]:
    summary = jaxslip.summarize(mu, n_bootstrap=0)
    return tuple(float(x) for x in summary.window)


def compare(mu: np.ndarray, reference_mu: np.ndarray, window, groups=None) -> dict:
    """KS distance and b difference of `mu` against the reference."""
    if len(mu) < 20:
        return {
            "ks": math.nan,
            "b": math.nan,
            "b_stderr": math.nan,
            "delta_b": math.nan,
            "n_events": int(len(mu)),
        }
    ks = float(scipy.stats.ks_2samp(mu, reference_mu).statistic)
    fit = jaxslip.fit_b_maximum_likelihood(mu, window, groups=groups, n_bootstrap=100)
    ref = jaxslip.fit_b_maximum_likelihood(reference_mu, window, n_bootstrap=0)
    return {
        "ks": ks,
        "b": float(fit.b),
        "b_stderr": float(fit.stderr),
        "delta_b": float(abs(fit.b - ref.b)),
        "n_events": int(len(mu)),
        "mean_mu": float(np.mean(mu)),
    }


def statistics_errors(ms: list[Method], spec: EnsembleSpec, log, resume: dict) -> dict:
    depths = ensemble_depths(spec, SEED)
    out = dict(resume)
    if "reference" not in out:
        ref = run_ensemble(STATISTICS_REFERENCE, spec, depths, cost_repeats=0)
        np.save(_mu_path("reference"), ref["run"].mu)
        out["reference"] = {
            "wall": ref["wall"],
            "n_events": int(len(ref["run"].mu)),
            "steps_per_cycle": ref["steps_per_cycle"],
        }
    reference_mu = np.load(_mu_path("reference"))
    window = b_window(reference_mu)
    out["window"] = list(window)
    ref_fit = jaxslip.fit_b_maximum_likelihood(reference_mu, window, n_bootstrap=100, groups=None)
    out["reference"].update(b=float(ref_fit.b))
    log(
        f"statistics reference ({STATISTICS_REFERENCE.key}): {len(reference_mu)} events, "
        f"b = {ref_fit.b:.3f} in [{window[0]:.2f}, {window[1]:.2f}], "
        f"{out['reference']['wall']:.0f} s"
    )

    floors = out.setdefault("noise_floor", {})
    if "independent" not in floors:
        other = run_ensemble(
            STATISTICS_REFERENCE, spec, ensemble_depths(spec, SEED + 1), cost_repeats=0
        )
        floors["independent"] = compare(other["run"].mu, reference_mu, window)
        log(f"  noise floor, independent potentials: {floors['independent']}")
    if "perturbed" not in floors:
        other = run_ensemble(
            STATISTICS_REFERENCE, spec, depths, cost_repeats=0, initial=jaxslip.RandomOffsets(1e-6)
        )
        floors["perturbed"] = compare(other["run"].mu, reference_mu, window)
        log(f"  noise floor, same potentials, offsets 1e-6: {floors['perturbed']}")
    save_partial("statistics", out)

    for method in ms:
        if method.key in out.get("methods", {}):
            continue
        result = run_ensemble(method, spec, depths)
        run = result["run"]
        entry = {
            "status": result["status"],
            "wall": result["wall"],
            "cost": result["cost"],
            "cost_walls": result["cost_walls"],
            "wall_per_realization_cycle": result["wall"]
            / (spec.realizations * (spec.burn_cycles + spec.cycles)),
            "steps_per_cycle": result["steps_per_cycle"],
        }
        if result["status"] == "ok":
            entry.update(compare(run.mu, reference_mu, window, groups=run.member))
        out.setdefault("methods", {})[method.key] = entry
        log(f"  statistics {method.key:32s} {entry}")
        save_partial("statistics", out)
    return out


def _mu_path(name):
    from benchmarks._common import RESULTS

    RESULTS.mkdir(exist_ok=True)
    return RESULTS / f"{NAME[0]}_mu_{name}.npy"


_PARTIAL: dict = {}
NAME = ["work_precision"]  # "work_precision_quick" with --quick


def save_partial(section: str, data: dict) -> None:
    _PARTIAL[section] = data
    save_json(NAME[0], _PARTIAL)


# ---------------------------------------------------------------------------------------------


def round_robin_cost(ms: list[Method], spec: EnsembleSpec, rounds: int, log) -> dict:
    """Wall time per realization and cycle of every method, timed in turns.

    The machine is shared: a slow minute would penalize whichever method ran in it, so each round
    times every method once (a burn chunk and a collect chunk of the ensemble, compiled
    beforehand), and the figure is the median over rounds (the minimum is kept too)."""
    depths = ensemble_depths(spec, SEED)
    runs = {}
    for method in ms:
        integrator = method.integrator(check_stability=False, chunk_samples=spec.chunk)
        per_chunk = spec.chunk * integrator.sample_every
        chain = jaxslip.Chain(n_blocks=N)

        def go(integrator=integrator, per_chunk=per_chunk, chain=chain):
            return jaxslip.simulate(
                PARAMS,
                chain,
                steps=per_chunk,
                burn_steps=per_chunk,
                seed=SEED,
                potential=jaxslip.Potential(depths),
                integrator=integrator,
                throw=False,
            )

        go()  # compile
        runs[method.key] = go
    cycles = 2 * spec.chunk / CYCLE * spec.realizations
    walls = {key: [] for key in runs}
    for r in range(rounds):
        for key, go in runs.items():
            start = time.perf_counter()
            go()
            walls[key].append((time.perf_counter() - start) / cycles)
        log(f"  cost round {r + 1}/{rounds} done")
    out = {
        key: {"median": float(np.median(w)), "min": float(np.min(w)), "all": w}
        for key, w in walls.items()
    }
    for key, entry in out.items():
        log(
            f"  cost {key:32s} median {entry['median']:.4f}  min {entry['min']:.4f} "
            "s per realization-cycle"
        )
    return out


def evaluations_per_cycle(method: Method, steps_per_cycle: float | None = None) -> float:
    if method.adaptive:
        return (steps_per_cycle or math.nan) * (method.stages - 1)
    return CYCLE * method.m / method.coarse * method.stages


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="few methods, a small ensemble")
    parser.add_argument("--only", default="trajectory,energy,statistics")
    parser.add_argument("--fresh", action="store_true", help="ignore saved partial results")
    args = parser.parse_args(argv)
    sections = set(args.only.split(","))
    if args.quick:
        NAME[0] = "work_precision_quick"
    previous = None if args.fresh else load_json(NAME[0])
    _PARTIAL.update(previous or {})
    _PARTIAL["machine"] = machine()
    log_lines = []

    def log(text):
        print(text, flush=True)
        log_lines.append(text)

    log(f"machine: {_PARTIAL['machine']}")
    ms = methods(args.quick)
    spec = (
        EnsembleSpec(realizations=2, burn_cycles=1, cycles=2, chunk=2500)
        if args.quick
        else EnsembleSpec()
    )
    _PARTIAL["spec"] = dataclasses.asdict(spec) | {"N": N, "delta": DELTA}
    _PARTIAL["methods"] = {
        m.key: {
            "label": m.label,
            "stages": m.stages,
            "m": m.m,
            "coarse": m.coarse,
            "rtol": m.rtol,
            "dt": m.dt,
            "evaluations_per_cycle": evaluations_per_cycle(m),
        }
        for m in ms + coarse_methods() + implicit_methods(args.quick)
    }
    start = start_state() if sections & {"trajectory", "energy"} else None
    if "trajectory" in sections:
        _PARTIAL["trajectory"] = trajectory_errors(
            start, ms + coarse_methods() + implicit_methods(args.quick), log
        )
        save_json(NAME[0], _PARTIAL)
    if "energy" in sections:
        energy = {}
        for method in ms + coarse_methods() + implicit_methods(args.quick):
            energy[method.key] = energy_residual(method, start)
            log(f"  energy {method.key:32s} {energy[method.key]:.3e}")
        _PARTIAL["energy"] = energy
        save_json(NAME[0], _PARTIAL)
    if "cost" in sections:  # not in the default: run it alone, after the statistics
        _PARTIAL["cost"] = round_robin_cost(ms, spec, 2 if args.quick else 5, log)
        _PARTIAL["cost_load"] = machine()["load_start"]
        save_json(NAME[0], _PARTIAL)
    if "statistics" in sections:
        resume = (previous or {}).get("statistics", {})
        _PARTIAL["statistics"] = statistics_errors(ms, spec, log, resume)
        save_json(NAME[0], _PARTIAL)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
