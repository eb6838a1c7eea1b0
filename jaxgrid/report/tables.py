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


def summary_columns(result: Any, last: int = 100) -> dict[str, Any]:
    """The per-setting summary numbers of a result (plain NumPy; no pandas needed).

    ``{"columns": {axis labels..., seeds, return_mean, return_lo, return_hi, return_iqm,
    length_mean, length_first, explore_mean}, "last", "first", "level"}``: the mean final
    return (each seed's mean over the last ``last`` episodes) with its 95% t-interval (NaN
    with one seed) and IQM across seeds, the mean length over the same episodes and over
    the first ``min(100, n_episodes)``, and the mean exploration actions per seed.
    """
    from jaxgrid import stats
    from jaxgrid.io import _coord_array
    from jaxgrid.validation import check_int

    last = min(check_int("last", last, minimum=1), result.n_episodes)
    first = min(100, result.n_episodes)
    n = result.n_seeds
    final = result.final_return(last).reshape(-1, n)
    if n >= 2:
        mean, lo, hi = (np.atleast_1d(np.asarray(x, np.float64))
                        for x in stats.mean_ci(final, axis=-1))
    else:
        mean = final.astype(np.float64).mean(-1)
        lo = hi = np.full_like(mean, np.nan)
    columns: dict[str, Any] = {}
    for i, name in enumerate(result.axes):
        labels = _coord_array(list(result.coords[name]))
        columns[name] = labels[np.indices(result.sweep_shape).reshape(len(result.axes), -1)[i]]
    columns.update(
        seeds=np.full(len(mean), n, np.int64), return_mean=mean, return_lo=lo, return_hi=hi,
        return_iqm=np.atleast_1d(np.asarray(stats.iqm(final, axis=-1), np.float64)),
        length_mean=result.lengths[..., -last:].mean(-1).reshape(-1, n).mean(-1),
        length_first=result.lengths[..., :first].mean(-1).reshape(-1, n).mean(-1),
        explore_mean=result.explore_counts.reshape(-1, n).mean(-1),
    )
    return {"columns": columns, "last": last, "first": first, "level": 0.95}


def _ci(lo: float, hi: float) -> str:
    return "n/a" if np.isnan(lo) else f"[{lo:.4f}, {hi:.4f}]"


def summary_table(result: Any, last: int = 100) -> str:
    """What :meth:`jaxgrid.Result.summary` prints: per setting the mean final return with
    its 95% t-interval, the IQM, the mean length of the first episodes and explore counts."""
    table = summary_columns(result, last)
    c = table["columns"]
    rows = [[*(str(c[a][i]) for a in result.axes), f"{c['return_mean'][i]:.4f}",
             _ci(c["return_lo"][i], c["return_hi"][i]), f"{c['return_iqm'][i]:.4f}",
             f"{c['length_first'][i]:.2f}", f"{c['explore_mean'][i]:.1f}"]
            for i in range(len(c["seeds"]))]
    header = [*result.axes, f"return(last {table['last']})", "95% CI", "IQM",
              f"len(first {table['first']})", "explore"]
    return (format_table(header, rows)
            + f"\n({result.n_seeds} seeds per setting, {result.n_episodes} episodes each)")


def result_table(result: Any, last: int = 100) -> str:
    """Per setting: mean final return with a 95% t-interval, IQM and mean length over the
    same last episodes (the table of ``jaxgrid report``)."""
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
