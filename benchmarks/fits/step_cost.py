"""What one step of `jaxslip fit` costs, in forward runs of the same ensemble, as a user meets it.

The command is `jaxslip fit --target-b 0.3 --params k,gamma --realizations 8 --cycles 3
--relax-cycles 1` (N = 50, burn-in 20 cycles), each step 4 cycles per parameter set (1 relaxed,
3 collected). Measured from whole processes, so everything a step does is counted (the
estimator's runs, the event detection, the bootstrap, the offset and the optimizer):

    step = ((T_fit(8 steps) - T_fit(4 steps)) - c * 6) / 4,    c = (T_run(40) - T_run(10)) / 30

where T_fit(n) is the wall time of the fit of n steps (the final run at the averaged iterates
collects 3 cycles per averaged step: 12 cycles after 8 steps, 6 after 4, hence the 6 cycles of
forward run taken off), and c the wall time of one cycle of `jaxslip run --realizations 8` (the
same chain, the same 8 realizations), from runs of 10 and 40 cycles. The step's cost is reported
as step / (4 c): forward runs of the same ensemble over the same 4 cycles.

Each configuration is measured in the same invocation, alternating, `--repeats` times (medians),
after one untimed short call of each (a fit of 1 step, a run of 1 cycle: the compilation cache
then holds every program, whose shapes do not depend on the lengths; what is left is what a user
with a warm cache waits for). The configurations:

- `before`: the fit as it was, from a checkout of `--before` (a commit; a temporary worktree);
- `smoothed`: today's code with `--estimator smoothed --directions 6` (the former default);
- `central`: today's default (central differences).

Usage: `python -m benchmarks.fits.step_cost [--before COMMIT] [--repeats 2] [--out FILE]`
(from the repository root; take the timing lock on a shared machine). Writes
`benchmarks/results/fit_step_cost.json` with the machine and the command.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks import _common

ROOT = Path(__file__).resolve().parents[2]
FIT = [
    "fit",
    "--target-b",
    "0.3",
    "--params",
    "k,gamma",
    "--realizations",
    "8",
    "--cycles",
    "3",
    "--relax-cycles",
    "1",
    "--quiet",
]
RUN = ["run", "--realizations", "8", "--quiet"]
CONFIGURATIONS = {
    "before": [],
    "smoothed": ["--estimator", "smoothed", "--directions", "6"],
    "central": [],
}
# --configurations picks some of them (default: before and central, or central alone)


def timed(command: list[str], source: Path, scratch: Path) -> float:
    """Wall seconds of `python -m jaxslip COMMAND` with `source` first on the path."""
    env = dict(os.environ, PYTHONPATH=str(source))
    start = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "jaxslip", *command],
        cwd=scratch,
        env=env,
        check=True,
        stdout=subprocess.DEVNULL,
    )
    return time.perf_counter() - start


def imported_from(source: Path, scratch: Path) -> str:
    """Which jaxslip a process with `source` first on the path imports, from where the timed
    commands run (a check of the set-up: `python -c` puts its working folder first)."""
    env = dict(os.environ, PYTHONPATH=str(source))
    return subprocess.run(
        [sys.executable, "-c", "import jaxslip; print(jaxslip.__file__)"],
        cwd=scratch,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", default=None, help="commit of the 'before' fit (optional)")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--out", default="fit_step_cost", help="results name")
    parser.add_argument("--configurations", default="before,central")
    args = parser.parse_args(argv)
    machine = _common.machine()
    chosen = args.configurations.split(",")
    if args.before is None and "before" in chosen:
        chosen.remove("before")
    configurations = {n: CONFIGURATIONS[n] for n in chosen}
    with tempfile.TemporaryDirectory() as tmp:
        scratch = Path(tmp)
        sources = {name: ROOT for name in configurations}
        if args.before is not None:
            before = scratch / "before"
            subprocess.run(
                ["git", "worktree", "add", "--detach", str(before), args.before],
                cwd=ROOT,
                check=True,
                capture_output=True,
            )
            sources["before"] = before
        try:
            where = {name: imported_from(src, scratch) for name, src in sources.items()}
            commands = {}
            for name, flags in configurations.items():
                for steps in (4, 8):
                    out = str(scratch / f"{name}_{steps}.json")
                    commands[(name, f"fit {steps}")] = (
                        [*FIT, *flags, "--iterations", str(steps), "--out", out],
                        sources[name],
                    )
            for cycles in (10, 40):
                out = str(scratch / f"run_{cycles}.npz")
                commands[("forward", f"run {cycles}")] = (
                    [*RUN, "--cycles", str(cycles), "--out", out],
                    ROOT,
                )
            for name, flags in configurations.items():  # compile once, untimed, cheaply
                out = str(scratch / "warm.json")
                warm = [*FIT, *flags, "--iterations", "1", "--out", out]
                timed(warm, sources[name], scratch)
            timed([*RUN, "--cycles", "1", "--out", str(scratch / "warm.npz")], ROOT, scratch)
            times = {key: [] for key in commands}
            for r in range(args.repeats):
                for key, (command, source) in commands.items():
                    times[key].append(timed(command, source, scratch))
                    print(
                        f"[{time.strftime('%H:%M:%S')}] {key}: {times[key][-1]:.1f} s", flush=True
                    )
        finally:
            if args.before is not None:
                subprocess.run(
                    ["git", "worktree", "remove", "--force", str(before)], cwd=ROOT, check=False
                )
    median = {key: statistics.median(t) for key, t in times.items()}
    cycle = (median[("forward", "run 40")] - median[("forward", "run 10")]) / 30
    results = {}
    for name in configurations:
        step = (median[(name, "fit 8")] - median[(name, "fit 4")] - 6 * cycle) / 4
        results[name] = {
            "step_s": step,
            "forward_runs_per_step": step / (4 * cycle),
            "fit_4_s": times[(name, "fit 4")],
            "fit_8_s": times[(name, "fit 8")],
            "jaxslip": where[name],
        }
        print(
            f"{name}: one step {step:.1f} s = {step / (4 * cycle):.1f} forward runs of 4 cycles "
            f"(fits of 4 / 8 steps: {median[(name, 'fit 4')]:.1f} / {median[(name, 'fit 8')]:.1f} s)"
        )
    print(f"forward: {cycle:.2f} s per cycle of 8 realizations (runs of 10 / 40 cycles)")
    path = _common.save_json(
        args.out,
        {
            "command": "python -m benchmarks.fits.step_cost " + " ".join(argv or sys.argv[1:]),
            "fit_command": "jaxslip " + " ".join(FIT),
            "machine": machine,
            "forward_cycle_s": cycle,
            "forward_10_s": times[("forward", "run 10")],
            "forward_40_s": times[("forward", "run 40")],
            "configurations": {n: " ".join(f) or "(defaults)" for n, f in configurations.items()},
            "before": args.before,
            "results": results,
        },
    )
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
