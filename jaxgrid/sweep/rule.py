r"""The decision between rounds of an adaptive sweep: pure, on per-seed statistics.

:func:`decide_round` takes every setting's per-seed statistics so far and decides which
settings stop, by one of three rules (:func:`check_rule`):

* ``'halfwidth'``: a setting stops once its confidence sequence is narrower than
  :math:`\pm H`;
* ``'best'``: a setting is eliminated once its paired-difference sequence against any
  other surviving setting excludes 0 in that setting's favour, until one is left;
* ``'ranking'``: a setting stops once it is separated from every other setting.

The levels are Bonferroni-corrected (:func:`setting_level`, :func:`pair_level`) so that
the guarantee of :func:`guarantee_text` holds over all settings at once.  Nothing here
trains: :func:`jaxgrid.sweep.adaptive.run_adaptive` feeds it the rounds it trains,
:mod:`jaxgrid.sweep.replay` the rounds of statistics already at hand.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from jaxgrid.stats.sequences import CS, confidence_sequence, paired_difference_cs

#: Status of a setting that is still trained.
ACTIVE = "active"
#: The rules of ``decide=...``.
DECIDE = ("best", "ranking")


def check_rule(until_halfwidth: Any, decide: Any) -> tuple[str, float | None]:
    """The rule (``'halfwidth'``, ``'best'`` or ``'ranking'``) and its half-width, from
    exactly one of ``until_halfwidth=H`` (finite, > 0) and ``decide``."""
    if (until_halfwidth is None) == (decide is None):
        raise ValueError("give exactly one stopping rule: until_halfwidth=H or "
                         f"decide='best'/'ranking' (got until_halfwidth={until_halfwidth!r}, "
                         f"decide={decide!r})")
    if decide is not None:
        if decide not in DECIDE:
            raise ValueError(f"decide must be 'best' or 'ranking', got decide={decide!r}")
        return str(decide), None
    try:
        h = float(until_halfwidth)
    except (TypeError, ValueError):
        h = math.nan
    if isinstance(until_halfwidth, bool) or not (math.isfinite(h) and h > 0):
        raise ValueError(f"until_halfwidth must be a finite number > 0, got "
                         f"until_halfwidth={until_halfwidth!r}")
    return "halfwidth", h


def setting_level(level: float, K: int) -> float:
    """Level of each setting's sequence, so that all ``K`` cover at once (Bonferroni)."""
    return 1.0 - (1.0 - level) / K


def pair_level(rule: str, level: float, K: int) -> float:
    """Level of each paired-difference sequence: ``best`` compares the true best with at
    most ``K - 1`` others, ``ranking`` needs every one of the ``K (K - 1) / 2`` pairs."""
    pairs = K - 1 if rule == "best" else K * (K - 1) // 2
    return 1.0 - (1.0 - level) / max(1, pairs)


def _pair_cs(stats: list[np.ndarray], bounds: np.ndarray, i: int, j: int, level: float,
             method: str) -> CS:
    """The paired-difference sequence of ``mean_i - mean_j`` (same seeds), over the range
    that holds both settings' bounds."""
    lo = min(bounds[i, 0], bounds[j, 0])
    hi = max(bounds[i, 1], bounds[j, 1])
    return paired_difference_cs(stats[i], stats[j], lo, hi, level=level, method=method)


def _stop_narrow(cs: list[CS], active: list[int], status: list[str], halfwidth: float,
                 done: str) -> None:
    """``halfwidth``: stop every active setting whose sequence is within ``+/-halfwidth``."""
    for i in active:
        if (cs[i].hi - cs[i].lo) / 2.0 <= halfwidth:
            status[i] = f"halfwidth reached {done}"


def _eliminate(stats: list[np.ndarray], cs: list[CS], active: list[int], status: list[str],
               record: dict[str, Any], bounds: np.ndarray, level: float, method: str,
               done: str) -> None:
    """``best``: compare every pair of survivors and eliminate each setting that one of them
    beats; the last one left is ``'best'``.  The leader is the highest mean (ties: the
    lowest index); ``record['difference']`` holds its intervals against the others."""
    leader = max(active, key=lambda i: (cs[i].estimate, -i))
    record["leader"] = leader
    record["difference"] = {}
    beaten: dict[int, int] = {}
    # every pair of survivors: a setting goes once any survivor beats it (the
    # sequence of each pair is one sequence whichever way round it is computed)
    for a, i in enumerate(active):
        for j in active[a + 1:]:
            d = _pair_cs(stats, bounds, i, j, level, method)
            if i == leader or j == leader:
                other, sign = (j, 1.0) if i == leader else (i, -1.0)
                lo_d, hi_d = sorted((sign * float(d.lo), sign * float(d.hi)))
                record["difference"][str(other)] = [lo_d, hi_d]
            if d.lo > 0:
                beaten.setdefault(j, i)
            elif d.hi < 0:
                beaten.setdefault(i, j)
    if len(beaten) < len(active):  # never all at once (only under miscoverage)
        for i in sorted(beaten):
            status[i] = f"eliminated {done}"
        record["eliminated_by"] = {str(i): j for i, j in sorted(beaten.items())}
    if sum(s == ACTIVE for s in status) == 1:
        status[next(i for i in active if status[i] == ACTIVE)] = "best"


