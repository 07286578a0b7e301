"""The `jaxslip` command line: `run`, `summary`, `plot`. A thin shell over the public API.

Every bad input is refused with one line on stderr, `jaxslip: error: ...`, and exit status 2; a
run that fails numerically (`jaxslip.SimulationError`) exits 1 and writes nothing.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import diffrax
import jax.numpy as jnp
import numpy as np

import jaxslip

from ._cli_fit import FIT_COMMANDS, add_fit_command
from ._cli_reproduce import REPRODUCE_COMMANDS, add_reproduce_command
from ._cli_scan import SCAN_COMMANDS, add_scan_commands
from ._integration import SOLVERS, solver_from_name
from ._io import BOUNDARIES, boundary_from_name, run_meta
from ._model import PRESETS

_PARAMETERS = {
    "s1": "spring constant between neighbouring blocks",
    "s2": "pulling-spring constant",
    "k": "depth of the random potential",
    "d": "width parameter of the potential wells",
    "v": "pulling speed (a loading cycle is 1/v)",
    "gamma": "viscous damping",
}
_DEFAULT_CYCLES = 20.0
_DEFAULT_BURN_CYCLES = 100.0
_PRECISIONS = {"float64": jnp.float64, "float32": jnp.float32}


class _UsageError(Exception):
    """A bad command line or input; becomes `jaxslip: error: ...` and exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse would print the usage and exit; we want one line
        raise _UsageError(f"{message} (see `{self.prog} --help`)")


