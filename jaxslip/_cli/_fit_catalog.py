"""What `jaxslip fit` adds for curves measured from catalogs: the model's reach checked before
any step is spent (`--force` fits anyway, `--reach-scan FILE` reads another scan), the residual
description and bound warnings after the fit (`jaxslip.describe_fit`), the residual plot, and
`--model carlson-langer` (`jaxslip.fit_carlson_langer`). Thin: the logic is in `jaxslip/_catalogs/`
and `jaxslip/_fit/_carlson_langer/`."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import jaxslip

from ._common import _carlson_langer_params, _UsageError

CL_FIT_DEFAULTS = {"realizations": 8, "cycles": 10.0, "burn_cycles": 10.0, "N": 50}


def add_catalog_fit_flags(fit) -> None:
    group = fit.add_argument_group("catalogs: the model's reach, the Carlson-Langer chain")
    group.add_argument(
        "--force",
        action="store_true",
        help="fit even where the target's b lies outside the range the model reaches over the "
        "box (checked before the first step, from the scan kept with jaxslip)",
    )
    group.add_argument(
        "--reach-scan",
        default=None,
        metavar="FILE.npz",
        help="the scan of the model's reach to check against (default: the one kept with "
        "jaxslip; make another with benchmarks/fits/model_reach.py)",
    )
    group.add_argument(
        "--cl-step",
        type=float,
        default=0.1,
        help="Carlson-Langer fits: h of the central differences in ln theta (default 0.1)",
    )


def check_reach(args, targets, names, bounds, params) -> None:
    """Print the model's reach against every curve's slope; refuse (exit 2) a curve whose b lies
    outside it, unless --force."""
    from .._catalogs._reach import ModelReach, curve_slope
    from .._fit._fit import DEFAULT_BOUNDS

    curves = [t for t in targets if isinstance(t, jaxslip.CurveTarget) and t.free_offset]
    if not curves:
        return
    try:
        reach = ModelReach.load(args.reach_scan)
    except (OSError, KeyError, ValueError) as error:
        raise _UsageError(f"--reach-scan {args.reach_scan}: cannot read it ({error})") from None
    box = {n: (bounds or {}).get(n, DEFAULT_BOUNDS[n]) for n in names if n in DEFAULT_BOUNDS}
    fixed = {n: float(getattr(params, n)) for n in ("s1", "s2", "k", "gamma") if n not in names}
    for curve in curves:
        b_mu, se, width = curve_slope(curve.mu, curve.log_density, curve.sigma)
        found = reach.b_range(width, args.boundary, box, fixed)
        name = curve.name or "the curve"
        print(f"reach: {name}: " + found.format(b_mu, se))
        side = found.outside(b_mu, se)
        if args.N != reach.meta.get("N"):
            # The reach of one chain length says little about another's (the event sizes and
            # the crossover scale with N): shown for orientation, never a reason to refuse.
            print(
                f"reach: note: the scan is at N = {reach.meta.get('N')}, the fit at N = {args.N}: "
                "the reach above is not checked (make a scan at this N with "
                "benchmarks/fits/model_reach.py and pass it with --reach-scan)"
            )
            if side:
                print(
                    f"reach: note: at N = {reach.meta.get('N')} the target's b would lie {side} it"
                )
            continue
        if side and not found.found and not args.force:
            raise _UsageError(
                f"{name} spans {width:.3g} in mu, wider than the model's small-event branch "
                f"(from its most populated bin to its crossover mu_0) at every one of the "
                f"{found.points} scanned points of the box ({found.boundary} ends, N = "
                f"{reach.meta.get('N')}): no offset puts it on one power-law stretch of the "
                "model; no step was spent; cut the curve to a narrower window (a higher "
                "--completeness), try --model carlson-langer, or --force to fit anyway"
            )
        if side and not args.force:
            raise _UsageError(
                f"{name}'s slope b_mu = {b_mu:.3f} +/- {se:.3f} lies {side} what the model "
                f"reaches over the box ({found.lowest:.3f} .. {found.highest:.3f}, +/- "
                f"{found.highest_stderr if side == 'above' else found.lowest_stderr:.2g}; "
                "printed above): no step was spent; try --model carlson-langer, a narrower "
                "window (a higher --completeness), other --bounds, or --force to fit anyway"
            )
        if side:
            print(f"reach: --force: fitting although the target's b lies {side} the reach")


def report_diagnostics(result) -> None:
    for line in jaxslip.describe_fit(result):
        print(f"diagnosis: {line}")


def plot_residuals(result, path: Path) -> Path | None:
    if not any(isinstance(t.target, jaxslip.CurveTarget) for t in result.targets):
        return None
    from .._catalogs._plot import plot_curve_fit
    from .._plotting import save_figure

    return save_figure(plot_curve_fit(result), path)


def fit_carlson_langer_command(args, names, targets, bounds, init, out):
    """`jaxslip fit --model carlson-langer`: the chain's parameters fitted to curves."""
    bad = [n for n in names if n not in ("alpha", "sigma", "l")]
    if bad:
        raise _UsageError(
            f"--params {args.params!r} with --model carlson-langer: choose from l, alpha, sigma"
        )
    if not all(isinstance(t, jaxslip.CurveTarget) for t in targets):
        raise _UsageError("--model carlson-langer fits curves (--target), not b values")
    if not (math.isfinite(args.cl_step) and 0 < args.cl_step < 1):
        raise _UsageError(f"--cl-step {args.cl_step:g} must lie in (0, 1)")
    params = _carlson_langer_params(args, **init)
    chain = jaxslip.Chain(
        n_blocks=args.N,
        boundary=jaxslip.Periodic() if args.boundary == "periodic" else jaxslip.Free(),
        initial=jaxslip.RandomOffsets(0.002),
    )
    if getattr(args, "event_reading", None) not in (None, "lattice"):
        raise _UsageError(
            "--event-reading: a Carlson-Langer fit reads its events on the lattice; drop the flag"
        )
    if args.boundary == "free-literal":
        raise _UsageError("--boundary free-literal belongs to the random potential")
    return jaxslip.fit_carlson_langer(
        targets,
        names,
        params,
        chain=chain,
        realizations=args.realizations or CL_FIT_DEFAULTS["realizations"],
        cycles=args.cycles or CL_FIT_DEFAULTS["cycles"],
        burn_cycles=args.burn_cycles or CL_FIT_DEFAULTS["burn_cycles"],
        steps=args.iterations,
        bounds=bounds,
        relative_step=args.cl_step,
        max_step=args.max_step,
        seed=args.seed,
        progress=not args.quiet,
    )


def note(text: str) -> None:
    print(text, file=sys.stderr)
