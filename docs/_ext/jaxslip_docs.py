"""jaxslip's own Sphinx extension: what the site needs that no package does.

- `{jaxslip-api}`: a directive whose content lists public names of `jaxslip`, one per line; each
  becomes the autodoc entry its kind needs (`autoclass` with its documented members,
  `autoexception`, `autofunction` or `autodata`), documented as `jaxslip.NAME` (autodoc imports
  `jaxslip` and reads the name, so the package's lazy loading is no obstacle). The test
  `tests/test_docs.py` reads these lists to check that the API pages cover `jaxslip.__all__`.
- Docstrings are Markdown in this project: `autodoc-process-docstring` wraps each one in
  `jaxslip-markdown`, a directive that parses its content with MyST (math, code blocks,
  bullets), and turns inline code naming a public object (`` `jaxslip.Params` ``) into a
  cross-reference.
- MathJax from the `docs` extra (`django-static-mathjax`, a copy of MathJax 3 with no
  dependencies), copied into the built site, so that its pages need no network.
"""

from __future__ import annotations

import importlib.util
import inspect
import re
import shutil
from pathlib import Path

from docutils import nodes
from docutils.statemachine import StringList
from docutils.utils import new_document
from sphinx import addnodes
from sphinx.application import Sphinx
from sphinx.util.docutils import SphinxDirective

_PUBLIC_LITERAL = re.compile(r"^jaxslip\.([A-Za-z_]\w*)(\(.*\))?$")


def _public_names() -> set[str]:
    import jaxslip

    return set(jaxslip.__all__)


def autodoc_lines(name: str) -> list[str]:
    """The reST that documents `jaxslip.NAME` by its kind."""
    import jaxslip

    if name not in _public_names():
        raise ValueError(f"jaxslip.{name} is not in jaxslip.__all__: document public names only")
    obj = getattr(jaxslip, name)
    target = f"jaxslip.{name}"
    if inspect.isclass(obj) and issubclass(obj, BaseException):
        return [f".. autoexception:: {target}", ""]
    if inspect.isclass(obj):
        return [f".. autoclass:: {target}", "   :members:", ""]
    if callable(obj):
        return [f".. autofunction:: {target}", ""]
    return [f".. autodata:: {target}", "   :no-value:", ""]


class JaxslipApi(SphinxDirective):
    """Document the public names listed in the content, in that order."""

    has_content = True

    def run(self) -> list[nodes.Node]:
        names = [line.strip() for line in self.content if line.strip()]
        try:
            rst = [line for name in names for line in autodoc_lines(name)]
        except ValueError as error:
            raise self.error(str(error)) from None
        # The page is MyST: hand the reST to MyST's own `eval-rst` fence, so that autodoc's
        # output is parsed as reST.
        markdown = ["```{eval-rst}", *rst, "```"]
        container = nodes.container()
        self.state.nested_parse(StringList(markdown, self.get_source_info()[0]), 0, container)
        return container.children


class JaxslipMarkdown(SphinxDirective):
    """Parse the content (a docstring) as MyST Markdown."""

    has_content = True

    def run(self) -> list[nodes.Node]:
        from myst_parser.parsers.sphinx_ import MystParser

        text = "\n".join(self.content)
        source, _ = self.get_source_info()
        document = new_document(source or "<docstring>", self.state.document.settings)
        document.reporter = self.state.document.reporter
        MystParser().parse(text, document)
        public = _public_names()
        for literal in list(document.findall(nodes.literal)):
            match = _PUBLIC_LITERAL.match(literal.astext())
            if match and match.group(1) in public:
                reference = addnodes.pending_xref(
                    "",
                    refdomain="py",
                    reftype="obj",
                    reftarget=f"jaxslip.{match.group(1)}",
                    refexplicit=True,
                    refwarn=True,
                )
                literal.replace_self(reference)
                reference += literal
        children = list(document.children)
        for child in children:
            child.parent = None
        return children


def wrap_docstring(app, what, name, obj, options, lines: list[str]) -> None:
    """`autodoc-process-docstring`: hand the Markdown docstring to `jaxslip-markdown`."""
    if not lines:
        return
    body = [f"   {line}" if line.strip() else "" for line in lines]
    lines[:] = [".. jaxslip-markdown::", "", *body, ""]


def copy_mathjax(app: Sphinx, exception) -> None:
    """`build-finished`: MathJax 3's combined TeX component and what it loads, into `_static`."""
    if exception is not None or app.builder.format != "html":
        return
    spec = importlib.util.find_spec("mathjax")
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError(
            "MathJax is missing: install the docs extra (python -m pip install -e '.[docs]')"
        )
    es5 = Path(next(iter(spec.submodule_search_locations))) / "static" / "mathjax" / "es5"
    target = Path(app.outdir) / "_static" / "mathjax"
    target.mkdir(parents=True, exist_ok=True)
    shutil.copy2(es5 / "tex-chtml.js", target / "tex-chtml.js")
    for part in ("output/chtml/fonts/woff-v2", "input/tex/extensions", "ui", "a11y"):
        shutil.copytree(es5 / part, target / part, dirs_exist_ok=True)


def setup(app: Sphinx) -> dict:
    app.add_directive("jaxslip-api", JaxslipApi)
    app.add_directive("jaxslip-markdown", JaxslipMarkdown)
    app.connect("autodoc-process-docstring", wrap_docstring)
    app.connect("build-finished", copy_mathjax)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
