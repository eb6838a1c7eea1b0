"""The adaptive rule replayed on per-seed statistics already at hand: no training.

:func:`replay_rounds` feeds a ``[K, n]`` array of per-seed statistics (seed order) to
:func:`jaxgrid.sweep.rule.decide_round` in rounds, exactly as
:func:`jaxgrid.sweep.adaptive.run_adaptive` feeds it the rounds it trains, with the ``n``
seeds as budget.  :func:`replay_adaptive` does so for the report of a fixed-budget sweep
("how many seeds would have sufficed"); :mod:`jaxgrid.sweep.coverage` for simulations.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from jaxgrid.sweep.bounds import check_within, per_setting_bounds
from jaxgrid.sweep.rule import ACTIVE, check_rule, decide_round, guarantee_text
from jaxgrid.sweep.state import AdaptiveResult
from jaxgrid.validation import check_int, check_level


def replay_rounds(
    x: Any,
    *,
    rule: str,
    level: float,
    bounds: np.ndarray,
    round_seeds: int,
    halfwidth: float | None = None,
    method: str = "eb",
) -> tuple[list[np.ndarray], list[str], list[dict[str, Any]], dict[str, int]]:
    """Feed per-seed statistics ``x`` (``[K, n]``, seed order) to
    :func:`~jaxgrid.sweep.rule.decide_round` in rounds of ``round_seeds``, as
    :func:`~jaxgrid.sweep.adaptive.run_adaptive` does, with the budget ``n``.

    Returns each setting's statistics used, the final status, the round records and the
    separated pairs (``ranking``).  Used by the simulations and by the report of a
    fixed-budget sweep ("how many seeds would have sufficed").
    """
    x = np.asarray(x, np.float64)
    K, max_seeds = x.shape
    stats: list[list[float]] = [[] for _ in range(K)]
    status = [ACTIVE] * K
    history: list[dict[str, Any]] = []
    separated: dict[str, int] = {}
    while any(s == ACTIVE for s in status):
        keep = [i for i in range(K) if status[i] == ACTIVE]
        first = len(stats[keep[0]])
        n = min(round_seeds, max_seeds - first)
        for i in keep:
            stats[i].extend(x[i, first:first + n].tolist())
        status, record = decide_round(
            [np.asarray(s) for s in stats], status, rule=rule, level=level, bounds=bounds,
            round_index=len(history) + 1, max_seeds=max_seeds, halfwidth=halfwidth,
            separated=separated, method=method)
        history.append(record)
    return [np.asarray(s) for s in stats], status, history, separated


def replay_adaptive(
    x: Any,
    *,
    until_halfwidth: float | None = None,
    decide: str | None = None,
    level: float = 0.95,
    round_seeds: int = 10,
    bounds: Any,
    labels: list[str] | None = None,
    statistic: str = "final return",
    method: str = "eb",
) -> AdaptiveResult:
    """The adaptive rule replayed on a fixed-budget sweep's per-seed statistics ``x``
    (``[K, n]``, seed order): in rounds of ``round_seeds`` seeds, through
    :func:`~jaxgrid.sweep.rule.decide_round`, with the ``n`` seeds as budget.
    ``seeds_used`` then says how many seeds would have sufficed per setting, and
    ``decision`` what would have been decided.  ``bounds``: ``(lo, hi)`` or ``[K, 2]``
    (:func:`~jaxgrid.sweep.bounds.per_setting_bounds`); a value outside is an error naming
    the seed (:func:`~jaxgrid.sweep.bounds.check_within`)."""
    rule, h = check_rule(until_halfwidth, decide)
    level = check_level("level", level)
    round_seeds = check_int("round_seeds", round_seeds, minimum=1)
    x = np.asarray(x, np.float64)
    if x.ndim != 2 or x.shape[1] < 1:
        raise ValueError(f"x must be [settings, seeds], got shape {x.shape}")
    K, n = x.shape
    if rule != "halfwidth" and K < 2:
        raise ValueError(f"decide={rule!r} needs at least two settings; the sweep has one")
    if n < round_seeds:
        raise ValueError(f"the sweep has {n} seeds, fewer than one round of "
                         f"round_seeds={round_seeds}; lower round_seeds")
    b = per_setting_bounds(bounds, K)
    labels = labels or [f"setting {i}" for i in range(K)]
    check_within(x, b, labels, statistic=statistic)
    stats, status, history, _ = replay_rounds(x, rule=rule, level=level, bounds=b,
                                              round_seeds=round_seeds, halfwidth=h,
                                              method=method)
    last = history[-1]
    return AdaptiveResult(
        rule=rule, level=level, axes=(), coordinates=[{} for _ in range(K)], labels=labels,
        seeds_used=np.array([len(s) for s in stats], np.int64),
        estimate=np.array(last["estimate"]), lo=np.array(last["lo"]),
        hi=np.array(last["hi"]), decision=status, statistics=stats, bounds=b,
        history=history, guarantee=guarantee_text(rule, level, K, h, statistic),
        max_seeds=n, round_seeds=round_seeds, statistic=statistic, method=method)
