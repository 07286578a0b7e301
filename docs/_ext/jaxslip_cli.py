"""The `{jaxslip-cli}` directive: the command-line reference, read from `jaxslip`'s own parsers.

Each command gets a section with its usage line, its description and, group by group, every
option with its values and its help, as `jaxslip COMMAND --help` prints them. Help texts are
plain text (argparse's), so they are rendered as text, never parsed as markup (sphinx-argparse
reads them as reST, where `|f| < 1` is a substitution). The data the page is made of is
`jaxslip_cli_data.command_reference` (no Sphinx there: `tests/test_docs.py` checks it against
the real `--help` output).
"""

from __future__ import annotations

from docutils import nodes
from jaxslip_cli_data import Command, command_reference
from sphinx.util.docutils import SphinxDirective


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
