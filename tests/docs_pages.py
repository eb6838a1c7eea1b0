"""The code blocks of the documentation pages and the outputs they show, for the docs tests
(``test_docs_examples.py`` runs the Python blocks, ``test_docs_commands.py`` the shell
blocks).

A page's fenced blocks are read in order. A ```` ```text ```` block that follows a
```` ```python ```` or ```` ```bash ```` block with only blank lines between is the output
that block prints (its standard output), and the tests compare the two with
:func:`output_matches`. A block marked by an HTML comment ``<!-- skip: reason -->`` on the
line above its fence is not run (nor its output compared).

Output comparison, doctest-style with two normalisations:

* whitespace: trailing spaces of each line and blank lines at either end are ignored, a
  run of spaces matches a run of any length (tables realign when a column's width
  changes), and spaces may follow a number (NumPy pads the elements of an array);
* ``...`` in the shown output matches any text, also across lines (doctest's ELLIPSIS):
  for what is not reproducible (timings, folders, progress) or too long to show;
* numbers: an integer must be equal; a number with a decimal point or an exponent matches
  within one unit of its last shown digit (``0.894`` matches 0.893 to 0.895,
  ``7.1e+07`` matches 7.0e7 to 7.2e7), so that a shown number states what it rounds to
  while float32 results of another CPU (other vector widths, fused multiply-adds) still
  match.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"

FENCE = re.compile(r"^(?P<indent> *)```(?P<info>[^\n`]*)\n(?P<code>.*?)^(?P=indent)```[ ]*$",
                   re.M | re.S)
SKIP = re.compile(r"<!--\s*skip:\s*(?P<reason>.+?)\s*-->\s*$")
NUMBER = re.compile(r"(?<![\w.])[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?(?![\w])")
SHELLS = ("bash", "sh", "shell")


@dataclass(frozen=True)
class Block:
    """A fenced block: its language, first line (1-based, the fence's), code, skip
    reason (``None`` when it runs) and the output shown under it (``None`` when none)."""

    lang: str
    line: int
    code: str
    skip: str | None = None
    output: str | None = None


def page_blocks(text: str) -> list[Block]:
    """The fenced blocks of a page, each code block with the ```text block under it."""
    found: list[tuple[re.Match[str], str, int, str | None, str]] = []
    for m in FENCE.finditer(text):
        line = text.count("\n", 0, m.start()) + 1
        above = text[:m.start()].rstrip("\n").rsplit("\n", 1)[-1]
        marked = SKIP.search(above)
        code = "\n".join(ln[len(m.group("indent")):] for ln in m.group("code").splitlines())
        found.append((m, m.group("info").strip(), line, marked and marked.group("reason"),
                      code))
    out: list[Block] = []
    for i, (m, lang, line, skip, code) in enumerate(found):
        before = found[i - 1] if i else None
        if (lang == "text" and before is not None and before[1] in ("python",) + SHELLS
                and not text[before[0].end():m.start()].strip()):
            shown = out.pop()
            out.append(Block(shown.lang, shown.line, shown.code, shown.skip, code))
        else:
            out.append(Block(lang, line, code, skip))
    return out


def _pattern(expected: str) -> tuple[re.Pattern[str], list[str]]:
    """A regex for ``expected`` (numbers as groups, ``...`` as any text, runs of spaces
    as any run) and the numbers as shown."""
    parts, numbers, pos = [], [], 0
    tokens = re.compile(r"\.\.\.| +|" + NUMBER.pattern)
    for m in tokens.finditer(expected):
        parts.append(re.escape(expected[pos:m.start()]))
        tok = m.group()
        if tok == "...":
            parts.append(r"(?:.*?)")
        elif tok.strip() == "":
            parts.append(r" +")
        else:
            parts.append(r"(" + NUMBER.pattern + r") *")  # NumPy pads array elements
            numbers.append(tok)
        pos = m.end()
    parts.append(re.escape(expected[pos:]))
    return re.compile("".join(parts), re.S), numbers


def _tidy(text: str) -> str:
    return "\n".join(ln.rstrip() for ln in text.strip("\n").splitlines()).strip("\n")


def number_matches(shown: str, actual: str) -> bool:
    """An integer exactly; a decimal or exponent form within one unit of its last digit."""
    if re.fullmatch(r"[-+]?\d+", shown):
        return re.fullmatch(r"[-+]?\d+", actual) is not None and int(shown) == int(actual)
    mantissa, _, exponent = shown.lower().partition("e")
    decimals = len(mantissa.partition(".")[2])
    unit = 10.0 ** (int(exponent or 0) - decimals)
    return abs(float(actual) - float(shown)) <= unit * (1 + 1e-9)


def output_matches(expected: str, actual: str) -> str | None:
    """``None`` where ``actual`` is the ``expected`` output (the module docstring's rules),
    else a one-paragraph description of the first difference."""
    expected, actual = _tidy(expected), _tidy(actual)
    pattern, shown = _pattern(expected)
    m = pattern.fullmatch(actual)
    if m is None:
        return f"the output differs from the one shown:\n--- shown\n{expected}\n--- printed\n" \
               f"{actual}"
    for i, (s, a) in enumerate(zip(shown, m.groups(), strict=True)):
        if not number_matches(s, a):
            return f"number {i + 1} of the output shown is {s}, printed {a}:\n--- printed\n" \
                   f"{actual}"
    return None