def _integer(text: str) -> int:
    """An integer, also written as `2e4` or `20_000`."""
    try:
        return int(text)
    except ValueError:
        pass
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not math.isfinite(value) or value != int(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer")
    return int(value)


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="jaxslip", allow_abbrev=False,
        description="Stick-slip dynamics of a chain of blocks pulled over a random potential.",
    )
    parser.add_argument("--version", action="version", version=f"jaxslip {jaxslip.__version__}")
    commands = parser.add_subparsers(dest="command",
                                     metavar="{run,summary,plot,scan,plot-scan,reproduce}")

    run = commands.add_parser(
        "run", allow_abbrev=False, help="simulate and write a results file",
        description="Simulate the chain, detect slip events and write a results file (.npz). "
                    "Parameters default to the preset (the paper's standard set); explicit flags "
                    "override it. A loading cycle is 1/v (5000 steps at the default dt).",
    )
    physics = run.add_argument_group("model (paper Eq. 5)")
    physics.add_argument("--preset", choices=sorted(PRESETS), default="standard",
                         help="parameter set: standard (s1=60 s2=20 k=250 d=50 v=0.015 gamma=3) "
                              "or fig2 (s1=30 k=350 gamma=4); default standard")
    physics.add_argument("--N", type=_integer, default=50, help="number of blocks (default 50)")
    for name, meaning in _PARAMETERS.items():
        physics.add_argument(f"--{name}", type=float, default=None,
                             help=f"{meaning} (default: the preset's)")
    physics.add_argument("--boundary", choices=list(BOUNDARIES), default="free",
                         help="free or periodic ends (default free)")
    physics.add_argument("--init", choices=["uniform", "random"], default=None,
                         help="initial state x_i = i (uniform, default) or x_i = i + (U - 0.5) "
                              "delta (random, Eq. 7)")
    physics.add_argument("--delta", type=float, default=None,
                         help="width of the random initial offsets (with --init random; "
                              "default 0.1)")
    physics.add_argument("--potential", metavar="R.npy", default=None,
                         help="explicit potential depths R[l] (1-D, or 2-D: one row per "
                              "realization) instead of drawing them from --seed")
    physics.add_argument("--positions", metavar="x0.npy", default=None,
                         help="explicit initial positions x_i (1-D, N values)")

    length = run.add_argument_group("run length (a cycle is 1/v)")
    collect = length.add_mutually_exclusive_group()
    collect.add_argument("--cycles", type=float, default=None,
                         help=f"loading cycles collected (default {_DEFAULT_CYCLES:g})")
    collect.add_argument("--steps", type=_integer, default=None, help="steps collected")
    burn = length.add_mutually_exclusive_group()
    burn.add_argument("--burn-cycles", type=float, default=None,
                      help=f"burn-in cycles discarded first (default {_DEFAULT_BURN_CYCLES:g})")
    burn.add_argument("--burn-steps", type=_integer, default=None, help="burn-in steps")
    length.add_argument("--seed", type=_integer, default=0,
                        help="seed of the potential and the initial offsets (default 0)")
    length.add_argument("--realizations", type=_integer, default=None,
                        help="independent potentials (default 1, or the rows of --potential)")

    numerics = run.add_argument_group("numerics")
    numerics.add_argument("--dt", type=float, default=None, help="time step (default 0.0002/v)")
    numerics.add_argument("--solver", type=str.lower, choices=sorted(SOLVERS), default="rk4",
                          help="diffrax solver (default rk4, the paper's Runge-Kutta)")
    numerics.add_argument("--rtol", type=float, default=None,
                          help="relative tolerance: switches to an adaptive PID step (needs an "
                               "adaptive solver such as tsit5; default 1e-6 with --atol)")
    numerics.add_argument("--atol", type=float, default=None,
                          help="absolute tolerance of the adaptive step (default 1e-9 with --rtol)")
    numerics.add_argument("--sample-every", type=_integer, default=1,
                          help="steps per sampling interval of the event lattice (default 1)")
    numerics.add_argument("--precision", choices=list(_PRECISIONS), default="float64",
                          help="floating-point precision (default float64)")

    events = run.add_argument_group("events (paper Sec. III)")
    events.add_argument("--threshold-factor", type=float, default=2.0,
                        help="c in the slip threshold dx_min = c v dt (default 2)")
    events.add_argument("--connectivity", type=int, choices=[4, 8], default=4,
                        help="4 (nearest neighbours, default) or 8 (with diagonals)")

    output = run.add_argument_group("output")
    output.add_argument("--out", metavar="FILE.npz", default="run.npz",
                        help="results file (default run.npz)")
    output.add_argument("--save-positions", action="store_true",
                        help="also store x_i at every sample (one realization only)")
    output.add_argument("--quiet", action="store_true", help="no progress bar")

    summary = commands.add_parser(
        "summary", allow_abbrev=False, help="print the statistics of a results file",
        description="Event count, b (natural-log magnitude, two estimators, with errors) and "
                    "the crossover mu_0 of a results file.",
    )
    summary.add_argument("file", metavar="FILE.npz")
    summary.add_argument("--window", type=float, nargs=2, metavar=("LO", "HI"), default=None,
                         help="mu window of the b fits (default: most populated bin to mu_0)")
    summary.add_argument("--bin-width", type=float, default=0.25,
                         help="histogram bin width in mu (default 0.25)")
    summary.add_argument("--param-set", type=_integer, default=None,
                         help="which parameter set, for files holding several")

    plot = commands.add_parser(
        "plot", allow_abbrev=False, help="plot P(mu) and the event times of a results file",
        description="Write <stem>_pmu.png (ln P(mu) with the fitted b line) and "
                    "<stem>_events.png (magnitude against time in loading cycles).",
    )
    plot.add_argument("file", metavar="FILE.npz")
    plot.add_argument("--out-dir", metavar="DIR", default=None,
                      help="folder for the PNG files (default: the results file's folder)")
    plot.add_argument("--bin-width", type=float, default=0.25,
                      help="histogram bin width in mu (default 0.25)")
    plot.add_argument("--param-set", type=_integer, default=None,
                      help="which parameter set, for files holding several")
    add_scan_commands(commands)
    add_reproduce_command(commands)
    add_fit_command(commands)
    return parser


# ---------------------------------------------------------------------------------------------
# Inputs


def _load_array(path: str, flag: str) -> np.ndarray:
    file = Path(path)
    if not file.is_file():
        raise _UsageError(f"{flag} {path}: no such file")
    try:
        array = np.load(file, allow_pickle=False)
    except (ValueError, OSError, EOFError) as error:
        raise _UsageError(f"{flag} {path} is not a NumPy .npy file ({error}); write one with "
                          "numpy.save") from None
    if not isinstance(array, np.ndarray):
        array.close()
        raise _UsageError(f"{flag} {path} is an .npz archive; pass a single array written with "
                          "numpy.save")
    if not (np.issubdtype(array.dtype, np.integer) or np.issubdtype(array.dtype, np.floating)):
        raise _UsageError(f"{flag} {path} holds {array.dtype} values; it must hold real numbers")
    array = np.asarray(array, float)
    if not np.all(np.isfinite(array)):
        raise _UsageError(f"{flag} {path} contains NaN or inf; every value must be finite")
    return array


def _params(args) -> jaxslip.Params:
    values = dict(PRESETS[args.preset])
    values.update({name: getattr(args, name) for name in _PARAMETERS
                   if getattr(args, name) is not None})
    return jaxslip.Params(**values)


