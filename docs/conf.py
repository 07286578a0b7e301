"""Sphinx configuration of jaxslip's documentation site.

Build it strictly (a broken link, a missing page or a docstring that does not render fails):

    python -m pip install -e '.[docs]'
    python -m sphinx -W --keep-going -n -b html docs build/docs

Why these tools: `docs/about.md`.
"""

from __future__ import annotations

import sys
from pathlib import Path

import jaxslip

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS / "_ext"))  # jaxslip's own extension (Sphinx's documented way)

project = "jaxslip"
author = "the jaxslip developers"
copyright = "2026, the jaxslip developers"
release = jaxslip.__version__
version = release

extensions = [
    "myst_nb",  # MyST Markdown pages and notebooks (it brings myst_parser)
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    "jaxslip_docs",  # the API pages: autodoc of `jaxslip.NAME`, Markdown docstrings
    "jaxslip_cli",  # the CLI reference, from the argument parsers
]

# Sources: Markdown pages and the notebooks. `docs/notebooks` is a link to `../notebooks` (the
# notebooks stay where users find them); `_build`-style folders and helper scripts are left out.
source_suffix = {".md": "myst-nb", ".ipynb": "myst-nb"}
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store", "_ext", "**/.ipynb_checkpoints"]
root_doc = "index"

# Strict: `-n` (nitpicky) reports every cross-reference that does not resolve. Types from other
# packages in signatures have no inventory offline (no intersphinx: the build needs no network),
# so they are named here, package by package; jaxslip's own names must resolve.
nitpicky = True
nitpick_ignore_regex = [
    ("py:.*", r"(os|pathlib|typing|collections\.abc|numbers|enum|concurrent\.futures)\..*"),
    ("py:.*", r"(np|numpy|jnp|jax|jaxlib|jaxtyping|diffrax|eqx|equinox|optax|xr|xarray|plt)\..*"),
    ("py:.*", r"(matplotlib|dask|distributed|scipy|lineax|optimistix)\..*"),
    # builtins and typing constructs as written in annotations
    ("py:.*", r"(Any|Callable|Literal|Mapping|Sequence|Iterable|Iterator|Self|Array|Float|Int)"),
    ("py:.*", r"(Bool|Key|PRNGKeyArray|ArrayLike|PathLike|ndarray|Dataset|Figure|Axes|Path)"),
    # jaxslip's internal types that public fields and signatures name (not public names, so
    # they have no entry to link to; their fields are described where they are used)
    ("py:class", r"jaxslip\._statistics\._warnings\.StatisticsWarning"),
    ("py:class", r"jaxslip\._fit\._profile\.ParameterProfile"),
    ("py:class", r"jaxslip\._fit\._curve_statistic\.CurveStatistic"),
]

# MyST: $...$ and $$...$$ math, ::: fences, definition lists; headings get anchors to link to.
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3
myst_dmath_double_inline = True

# Notebooks are rendered from their stored outputs (`docs/execute_notebooks.py` refreshes them).
nb_execution_mode = "off"
nb_merge_streams = True

# autodoc: `jaxslip.NAME`, imported (the names load lazily, so static analysis cannot see them);
# signatures in the order of the source, type hints in the signature.
autodoc_member_order = "bysource"
autodoc_typehints = "signature"
autodoc_class_signature = "mixed"
autodoc_default_options = {"exclude-members": "__init__, __new__"}
python_maximum_signature_line_length = 90
add_module_names = True

# The theme: furo (docs/about.md says why). MathJax comes from the `docs` extra and is copied
# into `_static/mathjax` (jaxslip_docs.copy_mathjax): pages load nothing from the network.
html_theme = "furo"
html_title = f"jaxslip {release}"
html_static_path = ["_static"]
html_css_files = ["jaxslip.css"]
html_favicon = "_static/favicon.svg"
mathjax_path = "mathjax/tex-chtml.js"
html_show_sourcelink = True
