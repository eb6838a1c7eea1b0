"""Every experiment script runs as a notebook: converted by jupytext, executed top to bottom
in a Jupyter kernel by nbclient at quick size, it shows its figures inline, prints its
verdicts and writes its outputs."""

from __future__ import annotations

import importlib.util
import re

import pytest

from tests.scripts import NOTEBOOKS, outputs, run_notebook

pytest.importorskip("jupytext")
pytest.importorskip("nbclient")
# not imported here: the kernel imports it, in its own process
if importlib.util.find_spec("ipykernel") is None:
    pytest.skip("the notebook tests need ipykernel", allow_module_level=True)

VERDICT = re.compile(r"^VERDICT: .+ -> (SUPPORTED|NOT SUPPORTED) \(p=.+, effect=.+\)$", re.M)


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_script_runs_as_notebook(name, tmp_path):
    notebook = run_notebook(name, tmp_path)
    assert outputs(notebook, "image/png"), f"{name} showed no figure inline"
    text = "".join(outputs(notebook, "stream"))
    assert VERDICT.search(text), f"{name} printed no verdict:\n{text[-2000:]}"
    written = list((tmp_path / "runs" / name).glob("*.png"))
    assert written, f"{name} wrote no figure to runs/{name}"
    # markdown first: the notebook opens with the question it answers
    assert notebook.cells[0].cell_type == "markdown"
