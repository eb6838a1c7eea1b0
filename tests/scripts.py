"""Running the experiment scripts from tests, as a script and as a notebook."""

from __future__ import annotations

import os
import runpy
import shutil
import sys
from pathlib import Path
from typing import Any

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"

#: The scripts that are also notebooks (the benchmarks are command-line tools only).
NOTEBOOKS = sorted(p.stem for p in EXPERIMENTS.glob("*.py")
                   if not p.stem.startswith(("_", "benchmark")))


def run_script(name: str, *argv: str) -> dict[str, Any]:
    """``python experiments/<name>.py *argv`` in this process; returns the script's globals
    (its ``report`` among them)."""
    path = EXPERIMENTS / f"{name}.py"
    saved = sys.argv
    sys.argv = [str(path), *argv]
    try:
        return runpy.run_path(str(path), run_name="__main__")
    finally:
        sys.argv = saved


def run_notebook(name: str, folder: Path, *, timeout: int = 900) -> Any:
    """Convert ``experiments/<name>.py`` with jupytext and execute it top to bottom in a fresh
    Jupyter kernel (nbclient) at quick size (``JAXGRID_QUICK=1``), in a copy of experiments/
    under ``folder`` (so its default outputs land in ``folder/runs/<name>``). Returns the
    executed notebook; a failing cell raises ``nbclient.exceptions.CellExecutionError``."""
    import jupytext
    from nbclient import NotebookClient

    for path in EXPERIMENTS.glob("*.py"):
        shutil.copy(path, folder / path.name)
    notebook = jupytext.read(folder / f"{name}.py")
    saved = os.environ.get("JAXGRID_QUICK")
    os.environ["JAXGRID_QUICK"] = "1"  # the kernel inherits this process's environment
    try:
        NotebookClient(notebook, timeout=timeout, startup_timeout=300, kernel_name="python3",
                       resources={"metadata": {"path": str(folder)}}).execute()
    finally:
        if saved is None:
            os.environ.pop("JAXGRID_QUICK")
        else:
            os.environ["JAXGRID_QUICK"] = saved
    return notebook


def outputs(notebook: Any, kind: str) -> list[Any]:
    """Every output of the notebook's code cells with data of MIME type ``kind``
    (``"image/png"``), or stream text for ``kind="stream"``."""
    found = []
    for cell in notebook.cells:
        for out in cell.get("outputs", []) if cell.cell_type == "code" else []:
            if kind == "stream" and out.get("output_type") == "stream":
                found.append(out["text"])
            elif kind in out.get("data", {}):
                found.append(out["data"][kind])
    return found
