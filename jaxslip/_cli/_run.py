"""`jaxslip run`: simulate the chain, detect its slip events and write a results file."""

from __future__ import annotations

import sys

import jaxslip

from .._events import READINGS
from .._integration import SOLVERS
from .._io import BOUNDARIES, boundary_from_name, run_meta
from .._model import PRESETS
from .._simulation import CARLSON_LANGER_BURN_CYCLES
from ._common import (
    _CARLSON_LANGER,
    _DEFAULT_BURN_CYCLES,
    _PARAMETERS,
    _PRECISIONS,
    _RUN_CYCLES,
    _RUN_REALIZATIONS,
    MODEL_NAMES,
    _carlson_langer_params,
    _check_counts,
    _describe,
    _initial,
    _integer,
    _integrator,
    _one_line,
    _output_path,
    _params,
    _potential,
    _UsageError,
)

# `jaxslip run --model carlson-langer` with no length flags: 8 realizations of 20 plate units
# after 20 of burn-in (about a minute at N = 50 on two cores).
_CL_REALIZATIONS, _CL_CYCLES, _CL_BURN_CYCLES = 8, 20.0, CARLSON_LANGER_BURN_CYCLES


def add_run_command(commands) -> None:
    """Add `run` to the subcommands of the `jaxslip` parser (`fit` inherits its flags)."""
    run = commands.add_parser(
        "run",
        allow_abbrev=False,
        help="simulate and write a results file",
        description="Simulate the chain, detect slip events and write a results file (.npz). "
        "Parameters default to the preset (the paper's standard set); explicit flags "
        "override it. A loading cycle is 1/v (5000 steps at the default dt).",
    )
    physics = run.add_argument_group("model (paper Eq. 5)")
    physics.add_argument(
        "--preset",
        choices=sorted(PRESETS),
        default="standard",
        help="parameter set: standard (s1=60 s2=20 k=250 d=50 v=0.015 gamma=3) "
        "or fig2 (s1=30 k=350 gamma=4); default standard",
    )
    physics.add_argument("--N", type=_integer, default=50, help="number of blocks (default 50)")
    for name, meaning in _PARAMETERS.items():
        physics.add_argument(
            f"--{name}", type=float, default=None, help=f"{meaning} (default: the preset's)"
        )
    physics.add_argument(
        "--boundary",
        choices=list(BOUNDARIES),
        default="free",
        help="free ends at natural length, free-literal (Eq. 5 read "
        "literally: x_0 = x_1, the end blocks pulled inward by s1) or "
        "periodic ends (default free)",
    )
    physics.add_argument(
        "--init",
        choices=["uniform", "random"],
        default=None,
        help="initial state x_i = i (uniform, default) or x_i = i + (U - 0.5) "
        "delta (random, Eq. 7)",
    )
    physics.add_argument(
        "--delta",
        type=float,
        default=None,
        help="width of the random initial offsets (with --init random; default 0.1)",
    )
    physics.add_argument(
        "--potential",
        metavar="R.npy",
        default=None,
        help="explicit potential depths R[l] (1-D, or 2-D: one row per "
        "realization) instead of drawing them from --seed",
    )
    physics.add_argument(
        "--positions",
        metavar="x0.npy",
        default=None,
        help="explicit initial positions x_i (1-D, N values)",
    )

    length = run.add_argument_group("run length (a cycle is 1/v)")
    collect = length.add_mutually_exclusive_group()
    collect.add_argument(
        "--cycles",
        type=float,
        default=None,
        help=f"loading cycles collected (default {_RUN_CYCLES:g}; {_CL_CYCLES:g} plate units "
        "with --model carlson-langer)",
    )
    collect.add_argument("--steps", type=_integer, default=None, help="steps collected")
    burn = length.add_mutually_exclusive_group()
    burn.add_argument(
        "--burn-cycles",
        type=float,
        default=None,
        help=f"burn-in cycles discarded first (default {_DEFAULT_BURN_CYCLES:g}; "
        f"{_CL_BURN_CYCLES:g} plate units with --model carlson-langer)",
    )
    burn.add_argument("--burn-steps", type=_integer, default=None, help="burn-in steps")
    length.add_argument(
        "--seed",
        type=_integer,
        default=0,
        help="seed of the potential and the initial offsets (default 0)",
    )
    length.add_argument(
        "--realizations",
        type=_integer,
        default=None,
        help=f"independent potentials (default {_RUN_REALIZATIONS}; 1 with "
        f"--save-positions; the rows of --potential; {_CL_REALIZATIONS} with --model "
        "carlson-langer)",
    )

    numerics = run.add_argument_group("numerics")
    numerics.add_argument("--dt", type=float, default=None, help="time step (default 0.0002/v)")
    numerics.add_argument(
        "--solver",
        type=str.lower,
        choices=sorted(SOLVERS),
        default="rk4",
        help="diffrax solver (default rk4, the paper's Runge-Kutta)",
    )
    numerics.add_argument(
        "--rtol",
        type=float,
        default=None,
        help="relative tolerance: switches to an adaptive PID step (needs an "
        "adaptive solver such as tsit5; default 1e-6 with --atol)",
    )
    numerics.add_argument(
        "--atol",
        type=float,
        default=None,
        help="absolute tolerance of the adaptive step (default 1e-9 with --rtol)",
    )
    numerics.add_argument(
        "--sample-every",
        type=_integer,
        default=1,
        help="steps per sampling interval of the event lattice (default 1)",
    )
    numerics.add_argument(
        "--precision",
        choices=list(_PRECISIONS),
        default="float64",
        help="floating-point precision (default float64)",
    )

    events = run.add_argument_group("events (paper Sec. III)")
    events.add_argument(
        "--threshold-factor",
        type=float,
        default=2.0,
        help="c in the slip threshold dx_min = c v dt (default 2)",
    )
    events.add_argument(
        "--connectivity",
        type=int,
        choices=[4, 8],
        default=4,
        help="4 (nearest neighbours, default) or 8 (with diagonals)",
    )

    output = run.add_argument_group("output")
    output.add_argument(
        "--out", metavar="FILE.npz", default="run.npz", help="results file (default run.npz)"
    )
    output.add_argument(
        "--save-positions",
        action="store_true",
        help="also store x_i at every sample (one realization only)",
    )
    output.add_argument("--quiet", action="store_true", help="no progress bar")