def _separate(stats: list[np.ndarray], active: list[int], status: list[str],
              record: dict[str, Any], bounds: np.ndarray, level: float, method: str,
              sep: dict[str, int], done: str) -> None:
    """``ranking``: record every newly separated pair of active settings in ``sep`` (both
    ways round, with the sign of the difference) and rank each setting separated from all
    others (rank 1 + the number of settings above it)."""
    K = len(stats)
    for a, i in enumerate(active):
        for j in active[a + 1:]:
            if f"{i},{j}" in sep:
                continue
            d = _pair_cs(stats, bounds, i, j, level, method)
            if d.lo > 0 or d.hi < 0:
                sign = 1 if d.lo > 0 else -1
                sep[f"{i},{j}"], sep[f"{j},{i}"] = sign, -sign
    for i in active:
        if all(f"{i},{j}" in sep for j in range(K) if j != i):
            rank = 1 + sum(sep[f"{i},{j}"] < 0 for j in range(K) if j != i)
            status[i] = f"ranked {rank} of {K} {done}"
    record["separated"] = sorted(k for k, v in sep.items() if v > 0)


def decide_round(
    stats: list[np.ndarray],
    status: list[str],
    *,
    rule: str,
    level: float,
    bounds: np.ndarray,
    round_index: int,
    max_seeds: int,
    halfwidth: float | None = None,
    separated: dict[str, int] | None = None,
    method: str = "eb",
    lower_is_better: bool = False,
) -> tuple[list[str], dict[str, Any]]:
    """One decision between rounds: the new status of every setting and the round's record.

    ``stats[i]`` holds setting ``i``'s per-seed statistics so far (every setting still
    ``'active'`` has the same number), ``status[i]`` is ``'active'`` or its final decision.
    ``separated`` (``ranking`` only, updated in place) maps ``"i,j"`` to the sign of the
    difference ``mean_i - mean_j`` of every pair whose sequence has excluded 0.

    ``best``: every pair of active settings is compared (paired-difference sequences at
    :func:`pair_level`), and a setting is eliminated once any of them excludes 0 against
    it (``record['eliminated_by']`` names which); ``record['difference']`` holds the
    leader's (highest mean) intervals against the others.  The true best can only go if
    one of its ``K - 1`` sequences misses, hence the guarantee of :func:`guarantee_text`.
    A setting still active after ``max_seeds`` seeds ends as ``'budget exhausted'``.

    ``lower_is_better`` (an error, a cost): ``best`` and ``ranking`` order the settings by
    their lowest means instead; they then run on the negated statistics, so
    ``record['difference']`` holds how much lower the leader's mean is than each other's.
    """
    K = len(stats)
    status = list(status)
    lvl_one = setting_level(level, K)
    cs = [confidence_sequence(s, bounds[i, 0], bounds[i, 1], level=lvl_one, method=method)
          for i, s in enumerate(stats)]
    active = [i for i in range(K) if status[i] == ACTIVE]
    record: dict[str, Any] = {
        "round": round_index, "trained": active,
        "seeds": [int(len(s)) for s in stats],
        "estimate": [float(c.estimate) for c in cs],
        "lo": [float(c.lo) for c in cs], "hi": [float(c.hi) for c in cs],
    }
    done = f"after round {round_index}"
    lvl_pair = pair_level(rule, level, K)
    if lower_is_better:  # the same rules on -x: the lowest mean leads
        stats = [-s for s in stats]
        cs = [c._replace(estimate=-c.estimate, lo=-c.hi, hi=-c.lo) for c in cs]
        bounds = -np.asarray(bounds)[:, ::-1]
    if rule == "halfwidth":
        _stop_narrow(cs, active, status, halfwidth, done)
    elif rule == "best" and active:
        _eliminate(stats, cs, active, status, record, bounds, lvl_pair, method, done)
    elif rule == "ranking" and active:
        sep = {} if separated is None else separated
        _separate(stats, active, status, record, bounds, lvl_pair, method, sep, done)
    for i in range(K):
        if status[i] == ACTIVE and len(stats[i]) >= max_seeds:
            status[i] = "budget exhausted"
    record["status"] = list(status)
    return status, record


def guarantee_text(rule: str, level: float, K: int, halfwidth: float | None,
                   statistic: str, lower_is_better: bool = False) -> str:
    """The guarantee of an adaptive run, in words (``lower_is_better``: the best setting
    is the one of the lowest true mean)."""
    a = 1.0 - level
    sim = (f"with probability at least {level:g}, every setting's true mean {statistic} "
           f"lies in its final interval at once (anytime-valid confidence sequences, "
           f"each at level 1 - {a:g}/{K} = {setting_level(level, K):.6g}), whatever the "
           "data-dependent stopping")
    if rule == "halfwidth":
        return (f"Stopped each setting once its interval was narrower than +/-{halfwidth:g}: "
                f"{sim}.")
    pl = pair_level(rule, level, K)
    if rule == "best":
        return (f"Eliminated a setting once its paired-difference sequence against any "
                f"surviving setting (same seeds, level {pl:.6g} each) excluded 0 in the "
                f"survivor's favour: the best setting "
                f"({'lowest' if lower_is_better else 'highest'} true mean {statistic}) can "
                f"only be eliminated if one of its {K - 1} sequences against the others "
                f"misses, so (Bonferroni over those {K - 1}) with probability at least "
                f"{level:g} it is never eliminated, and a setting decided 'best' is the "
                f"best with that probability; separately, {sim}.")
    return (f"Stopped a setting once its paired-difference sequences against every other "
            f"setting (same seeds, level {pl:.6g} each, Bonferroni over the "
            f"{K * (K - 1) // 2} pairs) excluded 0: with probability at least {level:g} "
            f"every separated pair, hence every rank given, is in the right order; "
            f"separately, {sim}.")
