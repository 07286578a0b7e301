"""The `jaxslip scan` and `jaxslip plot-scan` commands: a thin shell over `jaxslip.scan` and
`jaxslip.plot_scan`.

`add_scan_commands(commands)` adds both subparsers to the `jaxslip` parser's subcommands and
`SCAN_COMMANDS` maps their names to the functions that run them; `_main.py` hooks them in. Flags
shared with `jaxslip run` are read by the helpers of `_common.py`, so both commands spell and check
them alike. Errors are `ValueError`s: `main` prints them as one line `jaxslip: error: ...` and
exits with status 2.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import textwrap
from pathlib import Path

import jaxslip

from .._events import READINGS
from .._integration import SOLVERS
from .._io import BOUNDARIES, boundary_from_name
from .._model import PRESETS
from .._plotting import save_figure
from .._scans import (
    MEMBERS_PER_DEVICE,
    MEMBERS_PER_WORKER,
    CpuWorkers,
    ScanBatching,
    ScanStatistics,
    ScanTaskError,
    plot_scan,
    scan,
    store_path,
)
from .._statistics import MIN_GROUPS, format_error
from . import _common as base

_SCANNED = {
    "s1": "spring constant between neighbouring blocks",
    "s2": "pulling-spring constant",
    "k": "depth of the random potential",
    "d": "width parameter of the potential wells",
    "v": "pulling speed (a loading cycle is 1/v)",
    "gamma": "viscous damping",
}
_ESTIMATORS = {"ml": "maximum_likelihood", "ls": "least_squares"}


def _value_list(name: str, integer: bool = False):
    def parse(text: str) -> tuple:
        parts = [p.strip() for p in text.split(",")]
        if not parts or any(not p for p in parts):
            raise argparse.ArgumentTypeError(
                f"{text!r} is not a comma-separated list of numbers (e.g. --{name} 250,300)"
            )
        values = []
        for part in parts:
            try:
                value = float(part)
            except ValueError:
                raise argparse.ArgumentTypeError(f"{part!r} in {text!r} is not a number") from None
            if not math.isfinite(value) or (integer and value != int(value)):
                kind = "an integer" if integer else "a finite number"
                raise argparse.ArgumentTypeError(f"{part!r} in {text!r} is not {kind}")
            values.append(int(value) if integer else value)
        if len(set(values)) != len(values):
            raise argparse.ArgumentTypeError(f"{text!r} repeats a value; give each value once")
        return tuple(values)

    return parse


def add_scan_commands(commands) -> None:
    """Add `scan` and `plot-scan` to the subcommands of the `jaxslip` parser."""
    scan = commands.add_parser(
        "scan",
        allow_abbrev=False,
        help="event statistics over a grid of parameters",
        description="Run every point of a parameter grid (the product of the comma-separated "
        "lists; a single value just sets the parameter) with --realizations "
        "potentials each, and write b (two estimators, with errors), mu_0, b', the "
        "largest magnitude and the fraction of events with mu > 0 per point to a "
        "netCDF file. Finished points are kept in <out>.partial/ as they complete: "
        "after a kill, the same command resumes.",
    )
    scan.set_defaults(positions=None, potential=None)
    physics = scan.add_argument_group("model (paper Eq. 5); LIST = comma-separated values")
    physics.add_argument(
        "--preset",
        choices=sorted(PRESETS),
        default="standard",
        help="parameters not scanned: standard (default) or fig2",
    )
    physics.add_argument(
        "--N",
        type=_value_list("N", integer=True),
        default=(50,),
        metavar="LIST",
        help="number(s) of blocks (default 50)",
    )
    for name, meaning in _SCANNED.items():
        physics.add_argument(
            f"--{name}",
            type=_value_list(name),
            default=None,
            metavar="LIST",
            help=f"{meaning} (default: the preset's)",
        )
    model = scan.add_argument_group("the model (default: the paper's random potential)")
    model.add_argument(
        "--model",
        choices=base.MODEL_NAMES,
        default="random-potential",
        help="random-potential (default) or carlson-langer (then cycles are plate travel)",
    )
    model.add_argument(
        "--law",
        choices=["1991", "1989"],
        default=None,
        help="Carlson-Langer friction law (default 1991)",
    )
    for name, (meaning, default) in base._CARLSON_LANGER.items():
        model.add_argument(
            f"--{name}",
            type=_value_list(name),
            default=None,
            metavar="LIST",
            help=f"Carlson-Langer: {meaning} (default {default:g})",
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
        help="initial state: uniform (default; random with --delta 0.002 for "
        "carlson-langer) or random (Eq. 7)",
    )
    physics.add_argument(
        "--delta",
        type=float,
        default=None,
        help="width of the random initial offsets (with --init random)",
    )

    length = scan.add_argument_group("run length of every point (a cycle is 1/v)")
    collect = length.add_mutually_exclusive_group()
    collect.add_argument(
        "--cycles",
        type=float,
        default=None,
        help=f"loading cycles collected (default {base._DEFAULT_CYCLES:g})",
    )
    collect.add_argument("--steps", type=base._integer, default=None, help="steps collected")
    burn = length.add_mutually_exclusive_group()
    burn.add_argument(
        "--burn-cycles",
        type=float,
        default=None,
        help=f"burn-in cycles (default {base._DEFAULT_BURN_CYCLES:g})",
    )
    burn.add_argument("--burn-steps", type=base._integer, default=None, help="burn-in steps")
    length.add_argument("--seed", type=base._integer, default=0, help="seed (default 0)")
    length.add_argument(
        "--realizations",
        type=base._integer,
        default=1,
        help="independent potentials per point, the same for every point (default 1)",
    )

    numerics = scan.add_argument_group("numerics")
    numerics.add_argument("--dt", type=float, default=None, help="time step (default 0.0002/v)")
    numerics.add_argument(
        "--solver",
        type=str.lower,
        choices=sorted(SOLVERS),
        default="rk4",
        help="diffrax solver (default rk4)",
    )
    numerics.add_argument("--rtol", type=float, default=None, help="adaptive step: rtol")
    numerics.add_argument("--atol", type=float, default=None, help="adaptive step: atol")
    numerics.add_argument(
        "--sample-every",
        type=base._integer,
        default=1,
        help="steps per sampling interval of the event lattice (default 1)",
    )
    numerics.add_argument(
        "--precision",
        choices=list(base._PRECISIONS),
        default="float64",
        help="floating-point precision (default float64)",
    )

    events = scan.add_argument_group("events and statistics")
    events.add_argument(
        "--threshold-factor",
        type=_value_list("threshold-factor"),
        default=(2.0,),
        metavar="LIST",
        help="c in dx_min = c v dt (default 2)",
    )
    events.add_argument(
        "--connectivity", type=int, choices=[4, 8], default=4, help="4 (default) or 8"
    )
    events.add_argument(
        "--event-reading",
        choices=list(READINGS),
        default="lattice",
        help="lattice (default) or carlson-langer (--model carlson-langer only: "
        "events from the onsets and stops)",
    )
    events.add_argument(
        "--bin-width", type=float, default=0.25, help="bin width in mu (default 0.25)"
    )
    events.add_argument(
        "--window",
        type=float,
        nargs=2,
        metavar=("LO", "HI"),
        default=None,
        help="mu window of the b fits (default: automatic, per point)",
    )
    events.add_argument(
        "--n-bootstrap",
        type=base._integer,
        default=200,
        help="bootstrap resamples for the errors (default 200)",
    )
    events.add_argument(
        "--keep-events", action="store_true", help="also store every event in the file"
    )

    where = scan.add_argument_group("where to run (default: here, on every local device)")
    where.add_argument(
        "--members-per-task",
        type=base._integer,
        default=None,
        help=f"chains (points x realizations) per compiled call (default {MEMBERS_PER_DEVICE} "
        f"per CPU device, {MEMBERS_PER_WORKER} per worker with --workers); smaller tasks spread "
        "better over cluster workers",
    )
    cluster = where.add_mutually_exclusive_group()
    cluster.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="run the tasks on a Dask cluster, e.g. tcp://10.0.0.5:8786",
    )
    cluster.add_argument(
        "--scheduler-file",
        metavar="FILE",
        default=None,
        help="as --scheduler, from a `dask scheduler --scheduler-file` file",
    )
    cluster.add_argument(
        "--workers",
        type=base._integer,
        default=None,
        metavar="N",
        help="run the tasks on N worker processes here, each pinned to one CPU "
        "core (jaxslip.CpuWorkers; 0 = one per core): the fastest on a "
        "multi-core CPU",
    )

    output = scan.add_argument_group("output")
    output.add_argument(
        "--out", metavar="FILE.nc", default="scan.nc", help="netCDF file (default scan.nc)"
    )
    output.add_argument("--quiet", action="store_true", help="no progress bar, no table")

    plot = commands.add_parser(
        "plot-scan",
        allow_abbrev=False,
        help="phase diagram of a scan file",
        description="Draw b, mu_0 and the fraction of events with mu > 0 over two scanned "
        "parameters, marking points where the small-event part vanishes (x) and "
        "where instability is lost (o), the regimes of paper Sec. IV C.",
    )
    plot.add_argument("file", metavar="FILE.nc")
    plot.add_argument("--x", required=True, help="parameter on the horizontal axis")
    plot.add_argument("--y", required=True, help="parameter on the vertical axis")
    plot.add_argument(
        "--at",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="value of a further scanned parameter (repeat for several)",
    )
    plot.add_argument(
        "--estimator",
        choices=sorted(_ESTIMATORS),
        default="ml",
        help="b panel: ml (maximum likelihood, default) or ls (least squares)",
    )
    plot.add_argument(
        "--out",
        metavar="FILE.png",
        default=None,
        help="figure file (default <stem>_phase.png beside the scan file)",
    )


# ---------------------------------------------------------------------------------------------
# scan


def _grid(args) -> tuple[dict, dict]:
    """(grid axes, fixed values): lists of two or more values are scanned, single values set."""
    grid, fixed = {}, {}
    for name in (*_SCANNED, *base._CARLSON_LANGER, "N", "threshold_factor"):
        values = getattr(args, name)
        if values is None:
            continue
        (grid if len(values) > 1 else fixed)[name] = list(values) if len(values) > 1 else values[0]
    return grid, fixed


def _client(args):
    if args.workers is not None:
        if args.workers < 0:
            raise ValueError(
                f"--workers {args.workers}: give a number of worker processes >= 1, "
                "or 0 for one per CPU core"
            )
        return CpuWorkers(args.workers or None)
    if args.scheduler is None and args.scheduler_file is None:
        return None
    try:
        import distributed
    except ImportError:
        raise ValueError("--scheduler needs Dask: pip install 'jaxslip[cluster]'") from None
    try:
        if args.scheduler is not None:
            return distributed.Client(args.scheduler, timeout="20s")
        return distributed.Client(scheduler_file=args.scheduler_file, timeout="20s")
    except (OSError, TimeoutError) as error:
        where = args.scheduler or args.scheduler_file
        raise ValueError(f"cannot reach the Dask scheduler {where}: {error}") from None


def _b_cell(value: float, stderr: float) -> str:
    return f"{value:>7.3f}+-{format_error(stderr):<6}"


def _mu_0_cell(p) -> str:
    """mu_0, or why one value would mislead: at the edge of its range, or two distant modes."""
    if bool(p.mu_0_bimodal):
        return "bimodal"
    if bool(p.mu_0_at_edge):
        return f"{float(p.mu_0):.2f} edge"
    return f"{float(p.mu_0):.2f}"


def _point_warnings(p) -> list[str]:
    """Short words for the warnings of one point (the dataset's `warnings` has the full text)."""
    out = []
    if bool(p.b_too_few_events):
        out.append("few events for b")
    if bool(p.b_too_few_groups) or bool(p.mu_0_too_few_groups):
        groups = int(p.n_groups)
        out.append(f"{groups} group(s)" if 0 <= groups < MIN_GROUPS else "few groups in a fit")
    if bool(p.mu_0_too_few_events):
        out.append("few events for mu_0")
    if bool(p.mu_0_bimodal):
        modes = [
            (float(v), float(f))
            for v, f in zip(p.mu_0_modes.values, p.mu_0_mode_shares.values)
            if not math.isnan(f)
        ]
        out.append("mu_0 modes " + " / ".join(f"{v:.2f} ({f:.0%})" for v, f in sorted(modes)))
    return out


_LEGEND = (
    "b +- n/a: no error (nan in the file, *_stderr_flag says why); mu_0 'edge': at the end "
    "of its search range, not determined; 'bimodal': two distant values (mu_0_modes); "
    "'few events': < 100 in the fit; 'N group(s)': < 5 independent groups, so the errors "
    "are rough guesses. The full text is in the file's `warnings` variable."
)


def _table(ds) -> str:
    dims = [d for d in ds.n_events.dims]
    flat = ds.stack(_point=dims) if dims != ["point"] else ds.rename({"point": "_point"})
    names = json.loads(ds.attrs.get("scanned", "[]"))
    header = " ".join(f"{n:>9}" for n in names) + (
        f" {'events':>8} {'b (ML)':>15} {'b (LS)':>15} {'mu_0':>9} {'mu_max':>7} "
        f"{'frac>0':>7}  regime, warnings"
    )
    lines = [header]
    warned = False
    for i in range(flat.sizes["_point"]):
        p = flat.isel(_point=i)
        regime = []
        if bool(p.small_events_vanish):
            regime.append("no small events")
        if bool(p.instability_lost):
            regime.append("instability lost")
        if str(p.status.values) != "ok":
            regime = [f"FAILED: {p.status.values}"]
        else:
            regime += _point_warnings(p)
        warned = warned or bool(str(p.warnings.values))
        cells = " ".join(f"{float(p[n]):>9g}" for n in names)
        lines.append(
            f"{cells} {int(p.n_events):>8d} "
            f"{_b_cell(float(p.b_maximum_likelihood), float(p.b_maximum_likelihood_stderr))}"
            f" {_b_cell(float(p.b_least_squares), float(p.b_least_squares_stderr))}"
            f" {_mu_0_cell(p):>9} {float(p.mu_max):>7.2f} {float(p.fraction_positive):>7.3f}"
            f"  {', '.join(regime)}"
        )
    if warned:
        lines += textwrap.wrap(_LEGEND, width=100)
    return "\n".join(lines)


def _scan(args) -> int:
    base._check_counts(args)
    if not 0 <= args.seed < 2**63:
        raise ValueError(f"--seed {args.seed} must be an integer in 0 .. 2**63 - 1")
    if args.n_bootstrap < 0:
        raise ValueError(f"--n-bootstrap {args.n_bootstrap} must be >= 0")
    out = base._output_path(args.out)
    grid, fixed = _grid(args)
    params, integrator = base._scan_model(args, fixed, _SCANNED)
    n_blocks = fixed.get("N", min(args.N))
    if min(args.N) < 2:
        raise ValueError(f"--N {min(args.N)} blocks is too few; a chain needs N >= 2")
    chain = jaxslip.Chain(
        n_blocks=int(n_blocks),
        boundary=boundary_from_name(args.boundary),
        initial=base._initial(args),
    )
    events = jaxslip.EventOptions(
        threshold_factor=fixed.get("threshold_factor", 2.0),
        connectivity=args.connectivity,
        reading=args.event_reading,
    )
    cycles = base._DEFAULT_CYCLES if args.cycles is None and args.steps is None else args.cycles
    burn_cycles = (
        base._DEFAULT_BURN_CYCLES
        if args.burn_cycles is None and args.burn_steps is None
        else args.burn_cycles
    )
    statistics = ScanStatistics(
        bin_width=args.bin_width,
        window=None if args.window is None else tuple(args.window),
        n_bootstrap=args.n_bootstrap,
    )
    batching = ScanBatching(members_per_task=args.members_per_task)
    client = _client(args)
    try:
        ds = scan(
            grid,
            params=params,
            chain=chain,
            steps=args.steps,
            cycles=cycles,
            burn_steps=args.burn_steps,
            burn_cycles=burn_cycles,
            seed=args.seed,
            realizations=args.realizations,
            integrator=integrator,
            events=events,
            statistics=statistics,
            batching=batching,
            keep_events=args.keep_events,
            out=out,
            executor=client,
            progress=not args.quiet,
        )
    except KeyboardInterrupt:
        print(
            f"jaxslip: interrupted; the finished points are kept in {store_path(out)}: run the "
            "same command again to resume",
            file=sys.stderr,
        )
        return 130
    except ScanTaskError as error:  # a task failed (here or on a worker): the run failed
        print(f"jaxslip: error: {' '.join(str(error).split())}", file=sys.stderr)
        return 1
    finally:
        if isinstance(client, CpuWorkers):
            client.shutdown()
        elif client is not None:  # a distributed.Client
            client.close()
    n_points = int(ds.n_events.size)
    shape = " x ".join(f"{d} ({ds.sizes[d]})" for d in ds.n_events.dims)
    if not args.quiet:
        print(_table(ds))
    failed = int((ds.status != "ok").sum())
    print(
        f"{n_points} point(s) over {shape}, {args.realizations} realization(s) each; "
        f"{int(ds.n_events.sum())} events; b is the natural-log b (seismic log10 b = 1.5 x); "
        f"wrote {out}" + (f"; {failed} point(s) FAILED (see the status variable)" if failed else "")
    )
    return 0


# ---------------------------------------------------------------------------------------------
# plot-scan


def _at(items: list[str]) -> dict:
    at = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            if not sep:
                raise ValueError
            at[name.strip()] = float(value)
        except ValueError:
            raise ValueError(f"--at {item!r} must be NAME=VALUE, e.g. --at s1=30") from None
    return at


def _plot_scan(args) -> int:
    import xarray as xr

    path = Path(args.file)
    if not path.is_file():
        raise ValueError(f"no scan file at {path}; `jaxslip scan --out FILE.nc` writes one")
    try:
        with xr.open_dataset(path, engine="h5netcdf") as opened:
            ds = opened.load()
    except (OSError, ValueError) as error:
        raise ValueError(f"{path} is not a readable netCDF scan file ({error})") from None
    if ds.attrs.get("format") != "jaxslip.scan":
        raise ValueError(
            f"{path} is a netCDF file but not a jaxslip scan (no format attribute 'jaxslip.scan')"
        )
    out = Path(args.out) if args.out else path.with_name(f"{path.stem}_phase.png")
    if not out.parent.is_dir():
        raise ValueError(f"--out {out}: the folder {out.parent} does not exist; create it first")
    figure = plot_scan(ds, args.x, args.y, at=_at(args.at), estimator=_ESTIMATORS[args.estimator])
    print(save_figure(figure, out))
    return 0


SCAN_COMMANDS = {"scan": _scan, "plot-scan": _plot_scan}
