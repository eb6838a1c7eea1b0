r"""Seeds until decided: sweeps that add seeds in rounds and stop on a stated guarantee.

:func:`run_adaptive` trains a sweep in *rounds* of seeds.  After each round it computes
each seed's statistic (by default its mean return over the last ``last`` episodes),
updates anytime-valid confidence sequences (:func:`jaxgrid.stats.confidence_sequence`,
:func:`jaxgrid.stats.paired_difference_cs`), and decides which settings go on:

* ``until_halfwidth=H``: a setting stops once its confidence sequence is narrower than
  :math:`\pm H`;
* ``decide='best'``: a setting stops (is *eliminated*) once its paired-difference sequence
  against any other surviving setting excludes 0 in that setting's favour, until one
  setting is left;
* ``decide='ranking'``: a setting stops once it is separated from every other setting;

always within ``max_seeds`` seeds per setting.  Confidence sequences stay valid at a
stopping time chosen from the data, so the intervals and decisions at the end carry their
level although the run looked after every round (a fixed-n t-interval does not).

Why the numbers do not change: seed ``i`` of a setting depends only on
``(seed, setting, i)`` (its key is ``fold_in(PRNGKey(seed), i)``), so round ``k`` trains
``first_seed = k * round_seeds`` onwards and the per-seed data of an adaptive run are
bitwise those of one :func:`jaxgrid.train` call with the same seeds.  Settings are paired
by seed (common random numbers), which is what makes paired differences narrow.

With ``out_dir`` the state (every finished round's per-seed statistics and decisions) is
written to ``out_dir/adaptive.json`` after each round, atomically; rerunning the same call
reads it back and continues after the last finished round.

This module is the run loop; the parts it runs have a module each, their names importable
from here too: the bounds on a seed's statistic (:mod:`jaxgrid.sweep.bounds`), the
decision between rounds (:mod:`jaxgrid.sweep.rule`), the state file and
:class:`AdaptiveResult` (:mod:`jaxgrid.sweep.state`), the rule replayed on statistics at
hand (:mod:`jaxgrid.sweep.replay`) and its coverage by simulation
(:mod:`jaxgrid.sweep.coverage`, command line :mod:`jaxgrid.sweep.simulate`).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from jaxgrid import config
from jaxgrid.envs.base import require_one_model
from jaxgrid.report.adaptive import adaptive_table, write_figure
from jaxgrid.report.reference import policy_returns
from jaxgrid.sweep.bounds import check_within, setting_params, statistic_bounds

# the parts of an adaptive run, re-exported (they were defined here before they had modules)
from jaxgrid.sweep.bounds import environment_bounds as environment_bounds
from jaxgrid.sweep.bounds import greedy_bounds as greedy_bounds
from jaxgrid.sweep.coverage import Coverage as Coverage
from jaxgrid.sweep.coverage import rare_failure_sample as rare_failure_sample
from jaxgrid.sweep.coverage import simulate_coverage as simulate_coverage
from jaxgrid.sweep.replay import replay_adaptive as replay_adaptive
from jaxgrid.sweep.replay import replay_rounds as replay_rounds
from jaxgrid.sweep.rule import ACTIVE as ACTIVE
from jaxgrid.sweep.rule import DECIDE as DECIDE
from jaxgrid.sweep.rule import check_rule as check_rule
from jaxgrid.sweep.rule import decide_round as decide_round
from jaxgrid.sweep.rule import guarantee_text as guarantee_text
from jaxgrid.sweep.rule import pair_level as pair_level
from jaxgrid.sweep.rule import setting_level as setting_level
from jaxgrid.sweep.state import FORMAT as FORMAT
from jaxgrid.sweep.state import STATE as STATE
from jaxgrid.sweep.state import AdaptiveResult as AdaptiveResult
from jaxgrid.sweep.state import initial_state as initial_state
from jaxgrid.sweep.state import jsonable as jsonable
from jaxgrid.sweep.state import read_state as read_state
from jaxgrid.sweep.state import result_from_state as result_from_state
from jaxgrid.sweep.state import write_state as write_state
from jaxgrid.training import Plan, train
from jaxgrid.validation import check_int, check_level

#: The statistics a seed can be judged by (``statistic=``).
STATISTICS = ("final_return", "greedy_value")
#: The confidence sequences (``method=``, see :func:`jaxgrid.stats.confidence_sequence`).
METHODS = ("eb", "betting")


def _default_round(plan: Any, K: int, max_seeds: int) -> int:
    """Seeds per round: enough to fill one block of lanes per device over the settings,
    at least 10, as many as one compiled call holds within ``memory_budget`` at most."""
    budget = plan.settings.get("memory_budget") or config.BY_NAME["memory_budget"].default
    fit = max(1, int(budget) // max(1, plan.lane_bytes) // K)
    return max(1, min(max_seeds, fit, max(10, -(-plan.lane_unit // K))))


def _subset_settings(plan: Any, settings: dict[str, Any], keep: list[int]) -> dict[str, Any]:
    """``settings`` restricted to the smallest sub-grid holding the settings ``keep``
    (per swept axis, the values some kept setting uses; each axis stays a list)."""
    axes, shape = plan.grid.axes, plan.grid.shape
    if not axes:
        return dict(settings)
    combos = np.array(np.unravel_index(np.asarray(keep), shape)).T.reshape(-1, len(axes))
    out = dict(settings)
    env_params = dict(settings.get("env_params") or {})
    for j, name in enumerate(axes):
        idx = sorted(set(int(v) for v in combos[:, j]))
        if name in env_params:
            env_params[name] = [list(env_params[name])[i] for i in idx]
        else:
            out[name] = [list(settings[name])[i] for i in idx]
    if env_params:
        out["env_params"] = env_params
    return out


def _sub_index(plan: Any, keep: list[int]) -> tuple[tuple[int, ...], np.ndarray]:
    """Shape of the sub-grid of :func:`_subset_settings` and the flat index in it of each
    setting of ``keep``."""
    axes, shape = plan.grid.axes, plan.grid.shape
    if not axes:
        return (), np.zeros(len(keep), np.int64)
    combos = np.array(np.unravel_index(np.asarray(keep), shape)).T.reshape(-1, len(axes))
    per_axis = [sorted(set(int(v) for v in combos[:, j])) for j in range(len(axes))]
    sub_shape = tuple(len(v) for v in per_axis)
    local = np.array([[per_axis[j].index(int(c)) for j, c in enumerate(row)]
                      for row in combos]).reshape(-1, len(axes))
    return sub_shape, np.ravel_multi_index(tuple(local.T), sub_shape)


def seed_statistics(result: Any, last: int) -> np.ndarray:
    """Each seed's mean return over its last ``last`` episodes: ``[*grid, n_seeds]``
    (float64; a :class:`~jaxgrid.lazy.LazyResult` is read block by block of seeds)."""
    if not hasattr(result, "returns") and hasattr(result, "blocks"):
        out = np.empty((int(np.prod(result.sweep_shape, dtype=np.int64)), result.n_seeds))
        for block in result.blocks(variables=("returns",)):
            r = np.asarray(block.arrays["returns"])
            out[:, block.lo:block.hi] = r[..., -last:].astype(np.float64).mean(axis=-1)
        return out.reshape(*result.sweep_shape, result.n_seeds)
    returns = np.asarray(result.returns)
    return returns[..., -last:].astype(np.float64).mean(axis=-1)


def greedy_statistics(result: Any, plan: Any, keep: list[int]) -> np.ndarray:
    """Each seed's exact expected return (undiscounted, within ``max_steps``, from the
    start distribution) of its final greedy policy, for the settings ``keep`` of ``plan``
    whose sub-grid ``result`` is: ``[len(keep), n_seeds]``
    (:func:`jaxgrid.report.reference.policy_returns`)."""
    _, flat = _sub_index(plan, keep)
    n, S = result.n_seeds, plan.env.n_states
    policies = np.asarray(result.greedy_policy()).reshape(-1, n, S)[flat]
    out = np.empty((len(keep), n))
    for row, i in enumerate(keep):
        model = plan.env.model(setting_params(plan, i))
        unique, inverse = np.unique(policies[row], axis=0, return_inverse=True)
        out[row] = policy_returns(model, unique, 1.0, plan.max_steps)[inverse.reshape(-1)]
    return out


def _train_round(env: Any, plan: Any, settings: dict[str, Any], keep: list[int],
                 first: int, n: int, last: int, progress: Any,
                 statistic: str = "final_return") -> np.ndarray:
    """Train seeds ``first .. first + n - 1`` of the settings ``keep``; ``[len(keep), n]``."""
    sub = _subset_settings(plan, settings, keep)
    result = train(env, **sub, first_seed=first, n_seeds=n, progress=progress)
    if statistic == "greedy_value":
        return greedy_statistics(result, plan, keep)
    sub_shape, flat = _sub_index(plan, keep)
    values = seed_statistics(result, last).reshape(-1, n)
    return values[flat]


def _adaptive_plan(env: Any, train_settings: dict[str, Any], rule: str, last: int) -> Any:
    """The sweep's :class:`~jaxgrid.training.Plan`, after the checks only an adaptive run
    needs (the rounds choose the seeds; per-lane tables cannot follow them)."""
    for name in ("n_seeds", "first_seed"):
        if name in train_settings:
            raise ValueError(f"{name} is chosen by the rounds of an adaptive run; give "
                             "max_seeds (and round_seeds) instead")
    if np.ndim(train_settings.get("q_init", 0.0)) > 2:
        raise ValueError("q_init with one table per lane cannot be used in an adaptive run "
                         "(the lanes change between rounds); give one value or one table")
    plan = Plan(env, **train_settings, n_seeds=1)
    require_one_model(plan.env, "an adaptive run")  # its bounds come from one model
    if last > plan.n_episodes:
        raise ValueError(f"last={last} exceeds n_episodes={plan.n_episodes}")
    if rule != "halfwidth" and plan.grid.n_settings < 2:
        raise ValueError(f"decide={rule!r} needs at least two settings; the sweep has one "
                         "(sweep a setting, e.g. env_params={'p_success': [0.6, 0.9]})")
    return plan


def _check_round(plan: Any, K: int, max_seeds: int, round_seeds: int | None) -> int:
    """Seeds per round: given, or the default (:func:`_default_round`), within the budget."""
    if round_seeds is None:
        round_seeds = _default_round(plan, K, max_seeds)
    round_seeds = check_int("round_seeds", round_seeds, minimum=1)
    if max_seeds < round_seeds:
        raise ValueError(f"max_seeds={max_seeds} is smaller than one round of "
                         f"round_seeds={round_seeds}; raise max_seeds or lower round_seeds")
    if plan.first_seed + max_seeds > 2**32:
        raise ValueError("max_seeds must be below 2**32")
    return round_seeds


def run_adaptive(
    env: Any,
    out_dir: str | os.PathLike | None = None,
    *,
    until_halfwidth: float | None = None,
    decide: str | None = None,
    max_seeds: int,
    round_seeds: int | None = None,
    level: float = 0.95,
    last: int = 100,
    bounds: tuple[float, float] | None = None,
    method: str = "eb",
    statistic: str = "final_return",
    progress: bool = True,
    **train_settings: Any,
) -> AdaptiveResult:
    r"""Train a sweep in rounds of seeds until a stopping rule decides, or the budget ends.

    Exactly one rule: ``until_halfwidth=H`` (every setting's confidence sequence narrower
    than :math:`\pm H`), ``decide='best'`` (eliminate a setting once its paired-difference
    sequence against any surviving setting excludes 0 in the survivor's favour, until one
    is left) or
    ``decide='ranking'`` (until every pair is separated).  Every setting trains at most
    ``max_seeds`` seeds.  See the module docstring for why the numbers do not change.

    Each round trains seeds ``n .. n + round_seeds - 1`` of the settings still undecided,
    with :func:`jaxgrid.train` (``first_seed=n``).  Only those settings are trained: the
    sub-grid of the swept values they use is passed to ``train`` (``train`` takes a list of
    values per axis), and settings of that sub-grid that are already decided are dropped.
    With one swept axis this is exactly the undecided settings; across several axes some
    decided settings may be trained again when the undecided ones do not form a
    sub-grid, which costs time, never numbers (each setting's seeds are the same in any
    sub-grid), and is still far cheaper than training the full grid every round.

    The statistic of a seed is its mean return over the last ``last`` episodes; it must lie
    in known bounds, derived from the environment (reward range over its exact outcomes x
    ``max_steps``, see :func:`environment_bounds`) or given as ``bounds=(lo, hi)``.  A seed
    outside them is an error naming the seed.  Decisions are taken between rounds only.

    Parameters
    ----------
    env : Environment or str
        As in :func:`jaxgrid.train`.
    out_dir : path, optional
        Folder for ``adaptive.json``, written atomically after every round; a rerun with
        the same arguments resumes after the last finished round (other arguments: error).
    until_halfwidth : float, optional
        Target half-width :math:`H > 0` on the statistic's scale.
    decide : {'best', 'ranking'}, optional
    max_seeds : int
        Budget of seeds per setting, at least one round.
    round_seeds : int, optional
        Seeds per round (default: enough to fill one block of lanes per device over the
        settings, at least 10, within ``memory_budget``).
    level : float
        Confidence :math:`1 - \alpha` of the guarantee, in (0, 1).
    last : int
        Episodes averaged per seed (the final episodes), at most ``n_episodes``.
    bounds : (float, float) or array_like [K, 2], optional
        Range of every seed's statistic (one pair, or one per setting of the flattened
        grid), when the environment does not give one.
    method : {'eb', 'betting'}
        Confidence sequence (see :func:`jaxgrid.stats.confidence_sequence`).
    statistic : {'final_return', 'greedy_value'}
        A seed's statistic: its mean return over the last ``last`` episodes, or the exact
        expected return of its final greedy policy from the start distribution (where
        the environment has an exact model; free of sampling and exploration noise), with
        bounds from the lowest return to the optimum (:func:`greedy_bounds`).
    progress : bool
        Print one line per round on stderr (and ``train``'s progress bar).
    **train_settings
        The sweep, as for :func:`jaxgrid.train` (not ``n_seeds`` or ``first_seed``).

    Returns
    -------
    AdaptiveResult
    """
    rule, halfwidth = check_rule(until_halfwidth, decide)
    level = check_level("level", level)
    max_seeds = check_int("max_seeds", max_seeds, minimum=1)
    last = check_int("last", last, minimum=1)
    _check_choices(method, statistic)
    plan = _adaptive_plan(env, train_settings, rule, last)
    round_seeds = _check_round(plan, plan.grid.n_settings, max_seeds, round_seeds)
    b = statistic_bounds(plan, statistic, bounds)
    arguments = {
        "config": plan.config, "rule": rule, "halfwidth": halfwidth, "max_seeds": max_seeds,
        "round_seeds": round_seeds, "level": level, "last": last, "bounds": b,
        "method": method}
    if statistic != "final_return":  # older state files have no such key
        arguments["statistic"] = statistic
    path = Path(out_dir) / STATE if out_dir is not None else None
    state = initial_state(path, jsonable(arguments), plan)
    say = (lambda m: print(f"jaxgrid adaptive: {m}", file=sys.stderr)) if progress else \
        (lambda m: None)
    while any(s == ACTIVE for s in state["status"]):
        _round(env, plan, train_settings, state, {**arguments, "statistic": statistic},
               path, progress, say)
    return result_from_state(state, plan)


def _check_choices(method: Any, statistic: Any) -> None:
    """``method`` one of :data:`METHODS`, ``statistic`` one of :data:`STATISTICS`."""
    if method not in METHODS:
        raise ValueError(f"method must be 'eb' or 'betting', got method={method!r}")
    if statistic not in STATISTICS:
        raise ValueError(f"statistic must be 'final_return' or 'greedy_value', got "
                         f"statistic={statistic!r}")


def _round(env: Any, plan: Any, train_settings: dict[str, Any], state: dict[str, Any],
           args: dict[str, Any], path: Path | None, progress: bool,
           say: Callable[[str], None]) -> None:
    """One round: train the next seeds of the undecided settings, check their statistics
    against the bounds, decide (:func:`~jaxgrid.sweep.rule.decide_round`), record the
    round in ``state`` (in place) and write it to ``path``."""
    stats, status, b = state["stats"], state["status"], args["bounds"]
    keep = [i for i in range(len(status)) if status[i] == ACTIVE]
    first = len(stats[keep[0]])  # every undecided setting has trained as many seeds
    n = min(args["round_seeds"], args["max_seeds"] - first)
    k = len(state["history"]) + 1
    statistic = args["statistic"]
    values = _train_round(env, plan, train_settings, keep, plan.first_seed + first, n,
                          args["last"], None if progress else False, statistic)
    check_within(values, b[keep], [plan.grid.describe(i) for i in keep], first=first,
                 statistic="statistic" if statistic == "final_return" else "greedy value")
    for row, i in enumerate(keep):
        stats[i].extend(float(v) for v in values[row])
    status, record = decide_round(
        [np.asarray(s) for s in stats], status, rule=args["rule"], level=args["level"],
        bounds=b, round_index=k, max_seeds=args["max_seeds"], halfwidth=args["halfwidth"],
        separated=state["separated"], method=args["method"])
    state["history"].append(record)
    state["status"] = status
    if path is not None:
        write_state(path, state)
    undecided = sum(s == ACTIVE for s in status)
    say(f"round {k}: seeds {first}..{first + n - 1} of {len(keep)} setting(s); "
        f"{undecided} undecided")


def report_folder(folder: str | os.PathLike, *, figures: bool = False) -> str:
    """:func:`~jaxgrid.report.adaptive.adaptive_table` of the adaptive run whose state is
    in ``folder``; with ``figures``, also writes ``folder/figures/final_performance.png``
    (:func:`~jaxgrid.report.adaptive.sequences_figure`) and says so."""
    result = result_from_state(read_state(folder))
    text = adaptive_table(result)
    if figures:
        text += f"\nwrote {write_figure(result, Path(folder) / 'figures')}"
    return text
