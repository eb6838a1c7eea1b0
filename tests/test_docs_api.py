"""The API reference lists every public name: each name of the ``__all__`` of the packages
it documents is on its page (docs/api/<package>.rst), in an autosummary table or as data."""

from __future__ import annotations

import importlib
import re
import types
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
API = ROOT / "docs" / "api"
PACKAGES = ["jaxgrid", "jaxgrid.bandits", "jaxgrid.envs", "jaxgrid.learners", "jaxgrid.stats",
            "jaxgrid.prediction", "jaxgrid.planning", "jaxgrid.policy_gradient",
            "jaxgrid.solvers", "jaxgrid.report", "jaxgrid.sweep", "jaxgrid.scores",
            "jaxgrid.distributed"]


def documented(page: str) -> set[str]:
    """Names in autosummary tables, ``py:data`` entries and roles of a reST page."""
    names = set(re.findall(r"^ {3}~?([\w.]+)\s*$", page, re.M))
    names |= set(re.findall(r"^\.\. py:data:: (\w+)", page, re.M))
    names |= {n.rsplit(".", 1)[-1] for n in re.findall(r":(?:func|class|doc):`([\w.]+)`", page)}
    return names


@pytest.mark.parametrize("package", PACKAGES)
def test_every_public_name_is_documented(package):
    module = importlib.import_module(package)
    page = (API / f"{package.rsplit('.', 1)[-1]}.rst").read_text()
    assert f".. automodule:: {package}" in page
    names = set(documented(page))
    missing = [n for n in module.__all__
               if n not in names
               and not (isinstance(getattr(module, n), types.ModuleType)
                        and f".. automodule:: {getattr(module, n).__name__}\n" in page)]
    assert not missing, f"docs/api: {package} names not documented: {missing}"
