"""Every example of the documentation runs: each ```python block of README.md and of the
docs pages (docs/**/*.md) is executed, page by page, in one namespace and folder per page
(a block may use the names of the blocks above it), all pages in one fresh Python process;
the pages of ``TWICE`` run their blocks a second time, as a notebook re-runs its cells.
Where a ```text block follows a Python block, it is the output the block prints, compared
with what it prints by ``tests/docs_pages.output_matches`` (whose docstring has the rules:
``...`` for what is not reproducible, numbers to their last shown digit).

A block that cannot run here (a second host, a cluster) is marked by an HTML comment
``<!-- skip: reason -->`` on the line above its fence; those are the only blocks skipped.
Other fences (```bash, ```text, ```{literalinclude}) are not Python and are not run here
(``test_docs_commands.py`` runs the shell blocks)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from tests.docs_pages import output_matches, page_blocks

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
# docs/experiments links to experiments/ (notebooks, executed by the docs build itself)
PAGES = [ROOT / "README.md"] + sorted(
    p for p in DOCS.rglob("*.md")
    if p.relative_to(DOCS).parts[0] not in ("_build", "experiments")
    and p.name != "README.md")
FENCE = re.compile(r"^(?P<indent> *)```(?P<info>[^\n`]*)\n(?P<code>.*?)^(?P=indent)```[ ]*$",
                   re.M | re.S)
SKIP = re.compile(r"<!--\s*skip:\s*(?P<reason>.+?)\s*-->\s*$")
# a hang guard only: each page takes seconds
TIMEOUT = 600
#: Pages whose blocks run twice in one namespace, as a notebook's cells run again: the
#: learners guide registers its learners again (the same definitions), which must work.
TWICE = {"docs/guides/learners.md"}


def blocks(text: str) -> tuple[list[tuple[int, str]], list[tuple[int, str]]]:
    """The ``(line, code)`` of every Python block of a page, and the ``(line, reason)`` of
    the Python blocks marked to be skipped."""
    run, skipped = [], []
    for found in FENCE.finditer(text):
        if found.group("info").strip() != "python":
            continue
        line = text.count("\n", 0, found.start()) + 1
        above = text[:found.start()].rstrip("\n").rsplit("\n", 1)[-1]
        marked = SKIP.search(above)
        if marked:
            skipped.append((line, marked.group("reason")))
        else:
            code = "\n".join(ln[len(found.group("indent")):]
                             for ln in found.group("code").splitlines())
            run.append((line, code))
    return run, skipped


def shown_outputs(text: str) -> dict[int, str]:
    """The output shown under each Python block that runs, by the block's first line."""
    return {b.line: b.output for b in page_blocks(text)
            if b.lang == "python" and b.skip is None and b.output is not None}


# Runs pages one after the other in one process (JAX is imported and compiled code cached
# once), each page in a namespace and a working folder of its own; prints one JSON line per
# page, with what each block printed.
RUNNER = """
import contextlib, io, json, os, sys, traceback
for page, folder, blocks in json.loads(sys.stdin.read()):
    os.chdir(folder)
    namespace, error, printed = {"__name__": "__main__"}, None, {}
    for line, code in blocks:
        out = io.StringIO()
        try:
            with contextlib.redirect_stdout(out):
                exec(compile(code, f"{page}, block at line {line}", "exec"), namespace)
        except BaseException:
            error = traceback.format_exc() + f"FAILED: {page}, the block at line {line}"
            break
        finally:
            printed[line] = out.getvalue()
    if "matplotlib.pyplot" in sys.modules:
        sys.modules["matplotlib.pyplot"].close("all")
    print("PAGE " + json.dumps({"page": page, "error": error, "printed": printed}), flush=True)
"""


