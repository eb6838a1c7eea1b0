"""Numbers the docs quote from elsewhere in the repository are that number: the
false-failure sum of the suite, quoted by the citation page, is the total of the table in
tests/README.md."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_cite_quotes_the_false_failure_sum():
    table = (ROOT / "tests" / "README.md").read_text()
    total = re.search(r"^\| \*\*suite\*\* \| \| \*\*≤ (?P<sum>[0-9.e-]+)\*\*", table, re.M)
    assert total, "tests/README.md has no suite total"
    cite = (ROOT / "docs" / "cite.md").read_text()
    quoted = re.findall(r"their sum is below (?P<sum>[0-9.e-]+[0-9])", cite)
    assert quoted == [total["sum"]]


def test_the_suite_total_bounds_the_sum_of_the_table():
    """The table's total is at least the sum of its rows (each row's last column: its
    false-failure rate, or a bound ``< x``)."""
    table = (ROOT / "tests" / "README.md").read_text()
    section = table[table.index("## False-failure budget"):]
    rates = [re.search(r"([0-9.]+e-?[0-9]+)", line.rstrip(" |").rsplit("|", 1)[-1])
             for line in section.splitlines() if line.startswith("| `")]
    assert rates and all(rates), "a row of the false-failure table has no rate"
    total = re.search(r"^\| \*\*suite\*\* \| \| \*\*≤ (?P<sum>[0-9.e-]+)\*\*", table, re.M)
    assert sum(float(r.group(1)) for r in rates) <= float(total["sum"])
