"""Cost of one gradient estimate relative to a forward run of the same ensemble.

Two comparisons, each against its baseline measured in the same run (median of `--repeats` after
a compile run; wall time and the process's CPU time, since the machine is shared):

1. **The AD passes** over the same batch of windows (N = 50, steady-state starts, 4 parameters
   s1, s2, k, gamma): the primal pass (`advance`, what a forward run does) against the forward-mode
   tangent pass (`jax.jacfwd`: 4 tangents + the labelled moments) and the reverse-mode pass
   (`jax.vjp` with `jax.checkpoint` every 250 samples, one output).
2. **Whole estimates** of db/d(s1, s2, k, gamma) against a forward run of the same ensemble (one
   parameter set, the same realizations, relax and collection): `PathwiseForward`,
   `PathwiseReverse`, `Smoothed()` (41 parameter sets), `Smoothed(n_directions=4)` (9 sets, the
   cost of central differences), `CentralDifferences()` (9 sets: the centre and a pair per
   parameter) and `FiniteDifferences()` (17 sets), with their member-steps against the forward
   run's.

Usage: `python -m benchmarks.fits.gradient_cost [--quick] [--repeats 3] [--estimates-only
[--realizations 12 --relax-cycles 1.5 --cycles 4]] [--json FILE]` (from the repository root).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import jax.numpy as jnp
import numpy as np

import jaxslip
from benchmarks import _common
from jaxslip._gradients._ensemble import Ensemble
from jaxslip._gradients._ensemble_statistics import MaximumLikelihoodB
from jaxslip._gradients._estimators._base import parameter_sets
from jaxslip._gradients._estimators._finite_differences import (
    CentralDifferences,
    FiniteDifferences,
)
from jaxslip._gradients._estimators._pathwise import (
    PathwiseForward,
    PathwiseReverse,
    _complete_clusters,
    _forward_terms,
    _reverse_terms,
)
from jaxslip._gradients._estimators._smoothed import Smoothed
from jaxslip._events import label_points
from jaxslip._gradients._window import (
    WindowScan,
    params_with,
    window_displacements,
    window_geometry,
)

NAMES = ("s1", "s2", "k", "gamma")


def measure(fn, repeats):
    """Median wall and CPU seconds of `fn()` after one warm-up (compile) call."""
    fn()
    walls, cpus = [], []
    for _ in range(repeats):
        w, c = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
    return statistics.median(walls), statistics.median(cpus)


def ad_passes(ensemble, statistic, window_cycles, repeats):
    plan = ensemble.plan
    window = round(window_cycles * ensemble.cycle_steps)
    theta0 = np.array([float(getattr(ensemble.params, n)) for n in NAMES])
    run = ensemble.run(
        parameter_sets(ensemble, NAMES, theta0[None]), steps=window, window_steps=window
    )
    starts = run.window_starts[0, :, 0]
    steps0 = np.full(starts.shape[0], run.start_step + run.relax_steps)
    depths = plan.depths
    base_params = params_with(ensemble.params, NAMES, jnp.asarray(theta0))
    dx = window_displacements(plan, base_params, depths, starts, steps0, window)
    threshold = plan.event_options.threshold_factor * 0.015 * plan.dt
    labels, complete = [], []
    for d in dx:
        lab, n = label_points(d > threshold)
        labels.append(lab.astype(np.int32))
        complete.append(_complete_clusters(lab, n))
    width = max(16, -(-max(len(c) for c in complete) // 16) * 16)
    comp = np.zeros((len(complete), width))
    for i, c in enumerate(complete):
        comp[i, : len(c)] = c
    base, frac = window_geometry(plan, 0.015, steps0)
    args = tuple(jnp.asarray(a) for a in (depths, base, frac, starts, np.stack(labels), comp))
    cycles = jnp.asarray(window_cycles)
    cotangent = jnp.asarray([[0.0, 1.0]])
    forward_scan = WindowScan.of(plan, width)
    reverse_scan = WindowScan.of(plan, width, checkpoint_every=250)

    def primal():
        window_displacements(plan, base_params, depths, starts, steps0, window)

    def forward():
        np.asarray(
            _forward_terms(
                forward_scan, statistic, base_params, NAMES, jnp.asarray(theta0), cycles, *args
            )
        )

    def reverse():
        np.asarray(
            _reverse_terms(
                reverse_scan,
                statistic,
                base_params,
                NAMES,
                jnp.asarray(theta0),
                cycles,
                cotangent,
                *args,
            )
        )

    results = {"windows": starts.shape[0], "steps": window}
    for name, fn in (
        ("primal pass (advance)", primal),
        ("forward mode, 4 tangents", forward),
        ("reverse mode, checkpointed", reverse),
    ):
        results[name] = measure(fn, repeats)
    return results


def whole_estimates(ensemble, statistic, repeats, pathwise=True):
    theta0 = np.array([float(getattr(ensemble.params, n)) for n in NAMES])
    one_set = parameter_sets(ensemble, NAMES, theta0[None])
    out = {"forward run (1 set)": measure(lambda: ensemble.run(one_set), repeats)}
    members = {"forward run (1 set)": 1.0}
    estimators = [
        ("PathwiseForward", PathwiseForward(window_cycles=0.25)),
        ("PathwiseReverse", PathwiseReverse(window_cycles=0.25)),
    ]
    estimators = estimators if pathwise else []
    estimators += [
        ("Smoothed()", Smoothed()),
        ("Smoothed(n_directions=4)", Smoothed(n_directions=4)),
        ("CentralDifferences()", CentralDifferences()),
        ("FiniteDifferences()", FiniteDifferences()),
    ]
    forward = ensemble.realizations * (ensemble.relax_steps + ensemble.steps)
    for name, estimator in estimators:
        out[name] = measure(lambda e=estimator: e.estimate(statistic, ensemble, NAMES), repeats)
        estimate = estimator.estimate(statistic, ensemble, NAMES)
        members[name] = estimate.member_steps / forward
    return out, members


def table(rows, baseline, members=None):
    wall0, cpu0 = rows[baseline]
    extra = " member-steps ratio |" if members else ""
    lines = [
        "| computation | wall s | CPU s | wall ratio | CPU ratio |" + extra,
        "|---|---|---|---|---|" + ("---|" if members else ""),
    ]
    for name, value in rows.items():
        if not isinstance(value, tuple):
            continue
        wall, cpu = value
        tail = f" {members[name]:.0f} |" if members else ""
        lines.append(
            f"| {name} | {wall:.2f} | {cpu:.2f} | {wall / wall0:.2f} | {cpu / cpu0:.2f} |" + tail
        )
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="N = 16, tiny ensemble")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--estimates-only",
        action="store_true",
        help="only the whole estimates (no pathwise), on an ensemble of the sizes below",
    )
    parser.add_argument("--realizations", type=int, default=12)
    parser.add_argument("--relax-cycles", type=float, default=1.5)
    parser.add_argument("--cycles", type=float, default=4.0)
    parser.add_argument("--json", default=None, help="also write the figures here")
    args = parser.parse_args(argv)
    n_blocks = 16 if args.quick else 50
    realizations = 4 if args.quick else 16
    statistic = MaximumLikelihoodB()
    load = os.getloadavg()[0]
    if args.estimates_only:
        return estimates_only(args, n_blocks, statistic, load)
    ensemble = Ensemble.prepare(
        jaxslip.Params(),
        jaxslip.Chain(n_blocks=n_blocks),
        realizations=realizations,
        burn_cycles=2.0 if args.quick else 10.0,
        relax_cycles=0.25,
        cycles=0.5 if args.quick else 1.0,
        seed=0,
        horizon_cycles=400.0,
    )
    passes = ad_passes(ensemble, statistic, 0.25 if args.quick else 0.5, args.repeats)
    print(
        f"## AD passes over {passes['windows']} windows of {passes['steps']} steps, "
        f"N = {n_blocks}, 4 parameters (load average {load:.1f})\n"
    )
    print(table(passes, "primal pass (advance)"), "\n", flush=True)
    small = (
        ensemble
        if args.quick
        else Ensemble.prepare(
            jaxslip.Params(),
            jaxslip.Chain(n_blocks=n_blocks),
            realizations=8,
            burn_cycles=10.0,
            relax_cycles=0.25,
            cycles=0.5,
            seed=1,
            horizon_cycles=400.0,
        )
    )
    estimates, members = whole_estimates(small, statistic, max(1, args.repeats - 2))
    print(
        f"## Whole estimates, {small.realizations} realizations x "
        f"{(small.relax_steps + small.steps) / small.cycle_steps:g} cycles, N = {n_blocks} "
        f"(load average {os.getloadavg()[0]:.1f})\n"
    )
    print(table(estimates, "forward run (1 set)", members))


def estimates_only(args, n_blocks, statistic, load):
    machine = _common.machine()
    ensemble = Ensemble.prepare(
        jaxslip.Params(),
        jaxslip.Chain(n_blocks=n_blocks),
        realizations=args.realizations,
        burn_cycles=2.0 if args.quick else 10.0,
        relax_cycles=args.relax_cycles,
        cycles=args.cycles,
        seed=1,
        horizon_cycles=400.0,
    )
    estimates, members = whole_estimates(ensemble, statistic, args.repeats, pathwise=False)
    print(
        f"## Whole estimates, {ensemble.realizations} realizations x "
        f"{(ensemble.relax_steps + ensemble.steps) / ensemble.cycle_steps:g} cycles, N = "
        f"{n_blocks} (load average {load:.1f} / {os.getloadavg()[0]:.1f})\n"
    )
    print(table(estimates, "forward run (1 set)", members))
    if args.json:
        Path(args.json).write_text(
            json.dumps(
                {
                    "command": "python -m benchmarks.fits.gradient_cost " + " ".join(sys.argv[1:]),
                    "machine": machine,
                    "load_end": os.getloadavg()[0],
                    "wall_cpu_s": {k: list(v) for k, v in estimates.items()},
                    "member_steps_ratio": members,
                },
                indent=1,
            )
        )


if __name__ == "__main__":
    main()
