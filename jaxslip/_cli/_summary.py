"""`jaxslip summary`: print the statistics of a results file."""

from __future__ import annotations

import jaxslip

from ._common import _describe, _integer, _select_param_set


def add_summary_command(commands) -> None:
    """Add `summary` to the subcommands of the `jaxslip` parser."""
    summary = commands.add_parser(
        "summary",
        allow_abbrev=False,
        help="print the statistics of a results file",
        description="Event count, b (natural-log magnitude, two estimators, with errors) and "
        "the crossover mu_0 of a results file.",
    )
    summary.add_argument("file", metavar="FILE.npz")
    summary.add_argument(
        "--window",
        type=float,
        nargs=2,
        metavar=("LO", "HI"),
        default=None,
        help="mu window of the b fits (default: most populated bin to -1, the paper's mu_0)",
    )
    summary.add_argument(
        "--bin-width", type=float, default=0.25, help="histogram bin width in mu (default 0.25)"
    )
    summary.add_argument(
        "--param-set",
        type=_integer,
        default=None,
        help="which parameter set, for files holding several",
    )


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


SUMMARY_COMMANDS = {"summary": _summary}
