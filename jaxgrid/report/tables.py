"""Plain-text tables of results."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np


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


def summary_columns(result: Any, last: int = 100) -> dict[str, Any]:
    """The per-setting summary numbers of a result (plain NumPy; no pandas needed).

    ``result`` is a :class:`~jaxgrid.Result`, a :class:`~jaxgrid.lazy.LazyResult` (read
    in one streamed pass) or a :class:`~jaxgrid.report.data.ReportData` (its own
    ``last``). ``{"columns": {axis labels..., seeds, return_mean, return_lo, return_hi,
    return_iqm, length_mean, length_first, explore_mean}, "last", "first", "level"}``: the
    mean final return (each seed's mean over the last ``last`` episodes) with its 95%
    t-interval (NaN with one seed) and IQM across seeds, the mean length over the same
    episodes and over the first ``min(100, n_episodes)``, and the mean exploration
    actions per seed.
    """
    from jaxgrid import stats
    from jaxgrid.io import _coord_array
    from jaxgrid.report.data import LEVEL, collect

    data = collect(result, last, curves=False, policy=False)
    final = data.final
    if data.n_seeds >= 2:
        mean, lo, hi = (np.atleast_1d(np.asarray(x, np.float64))
                        for x in stats.mean_ci(final, axis=-1, level=LEVEL))
    else:
        mean = final.astype(np.float64).mean(-1)
        lo = hi = np.full_like(mean, np.nan)
    columns: dict[str, Any] = {}
    shape = data.sweep_shape
    for i, name in enumerate(data.axes):
        labels = _coord_array(list(data.coords[name]))
        columns[name] = labels[np.indices(shape).reshape(len(data.axes), -1)[i]]
    columns.update(
        seeds=np.full(len(mean), data.n_seeds, np.int64), return_mean=mean, return_lo=lo,
        return_hi=hi,
        return_iqm=np.atleast_1d(np.asarray(stats.iqm(final, axis=-1), np.float64)),
        length_mean=data.length_last.mean(-1), length_first=data.length_first.mean(-1),
        explore_mean=data.explore.mean(-1),
    )
    return {"columns": columns, "last": data.last, "first": data.first, "level": LEVEL}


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
    return (format_table(header, rows)
            + f"\n({result.n_seeds} seeds per setting, {result.n_episodes} episodes each)")


def result_table(result: Any, last: int = 100) -> str:
    """Per setting: mean final return with a 95% t-interval, IQM and mean length over the
    same last episodes (the table of ``jaxgrid report``; ``result`` as in
    :func:`summary_columns`)."""
    table = summary_columns(result, max(1, min(last, result.n_episodes)))
    c = table["columns"]
    settings = result.settings() if result.axes else [{}]
    rows = [[*(short(s[a]) for a in result.axes), str(c["seeds"][i]),
             f"{c['return_mean'][i]:.4f}", _ci(c["return_lo"][i], c["return_hi"][i]),
             f"{c['return_iqm'][i]:.4f}", f"{c['length_mean'][i]:.2f}"]
            for i, s in enumerate(settings)]
    header = [*result.axes, "seeds", f"final return (last {table['last']})", "95% CI", "IQM",
              "mean length"]
    return format_table(header, rows)
