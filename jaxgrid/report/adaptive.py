"""The report of an adaptive sweep (:func:`jaxgrid.sweep.adaptive.run_adaptive`): what was
decided per setting, on how many seeds, and with which guarantee.

Everything here reads the fields of an :class:`~jaxgrid.sweep.adaptive.AdaptiveResult`
(or of anything with them) and imports nothing of :mod:`jaxgrid.sweep`, which is above
the report; the report of a run's folder, which reads its state file, is
:func:`jaxgrid.sweep.adaptive.report_folder`."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path
from typing import Any

import numpy as np

from jaxgrid.report.figures import _figure, save_figure
from jaxgrid.stats import confidence_sequence

RULES = {"halfwidth": "until every confidence sequence is narrow enough",
         "best": "until the best setting is identified",
         "ranking": "until every pair of settings is ordered"}


def adaptive_table(result: Any, *, replayed: bool = False) -> str:
    """Per setting: seeds used, the estimate and its final confidence sequence, the
    decision; then the budget used and the guarantee in words.  ``result`` is an
    :class:`~jaxgrid.sweep.adaptive.AdaptiveResult`; ``replayed``: it comes from
    :func:`~jaxgrid.sweep.adaptive.replay_adaptive` on a fixed-budget sweep, and the table
    says how many of its seeds would have sufficed."""
    r = result
    K = r.n_settings
    unit = getattr(r, "unit", "seeds")
    head = ("setting", unit, "estimate", "CS low", "CS high", "decision")
    rows = [(r.labels[i], str(int(r.seeds_used[i])), f"{r.estimate[i]:.4f}",
             f"{r.lo[i]:.4f}", f"{r.hi[i]:.4f}", r.decision[i]) for i in range(K)]
    widths = [max(len(x[j]) for x in [head, *rows]) for j in range(len(head))]

    def line(cells):
        return "  ".join(c.ljust(w) if j in (0, 5) else c.rjust(w)
                         for j, (c, w) in enumerate(zip(cells, widths, strict=True))).rstrip()

    undecided = sum(d == "active" for d in r.decision)
    what = (f"the adaptive rule replayed on this fixed-budget sweep, seeds in their order: "
            f"how many would have sufficed {RULES.get(r.rule, r.rule)}" if replayed else
            f"adaptive sweep, {RULES.get(r.rule, r.rule)}")
    budget = (f"{K * r.max_seeds} {unit} the sweep trained ({r.max_seeds} per setting)"
              if replayed else f"{K * r.max_seeds} for the budget of {r.max_seeds} per setting")
    out = [f"{what} (confidence {r.level:g}); statistic: {r.statistic}",
           f"{len(r.history)} round(s) of {r.round_seeds} {unit}; {r.total_seeds} {unit} in all, "
           f"against {budget} ({r.total_seeds / (K * r.max_seeds):.0%})",
           "", line(head), line(["-" * w for w in widths]), *map(line, rows), ""]
    if undecided:
        out.append(f"({undecided} setting(s) still undecided: the run was stopped before "
                   "its end; rerun the same command to resume it)")
    out.append(textwrap.fill(r.guarantee, 88, initial_indent="guarantee: ",
                             subsequent_indent="  "))
    return "\n".join(out)


def running_t_interval(x: Any, level: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The fixed-n Student-t interval after each seed, ``(mean, lower, upper)`` of the
    shape of ``x`` (1-d); NaN bounds before the second seed.  Valid only at an ``n`` fixed
    in advance: drawn beside a confidence sequence to show what peeking at it means."""
    from scipy import stats as sst

    x = np.asarray(x, np.float64)
    n = np.arange(1, x.size + 1, dtype=np.float64)
    mean = np.cumsum(x) / n
    with np.errstate(invalid="ignore", divide="ignore"):
        var = (np.cumsum(x * x) - n * mean**2) / (n - 1)
        half = sst.t.ppf(0.5 + level / 2, n - 1) * np.sqrt(np.maximum(var, 0.0) / n)
    half[0] = np.nan
    return mean, mean - half, mean + half


def sequences_figure(result: Any):
    """Each setting's confidence sequence over its seeds: the running lower and upper
    bounds (at the level each setting's sequence had in the rule), the running mean, and
    the fixed-n t-interval at the same level for comparison; one panel per setting,
    titled with its decision.  ``result``: an
    :class:`~jaxgrid.sweep.adaptive.AdaptiveResult` (of a run or a replay)."""
    r = result
    K = r.n_settings
    one = r.setting_level
    cols = min(K, 3)
    rows = math.ceil(K / cols)
    fig = _figure(figsize=(4.2 * cols, 3.0 * rows + 0.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    for i, ax in enumerate(axes):
        if i >= K:
            ax.set_visible(False)
            continue
        x = np.asarray(r.statistics[i], np.float64)
        seeds = np.arange(1, x.size + 1)
        if x.size:
            cs = confidence_sequence(x, r.bounds[i, 0], r.bounds[i, 1], level=one,
                                     method=r.method)
            mean, t_lo, t_hi = running_t_interval(x, one)
            ax.fill_between(seeds, cs.lower, cs.upper, color="C0", alpha=0.2, lw=0)
            ax.plot(seeds, cs.lower, color="C0", label="confidence sequence (anytime)")
            ax.plot(seeds, cs.upper, color="C0")
            ax.plot(seeds, t_lo, color="C3", ls="--", label="t-interval (fixed n)")
            ax.plot(seeds, t_hi, color="C3", ls="--")
            ax.plot(seeds, mean, color="k", lw=1, label="mean")
            # frame the final interval with one of its widths on each side
            pad = max(float(cs.upper[-1] - cs.lower[-1]), 1e-9)
            ax.set_ylim(max(r.bounds[i, 0], cs.lower[-1] - pad),
                        min(r.bounds[i, 1], cs.upper[-1] + pad))
        ax.set_xscale("log")
        ax.set_xlabel("seeds")
        ax.set_title(f"{r.labels[i]}\n{r.decision[i]}", fontsize=8)
        if i == 0:
            ax.set_ylabel(r.statistic.split(" (")[0])
            ax.legend(fontsize=7, loc="lower right")
    fig.suptitle(f"confidence sequences at level {one:.4g} per setting (overall "
                 f"{r.level:g}), rule: {RULES.get(r.rule, r.rule)}", fontsize=9)
    return fig


def write_figure(result: Any, folder: str | Path) -> Path:
    """:func:`sequences_figure` saved as ``folder/final_performance.png``."""
    return save_figure(sequences_figure(result), Path(folder) / "final_performance.png")