def _initial(args):
    if args.positions is not None:
        if args.init is not None or args.delta is not None:
            raise _UsageError("--positions sets the initial state; drop --init/--delta")
        positions = _load_array(args.positions, "--positions")
        if positions.shape != (args.N,):
            raise _UsageError(f"--positions {args.positions} holds an array of shape "
                              f"{positions.shape}, but the chain has --N {args.N} blocks; pass "
                              f"a 1-D array of {args.N} positions (or set --N)")
        return jaxslip.Given(positions)
    if args.init == "random":
        return jaxslip.RandomOffsets(0.1 if args.delta is None else args.delta)
    if args.delta is not None:
        raise _UsageError("--delta sets the width of random initial offsets; add --init random")
    return jaxslip.Uniform()


def _potential(args):
    if args.potential is None:
        return None
    depths = _load_array(args.potential, "--potential")
    if depths.ndim not in (1, 2):
        raise _UsageError(f"--potential {args.potential} holds an array of shape {depths.shape}; "
                          "pass R[l] as a 1-D array (or 2-D: one row per realization)")
    try:
        return jaxslip.Potential(depths)
    except ValueError as error:
        raise _UsageError(f"--potential {args.potential}: {error}") from None


def _integrator(args) -> jaxslip.Integrator:
    adaptive = args.rtol is not None or args.atol is not None
    if adaptive:
        rtol = 1e-6 if args.rtol is None else args.rtol
        atol = 1e-9 if args.atol is None else args.atol
        for flag, value in (("--rtol", rtol), ("--atol", atol)):
            if not (math.isfinite(value) and value > 0):
                raise _UsageError(f"{flag}={value} must be a positive tolerance, e.g. 1e-6")
        controller = diffrax.PIDController(rtol=rtol, atol=atol)
        if args.solver == "rk4":
            raise _UsageError("--rtol/--atol need an adaptive solver with an error estimate; add "
                              "--solver tsit5 (or dopri5, bosh3, ...)")
    else:
        controller = diffrax.ConstantStepSize()
    return jaxslip.Integrator(solver=solver_from_name(args.solver),
                              stepsize_controller=controller, dt=args.dt,
                              sample_every=args.sample_every,
                              dtype=_PRECISIONS[args.precision])


def _output_path(text: str) -> Path:
    out = Path(text)
    if out.is_dir():
        raise _UsageError(f"--out {text} is a folder; name a file such as {out / 'run.npz'}")
    if not out.parent.is_dir():
        raise _UsageError(f"--out {text}: the folder {out.parent} does not exist; create it first")
    return out


# ---------------------------------------------------------------------------------------------
# Commands


def _describe(meta: dict) -> str:
    params = meta["param_sets"]
    text = ", ".join(f"{name}={value:g}" for name, value in params[0].items())
    if len(params) > 1:
        text = f"{len(params)} parameter sets"
    return (f"N={meta['N']} ({meta['boundary']} ends), {text}; {meta['realizations']} "
            f"realization(s) of {meta['cycles']:g} cycles after {meta['burn_cycles']:g} burn-in "
            f"cycles, seed {meta['seed']}")


def _check_counts(args) -> None:
    """Refuse bad run lengths with the flag's name (the API would name its argument)."""
    for flag, value in (("--steps", args.steps), ("--burn-steps", args.burn_steps)):
        if value is not None and value < 0:
            raise _UsageError(f"{flag} {value} must be a non-negative number of steps")
    for flag, value in (("--cycles", args.cycles), ("--burn-cycles", args.burn_cycles)):
        if value is not None and not (math.isfinite(value) and value >= 0):
            raise _UsageError(f"{flag} {value} must be a finite, non-negative number of loading "
                              "cycles (a cycle is 1/v)")
    for flag, value in (("--realizations", args.realizations),
                        ("--sample-every", args.sample_every)):
        if value is not None and value < 1:
            raise _UsageError(f"{flag} {value} must be a positive integer")


