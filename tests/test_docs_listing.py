"""The learners guide's listings: its Q(lambda) listing is the shipped file
(jaxgrid/learners/q_lambda.py below its docstring) under a name of its own, so that the
two cannot drift apart and pasting the listing registers no built-in name; no listing of
the guide uses a built-in learner's name."""

from __future__ import annotations

import re
from pathlib import Path

from jaxgrid import learners
from tests.test_docs_examples import blocks

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "guides" / "learners.md"
SHIPPED = ROOT / "jaxgrid" / "learners" / "q_lambda.py"
# a learner's name where a listing defines one: the first argument or name=
NAMED = re.compile(r"(?:StepLearner|EpisodeLearner|Learner)\(\s*\"(\w+)\"|name=\"(\w+)\"")


def _listings() -> list[str]:
    return [code for _, code in blocks(PAGE.read_text())[0]]


def test_the_q_lambda_listing_is_the_shipped_file_under_its_own_name():
    shipped = SHIPPED.read_text()
    code = shipped[shipped.index('"""', 3) + 3:].lstrip("\n")  # below the module docstring
    assert '"q_lambda"' in code and ", doc=__doc__" in code
    # the listing's only changes: its name, and no module docstring to take as doc
    want = code.replace('"q_lambda"', '"my_q_lambda"').replace(", doc=__doc__", "")
    found = [c for c in _listings() if '"my_q_lambda"' in c and "register(" in c]
    assert len(found) == 1, "the guide has no (or more than one) Q(lambda) listing"
    assert found[0].strip() == want.strip()


def test_the_guide_s_learners_have_names_of_their_own():
    names = [a or b for c in _listings() for a, b in NAMED.findall(c)]
    assert {"my_q_learning", "my_sarsa", "my_mc_control", "my_q_lambda"} <= set(names)
    assert not set(names) & set(learners.BUILTINS), names
    assert all(n.startswith("my_") for n in names), names
