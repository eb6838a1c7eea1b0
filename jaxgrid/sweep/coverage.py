"""Coverage of the adaptive ``until_halfwidth`` rule under optional stopping, by simulation.

:func:`simulate_coverage` draws synthetic per-seed statistics with known means, runs them
through the real decision code (:func:`jaxgrid.sweep.replay.replay_rounds`, as
:func:`jaxgrid.sweep.adaptive.run_adaptive` does, no training) and counts how often the
final confidence sequences miss, beside the usual practice of checking a Student-t
interval after every round.  Its command line is ``python -m jaxgrid.sweep.simulate``.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from jaxgrid.sweep.bounds import per_setting_bounds
from jaxgrid.sweep.replay import replay_rounds
from jaxgrid.sweep.rule import check_rule, setting_level
from jaxgrid.validation import check_int, check_level


@dataclasses.dataclass
class Coverage:
    """What :func:`simulate_coverage` measured over ``runs`` simulated adaptive runs.

    ``cs_miss`` / ``naive_miss``: fraction of runs whose final interval missed the true
    mean of at least one setting (the rule's confidence sequences / the naive peeked
    t-interval); ``cs_seeds`` / ``naive_seeds``: mean seeds per setting used;
    ``cs_reached`` / ``naive_reached``: fraction of runs where every setting reached the
    half-width before the budget.  The counts are ``cs_misses`` and ``naive_misses``.
    """

    runs: int
    level: float
    halfwidth: float
    round_seeds: int
    max_seeds: int
    cs_misses: int
    naive_misses: int
    cs_seeds: float
    naive_seeds: float
    cs_reached: float
    naive_reached: float

    @property
    def cs_miss(self) -> float:
        return self.cs_misses / self.runs

    @property
    def naive_miss(self) -> float:
        return self.naive_misses / self.runs

    def __str__(self) -> str:
        a = 1.0 - self.level
        return "\n".join([
            f"{self.runs} simulated runs of 'add rounds of {self.round_seeds} seeds until "
            f"the interval is narrower than +/-{self.halfwidth:g}' (budget "
            f"{self.max_seeds} seeds, confidence {self.level:g}, alpha = {a:g})",
            f"  {'procedure':<38}{'miscoverage':>12}{'mean seeds':>12}{'reached H':>11}",
            f"  {'confidence sequence (decide_round)':<38}{self.cs_miss:>12.4f}"
            f"{self.cs_seeds:>12.1f}{self.cs_reached:>11.1%}",
            f"  {'t-interval checked after each round':<38}{self.naive_miss:>12.4f}"
            f"{self.naive_seeds:>12.1f}{self.naive_reached:>11.1%}",
        ])


def rare_failure_sample(rng: np.random.Generator, n: int, failure: float = 0.08,
                        low: float = 0.9) -> np.ndarray:
    """Synthetic per-seed statistics in [0, 1] like final returns of a learner that
    usually learns and sometimes fails: 0 with probability ``failure``, else
    ``low + (1 - low) Beta(2, 2)``.  The mean is ``(1 - failure) (1 + low) / 2``."""
    fail = rng.random(n) < failure
    return np.where(fail, 0.0, low + (1.0 - low) * rng.beta(2.0, 2.0, n))


def _naive_halfwidth_stop(x: np.ndarray, mu: float, level: float, halfwidth: float,
                          round_seeds: int, max_seeds: int) -> tuple[bool, int, bool]:
    """The t-interval checked after each round, stopped once narrower than ``halfwidth``:
    (missed ``mu`` at the stop, seeds used, reached the half-width)."""
    from scipy import stats as sst

    looks = np.arange(round_seeds, max_seeds + 1, round_seeds)
    if looks[-1] != max_seeds:
        looks = np.append(looks, max_seeds)
    s1 = np.cumsum(x)[looks - 1]
    s2 = np.cumsum(x * x)[looks - 1]
    mean = s1 / looks
    var = np.maximum(s2 - looks * mean**2, 0.0) / np.maximum(looks - 1, 1)
    t = sst.t.ppf(0.5 + level / 2.0, np.maximum(looks - 1, 1))
    half = np.where(looks > 1, t * np.sqrt(var / looks), np.inf)
    narrow = half <= halfwidth
    k = int(np.argmax(narrow)) if narrow.any() else len(looks) - 1
    return bool(abs(mean[k] - mu) > half[k]), int(looks[k]), bool(narrow.any())


def simulate_coverage(
    sample: Any = None,
    means: Any = None,
    *,
    bounds: Any = (0.0, 1.0),
    halfwidth: float = 0.1,
    level: float = 0.9,
    round_seeds: int = 20,
    max_seeds: int = 200,
    runs: int = 1000,
    seed: int = 21,
    method: str = "eb",
) -> Coverage:
    r"""Miscoverage of the adaptive ``until_halfwidth`` rule, and of the naive one, by
    simulation on synthetic per-seed data with known means (no training).

    Each run draws every setting's per-seed statistics for the whole budget
    (``sample(rng, max_seeds)`` returns a ``[K, max_seeds]`` array, or ``[max_seeds]`` for
    one setting; the default is :func:`rare_failure_sample`, mean ``means``), then

    * feeds them to :func:`~jaxgrid.sweep.rule.decide_round` round by round exactly as
      :func:`~jaxgrid.sweep.adaptive.run_adaptive` does (rounds of ``round_seeds`` seeds
      for the settings still active; the budget closes the rest) and records whether a
      final confidence sequence misses its true mean (guaranteed at most
      :math:`\alpha = 1 -` ``level`` of the runs);
    * on the same data, checks each setting's Student-t interval (at the same per-setting
      level) after every round and stops it once narrower than ``halfwidth``: the usual
      practice, whose fixed-n coverage no longer holds.
    """
    if sample is None:
        sample = rare_failure_sample
        if means is None:
            means = [(1 - 0.08) * (1 + 0.9) / 2]
    if means is None:
        raise ValueError("give the true means of the settings sampled by sample()")
    mu = np.atleast_1d(np.asarray(means, np.float64))
    K = mu.size
    level = check_level("level", level)
    rule, h = check_rule(halfwidth, None)
    round_seeds = check_int("round_seeds", round_seeds, minimum=1)
    max_seeds = check_int("max_seeds", max_seeds, minimum=1)
    runs = check_int("runs", runs, minimum=1)
    b = per_setting_bounds(bounds, K)
    one = setting_level(level, K)
    rng = np.random.default_rng(seed)
    cs_misses = naive_misses = 0
    cs_seeds = naive_seeds = 0.0
    cs_reached = naive_reached = 0
    for _ in range(runs):
        x = np.asarray(sample(rng, max_seeds), np.float64).reshape(K, max_seeds)
        # the rule, through the decision code, as run_adaptive feeds it
        stats, status, history, _ = replay_rounds(
            x, rule=rule, level=level, bounds=b, round_seeds=round_seeds, halfwidth=h,
            method=method)
        lo, hi = np.asarray(history[-1]["lo"]), np.asarray(history[-1]["hi"])
        cs_misses += bool(((mu < lo) | (mu > hi)).any())
        cs_seeds += np.mean([len(s) for s in stats])
        cs_reached += all(s.startswith("halfwidth") for s in status)
        # the naive procedure on the same data
        out = [_naive_halfwidth_stop(x[i], mu[i], one, h, round_seeds, max_seeds)
               for i in range(K)]
        naive_misses += any(o[0] for o in out)
        naive_seeds += np.mean([o[1] for o in out])
        naive_reached += all(o[2] for o in out)
    return Coverage(runs=runs, level=level, halfwidth=h, round_seeds=round_seeds,
                    max_seeds=max_seeds, cs_misses=cs_misses, naive_misses=naive_misses,
                    cs_seeds=cs_seeds / runs, naive_seeds=naive_seeds / runs,
                    cs_reached=cs_reached / runs, naive_reached=naive_reached / runs)