def run_pages(pages: list[tuple[str, list[tuple[int, str]]]], folder: Path) -> dict[str, Any]:
    """Run the blocks of each ``(page, blocks)`` in a fresh Python process; returns each
    page's traceback (``None`` where every block ran) and, under ``(page, "printed")``,
    what each block printed by its first line; or the process's output under
    ``"process"`` where it died."""
    work = []
    for i, (page, code) in enumerate(pages):
        (folder / str(i)).mkdir()
        work.append([page, str(folder / str(i)), code])
    env = dict(os.environ, MPLBACKEND="Agg",
               PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT),
                                                        os.environ.get("PYTHONPATH")])))
    done = subprocess.run([sys.executable, "-c", RUNNER], input=json.dumps(work),
                          capture_output=True, text=True, env=env, timeout=TIMEOUT)
    results = {}
    for line in done.stdout.splitlines():
        if line.startswith("PAGE "):
            found = json.loads(line[5:])
            results[found["page"]] = found["error"]
            results[found["page"], "printed"] = {int(k): v for k, v in found["printed"].items()}
    if done.returncode != 0 or len(results) != 2 * len(pages):
        results["process"] = f"exit {done.returncode}\n{done.stdout[-3000:]}\n{done.stderr[-6000:]}"
    return results


@pytest.fixture(scope="module")
def page_results(tmp_path_factory):
    """Every page with Python blocks, run once for the tests below."""
    pages = [(p.relative_to(ROOT).as_posix(), blocks(p.read_text())[0]) for p in PAGES]
    return run_pages([(p, c + c if p in TWICE else c) for p, c in pages if c],
                     tmp_path_factory.mktemp("docs"))


def test_pages_found():
    names = {p.relative_to(ROOT).as_posix() for p in PAGES}
    assert {"README.md", "docs/getting-started.md", "docs/guides/learners.md"} <= names


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_examples_run(page, page_results):
    name = page.relative_to(ROOT).as_posix()
    code, skipped = blocks(page.read_text())
    if not code:
        pytest.skip(f"{name} has no Python block to run ({len(skipped)} marked to skip)")
    assert "process" not in page_results, page_results.get("process")
    assert page_results[name] is None, page_results[name]
    printed = page_results[name, "printed"]
    for line, shown in shown_outputs(page.read_text()).items():
        differs = output_matches(shown, printed[line])
        assert differs is None, f"{name}, the block at line {line}: {differs}"


def test_a_raising_block_fails(tmp_path):
    """A block that raises fails its page, with the page and line; the next page still
    runs, in a namespace of its own."""
    text = "```python\nx = 1\n```\n\n```python\nraise ValueError(x)\n```\n"
    other = "```python\nassert 'x' not in globals()\n```\n"
    results = run_pages([("broken.md", blocks(text)[0]), ("next.md", blocks(other)[0])],
                        tmp_path)
    assert "FAILED: broken.md, the block at line 5" in results["broken.md"]
    assert "ValueError: 1" in results["broken.md"]
    assert results["next.md"] is None
    assert "process" not in results


def test_skip_marks():
    text = ("```python\na = 1\n```\n<!-- skip: needs a second host -->\n```python\nb\n```\n"
            "```bash\nls\n```\n")
    code, skipped = blocks(text)
    assert code == [(1, "a = 1")]
    assert skipped == [(5, "needs a second host")]


def test_shown_output_is_compared(tmp_path):
    """The ```text block under a Python block is what it prints: a stale number fails, a
    number to its last shown digit and ``...`` pass."""
    text = ("```python\nprint('seeds', 352, 0.89163)\n```\n\n```text\nseeds 352 0.892\n```\n"
            "```python\nprint('round', 11, 'in 3.2 s')\n```\n```text\nround 10 in ... s\n```\n")
    code, _ = blocks(text)
    results = run_pages([("shown.md", code)], tmp_path)
    shown = shown_outputs(text)
    assert list(shown) == [1, 8]
    printed = results["shown.md", "printed"]
    assert output_matches(shown[1], printed[1]) is None
    assert "shown is 10, printed 11" in output_matches(shown[8], printed[8])
