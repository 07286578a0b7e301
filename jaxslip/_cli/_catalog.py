"""`jaxslip catalog`: a measured event catalog to its statistics and its ln P(mu) curve (a thin
shell over `jaxslip.read_catalog`, `jaxslip.catalog_statistics` and `jaxslip.catalog_curve`).

    jaxslip catalog catalog_sed.csv --where event_type=earthquake --out curve.csv
    jaxslip catalog quakes.txt --missing 0 --completeness 4.0 --json stats.json --out curve.csv
    jaxslip catalog ae.txt --column amplitude --kind moment --out curve.csv

Strings map to objects only here: `--kind` to `jaxslip.Magnitudes`/`LogMoments`/`Moments` (with
`--magnitude-scale`), `--completeness` to `jaxslip.MaximumCurvature`/`GoodnessOfFit` or a value.
"""

from __future__ import annotations

import json
import math

import jaxslip

from ._common import _output_path, _refuse_nan, _UsageError

# The names of `jaxslip._catalogs.KINDS` (tests/test_catalogs.py checks they are the same),
# written here so that building the parser imports no catalog code: importing
# `jaxslip._catalogs` loads the fits and the gradients with it, about a second of every
# `jaxslip` command's start on a 2-core laptop (issue 31, the main job's time).
KIND_NAMES = ("magnitude", "log-moment", "moment")

COMPLETENESS = {
    "auto": lambda: jaxslip.MaximumCurvature(),
    "maxc": lambda: jaxslip.MaximumCurvature(),
    "gft90": lambda: jaxslip.GoodnessOfFit(0.9),
    "gft95": lambda: jaxslip.GoodnessOfFit(0.95),
}


def add_catalog_command(commands) -> None:
    """Add `catalog` to the subcommands of the `jaxslip` parser."""
    catalog = commands.add_parser(
        "catalog",
        allow_abbrev=False,
        help="a measured catalog to its completeness, b and ln P(mu) curve",
        description="Read a catalog (CSV or whitespace-separated), find its rounding step and "
        "completeness magnitude, estimate b (Aki-Utsu with the binned-magnitude correction, "
        "Shi-Bolt error) in log10 and natural-log conventions, and write its ln P(mu) curve "
        "above the completeness for `jaxslip fit --target` (mu = ln M).",
    )
    catalog.add_argument("file", metavar="FILE")
    catalog.add_argument(
        "--column", default=None, help="the column of sizes, by name or 1-based number"
    )
    catalog.add_argument(
        "--kind",
        choices=KIND_NAMES,
        default="magnitude",
        help="what the column holds: magnitude (mu = ln 10 (c m + 9.1)), moment (mu = ln M) "
        "or log-moment (log10 M; mu = ln 10 x value); default magnitude",
    )
    catalog.add_argument(
        "--magnitude-scale",
        type=float,
        default=1.5,
        metavar="C",
        help="c = d log10 M / d m (1.5 for moment magnitudes, Hanks-Kanamori; local "
        "magnitudes scale differently); b = c b_mu (default 1.5)",
    )
    catalog.add_argument(
        "--where",
        action="append",
        default=[],
        metavar="COLUMN=VALUE",
        help="keep the rows with COLUMN=VALUE (or COLUMN!=VALUE); repeatable (all must hold)",
    )
    catalog.add_argument(
        "--missing",
        type=float,
        action="append",
        default=[],
        metavar="VALUE",
        help="a value that means missing in this catalog (e.g. 0), besides empty cells and nan",
    )
    catalog.add_argument(
        "--completeness",
        default="auto",
        metavar="auto|maxc|gft90|gft95|VALUE",
        help="Mc: auto (default) = maxc (maximum curvature + 0.2, Woessner and Wiemer 2005), "
        "gft90/gft95 "
        "(goodness of fit, Wiemer and Wyss 2000), or a value on the column's axis",
    )
    catalog.add_argument(
        "--bin-width",
        type=float,
        default=None,
        metavar="W",
        help="bin width on the column's axis, a whole number of rounding steps (default: the "
        "rounding step, or 0.1 magnitude units for unrounded values)",
    )
    catalog.add_argument(
        "--upper",
        type=float,
        default=None,
        metavar="VALUE",
        help="the largest size in the curve (on the column's axis; default: every event): a "
        "narrower window for a model whose power-law stretch is shorter than the catalog's",
    )
    catalog.add_argument(
        "--bootstrap", type=int, default=200, help="bootstrap resamples of Mc (default 200)"
    )
    catalog.add_argument("--seed", type=int, default=0, help="seed of the bootstrap (default 0)")
    catalog.add_argument("--json", default=None, metavar="stats.json", help="write the statistics")
    catalog.add_argument("--out", default=None, metavar="curve.csv", help="write the curve")


