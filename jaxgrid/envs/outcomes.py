"""Outcome lists ``outcomes[s][a] = [(probability, next_state, reward), ...]`` read into
arrays: merged by ``(next_state, reward)``, validated with errors that name the entry, and
the expected rewards. :meth:`jaxgrid.envs.TabularMDP.from_outcomes` builds on them."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from numbers import Integral, Real
from typing import Any

import numpy as np

#: Distinct rewards one ``(s, a, s')`` may carry (the sampled step's ``event`` has 2 bits).
MAX_EVENTS = 4
#: Tolerance of the sums of probability rows and of the start distribution.
SUM_ATOL = 1e-6


def expected_rewards(outcomes: list, S: int, A: int) -> np.ndarray:
    """``R[s, a] = sum_j p_j r_j`` over each pair's outcome list ``(next, event, p, r)``."""
    R = np.zeros((S, A))
    for i, (_, _, p, r) in enumerate(outcomes):
        R[i // A, i % A] = float(np.dot(p, r)) if len(p) else 0.0
    return R


def entry(table: Any, i: int, name: str, n: int) -> Any:
    """``table[i]`` of a list or a dict keyed by ``0 .. n - 1``, with a clear error."""
    try:
        return table[i]
    except (KeyError, IndexError, TypeError):
        keys = list(table.keys()) if isinstance(table, Mapping) else None
        extra = f" (its keys: {keys[:8]}{'...' if len(keys) > 8 else ''})" if keys else ""
        raise ValueError(f"{name} must have an entry for every index 0..{n - 1}, "
                         f"missing {i}{extra}") from None


def merge_outcomes(entries: Any, s: int, a: int, S: int, required: bool):
    """``(next, event, prob, reward)`` arrays of one pair's outcomes, merged and sorted by
    ``(next, reward)``; events number the different rewards of one next state."""
    where = f"outcomes[{s}][{a}]"
    acc: dict[tuple[int, float], float] = {}
    try:
        items = list(entries)
    except TypeError:
        raise TypeError(f"{where} must be a list of (probability, next_state, reward), got "
                        f"{entries!r}") from None
    for j, item in enumerate(items):
        if not isinstance(item, Sequence) or len(item) < 3:
            raise ValueError(f"{where}[{j}] must be (probability, next_state, reward), got "
                             f"{item!r}")
        prob, nxt, rew = item[0], item[1], item[2]
        if isinstance(prob, bool) or not isinstance(prob, Real) or not np.isfinite(prob) \
                or prob < 0:
            raise ValueError(f"{where}[{j}] probability must be a finite number >= 0, got "
                             f"{prob!r}")
        if isinstance(nxt, bool) or not isinstance(nxt, Integral) or not 0 <= int(nxt) < S:
            raise ValueError(f"{where}[{j}] next state must be an integer in [0, {S - 1}], got "
                             f"{nxt!r}")
        if isinstance(rew, bool) or not isinstance(rew, Real) or not np.isfinite(rew):
            raise ValueError(f"{where}[{j}] reward must be a finite number, got {rew!r}")
        if prob > 0:
            key = (int(nxt), float(rew))
            acc[key] = acc.get(key, 0.0) + float(prob)
    total = sum(float(item[0]) for item in items)
    if not required:
        if not acc:
            return (np.array([s]), np.zeros(1, np.int32), np.ones(1), np.zeros(1))
    elif abs(total - 1.0) > SUM_ATOL:
        raise ValueError(f"the probabilities of {where} must sum to 1, got sum {total:.6g}")
    keys = sorted(acc)
    nxt = np.array([k[0] for k in keys], np.int64)
    events = np.zeros(len(keys), np.int32)
    for j in range(1, len(keys)):
        if nxt[j] == nxt[j - 1]:
            events[j] = events[j - 1] + 1
            if events[j] >= MAX_EVENTS:
                raise ValueError(
                    f"{where} gives next state {nxt[j]} more than {MAX_EVENTS} different "
                    "rewards; at most 4 are supported"
                )
    prob = np.array([acc[k] for k in keys])
    return nxt, events, prob, np.array([k[1] for k in keys])