def add_model_flags(run) -> None:
    """Add `--model` and the Carlson-Langer chain's flags to `run` (after `fit` has copied the
    run parser: fits exist for the random potential only)."""
    model = run.add_argument_group("the model (default: the paper's random potential)")
    model.add_argument(
        "--model",
        choices=MODEL_NAMES,
        default="random-potential",
        help="random-potential (paper Eq. 5, default) or carlson-langer (the "
        "Burridge-Knopoff chain with velocity-weakening friction)",
    )
    model.add_argument(
        "--law",
        choices=["1991", "1989"],
        default=None,
        help="Carlson-Langer friction law: 1991 (stuck while f < 1, default) or "
        "1989 (stuck while |f| < 1, needs --nu > 0)",
    )
    for name, (meaning, default) in _CARLSON_LANGER.items():
        model.add_argument(
            f"--{name}",
            type=float,
            default=None,
            help=f"Carlson-Langer: {meaning} (default {default:g})",
        )
    model.add_argument(
        "--event-reading",
        choices=list(READINGS),
        default=None,
        help="Carlson-Langer: how slip becomes events: lattice (connected "
        "clusters of slipping cells, default) or carlson-langer (from the "
        "onsets and stops: a block starting beside a slipping one joins "
        "its event)",
    )


# Flags of the random potential and their defaults: set with --model carlson-langer, refused.
_RANDOM_POTENTIAL_ONLY = {
    "preset": "standard",
    "potential": None,
    "solver": "rk4",
    "rtol": None,
    "atol": None,
    "sample_every": 1,
    "precision": "float64",
    "threshold_factor": 2.0,
    "save_positions": False,
    **{name: None for name in _PARAMETERS},
}


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def _run_carlson_langer(args) -> int:
    given = [
        _flag(name)
        for name, default in _RANDOM_POTENTIAL_ONLY.items()
        if getattr(args, name) != default
    ]
    if given:
        raise _UsageError(
            f"{', '.join(given)} belong(s) to the random-potential model; drop "
            "it with --model carlson-langer (its flags: --law, --l, --alpha, "
            "--sigma, --nu)"
        )
    if args.init is None and args.positions is None:
        args.init = "random"
        args.delta = 0.002 if args.delta is None else args.delta
    chain = jaxslip.Chain(
        n_blocks=args.N, boundary=boundary_from_name(args.boundary), initial=_initial(args)
    )
    integrator = jaxslip.Integrator(dt=args.dt)
    events = jaxslip.EventOptions(
        connectivity=args.connectivity, reading=args.event_reading or "lattice"
    )
    cycles = _CL_CYCLES if args.cycles is None and args.steps is None else args.cycles
    realizations = _CL_REALIZATIONS if args.realizations is None else args.realizations
    params = _carlson_langer_params(args)
    return _simulate_and_save(
        args,
        params,
        chain,
        cycles=cycles,
        burn_cycles=args.burn_cycles,
        realizations=realizations,
        potential=None,
        integrator=integrator,
        events=events,
    )