def _completeness(text: str):
    key = text.strip().lower()
    if key in COMPLETENESS:
        return COMPLETENESS[key]()
    try:
        value = float(text)
    except ValueError:
        raise _UsageError(
            f"--completeness {text!r}: choose {', '.join(COMPLETENESS)} or a number"
        ) from None
    if not math.isfinite(value):
        raise _UsageError(f"--completeness {text!r} must be finite")
    return value


def _catalog(args) -> int:
    _refuse_nan(args)  # --missing nan too: NaN cells are missing already, a NaN flag is a slip
    if args.bin_width is not None and not (math.isfinite(args.bin_width) and args.bin_width > 0):
        raise _UsageError(
            f"--bin-width {args.bin_width:g} must be a positive width on the column's axis "
            "(a whole number of the catalog's rounding steps)"
        )
    if not (math.isfinite(args.magnitude_scale) and args.magnitude_scale > 0):
        raise _UsageError(f"--magnitude-scale {args.magnitude_scale:g} must be positive")
    if args.seed < 0:
        raise _UsageError(f"--seed {args.seed} must be a non-negative integer")
    if args.bootstrap < 2:
        raise _UsageError(f"--bootstrap {args.bootstrap} must be at least 2")
    completeness = _completeness(args.completeness)
    out = None if args.out is None else _output_path(args.out)
    stats_path = None if args.json is None else _output_path(args.json)
    from .._catalogs import KINDS

    kind = KINDS[args.kind](scale=args.magnitude_scale)
    catalog = jaxslip.read_catalog(
        args.file, column=args.column, kind=kind, where=args.where, missing=tuple(args.missing)
    )
    statistics = jaxslip.catalog_statistics(
        catalog,
        completeness=completeness,
        bin_width=args.bin_width,
        bootstrap=args.bootstrap,
        seed=args.seed,
    )
    curve = (
        jaxslip.catalog_curve(catalog, statistics, upper=args.upper) if out is not None else None
    )
    print(catalog.describe())
    print(statistics.format())
    if stats_path is not None:
        payload = {**statistics.as_dict(), "source": catalog.source, "column": catalog.column}
        payload["filters"] = ["".join(f) for f in catalog.filters]
        payload["version"] = jaxslip.__version__
        stats_path.write_text(json.dumps(payload, indent=1))
        print(f"wrote {stats_path}")
    if curve is not None:
        comments = [
            f"jaxslip catalog {catalog.source} (column {catalog.column}, {statistics.kind}, "
            f"magnitude scale c = {statistics.magnitude_scale:g})",
            f"b = {statistics.b:.4f} +/- {statistics.b_stderr:.4f}, b_mu = {statistics.b_mu:.4f} "
            f"+/- {statistics.b_mu_stderr:.4f}, Mc = {statistics.completeness:.4g} "
            f"({statistics.completeness_method}), {statistics.n_above} events above",
            f"bin_width: {curve.bin_width!r}",
        ]
        jaxslip.write_target_curve(out, curve.mu, curve.log_density, curve.sigma, comments=comments)
        print(
            f"wrote {out}: {len(curve.mu)} bins of width {curve.bin_width:.4g} in mu = ln M, "
            f"mu {curve.mu[0]:.4g} .. {curve.mu[-1]:.4g}; fit it with `jaxslip fit --target "
            f"{out} --magnitude-offset free --normalized-over observed --params k,gamma`"
        )
    return 0


CATALOG_COMMANDS = {"catalog": _catalog}
