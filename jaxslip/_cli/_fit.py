"""`jaxslip fit`: fit parameters to target b values or ln P(mu) curves (a thin shell over
`jaxslip.fit`).

    jaxslip fit --target curve.csv --params k,gamma [--init k=250,gamma=3] --out fit.json
    jaxslip fit --target low.csv@gamma=3 --target high.csv@gamma=5 --params k \
        --magnitude-offset free --normalized-over observed --profile
    jaxslip fit --target-b 0.65 --params gamma --out fit.json

Model, numerics and event flags are those of `jaxslip run` (the subcommand is built with the run
parser as a parent); `--init` here sets the starting parameters, so the run's initial *chain*
state is chosen with `--initial-state`. Strings map to objects only here and in
`_fit_targets.py` (the target specs, the offset, the normalization).
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import sys
from pathlib import Path

import jaxslip

from .._io import boundary_from_name, initial_to_dict
from ._common import (
    _check_counts,
    _initial,
    _integrator,
    _one_line,
    _output_path,
    _params,
    _potential,
    _refuse_nan,
    _UsageError,
)
from ._fit_catalog import (
    add_catalog_fit_flags,
    check_reach,
    fit_carlson_langer_command,
    plot_residuals,
    report_diagnostics,
)
from ._fit_targets import BINNINGS, CORRELATIONS, NORMALIZATIONS, build_targets
from ._run import add_model_flags

# optax's optimizers by name (looked up when the command runs: `jaxslip run` must not import optax)
OPTIMIZERS = ("adam", "sgd", "adamw", "rmsprop", "adabelief")
GAUSS_NEWTON = "gauss-newton"  # jaxslip.GaussNewton
ESTIMATORS = ("smoothed", "central-differences", "finite-differences", "pathwise")
_FIT_DEFAULTS = {"realizations": 8, "cycles": 3.0, "burn_cycles": 20.0}


def add_fit_command(commands) -> argparse.ArgumentParser:
    """Add `fit` to the subcommands of the `jaxslip` parser, inheriting `run`'s flags (the `run`
    subcommand must be registered first)."""
    fit = commands.add_parser(
        # A copy: with conflict_handler="resolve" argparse strips the redefined option strings
        # from the parent's (shared) actions, which blanked --out/--init/--quiet in `run --help`.
        "fit",
        parents=[copy.deepcopy(commands.choices["run"])],
        conflict_handler="resolve",
        allow_abbrev=False,
        help="fit parameters to a target b or ln P(mu) curve",
        description="Fit the named parameters so that the ensemble's b (or smoothed ln P(mu)) "
        "matches a target, with Gauss-Newton steps (or an optax optimizer) on ln(theta) "
        "and the validated "
        "gradient estimator. Model/numerics/event flags as for `jaxslip run`; "
        "--cycles/--steps are collected per gradient estimate (default 3 cycles), "
        "--realizations the ensemble size (default 8), --burn-cycles the burn-in at "
        "the initial parameters (default 20).",
    )
    # The run flags whose meaning or default differs in a fit: the help says what a fit uses.
    inherited = {
        "cycles": "loading cycles collected per gradient estimate (default "
        f"{_FIT_DEFAULTS['cycles']:g})",
        "burn_cycles": "burn-in cycles at the initial parameters (default "
        f"{_FIT_DEFAULTS['burn_cycles']:g})",
        "realizations": f"realizations of the ensemble (default {_FIT_DEFAULTS['realizations']})",
        "delta": "width of the random initial offsets (with --initial-state random; default 0.1)",
        "save_positions": argparse.SUPPRESS,  # refused: a fit keeps no trajectory
    }
    for action in fit._actions:
        action.help = inherited.get(action.dest, action.help)
    target = fit.add_argument_group("targets (curves or b values)")
    which = target.add_mutually_exclusive_group(required=True)
    which.add_argument(
        "--target",
        metavar="curve.csv[@gamma=3]",
        action="append",
        help="CSV with columns mu, lnP and optionally sigma (header row); "
        "repeat for several curves, each with its fixed settings after @ "
        "(e.g. --target low.csv@gamma=3 --target high.csv@gamma=5); the "
        "fitted parameters are shared, the loss is the sum",
    )
    which.add_argument(
        "--target-b",
        metavar="B[@gamma=3]",
        action="append",
        help="a b value (maximum likelihood on --window, natural-log magnitude), "
        "repeatable with settings after @ as for --target",
    )
    target.add_argument(
        "--window",
        type=float,
        nargs=2,
        metavar=("LO", "HI"),
        default=(-5.5, -1.0),
        help="mu window of b (default -5.5 -1)",
    )
    target.add_argument(
        "--target-sigma",
        type=float,
        default=None,
        help="uncertainty of --target-b (sets the loss units and the errors)",
    )
    target.add_argument(
        "--bin-width",
        type=float,
        default=None,
        help="width of the bins the curves were made with, and of the model's "
        "smoothed bins around each target mu (default: the curve file's `# bin_width:` line, "
        "as `jaxslip catalog` writes it, else 0.25)",
    )
    target.add_argument(
        "--curve-binning",
        choices=BINNINGS,
        default="histogram",
        help="how the curves were binned: histogram (default: events counted "
        "in hard bins, as a lab counts them; the model's bins are then "
        "nearly hard too) or smoothed (jaxslip's kernel-smoothed ln P, "
        "the same kernel); a mismatch biases the fit",
    )
    target.add_argument(
        "--magnitude-offset",
        default="0",
        metavar="free|VALUE",
        help="c in mu_target = mu_model + c (the curves' magnitude unit): a "
        "number (default 0) or free, fitted with the parameters (reported "
        "as magnitude_offset, with its error)",
    )
    target.add_argument(
        "--offset-bounds",
        type=float,
        nargs=2,
        metavar=("LO", "HI"),
        default=None,
        help="bounds of a free offset (default: wherever the curves overlap the model's events)",
    )
    target.add_argument(
        "--normalized-over",
        choices=NORMALIZATIONS,
        default="all",
        help="all: P normalized by all the model's events (the paper's, default);"
        " observed: by its events inside the curve's mu range after the "
        "offset, as a lab that divides by the events it saw",
    )
    target.add_argument(
        "--observed-range",
        type=float,
        nargs=2,
        metavar=("LO", "HI"),
        default=None,
        help="the mu range (curve units; HI may be inf) of the "
        "observed events (default: the curve's bins)",
    )
    target.add_argument(
        "--target-correlation",
        choices=CORRELATIONS,
        default="as-model",
        help="how the errors of a curve's points are correlated, for the "
        "standard errors: as-model (default: as the model's realizations "
        "correlate them, each potential shifting and tilting a curve) or "
        "independent (one sigma per point)",
    )
    opt = fit.add_argument_group("fit")
    opt.add_argument(
        "--params",
        required=True,
        metavar="k,gamma",
        help="comma-separated parameters to fit (from s1, s2, k, gamma, d)",
    )
    opt.add_argument(
        "--init",
        default=None,
        metavar="k=250,gamma=3",
        help="starting values (default: the preset/flags)",
    )
    opt.add_argument(
        "--bounds",
        default=None,
        metavar="k=100:600,gamma=1:10",
        help="bounds lo:hi per parameter (default: physical, RK4-stable)",
    )
    opt.add_argument("--iterations", type=int, default=30, help="optimizer steps (default 30)")
    opt.add_argument(
        "--optimizer",
        choices=[GAUSS_NEWTON, *sorted(OPTIMIZERS)],
        default=GAUSS_NEWTON,
        help="damped Gauss-Newton on a median of the recent Jacobians (default), "
        "or an optax optimizer on ln(theta)",
    )
    opt.add_argument(
        "--learning-rate",
        type=float,
        default=0.05,
        help="learning rate in ln(theta) of an optax optimizer (default 0.05: ~5%% steps)",
    )
    opt.add_argument(
        "--max-step",
        type=float,
        default=None,
        help="gauss-newton: the largest change of ln(theta) in one step (default 0.15; with "
        "--model carlson-langer 0.3)",
    )
    opt.add_argument(
        "--estimator",
        choices=ESTIMATORS,
        default="smoothed",
        help="gradient estimator (default smoothed, the validated one; central-differences: "
        "2P+1 parameter sets per step; see docs/gradients.md)",
    )
    opt.add_argument(
        "--span",
        type=float,
        default=None,
        help="central-differences: relative half-width h of each pair (default 0.2)",
    )
    opt.add_argument(
        "--directions",
        type=int,
        default=None,
        help="smoothed: antithetic direction pairs (default 6)",
    )
    opt.add_argument(
        "--scale",
        type=float,
        default=None,
        help="smoothed: relative smoothing scale (default 0.1)",
    )
    opt.add_argument(
        "--relax-cycles",
        type=float,
        default=1.0,
        help="cycles discarded after each restart (default 1)",
    )
    opt.add_argument(
        "--initial-state",
        choices=["uniform", "random"],
        default=None,
        help="initial chain state (as `jaxslip run --init`; default uniform)",
    )
    opt.add_argument("--fit-seed", type=int, default=0, help="seed of the estimator (default 0)")
    out = fit.add_argument_group("output")
    out.add_argument(
        "--out",
        metavar="fit.json",
        default="fit.json",
        help="results file (JSON; default fit.json)",
    )
    out.add_argument(
        "--plot",
        metavar="fit.png",
        default=None,
        help="plot of target vs fit (default: the --out name with .png)",
    )
    out.add_argument("--no-plot", action="store_true", help="do not write the plots")
    out.add_argument(
        "--profile",
        action="store_true",
        help="also measure the loss along each fitted parameter (one batched run "
        "per setting) and plot it (the --out name with _profile.png)",
    )
    out.add_argument(
        "--profile-points",
        type=int,
        default=7,
        help="grid points per parameter of --profile (odd, default 7)",
    )
    out.add_argument(
        "--profile-cycles",
        type=float,
        default=None,
        help="collected cycles per run of --profile (default: --cycles); the "
        "model's own noise in the loss falls with it",
    )
    out.add_argument("--quiet", action="store_true", help="no progress bar")
    add_catalog_fit_flags(fit)
    add_model_flags(fit)
    return fit


def _name_values(text: str, flag: str, names, parse):
    values = {}
    for item in filter(None, (part.strip() for part in text.split(","))):
        if "=" not in item:
            raise _UsageError(
                f"{flag} {text!r}: write name=value pairs separated by commas, e.g. k=250,gamma=3"
            )
        name, value = (s.strip() for s in item.split("=", 1))
        if name not in names:
            raise _UsageError(
                f"{flag}: {name!r} is not among the fitted --params {','.join(names)}"
            )
        try:
            values[name] = parse(value)
        except ValueError:
            raise _UsageError(f"{flag}: {item!r} does not hold a valid value") from None
    return values


# the estimators' own flags, and their defaults in the command line
_ESTIMATOR_FLAGS = {
    "central-differences": {"span": 0.2},
    "smoothed": {"directions": 6, "scale": 0.1},
    "finite-differences": {},
    "pathwise": {},
}


def _estimator(args):
    """The gradient estimator of --estimator and its flags (a flag of another estimator is
    refused, not ignored)."""
    from .._gradients import CentralDifferences, FiniteDifferences, PathwiseForward, Smoothed

    own = _ESTIMATOR_FLAGS[args.estimator]
    for name in ("span", "directions", "scale"):
        if getattr(args, name) is not None and name not in own:
            users = [e for e, flags in _ESTIMATOR_FLAGS.items() if name in flags]
            raise _UsageError(
                f"--{name} applies to --estimator {users[0]}, not {args.estimator}; drop it or "
                f"add --estimator {users[0]}"
            )
    value = {n: own[n] if getattr(args, n) is None else getattr(args, n) for n in own}
    try:
        if args.estimator == "central-differences":
            return CentralDifferences(span=value["span"])
        if args.estimator == "smoothed":
            return Smoothed(scale=value["scale"], n_directions=value["directions"])
    except ValueError as error:
        raise _UsageError(f"--estimator {args.estimator}: {error}") from None
    return FiniteDifferences() if args.estimator == "finite-differences" else PathwiseForward()


def _bounds(text: str):
    lo, hi = (float(x) for x in text.split(":"))
    return lo, hi


def _fit(args) -> int:
    """Run `jaxslip fit` with parsed arguments; returns the exit status."""
    # The fit machinery loads here, when the command runs (the other commands skip it).
    from .._fit import fit, prepare_ensembles, profile_fit
    from .._gradients import DIFFERENTIABLE

    names = tuple(filter(None, (n.strip() for n in args.params.split(","))))
    carlson_langer = args.model == "carlson-langer"
    bad = [n for n in names if n not in DIFFERENTIABLE and not carlson_langer]
    if not names or bad:
        raise _UsageError(f"--params {args.params!r}: choose from {', '.join(DIFFERENTIABLE)}")
    _refuse_nan(args)
    _check_counts(args)
    if args.bin_width is not None and not (math.isfinite(args.bin_width) and args.bin_width > 0):
        raise _UsageError(
            f"--bin-width {args.bin_width} must be a positive bin width in mu (e.g. 0.25)"
        )
    lo, hi = args.window
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise _UsageError(
            f"--window {lo} {hi} must be two finite magnitudes LO < HI (e.g. -5.5 -1)"
        )
    if args.target_sigma is not None and not (
        math.isfinite(args.target_sigma) and args.target_sigma > 0
    ):
        raise _UsageError(
            f"--target-sigma {args.target_sigma} must be a positive, finite uncertainty of "
            "--target-b (e.g. 0.05)"
        )
    if args.N < 2:
        raise _UsageError(
            f"--N {args.N} blocks is too few; a chain needs N >= 2 (the paper uses 50)"
        )
    out = _output_path(args.out)
    if not (args.iterations >= 1 and math.isfinite(args.learning_rate) and args.learning_rate > 0):
        raise _UsageError("--iterations must be >= 1 and --learning-rate positive")
    if args.max_step is not None and not (math.isfinite(args.max_step) and args.max_step > 0):
        raise _UsageError(f"--max-step {args.max_step:g} must be a positive change of ln(theta)")
    if args.profile and not (args.profile_points >= 3 and args.profile_points % 2 == 1):
        raise _UsageError("--profile-points must be an odd number >= 3")
    if args.profile_cycles is not None and not (
        math.isfinite(args.profile_cycles) and args.profile_cycles > 0
    ):
        raise _UsageError("--profile-cycles must be a positive number of cycles")
    init = {} if args.init is None else _name_values(args.init, "--init", names, float)
    bounds = None if args.bounds is None else _name_values(args.bounds, "--bounds", names, _bounds)
    targets = build_targets(args, names)  # every file and setting checked before any run
    estimator = _estimator(args)
    if carlson_langer:
        try:
            result = fit_carlson_langer_command(args, names, targets, bounds, init, out)
        except jaxslip.SimulationError as error:
            print(f"jaxslip: error: the fit's runs failed: {_one_line(error)}", file=sys.stderr)
            return 1
        return _write(args, out, result, None, {"model": "carlson-langer", "N": args.N})

    args.init = args.initial_state  # `jaxslip run`'s meaning of --init, for its helper
    params = _params(args)
    values = {n: float(getattr(params, n)) for n in ("s1", "s2", "k", "d", "v", "gamma")}
    values.update(init)
    params = jaxslip.Params(**values)
    check_reach(args, targets, names, bounds, params)  # before any step is spent
    chain = jaxslip.Chain(
        n_blocks=args.N, boundary=boundary_from_name(args.boundary), initial=_initial(args)
    )
    if args.save_positions:
        raise _UsageError("--save-positions does not apply to a fit")
    dt = params.default_dt() if args.dt is None else args.dt
    cycles = args.cycles if args.steps is None else args.steps * dt * float(params.v)
    burn_cycles = (
        args.burn_cycles if args.burn_steps is None else args.burn_steps * dt * float(params.v)
    )
    # One ensemble per distinct setting, all on the potentials of --seed (common random numbers).
    ensembles = prepare_ensembles(
        targets,
        params,
        chain,
        realizations=args.realizations or _FIT_DEFAULTS["realizations"],
        burn_cycles=_FIT_DEFAULTS["burn_cycles"] if burn_cycles is None else burn_cycles,
        relax_cycles=args.relax_cycles,
        cycles=_FIT_DEFAULTS["cycles"] if cycles is None else cycles,
        seed=args.seed,
        potential=_potential(args),
        integrator=_integrator(args),
        events=jaxslip.EventOptions(
            threshold_factor=args.threshold_factor, connectivity=args.connectivity
        ),
        horizon_cycles=args.iterations * 20.0 + 200.0,
        progress=not args.quiet,
    )
    if args.optimizer == GAUSS_NEWTON:
        from .._fit import GaussNewton

        optimizer = GaussNewton(max_step=0.15 if args.max_step is None else args.max_step)
    else:
        import optax

        optimizer = getattr(optax, args.optimizer)(args.learning_rate)
    try:
        result = fit(
            targets,
            ensembles,
            names,
            init=init or None,
            optimizer=optimizer,
            estimator=estimator,
            steps=args.iterations,
            bounds=bounds,
            seed=args.fit_seed,
            progress=not args.quiet,
        )
        profile = (
            profile_fit(result, points=args.profile_points, cycles=args.profile_cycles)
            if args.profile
            else None
        )
    except jaxslip.SimulationError as error:
        print(
            f"jaxslip: error: the fit's runs failed, nothing was written: {_one_line(error)}",
            file=sys.stderr,
        )
        return 1
    first = ensembles[0]
    ensemble = {
        "N": args.N,
        "realizations": first.realizations,
        "cycles_per_estimate": first.steps / first.cycle_steps,
        "relax_cycles": first.relax_steps / first.cycle_steps,
        "seed": args.seed,
        "initial": initial_to_dict(chain.initial),
        "base_params": params.as_dict(),
        "settings": [dict(t.settings) for t in targets],
    }
    return _write(args, out, result, profile, ensemble)


def _write(args, out, result, profile, ensemble) -> int:
    """The results file, the report and the plots of a fit."""
    from .._fit import plot_fit, plot_fit_profile
    from .._plotting import save_figure

    payload = result.as_dict()
    if args.optimizer != GAUSS_NEWTON:
        payload["optimizer"] = f"{args.optimizer}(learning_rate={args.learning_rate:g})"
    payload["ensemble"] = ensemble
    payload["fit_seed"] = args.fit_seed
    if profile is not None:
        payload["profile"] = profile.as_dict()
    payload["diagnosis"] = jaxslip.describe_fit(result)
    payload["version"] = jaxslip.__version__
    out.write_text(json.dumps(payload, indent=1))
    _report(result, profile)
    print(f"wrote {out}")
    if not args.no_plot:
        plot_path = Path(args.plot) if args.plot else out.with_suffix(".png")
        print(f"wrote {save_figure(plot_fit(result), plot_path)}")
        residuals = plot_residuals(result, plot_path.with_name(plot_path.stem + "_residuals.png"))
        if residuals is not None:
            print(f"wrote {residuals}")
        if profile is not None:
            profile_path = plot_path.with_name(plot_path.stem + "_profile.png")
            print(f"wrote {save_figure(plot_fit_profile(profile), profile_path)}")
    return 0


def _report(result, profile) -> None:
    """The fitted values with both errors, correlations, the chi^2, and every warning."""
    print("fitted (standard error from the loss's curvature; spread of the averaged iterates):")
    for n, v in result.params.items():
        se, sd = result.stderr[n], result.iterate_sd[n]
        error = f"+/- {se:.2g}" if math.isfinite(se) else "(not determined)"
        spread = f"; iterate spread {sd:.2g}" if math.isfinite(sd) else ""
        extra = ""
        if profile is not None:
            p = profile[n]
            extra = (
                "; profile flat"
                if p.flat
                else f"; profile +/- {p.profile_stderr:.2g}"
                if math.isfinite(p.profile_stderr)
                else "; profile not convex"
            )
        print(f"  {n} = {v:.5g} {error}{spread}{extra}")
    if len(result.names) > 1:
        pairs = [
            f"{a}/{b} {result.correlations[i, j]:+.2f}"
            for i, a in enumerate(result.names)
            for j, b in enumerate(result.names)
            if i < j and math.isfinite(result.correlations[i, j])
        ]
        if pairs:
            print("correlations: " + ", ".join(pairs))
    if result.dof > 0 and math.isfinite(result.chi2_probability):
        print(
            f"chi2 = {result.chi2:.1f} for {result.dof} degrees of freedom (probability "
            f"{result.chi2_probability:.2g}); {len(result.targets)} target(s)"
        )
    best = ", ".join(f"{n} = {v:.4g}" for n, v in result.best_params.items())
    if result.history:
        print(
            f"lowest loss {result.loss_history[result.best_step]:.3g} at step "
            f"{result.best_step}: {best}"
        )
    report_diagnostics(result)
    for warning in list(result.warnings) + list(profile.warnings if profile else ()):
        print(f"warning: {warning}")
    others = [n for n in result.notes.split("; ") if n and n not in result.warnings]
    if others:
        print("notes: " + "; ".join(others))


FIT_COMMANDS = {"fit": _fit}
