"""The `{jaxslip-cli}` directive: the command-line reference, read from `jaxslip`'s own parsers.

Each command gets a section with its usage line, its description and, group by group, every
option with its values and its help, as `jaxslip COMMAND --help` prints them. Help texts are
plain text (argparse's), so they are rendered as text, never parsed as markup (sphinx-argparse
reads them as reST, where `|f| < 1` is a substitution). `command_reference` is the data the page
is made of; `tests/test_docs.py` checks it against the real `--help` output.
"""

from __future__ import annotations

import argparse
import dataclasses

from docutils import nodes
from sphinx.util.docutils import SphinxDirective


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


def _section(command: Command, document) -> nodes.section:
    section = nodes.section(ids=[nodes.make_id(command.name)], names=[command.name])
    document.note_implicit_target(section)
    section += nodes.title(text=command.name)
    if command.description:
        section += nodes.paragraph(text=command.description)
    section += nodes.literal_block(text=command.usage, language="none")
    for title, options in command.groups:
        section += nodes.rubric(text=title)
        items = nodes.definition_list()
        for option in options:
            term = nodes.term()
            for i, flag in enumerate(option.flags):
                if i:
                    term += nodes.Text(", ")
                term += nodes.literal(text=flag)
            if option.values:
                term += nodes.Text(" ")
                term += nodes.literal(text=option.values)
            definition = nodes.definition()
            definition += nodes.paragraph(text=option.help or "(no help text)")
            items += nodes.definition_list_item("", term, definition)
        section += items
    return section


class JaxslipCli(SphinxDirective):
    """Render `command_reference(jaxslip._cli._main._build_parser())`."""

    def run(self) -> list[nodes.Node]:
        from jaxslip._cli._main import _build_parser

        return [_section(c, self.state.document) for c in command_reference(_build_parser())]


def setup(app) -> dict:
    app.add_directive("jaxslip-cli", JaxslipCli)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
