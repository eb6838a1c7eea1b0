"""Plain-text tables of results."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from jaxgrid.report.data import (  # noqa: F401  (summary_columns, gap_columns: defined there)
    _mean_ci,
    gap_columns,
    summary_columns,
)


def format_table(header: Sequence[str], rows: Sequence[Sequence[Any]], *,
                 title: str | None = None, rule: bool = False) -> str:
    """A right-aligned plain-text table (``title`` as ``=== title ===`` above it, a dashed
    rule under the header with ``rule=True``)."""
    cells = [[str(c) for c in r] for r in rows]
    widths = [max(len(str(h)), *(len(r[j]) for r in cells)) for j, h in enumerate(header)]
    lines = [f"=== {title} ==="] if title else []
    lines.append("  ".join(str(h).rjust(w) for h, w in zip(header, widths, strict=True)))
    if rule:
        lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in cells]
    return "\n".join(lines)


def format_ci(est: float, lo: float, hi: float, digits: int = 3) -> str:
    """``est [lo, hi]``; ``format_ci(*stats.mean_ci(sample))`` gives a sample's mean and 95% CI."""
    return f"{est:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def format_rate(k: int, n: int) -> str:
    """A proportion ``k / n`` with its Wilson 95% interval (``scipy.stats.binomtest``)."""
    from scipy import stats as sst

    ci = sst.binomtest(int(k), int(n)).proportion_ci(0.95, method="wilson")
    return f"{k / n:.3f} [{ci.low:.3f}, {ci.high:.3f}]"


def short(v: Any) -> str:
    """A coordinate as a short label: vectors as ``(a,b,c)``."""
    if isinstance(v, tuple | list):
        return "(" + ",".join(map(str, v)) + ")"
    return str(v)


def setting_labels(result: Any) -> list[str]:
    """``"alpha=0.1, p_success=0.8"`` per setting, in C order of the sweep axes."""
    if not result.axes:
        return ["all"]
    return [", ".join(f"{a}={short(v)}" for a, v in s.items()) for s in result.settings()]


def _ci(lo: float, hi: float) -> str:
    return "n/a" if np.isnan(lo) else f"[{lo:.4f}, {hi:.4f}]"


def summary_table(result: Any, last: int = 100) -> str:
    """What :meth:`jaxgrid.Result.summary` prints: per setting the mean final return with
    its 95% t-interval, the IQM, the mean length of the first episodes and explore counts
    (``result`` as in :func:`summary_columns`)."""
    table = summary_columns(result, last)
    c = table["columns"]
    axes = tuple(result.axes)
    rows = [[*(str(c[a][i]) for a in axes), f"{c['return_mean'][i]:.4f}",
             _ci(c["return_lo"][i], c["return_hi"][i]), f"{c['return_iqm'][i]:.4f}",
             f"{c['length_first'][i]:.2f}", f"{c['explore_mean'][i]:.1f}"]
            for i in range(len(c["seeds"]))]
    header = [*axes, f"return(last {table['last']})", "95% CI", "IQM",
              f"len(first {table['first']})", "explore"]
    own = (f"; every seed on its own instance ({', '.join(fields)} per run)"
           if (fields := result.config.get("instance_fields")) else "")
    return (format_table(header, rows) + f"\n({result.n_seeds} seeds per setting, "
            f"{result.n_episodes} episodes each{own})")


def _number(x: float) -> str:
    """``x`` to 4 decimals, with no ``-0.0000`` for a round-off below zero."""
    return "n/a" if np.isnan(x) else f"{round(float(x), 4) + 0.0:.4f}"


def _gap_ci(lo: float, hi: float) -> str:
    return "n/a" if np.isnan(lo) else f"[{_number(lo)}, {_number(hi)}]"


def result_table(result: Any, last: int = 100, reference: Any = None) -> str:
    """Per setting: mean final return with a 95% t-interval, IQM and mean length over the
    same last episodes (the table of ``jaxgrid report``; ``result`` as in
    :func:`summary_columns`); with a ``reference``
    (:func:`jaxgrid.report.reference.exact_reference`), then the exact ``optimum``, the
    ``online gap`` and the ``greedy gap`` with their 95% t-intervals
    (:func:`summary_columns`)."""
    table = summary_columns(result, max(1, min(last, result.n_episodes)), reference)
    c = table["columns"]
    settings = result.settings() if result.axes else [{}]
    rows = [[*(short(s[a]) for a in result.axes), str(c["seeds"][i]),
             f"{c['return_mean'][i]:.4f}", _ci(c["return_lo"][i], c["return_hi"][i]),
             f"{c['return_iqm'][i]:.4f}", f"{c['length_mean'][i]:.2f}"]
            for i, s in enumerate(settings)]
    header = [*result.axes, "seeds", f"final return (last {table['last']})", "95% CI", "IQM",
              "mean length"]
    if reference is not None:
        for i, row in enumerate(rows):
            row += [_number(c["optimum"][i]), _number(c["online_gap_mean"][i]),
                    _gap_ci(c["online_gap_lo"][i], c["online_gap_hi"][i]),
                    _number(c["greedy_gap_mean"][i]),
                    _gap_ci(c["greedy_gap_lo"][i], c["greedy_gap_hi"][i])]
        optimum = "optimum (runs' mean)" if getattr(reference, "per_run", False) else "optimum"
        header += [optimum, "online gap", "95% CI", "greedy gap", "95% CI"]
    return format_table(header, rows)