def _simulate_and_save(
    args, params, chain, *, cycles, burn_cycles, realizations, potential, integrator, events
) -> int:
    out = _output_path(args.out)
    try:
        run = jaxslip.simulate(
            params,
            chain,
            steps=args.steps,
            cycles=cycles,
            burn_steps=args.burn_steps,
            burn_cycles=burn_cycles,
            seed=args.seed,
            realizations=realizations,
            potential=potential,
            integrator=integrator,
            events=events,
            save_positions=args.save_positions,
            progress=not args.quiet,
        )
    except jaxslip.SimulationError as error:
        print(
            f"jaxslip: error: the run failed, nothing was written: {_one_line(error)}",
            file=sys.stderr,
        )
        return 1
    jaxslip.save_run(run, out)
    print(_describe(run_meta(run)))
    print(run.summary())
    print(f"wrote {out} ({len(run.events)} events, {run.wall_time:.1f} s)")
    return 0


def _run(args) -> int:
    _check_counts(args)
    if args.save_positions and args.realizations is not None and args.realizations > 1:
        raise _UsageError(
            f"--save-positions keeps every step of one chain, but "
            f"--realizations is {args.realizations}; drop one of the two"
        )
    if not 0 <= args.seed < 2**63:
        raise _UsageError(f"--seed {args.seed} must be an integer in 0 .. 2**63 - 1")
    if args.N < 2:
        raise _UsageError(
            f"--N {args.N} blocks is too few; a chain needs N >= 2 (the paper uses 50)"
        )
    if args.model == "carlson-langer":
        return _run_carlson_langer(args)
    given = [
        _flag(name)
        for name in ("law", *_CARLSON_LANGER, "event_reading")
        if getattr(args, name) is not None
    ]
    if given:
        raise _UsageError(
            f"{', '.join(given)} belong(s) to the Carlson-Langer chain; add --model carlson-langer"
        )
    _output_path(args.out)
    params = _params(args)
    chain = jaxslip.Chain(
        n_blocks=args.N, boundary=boundary_from_name(args.boundary), initial=_initial(args)
    )
    potential = _potential(args)
    integrator = _integrator(args)
    events = jaxslip.EventOptions(
        threshold_factor=args.threshold_factor, connectivity=args.connectivity
    )
    cycles = _RUN_CYCLES if args.cycles is None and args.steps is None else args.cycles
    burn_cycles = (
        _DEFAULT_BURN_CYCLES
        if args.burn_cycles is None and args.burn_steps is None
        else args.burn_cycles
    )
    realizations = args.realizations
    if realizations is None and potential is None and not args.save_positions:
        realizations = _RUN_REALIZATIONS
    return _simulate_and_save(
        args,
        params,
        chain,
        cycles=cycles,
        burn_cycles=burn_cycles,
        realizations=realizations,
        potential=potential,
        integrator=integrator,
        events=events,
    )


RUN_COMMANDS = {"run": _run}
