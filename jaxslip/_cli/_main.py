"""The `jaxslip` command line: the parser and `main`. A thin shell over the public API, one module
per command: `run` (`_run.py`), `summary` (`_summary.py`), `plot` (`_plot.py`), `scan` and
`plot-scan` (`_scan.py`), `reproduce` (`_reproduce.py`), `compare-models` (`_compare.py`), `fit`
(`_fit.py`), `catalog` (`_catalog.py`); what they share is `_common.py`.

Every bad input is refused with one line on stderr, `jaxslip: error: ...`, and exit status 2; a
run that fails numerically (`jaxslip.SimulationError`) exits 1 and writes nothing.
"""

from __future__ import annotations

import argparse
import atexit
import os
import sys
import threading

import jaxslip

from ._catalog import CATALOG_COMMANDS, add_catalog_command
from ._common import _one_line, _Parser, _UsageError
from ._compare import COMPARE_COMMANDS, add_compare_command
from ._fit import FIT_COMMANDS, add_fit_command
from ._plot import PLOT_COMMANDS, add_plot_command
from ._reproduce import REPRODUCE_COMMANDS, add_reproduce_command
from ._run import RUN_COMMANDS, add_model_flags, add_run_command
from ._scan import SCAN_COMMANDS, add_scan_commands
from ._summary import SUMMARY_COMMANDS, add_summary_command


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="jaxslip",
        allow_abbrev=False,
        description="Stick-slip dynamics of a chain of blocks pulled over a random potential.",
    )
    parser.add_argument("--version", action="version", version=f"jaxslip {jaxslip.__version__}")
    commands = parser.add_subparsers(
        dest="command",
        metavar="{run,summary,plot,scan,plot-scan,reproduce,compare-models,fit,catalog}",
    )
    add_run_command(commands)
    add_summary_command(commands)
    add_plot_command(commands)
    add_scan_commands(commands)
    add_reproduce_command(commands)
    add_compare_command(commands)
    add_fit_command(commands)
    add_catalog_command(commands)
    add_model_flags(commands.choices["run"])  # after fit copied run's flags: fits are for RP
    return parser


def _commands(parser: argparse.ArgumentParser) -> dict:
    """The subcommands' parsers by name, in the order `jaxslip --help` lists them."""
    (commands,) = [
        action
        for action in parser._actions
        if isinstance(action, argparse._SubParsersAction) and action.dest == "command"
    ]
    return commands.choices


def main(argv: list[str] | None = None) -> int:
    """Entry point of the `jaxslip` command; returns the exit status (0 ok, 1 run failed,
    2 bad input)."""
    parser = _build_parser()
    try:
        args = parser.parse_args(argv)
        if args.command is None:
            names = list(_commands(parser))
            raise _UsageError(
                f"choose a command: {', '.join(names[:-1])} or {names[-1]} (see `jaxslip --help`)"
            )
        commands = {
            **RUN_COMMANDS,
            **SUMMARY_COMMANDS,
            **PLOT_COMMANDS,
            **SCAN_COMMANDS,
            **REPRODUCE_COMMANDS,
            **COMPARE_COMMANDS,
            **FIT_COMMANDS,
            **CATALOG_COMMANDS,
        }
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


def console_main() -> None:
    """The console script and `python -m jaxslip`: `main`, then the exit without the
    interpreter's teardown.

    Python's teardown after a run (freeing the thousands of modules and objects of JAX, XLA and
    the run) took 0.7-0.9 s of every `jaxslip` process, on top of 0.35 s for `import jax` alone
    (2-core VM, 2026-12-17; benchmarks/HISTORY.md, "Time to a result"). Once `main` has returned,
    every results file is written and closed, so the process flushes its streams, runs the
    `atexit` handlers (JAX's, multiprocessing's, logging's) and leaves with `os._exit`. Where a
    non-daemon thread is still running, it exits the ordinary way, which waits for it.
    """
    code = main()
    workers = [
        t
        for t in threading.enumerate()
        if t is not threading.main_thread() and t.is_alive() and not t.daemon
    ]
    if workers:
        sys.exit(code)
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe or stream: nothing left to write to
            pass
    os._exit(code)
