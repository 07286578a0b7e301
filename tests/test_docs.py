"""The documentation site's sources against the package (no Sphinx needed; docs/about.md).

- The API pages (`docs/api/*.md`) document every name of `jaxslip.__all__`, each once, and no
  other: the names are read from the pages' `{jaxslip-api}` blocks, the list the site is built
  from.
- The command-line reference (`docs/_ext/jaxslip_cli_data.py`, the data the CLI page is made of)
  covers every subcommand and every option string that `jaxslip --help` and `jaxslip COMMAND
  --help` print: argparse's own help formatter, not the page's walk over the parsers.
- Importing `jaxslip.__main__` (as a documentation builder or a package walker does) runs no
  command.
- Every notebook in `notebooks/` is stored with its outputs: every code cell executed, no error,
  at least one figure (the site and GitHub render the stored outputs).
"""

import importlib.util
import json
import pathlib
import re
import subprocess
import sys

import pytest

import jaxslip

ROOT = pathlib.Path(__file__).resolve().parents[1]
API_PAGES = ROOT / "docs" / "api"
NOTEBOOKS = ROOT / "notebooks"
BLOCK = re.compile(r"^```\{jaxslip-api\}\n(.*?)^```", re.MULTILINE | re.DOTALL)


def documented_names() -> dict[str, list[str]]:
    """Page name -> the names its `{jaxslip-api}` blocks list, in order."""
    return {
        page.stem: [name for block in BLOCK.findall(page.read_text()) for name in block.split()]
        for page in sorted(API_PAGES.glob("*.md"))
    }


def test_api_pages_document_every_public_name_once_and_nothing_else():
    pages = documented_names()
    listed = [name for names in pages.values() for name in names]
    public = set(jaxslip.__all__)
    missing = sorted(public - set(listed))
    not_public = sorted(set(listed) - public)
    repeated = sorted({name for name in listed if listed.count(name) > 1})
    assert not missing, f"public names missing from docs/api/*.md: {missing}"
    assert not not_public, f"docs/api/*.md documents names that are not public: {not_public}"
    assert not repeated, f"documented on more than one API page: {repeated}"


def test_every_api_page_is_in_the_api_table_of_contents():
    index = (API_PAGES / "index.md").read_text()
    toctree = re.search(r"```\{toctree\}\n(.*?)```", index, re.DOTALL).group(1)
    entries = {line.strip() for line in toctree.splitlines() if line.strip()[:1].isalpha()}
    pages = {page.stem for page in API_PAGES.glob("*.md")} - {"index"}
    assert pages == entries


def _cli_reference():
    spec = importlib.util.spec_from_file_location(
        "jaxslip_cli_data", ROOT / "docs" / "_ext" / "jaxslip_cli_data.py"
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up there
    spec.loader.exec_module(module)
    from jaxslip._cli._main import _build_parser

    return {command.name: command for command in module.command_reference(_build_parser())}


def _help(*args: str) -> str:
    done = subprocess.run(
        [sys.executable, "-m", "jaxslip", *args, "--help"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    return done.stdout


def _options_listed(help_text: str) -> set[str]:
    """The option strings of the entries of a `--help` text: argparse starts each entry at
    column 2 with its option strings, then two spaces and the help (or the help on the next
    lines, indented further)."""
    flags = set()
    for line in help_text.splitlines():
        entry = re.match(r"^  (-\S.*?)(?:  |$)", line)
        if entry:
            flags |= set(re.findall(r"(?<![\w-])--?[A-Za-z][\w-]*", entry.group(1)))
    return flags


def test_cli_reference_covers_every_command_and_option_of_help():
    # One process per command (about 1-2 s each: Python and `import jaxslip`).
    reference = _cli_reference()
    top = _help()
    commands = re.search(r"\{([a-z,-]+)\}", top).group(1).split(",")
    assert len(commands) >= 8  # run, summary, plot, scan, plot-scan, reproduce, ...
    assert set(reference) == {"jaxslip", *(f"jaxslip {c}" for c in commands)}
    for name, text in [("jaxslip", top), *((f"jaxslip {c}", _help(c)) for c in commands)]:
        on_page = {
            flag
            for _, options in reference[name].groups
            for option in options
            for flag in option.flags
            if flag.startswith("-")
        }
        listed = _options_listed(text)
        assert len(listed) > 1, name  # the parse found the entries (-h and more)
        assert on_page == listed, (name, sorted(on_page ^ listed))


def test_importing_main_runs_no_command(capsys, monkeypatch):
    # Arguments that would make the CLI print its version and exit, were it run on import.
    monkeypatch.setattr(sys, "argv", ["sphinx-build", "--version"])
    for module in ("jaxslip.__main__", "jaxslip._cli.__main__"):
        sys.modules.pop(module, None)
        importlib.import_module(module)
    out = capsys.readouterr()
    assert out.out == "" and out.err == ""


def test_python_m_jaxslip_still_runs_the_command():
    done = subprocess.run(
        [sys.executable, "-m", "jaxslip", "--version"], capture_output=True, text=True, check=False
    )
    assert done.returncode == 0 and done.stdout.strip() == f"jaxslip {jaxslip.__version__}"


@pytest.mark.parametrize("path", sorted(NOTEBOOKS.glob("*.ipynb")), ids=lambda p: p.name)
def test_notebook_is_stored_with_its_outputs_and_figures(path):
    notebook = json.loads(path.read_text())
    code = [cell for cell in notebook["cells"] if cell["cell_type"] == "code"]
    not_run = [i for i, cell in enumerate(code) if cell.get("execution_count") is None]
    assert not not_run, (
        f"{path.name}: code cells {not_run} were not executed (run docs/execute_notebooks.py)"
    )
    outputs = [out for cell in code for out in cell.get("outputs", [])]
    errors = [out for out in outputs if out["output_type"] == "error"]
    assert not errors, f"{path.name}: stored with an error: {errors[0].get('ename')}"
    images = [out for out in outputs if "image/png" in out.get("data", {})]
    assert images, f"{path.name}: no figure among its stored outputs"
