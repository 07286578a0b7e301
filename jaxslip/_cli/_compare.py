"""The `jaxslip compare-models` command: a thin shell over `jaxslip.compare_models`.

`add_compare_command(commands)` adds the subparser to the `jaxslip` parser's subcommands and
`COMPARE_COMMANDS` maps its name to the function that runs it; `_main.py` hooks them in. Errors
are `ValueError`s: `main` prints them as one line `jaxslip: error: ...` and exits with 2.
"""

from __future__ import annotations

import sys
from pathlib import Path


def add_compare_command(commands) -> None:
    """Add `compare-models` to the subcommands of the `jaxslip` parser."""
    compare = commands.add_parser(
        "compare-models",
        allow_abbrev=False,
        help="the random potential and the Carlson-Langer chain against the rubber-sheet "
        "experiment",
        description="Run (or reuse from DIR/data) the random-potential chain at several gamma "
        "and the Carlson-Langer chain (1991 law) at several alpha, draw P(mu) of "
        "both on the same axes and b against dissipation for each "
        "(DIR/figures/model_comparison.png), and write DIR/MODEL_COMPARISON.md: "
        "which model behaves like the rubber-sheet experiment (b falls as "
        "dissipation rises), with 95%% intervals. The full comparison took about 50 "
        "minutes on 2 shared cores (most of it the Carlson-Langer chain at "
        "alpha = 1); --quick about a minute.",
    )
    compare.add_argument(
        "--out", required=True, metavar="DIR", help="folder for data/, figures/ and the report"
    )
    compare.add_argument(
        "--quick",
        action="store_true",
        help="a few cycles per run instead of the full comparison (for CI)",
    )
    compare.add_argument(
        "--reproduction-data",
        metavar="DIR",
        default=None,
        help="a reproduction's data folder (jaxslip reproduce --out X writes "
        "X/data): its stored paper-scale runs at gamma = 3 and 7 are "
        "added to the random potential's points",
    )
    compare.add_argument(
        "--rerun", action="store_true", help="simulate again even where results are stored"
    )
    compare.add_argument("--quiet", action="store_true", help="no progress bars")


def _compare(args) -> int:
    from .._paper import compare_models  # the paper's machinery loads when the command runs

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {args.out} is a file; name a folder (it is created if missing)")
    if args.reproduction_data is not None and not Path(args.reproduction_data).is_dir():
        raise ValueError(
            f"--reproduction-data {args.reproduction_data} is not a folder; name "
            "the data/ folder of a reproduction (jaxslip reproduce --out DIR)"
        )
    out.mkdir(parents=True, exist_ok=True)
    path = compare_models(
        out,
        quick=args.quick,
        reproduction=args.reproduction_data,
        rerun=args.rerun,
        progress=not args.quiet,
        log=lambda line: print(line, file=sys.stderr, flush=True),
    )
    print(path)
    return 0


COMPARE_COMMANDS = {"compare-models": _compare}
