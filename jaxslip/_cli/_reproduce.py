"""The `jaxslip reproduce` command: a thin shell over `jaxslip.reproduce`.

`add_reproduce_command(commands)` adds the subparser to the `jaxslip` parser's subcommands and
`REPRODUCE_COMMANDS` maps its name to the function that runs it; `_main.py` hooks them in. Errors
are `ValueError`s: `main` prints them as one line `jaxslip: error: ...` and exits with 2.
"""

from __future__ import annotations

import sys
from pathlib import Path


def add_reproduce_command(commands) -> None:
    """Add `reproduce` to the subcommands of the `jaxslip` parser."""
    reproduce = commands.add_parser(
        "reproduce",
        allow_abbrev=False,
        help="rerun the paper: every figure and claim, with a report",
        description="Run (or reuse from DIR/data) every simulation behind the paper's figures "
        "and claims, draw the figures into DIR/figures and write the reproduction "
        "report (DIR/REPRODUCTION.md unless --report is given). Paper scale is 8 "
        "realizations x 250 loading cycles per curve after 100 burn-in cycles "
        "(about 40 minutes of simulation on 2 shared CPU cores, measured); --quick "
        "shortens every run to a few cycles (about a minute). Finished runs are "
        "stored and reused, so an interrupted reproduction resumes where it stopped.",
    )
    reproduce.add_argument(
        "--out", required=True, metavar="DIR", help="folder for data/, figures/ and the report"
    )
    reproduce.add_argument(
        "--quick",
        action="store_true",
        help="a few cycles per curve instead of paper scale (for CI)",
    )
    reproduce.add_argument(
        "--report",
        metavar="FILE",
        default=None,
        help="where to write the report (default DIR/REPRODUCTION.md)",
    )
    reproduce.add_argument(
        "--rerun", action="store_true", help="simulate again even where results are stored"
    )
    reproduce.add_argument(
        "--no-simulate",
        action="store_true",
        help="only draw figures and write a (possibly partial) report from the stored runs",
    )
    reproduce.add_argument("--quiet", action="store_true", help="no progress bars")


def _reproduce(args) -> int:
    from .._paper import reproduce  # the paper's machinery loads when the command runs

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {args.out} is a file; name a folder (it is created if missing)")
    if args.report is not None and Path(args.report).is_dir():
        raise ValueError(
            f"--report {args.report} is a folder; name a file such as "
            f"{Path(args.report) / 'REPRODUCTION.md'}"
        )
    if args.rerun and args.no_simulate:
        raise ValueError("--rerun and --no-simulate contradict each other; drop one")
    out.mkdir(parents=True, exist_ok=True)
    path = reproduce(
        out,
        quick=args.quick,
        report=args.report,
        rerun=args.rerun,
        simulate_missing=not args.no_simulate,
        progress=not args.quiet,
        log=lambda line: print(line, file=sys.stderr, flush=True),
    )
    print(path)
    return 0


REPRODUCE_COMMANDS = {"reproduce": _reproduce}
