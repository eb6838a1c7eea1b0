"""``--import MODULE``: the user's modules, imported before the parser is built, so that the
learners they register add their flags (and ``--algo NAME --help`` shows them)."""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import os
import sys
from pathlib import Path

from jaxgrid.cli.common import CLIError


def early(argv: list[str]) -> argparse.Namespace:
    """``--import`` and ``--algo`` from anywhere in the command line (before parsing it)."""
    parser = argparse.ArgumentParser(add_help=False, allow_abbrev=False, exit_on_error=False)
    parser.add_argument("--import", dest="imports", action="append", default=[])
    parser.add_argument("--algo")
    try:
        return parser.parse_known_args(argv)[0]
    except argparse.ArgumentError:  # e.g. --algo without a value: the parser says so
        return argparse.Namespace(imports=[], algo=None)


def is_path(spec: str) -> bool:
    """Whether ``--import``'s value names a file: it ends in ``.py`` or holds a path
    separator (a module name has neither)."""
    return spec.endswith(".py") or any(sep and sep in spec for sep in (os.sep, os.altsep))


def _load_file(spec: str) -> None:
    """Execute the file ``spec`` as the module named by its stem (``./my_q.py``: ``my_q``),
    as ``import`` would: it is in ``sys.modules`` while it runs, and dropped if it raises."""
    path = Path(spec).expanduser().resolve()
    if path.is_dir():
        raise CLIError(f"--import {spec}: a folder; give a .py file, or a package by its "
                       "module name from the folder above it")
    if not path.is_file():
        raise CLIError(f"--import {spec}: no such file")
    name = path.stem
    loaded = sys.modules.get(name)
    if loaded is not None:
        if Path(getattr(loaded, "__file__", "") or "").resolve() == path:
            return  # imported already, e.g. named twice
        raise CLIError(f"--import {spec}: a module named {name!r} is imported already "
                       f"(from {getattr(loaded, '__file__', None) or 'built-in'}); rename the "
                       "file")
    module_spec = importlib.util.spec_from_file_location(name, path)
    if module_spec is None or module_spec.loader is None:
        raise CLIError(f"--import {spec}: cannot load it as a Python module")
    module = importlib.util.module_from_spec(module_spec)
    sys.modules[name] = module
    try:
        module_spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise


def _find_in_current_folder() -> None:
    """Put the current folder first on the module path, as ``python -m`` and
    ``PYTHONPATH=.`` do: the ``jaxgrid`` script's own folder is first there otherwise."""
    here = os.getcwd()
    if not any(os.path.abspath(p or os.curdir) == here for p in sys.path):
        sys.path.insert(0, here)


def import_module(spec: str) -> None:
    """Import ``--import``'s value ``spec``: a module name (found in the current folder as
    well as on the module path) or a path to a ``.py`` file (:func:`is_path`).

    Whatever fails, a module not found or one that raises while it is imported, is a
    :class:`CLIError` naming the flag and the value, in one line.
    """
    try:
        if is_path(spec):
            _load_file(spec)
            return
        _find_in_current_folder()
        importlib.import_module(spec)
    except CLIError:
        raise
    except ModuleNotFoundError as err:
        hint = ""
        if err.name is not None and (spec == err.name or spec.startswith(err.name + ".")):
            hint = " (not in the current folder or on the module path" + (
                f"; a file elsewhere is --import PATH/{spec}.py)" if "." not in spec else ")")
        raise CLIError(f"--import {spec}: {err}{hint}") from None
    except Exception as err:  # the module's own error, as one line
        message = " ".join(str(err).split())
        raise CLIError(f"--import {spec}: {type(err).__name__}" +
                       (f": {message}" if message else "")) from None


def import_modules(argv: list[str]) -> None:
    """Import every ``--import`` module of ``argv``, in order."""
    for spec in early(argv).imports:
        import_module(spec)