def _run(args) -> int:
    _check_counts(args)
    if args.save_positions and args.realizations is not None and args.realizations > 1:
        raise _UsageError(f"--save-positions keeps every step of one chain, but "
                          f"--realizations is {args.realizations}; drop one of the two")
    if not 0 <= args.seed < 2**63:
        raise _UsageError(f"--seed {args.seed} must be an integer in 0 .. 2**63 - 1")
    if args.N < 2:
        raise _UsageError(f"--N {args.N} blocks is too few; a chain needs N >= 2 (the paper "
                          "uses 50)")
    out = _output_path(args.out)
    params = _params(args)
    chain = jaxslip.Chain(n_blocks=args.N, boundary=boundary_from_name(args.boundary),
                          initial=_initial(args))
    potential = _potential(args)
    integrator = _integrator(args)
    events = jaxslip.EventOptions(threshold_factor=args.threshold_factor,
                                  connectivity=args.connectivity)
    cycles = _DEFAULT_CYCLES if args.cycles is None and args.steps is None else args.cycles
    burn_cycles = (_DEFAULT_BURN_CYCLES if args.burn_cycles is None and args.burn_steps is None
                   else args.burn_cycles)
    try:
        run = jaxslip.simulate(params, chain, steps=args.steps, cycles=cycles,
                               burn_steps=args.burn_steps, burn_cycles=burn_cycles,
                               seed=args.seed, realizations=args.realizations,
                               potential=potential, integrator=integrator, events=events,
                               save_positions=args.save_positions, progress=not args.quiet)
    except jaxslip.SimulationError as error:
        print(f"jaxslip: error: the run failed, nothing was written: {_one_line(error)}",
              file=sys.stderr)
        return 1
    jaxslip.save_run(run, out)
    print(_describe(run_meta(run)))
    print(run.summary())
    print(f"wrote {out} ({len(run.events)} events, {run.wall_time:.1f} s)")
    return 0


def _select_param_set(saved, param_set):
    n_sets = saved.meta["n_param_sets"]
    if param_set is None:
        if n_sets > 1:
            raise _UsageError(f"{saved.path} holds {n_sets} parameter sets; choose one with "
                              f"--param-set 0..{n_sets - 1}")
        return None
    if not 0 <= param_set < n_sets:
        raise _UsageError(f"--param-set {param_set} is out of range; {saved.path} holds "
                          f"{n_sets} parameter set(s): 0..{n_sets - 1}")
    return param_set


def _summary(args) -> int:
    saved = jaxslip.load_run(args.file)
    index = _select_param_set(saved, args.param_set)
    window = None if args.window is None else tuple(args.window)
    summary = saved.summary(param_index=index, window=window, bin_width=args.bin_width)
    print(f"{saved.path}: {_describe(saved.meta)}")
    if saved.meta["status"] != "ok":
        print(f"the run stopped early ({saved.meta['status']}): {saved.meta['message']}")
    print(summary)
    return 0


def _plot(args) -> int:
    from . import _plotting as plots

    saved = jaxslip.load_run(args.file)
    index = _select_param_set(saved, args.param_set)
    out_dir = saved.path.parent if args.out_dir is None else Path(args.out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise _UsageError(f"--out-dir {out_dir} is a file, not a folder")
    summary = saved.summary(param_index=index, bin_width=args.bin_width)
    events = saved.events if index is None else saved.events.select(saved.param_index == index)
    meta = saved.meta
    params = meta["param_sets"][0 if index is None else index]
    title = (f"N={meta['N']}, " + ", ".join(f"{name}={value:g}" for name, value in params.items())
             + f"\n{meta['realizations']} realization(s), {meta['cycles']:g} cycles")
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = saved.path.stem
    written = []
    figure = plots.plot_magnitude_distribution(events, bin_width=args.bin_width, fit=summary,
                                               title=title)
    written.append(plots.save_figure(figure, out_dir / f"{stem}_pmu.png"))
    figure = plots.plot_event_times(saved if index is None else events,
                                    cycle_steps=saved.cycle_steps, title=title)
    written.append(plots.save_figure(figure, out_dir / f"{stem}_events.png"))
    for path in written:
        print(path)
    return 0


def _one_line(error: BaseException) -> str:
    return " ".join(str(error).split())


def main(argv: list[str] | None = None) -> int:
    """Entry point of the `jaxslip` command; returns the exit status (0 ok, 1 run failed,
    2 bad input)."""
    parser = _build_parser()
    try:
        args = parser.parse_args(argv)
        if args.command is None:
            raise _UsageError("choose a command: run, summary or plot (see `jaxslip --help`)")
        commands = {"run": _run, "summary": _summary, "plot": _plot, **SCAN_COMMANDS,
                    **REPRODUCE_COMMANDS, **FIT_COMMANDS}
        return commands[args.command](args)
    except SystemExit as done:  # --help and --version
        return int(done.code or 0)
    except (_UsageError, ValueError) as error:
        print(f"jaxslip: error: {_one_line(error)}", file=sys.stderr)
        return 2
    except OSError as error:
        print(f"jaxslip: error: {_one_line(error)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("jaxslip: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
