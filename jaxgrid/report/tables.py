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


def summary_columns(result: Any, last: int = 100, reference: Any = None) -> dict[str, Any]:
    """The per-setting summary numbers of a result (plain NumPy; no pandas needed).

    ``result`` is a :class:`~jaxgrid.Result`, a :class:`~jaxgrid.lazy.LazyResult` (read
    in one streamed pass) or a :class:`~jaxgrid.report.data.ReportData` (its own
    ``last``). ``{"columns": {axis labels..., seeds, return_mean, return_lo, return_hi,
    return_iqm, length_mean, length_first, explore_mean}, "last", "first", "level"}``: the
    mean final return (each seed's mean over the last ``last`` episodes) with its 95%
    t-interval (NaN with one seed) and IQM across seeds, the mean length over the same
    episodes and over the first ``min(100, n_episodes)``, and the mean exploration
    actions per seed.

    With a ``reference`` (:func:`jaxgrid.report.reference.exact_reference` of this result,
    ``quantity="return"``) the columns go on with ``optimum`` (``G*_H``, the best expected
    undiscounted return within ``max_steps``), the online gap ``G*_H - final return``
    (``online_gap_mean``, ``_lo``, ``_hi``) and the greedy gap ``G*_H - G^{pi}_H`` of each
    seed's greedy policy (``greedy_gap_mean``, ``_lo``, ``_hi``), each a mean across seeds
    with the same 95% t-interval as the return.
    """
    from jaxgrid import stats
    from jaxgrid.io import coord_array
    from jaxgrid.report.data import LEVEL, collect

    data = collect(result, last, curves=False, policy=False)
    final = data.final
    mean, lo, hi = _mean_ci(final)
    columns: dict[str, Any] = {}
    shape = data.sweep_shape
    for i, name in enumerate(data.axes):
        labels = coord_array(list(data.coords[name]))
        columns[name] = labels[np.indices(shape).reshape(len(data.axes), -1)[i]]
    columns.update(
        seeds=np.full(len(mean), data.n_seeds, np.int64), return_mean=mean, return_lo=lo,
        return_hi=hi,
        return_iqm=np.atleast_1d(np.asarray(stats.iqm(final, axis=-1), np.float64)),
        length_mean=data.length_last.mean(-1), length_first=data.length_first.mean(-1),
        explore_mean=data.explore.mean(-1),
    )
    if reference is not None:
        columns.update(gap_columns(data, reference))
    return {"columns": columns, "last": data.last, "first": data.first, "level": LEVEL}


def gap_columns(data: Any, reference: Any) -> dict[str, np.ndarray]:
    """``optimum``, ``online_gap_{mean,lo,hi}`` and ``greedy_gap_{mean,lo,hi}`` per setting
    (see :func:`summary_columns`) from a :class:`~jaxgrid.report.data.ReportData` (its
    per-seed final returns) and a reference; the greedy columns are NaN without greedy
    values."""
    if reference.quantity != "return":
        raise ValueError(f"reference: the table compares undiscounted returns, but the "
                         f"reference is of quantity={reference.quantity!r}; use "
                         "exact_reference(result, quantity='return')")
    reference.check_matches(data)
    optimum = reference.optimum.reshape(-1).astype(np.float64)
    online = _mean_ci(optimum[:, None] - data.final.astype(np.float64))
    greedy = (_mean_ci(reference.greedy_gap().reshape(len(optimum), -1))
              if reference.greedy is not None else (np.full(len(optimum), np.nan),) * 3)
    out = {"optimum": optimum}
    for name, (m, lo, hi) in (("online_gap", online), ("greedy_gap", greedy)):
        out.update({f"{name}_mean": m, f"{name}_lo": lo, f"{name}_hi": hi})
    return out


def _mean_ci(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over the last axis with its 95% t-interval (NaN bounds with one sample)."""
    from jaxgrid import stats
    from jaxgrid.report.data import LEVEL

    if x.shape[-1] >= 2:
        return tuple(np.atleast_1d(np.asarray(v, np.float64))
                     for v in stats.mean_ci(x, axis=-1, level=LEVEL))
    mean = x.astype(np.float64).mean(-1)
    return mean, np.full_like(mean, np.nan), np.full_like(mean, np.nan)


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
        header += ["optimum", "online gap", "95% CI", "greedy gap", "95% CI"]
    return format_table(header, rows)
