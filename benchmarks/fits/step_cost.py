"""What one step of `jaxslip fit` costs, in forward runs of the same ensemble, as a user meets it.

The command is `jaxslip fit --target-b 0.3 --params k,gamma --realizations 8 --cycles 3
--relax-cycles 1` (N = 50, burn-in 20 cycles), each step 4 cycles per parameter set (1 relaxed,
3 collected). Measured from whole processes, so everything a step does is counted (the
estimator's runs, the event detection, the bootstrap, the offset and the optimizer):

    step = ((T_fit(n2) - T_fit(n1)) - c * 1.5 (n2 - n1)) / (n2 - n1),
    c = (T_run(m2) - T_run(m1)) / (m2 - m1)

where T_fit(n) is the wall time of the fit of n steps (the final run at the averaged iterates
collects 3 cycles per averaged step, n / 2 of them: 12 cycles after 8 steps, 6 after 4, hence
1.5 cycles of forward run taken off per step), and c the wall time of one cycle of `jaxslip run
--realizations 8` (the same chain, the same 8 realizations), from runs of m1 and m2 cycles
(`--steps n1,n2`, default 4,8, the issue's; `--cycles m1,m2`, default 10,40). The step's cost is
reported as step / (4 c): forward runs of the same ensemble over the same 4 cycles. A cycle of
this chain (N = 50, 8 realizations) took 0.085 s on the shared 2-core Zen 3 at load 4-7
(2026-12-25), and whole processes scatter by seconds there: runs of 10 and 40 cycles came out
9.5 and 9.0 s, so the runs must differ by hundreds of cycles (`--cycles 10,610`) and the fits by
more than 4 steps (`--steps 4,16`) for the differences to stand above that noise.

Each configuration is measured in the same invocation, alternating, `--repeats` times (medians),
after one untimed short call of each (a fit of 1 step, a run of 1 cycle: the compilation cache
then holds every program, whose shapes do not depend on the lengths; what is left is what a user
with a warm cache waits for). The configurations:

- `before`: the fit as it was, from a checkout of `--before` (a commit; a temporary worktree);
- `smoothed`: today's code with `--estimator smoothed --directions 6` (the former default);
- `central`: today's default (central differences).

Usage: `python -m benchmarks.fits.step_cost [--before COMMIT] [--repeats 2] [--steps 4,16]
[--cycles 10,610] [--configurations smoothed,central] [--out FILE]`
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
    parser.add_argument("--steps", default="4,8", help="the two fits' steps, n1,n2")
    parser.add_argument("--cycles", default="10,40", help="the two forward runs' cycles, m1,m2")
    args = parser.parse_args(argv)
    n1, n2 = (int(x) for x in args.steps.split(","))
    m1, m2 = (int(x) for x in args.cycles.split(","))
    if not (0 < n1 < n2 and n1 % 2 == 0 and n2 % 2 == 0 and 0 < m1 < m2):
        raise SystemExit("--steps n1,n2: even, 0 < n1 < n2; --cycles m1,m2: 0 < m1 < m2")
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
                for steps in (n1, n2):
                    out = str(scratch / f"{name}_{steps}.json")
                    commands[(name, f"fit {steps}")] = (
                        [*FIT, *flags, "--iterations", str(steps), "--out", out],
                        sources[name],
                    )
            for cycles in (m1, m2):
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
    cycle = (median[("forward", f"run {m2}")] - median[("forward", f"run {m1}")]) / (m2 - m1)
    results = {}
    for name in configurations:
        fits = median[(name, f"fit {n2}")] - median[(name, f"fit {n1}")]
        step = (fits - 1.5 * (n2 - n1) * cycle) / (n2 - n1)
        results[name] = {
            "step_s": step,
            "forward_runs_per_step": step / (4 * cycle),
            f"fit_{n1}_s": times[(name, f"fit {n1}")],
            f"fit_{n2}_s": times[(name, f"fit {n2}")],
            "jaxslip": where[name],
        }
        print(
            f"{name}: one step {step:.2f} s = {step / (4 * cycle):.1f} forward runs of 4 cycles "
            f"(fits of {n1} / {n2} steps: {median[(name, f'fit {n1}')]:.1f} / "
            f"{median[(name, f'fit {n2}')]:.1f} s)"
        )
    print(
        f"forward: {cycle:.4f} s per cycle of 8 realizations (runs of {m1} / {m2} cycles: "
        f"{median[('forward', f'run {m1}')]:.1f} / {median[('forward', f'run {m2}')]:.1f} s)"
    )
    path = _common.save_json(
        args.out,
        {
            "command": "python -m benchmarks.fits.step_cost " + " ".join(argv or sys.argv[1:]),
            "fit_command": "jaxslip " + " ".join(FIT),
            "machine": machine,
            "forward_cycle_s": cycle,
            "steps": [n1, n2],
            "cycles": [m1, m2],
            f"forward_{m1}_s": times[("forward", f"run {m1}")],
            f"forward_{m2}_s": times[("forward", f"run {m2}")],
            "load_end": os.getloadavg(),
            "configurations": {n: " ".join(f) or "(defaults)" for n, f in configurations.items()},
            "before": args.before,
            "results": results,
        },
    )
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
