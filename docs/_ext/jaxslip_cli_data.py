"""The command-line reference as data, read from `jaxslip`'s own argument parsers.

`command_reference` walks the parsers (the top-level one and each subcommand's) and returns,
for each command, its usage line, its description and, group by group, every option with its
values and its help, as `jaxslip COMMAND --help` prints them. No Sphinx here: the
`{jaxslip-cli}` directive (`jaxslip_cli.py`) renders this data, and `tests/test_docs.py` checks
it against the real `--help` output in an environment without the docs extra.
"""

from __future__ import annotations

import argparse
import dataclasses


@dataclasses.dataclass(frozen=True)
class Option:
    flags: tuple[str, ...]  # option strings, or the positional argument's name
    values: str  # the metavar or choices, as --help shows them ("" for a flag)
    help: str  # the help text, %(default)s and friends expanded


@dataclasses.dataclass(frozen=True)
class Command:
    name: str  # "jaxslip run"
    usage: str  # as --help prints it, wrapped
    description: str
    groups: tuple[tuple[str, tuple[Option, ...]], ...]  # (group title, its options)


def _option(parser: argparse.ArgumentParser, action: argparse.Action) -> Option:
    formatter = parser._get_formatter()
    if action.option_strings:
        values = "" if action.nargs == 0 else formatter._format_args(action, action.dest.upper())
        flags = tuple(action.option_strings)
    else:
        values = ""
        flags = (formatter._metavar_formatter(action, action.dest)(1)[0],)
    text = formatter._expand_help(action) if action.help else ""
    return Option(flags, values, " ".join(text.split()))


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def command_reference(parser: argparse.ArgumentParser) -> list[Command]:
    """The top-level command and each subcommand, with every option group and option."""
    out = []
    for name, sub in [(parser.prog, parser), *_subcommands(parser).items()]:
        groups = []
        for group in sub._action_groups:
            options = tuple(
                _option(sub, action)
                for action in group._group_actions
                if action.help is not argparse.SUPPRESS
                and not isinstance(action, argparse._SubParsersAction)
            )
            if options:
                groups.append((group.title or "options", options))
        usage = sub.format_usage().removeprefix("usage: ").rstrip()  # argparse's wrapping
        full = name if sub is parser else f"{parser.prog} {name}"
        out.append(Command(full, usage, sub.description or "", tuple(groups)))
    return out
