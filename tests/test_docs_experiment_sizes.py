"""The experiment pages do not present a quick-size verdict as the finding: the docs build
runs the notebooks at their documented size (``docs/conf.py`` sets no quick size), and at
the quick size every verdict carries a ``size:`` line that says so, with the sizes it ran
at and the documented ones (made by ``experiments/_common.py`` from the script's own
settings, not written by hand)."""

from __future__ import annotations

import contextlib
import io
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "experiments"))
import _common as C  # noqa: E402

sys.path.remove(str(ROOT / "experiments"))


def test_docs_build_does_not_select_the_quick_size():
    conf = (ROOT / "docs" / "conf.py").read_text()
    assert not re.search(r"environ\S*\(?[\"']" + C.QUICK_ENV, conf), "conf.py sets the quick size"
    assert "JAXGRID_QUICK" not in (ROOT / "docs" / "build.sh").read_text().split("set -euo")[1]


@pytest.mark.parametrize("quick", [True, False])
def test_a_quick_verdict_is_labelled_with_its_size(quick, tmp_path, monkeypatch):
    monkeypatch.delenv(C.QUICK_ENV, raising=False)
    monkeypatch.setenv("JAXGRID_CACHE_DIR", "0")
    monkeypatch.setattr(sys, "argv", ["windy.py", "--out", str(tmp_path)])
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        C.setup("windy", "a test", seeds=1000, episodes=500, quick=quick,
                quick_size={"seeds": 64, "episodes": 50})
        C.verdict("a claim", True, 0.01, "an effect")
    lines = text.getvalue().splitlines()
    at = lines.index(next(ln for ln in lines if ln.startswith("VERDICT: a claim")))
    if quick:
        assert lines[at + 1] == (
            "  size: computed at quick size (64 seeds x 50 episodes), a smoke run and not the "
            "finding: the documented size is 1000 seeds x 500 episodes (python "
            "experiments/windy.py)")
    else:
        assert not any(ln.startswith("  size:") for ln in lines)
        assert lines[0].startswith("windy: full size, 1000 seeds x 500 episodes")
