"""Plain-text tables of results."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any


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


def summary_table(result: Any, last: int = 100) -> str:
    """Per setting: mean final return with a 95% t-interval, mean first-100 length and
    explore counts (what :meth:`jaxgrid.Result.summary` prints)."""
    from jaxgrid.stats import mean_ci

    n = result.n_seeds
    final = result.final_return(last).reshape(-1, n)
    lens = result.lengths[..., : min(100, result.n_episodes)].mean(-1).reshape(-1, n)
    expl = result.explore_counts.reshape(-1, n)
    rows = []
    for i, setting in enumerate(result.settings() if result.axes else [{}]):
        m, lo, hi = mean_ci(final[i])
        rows.append([*(str(setting[a]) for a in result.axes), f"{m:.4f}",
                     f"[{lo:.4f}, {hi:.4f}]", f"{lens[i].mean():.2f}", f"{expl[i].mean():.1f}"])
    header = [*result.axes, f"return(last {last})", "95% CI", "len(first 100)", "explore"]
    return (format_table(header, rows)
            + f"\n({n} seeds per setting, {result.n_episodes} episodes each)")


def result_table(result: Any, last: int = 100) -> str:
    """Per setting: mean final return with a 95% t-interval, IQM and mean length (the
    table of ``jaxgrid report``)."""
    from jaxgrid import stats

    last = max(1, min(last, result.n_episodes))
    n = result.n_seeds
    final = result.final_return(last).reshape(-1, n)
    lens = result.lengths[..., -last:].mean(-1).reshape(-1, n)
    rows = []
    for i, setting in enumerate(result.settings() if result.axes else [{}]):
        if n >= 2:
            m, lo, hi = stats.mean_ci(final[i])
            ci = f"[{lo:.4f}, {hi:.4f}]"
        else:
            m, ci = float(final[i].mean()), "n/a"
        rows.append([*(short(setting[a]) for a in result.axes), str(n), f"{m:.4f}", ci,
                     f"{stats.iqm(final[i]):.4f}", f"{lens[i].mean():.2f}"])
    header = [*result.axes, "seeds", f"final return (last {last})", "95% CI", "IQM",
              "mean length"]
    return format_table(header, rows)
