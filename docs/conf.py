"""Sphinx configuration of jaxgrid's documentation (docs/README.md says how to build it)."""

from __future__ import annotations

import inspect
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# Document, and execute the notebooks with, the jaxgrid of this checkout: autodoc imports
# it from sys.path, the notebooks' kernels inherit PYTHONPATH.
sys.path.insert(0, str(ROOT))
os.environ["PYTHONPATH"] = os.pathsep.join(
    [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])
# The experiments run at their quick size (seconds each, plus compilation). No
# MPLBACKEND here: the kernels inherit this environment and must keep matplotlib's inline
# backend, which puts the figures into the pages.
os.environ.setdefault("JAXGRID_QUICK", "1")
os.environ.pop("MPLBACKEND", None)

import jaxgrid  # noqa: E402

project = "jaxgrid"
author = "jaxgrid contributors"
copyright = "jaxgrid contributors, Apache-2.0"  # noqa: A001
release = jaxgrid.__version__
version = release

extensions = [
    "myst_nb",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
    "sphinx_copybutton",
]

source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".py": "myst-nb"}
# The experiments are jupytext percent-format scripts (docs/experiments links to
# experiments/): myst-nb reads them with jupytext and executes them, as JAX's docs do.
nb_custom_formats = {".py": ["jupytext.reads", {"fmt": "py:percent"}]}
exclude_patterns = [
    "_build",
    "README.md",
    "conf.py",
    "build.sh",
    "experiments/README.md",
    "experiments/_*.py",
    "experiments/benchmark.py",
    "experiments/benchmark_prediction.py",
    "experiments/runs",
    "**/__pycache__",
    "**/.ipynb_checkpoints",
]
templates_path = ["_templates"]

# Notebook execution: cached by myst-nb (jupyter-cache, under docs/_build/), so a rebuild
# re-executes only the notebooks that changed; a cell that raises fails the build.
nb_execution_mode = os.environ.get("JAXGRID_DOCS_EXECUTE", "cache")
nb_execution_cache_path = str(Path(__file__).parent / "_build" / ".jupyter_cache")
nb_execution_timeout = 600
nb_execution_raise_on_error = True
nb_execution_show_tb = True
nb_merge_streams = True
myst_enable_extensions = ["colon_fence", "deflist", "dollarmath"]
myst_heading_anchors = 3

# API reference: autosummary writes one page per public name (docs/api/generated/,
# not committed); docstrings are numpy- or Google-style, read by napoleon.
autosummary_generate = True
autosummary_imported_members = True
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_typehints_format = "short"
napoleon_google_docstring = True
napoleon_numpy_docstring = True
napoleon_use_rtype = False

html_theme = "sphinx_book_theme"
html_title = f"jaxgrid {release}"
html_theme_options = {
    "show_toc_level": 2,
    "navigation_with_keys": False,
}
html_static_path: list[str] = []


def _settings_as_literal(app, what, name, obj, options, lines):
    """``jaxgrid.train``'s docstring ends with a table of its settings made from
    ``jaxgrid/config.py`` (one line each, ``*`` marking sweep axes) and appended at column 0,
    so the text above it keeps its indentation: dedent that text and show the table as the
    plain text it is, as ``help(jaxgrid.train)`` does."""
    for i, line in enumerate(lines):
        if line.startswith("Settings (a list is a sweep axis"):
            body = lines[1:i]
            if all(not ln.strip() or ln.startswith("    ") for ln in body):
                body = [ln[4:] for ln in body]
            head = line.strip().rstrip(":").replace("*", "``*``")
            lines[1:] = body + [head + ":", "", ".. code-block:: text", ""] + [
                "    " + rest for rest in lines[i + 1:]]
            return


def _init_signature(app, what, name, obj, options, signature, return_annotation):
    """The environments define ``__new__(cls, *args, **kwargs)`` (it records their
    construction arguments), which autodoc would show as every class's signature: show
    ``__init__``'s parameters instead."""
    if what != "class" or signature != "(*args, **kwargs)":
        return None
    try:
        params = list(inspect.signature(obj.__init__).parameters.values())[1:]
    except (TypeError, ValueError):
        return None
    params = [p.replace(annotation=inspect.Parameter.empty) for p in params]
    return str(inspect.Signature(params)), return_annotation


def setup(app):
    app.connect("autodoc-process-docstring", _settings_as_literal)
    app.connect("autodoc-process-signature", _init_signature)
