"""Every shell block of the documentation runs: the ```bash blocks of each docs page
(docs/**/*.md, and experiments/README.md, which docs/experiments.md includes) are run in
order, each by ``bash -e -o pipefail``, in one fresh temporary folder per page, and each
must succeed; where a ```text block follows one, it is the block's standard output,
compared by ``tests/docs_pages.output_matches`` (numbers to their last shown digit,
``...`` for timings and progress).

The blocks are written for a clone of the repository with jaxgrid installed: the folder
starts with a copy of the repository's ``experiments/`` scripts, and ``pip install`` is a
no-op there (the suite runs where the extras are installed; any other ``pip`` command
runs). A block marked ``<!-- skip: reason -->`` on the line above its fence (a cluster, a
server, the whole test suite) is the only kind not run."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.docs_pages import DOCS, ROOT, SHELLS, Block, output_matches, page_blocks

PAGES = sorted(p for p in DOCS.rglob("*.md")
               if p.relative_to(DOCS).parts[0] not in ("_build", "experiments")
               and p.name != "README.md") + [ROOT / "experiments" / "README.md"]
# `pip install ...` is a no-op; every other pip command is pip's
PREAMBLE = 'pip() { if [ "${1:-}" = install ]; then return 0; fi; command pip "$@"; }\n'
# a hang guard only: each block takes seconds
TIMEOUT = 300


def shell_blocks(page: Path) -> list[Block]:
    return [b for b in page_blocks(page.read_text()) if b.lang in SHELLS]


def run_block(block: Block, folder: Path, env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", "-e", "-o", "pipefail", "-c", PREAMBLE + block.code],
                          cwd=folder, env=env, capture_output=True, text=True,
                          timeout=TIMEOUT)


@pytest.fixture(scope="module")
def shell_env(tmp_path_factory) -> dict[str, str]:
    """The environment of every block: this interpreter's scripts first on ``PATH``, this
    checkout's jaxgrid, no display, one compilation cache for all pages and workers (under
    pytest's temporary folders: the quickstart and the sweeps guide train the same
    program, which compiles once)."""
    path = os.pathsep.join([str(Path(sys.executable).parent), os.environ.get("PATH", "")])
    python_path = os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))
    base = tmp_path_factory.getbasetemp()
    cache = (base.parent if base.name.startswith("popen-gw") else base) / "docs-xla-cache"
    cache.mkdir(exist_ok=True)
    return dict(os.environ, PATH=path, PYTHONPATH=python_path, MPLBACKEND="Agg",
                JAXGRID_CACHE_DIR=str(cache))


def fresh_folder(folder: Path) -> Path:
    """A folder laid out as a clone's root for the blocks: the experiments' scripts."""
    shutil.copytree(ROOT / "experiments", folder / "experiments",
                    ignore=shutil.ignore_patterns("runs", "__pycache__", "*.ipynb"))
    return folder


def test_pages_found():
    names = {p.relative_to(ROOT).as_posix() for p in PAGES}
    assert {"docs/guides/adaptive.md", "docs/guides/sweeps.md",
            "experiments/README.md"} <= names
    assert any(b.skip is None for p in PAGES for b in shell_blocks(p))


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_shell_blocks_run(page, shell_env, tmp_path):
    name = page.relative_to(ROOT).as_posix()
    blocks = [b for b in shell_blocks(page) if b.skip is None]
    if not blocks:
        pytest.skip(f"{name} has no shell block to run")
    folder = fresh_folder(tmp_path)
    for block in blocks:
        done = run_block(block, folder, shell_env)
        assert done.returncode == 0, (
            f"{name}, the block at line {block.line} failed (exit {done.returncode}):\n"
            f"{done.stdout[-3000:]}\n{done.stderr[-3000:]}")
        if block.output is not None:
            differs = output_matches(block.output, done.stdout)
            assert differs is None, f"{name}, the block at line {block.line}: {differs}"


def test_a_failing_command_fails_its_block(shell_env, tmp_path):
    """``-e``: a failing command stops the block, whatever follows it; ``pip install`` is
    a no-op; the shown output is compared."""
    text = ("```bash\npip install nothing-of-this-name\nfalse\necho after\n```\n\n"
            "```bash\necho 6112 seeds\n```\n\n```text\n6080 seeds\n```\n")
    failing, printing = page_blocks(text)
    done = run_block(failing, tmp_path, shell_env)
    assert done.returncode != 0 and "after" not in done.stdout
    done = run_block(printing, tmp_path, shell_env)
    assert done.returncode == 0
    assert "shown is 6080, printed 6112" in output_matches(printing.output, done.stdout)
