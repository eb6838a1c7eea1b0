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
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from jaxgrid import config
from jaxgrid.report.adaptive import adaptive_table, write_figure
from jaxgrid.report.reference import optimal_returns, policy_returns
from jaxgrid.stats._inputs import _check_level
from jaxgrid.stats.sequences import confidence_sequence, paired_difference_cs
from jaxgrid.training import Plan, train

#: Name of the state file in an adaptive run's folder.
STATE = "adaptive.json"
FORMAT = "jaxgrid-adaptive-1"
DECIDE = ("best", "ranking")
ACTIVE = "active"
STATISTICS = ("final_return", "greedy_value")


@dataclasses.dataclass
class AdaptiveResult:
    """What :func:`run_adaptive` decided, per setting (flattened grid, C order).

    ``labels[i]`` describes setting ``i`` (``coordinates[i]`` as a dict), ``seeds_used[i]``
    the seeds it trained, ``estimate[i]`` the mean of its per-seed statistics and
    ``lo[i], hi[i]`` its confidence sequence at the end (simultaneous over the settings:
    each at level ``1 - (1 - level) / n_settings``), ``decision[i]`` one of ``'best'``,
    ``'eliminated after round k'``, ``'ranked r of K after round k'``,
    ``'halfwidth reached after round k'`` or ``'budget exhausted'``; ``statistics[i]`` its
    per-seed statistics (seed ``0, 1, ...``), ``bounds[i]`` the range they were known to lie
    in.  ``history`` has one record per round; ``guarantee`` says what holds, in words.
    """

    rule: str
    level: float
    axes: tuple[str, ...]
    coordinates: list[dict[str, Any]]
    labels: list[str]
    seeds_used: np.ndarray
    estimate: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    decision: list[str]
    statistics: list[np.ndarray]
    bounds: np.ndarray
    history: list[dict[str, Any]]
    guarantee: str
    max_seeds: int
    round_seeds: int
    statistic: str
    method: str = "eb"

    @property
    def n_settings(self) -> int:
        return len(self.labels)

    @property
    def best(self) -> int | None:
        """Index of the setting decided best (``decide='best'``), else ``None``."""
        return next((i for i, d in enumerate(self.decision) if d == "best"), None)

    @property
    def total_seeds(self) -> int:
        return int(self.seeds_used.sum())

    @property
    def setting_level(self) -> float:
        """Level of each setting's confidence sequence (:func:`setting_level` of ``level``
        over the settings), the level its ``lo, hi`` have."""
        return setting_level(self.level, self.n_settings)


# --------------------------------------------------------------------------------------
# checks and bounds
# --------------------------------------------------------------------------------------


def _check_rule(until_halfwidth: Any, decide: Any) -> tuple[str, float | None]:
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


def _check_count(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {name}={value!r}")
    return int(value)


def _setting_params(plan: Any, index: int) -> Any:
    """The environment's params of one setting of the plan's grid."""
    arrays = plan._settings
    params = plan.env.default_params()
    fields = {n: arrays[n][index] for n in plan.env.param_names() if n in arrays}
    return dataclasses.replace(params, **fields) if fields else params


def environment_bounds(plan: Any) -> np.ndarray:
    r"""Range ``[K, 2]`` of an episode's return, per setting of a :class:`~jaxgrid.training.Plan`.

    From the environment's exact outcomes (:meth:`~jaxgrid.envs.Environment.outcomes`)
    of every non-terminal state and action, with positive probability: a step that does
    not end the episode pays a reward in ``[c_min, c_max]``, one that enters a terminal
    state a reward in ``[t_min, t_max]``.  An episode ends at a terminal state after
    ``k`` steps (``1 <= k <= max_steps``: ``k - 1`` ordinary steps, then a terminating
    one) or is truncated after exactly ``T = max_steps`` ordinary steps, so its return lies
    in

    .. math:: \bigl[\min(T c_{min},\, t_{min} + \min(0, (T-1) c_{min})),\;
       \max(T c_{max},\, t_{max} + \max(0, (T-1) c_{max}))\bigr]

    (each term only where such steps exist).  The mean over episodes of one seed stays in
    the same range.  ``NotImplementedError`` where the environment states no outcomes.
    """
    env, T = plan.env, plan.max_steps
    terminal = np.asarray(env.terminal_mask(), bool)
    out = np.empty((plan.grid.n_settings, 2))
    cache: dict[str, tuple[float, float]] = {}
    for i in range(plan.grid.n_settings):
        params = _setting_params(plan, i)
        key = repr(params)
        if key not in cache:
            steps: list[float] = []
            ends: list[float] = []
            for s in range(env.n_states):
                if terminal[s]:
                    continue
                for a in range(env.n_actions):
                    for p, s2, r in env.outcomes(s, a, params):
                        if p > 0:
                            (ends if terminal[s2] else steps).append(float(r))
            lo, hi = [], []
            if steps:
                lo.append(T * min(steps))
                hi.append(T * max(steps))
            if ends:
                c_min, c_max = (min(steps), max(steps)) if steps else (0.0, 0.0)
                lo.append(min(ends) + min(0.0, (T - 1) * c_min))
                hi.append(max(ends) + max(0.0, (T - 1) * c_max))
            if not lo:
                raise NotImplementedError("the environment has no non-terminal outcomes")
            cache[key] = (min(lo), max(hi))
        out[i] = cache[key]
    return out


def _resolve_bounds(plan: Any, bounds: Any) -> np.ndarray:
    K = plan.grid.n_settings
    if bounds is not None:
        try:
            lo, hi = (float(b) for b in bounds)
        except (TypeError, ValueError):
            raise ValueError(f"bounds must be a pair (lo, hi) of numbers, got {bounds!r}") \
                from None
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(f"bounds must be finite with lo < hi, got bounds={bounds!r}")
        return np.tile([lo, hi], (K, 1))
    try:
        b = environment_bounds(plan)
    except NotImplementedError:
        raise ValueError(
            f"cannot derive bounds on the return from {plan.env!r} (it states no exact "
            "outcomes); give bounds=(lo, hi) on each seed's statistic (--bounds LO,HI)"
        ) from None
    flat = b[:, 1] <= b[:, 0]
    if flat.any():  # a constant return: widen to a proper range around it
        b[flat] += np.array([-1.0, 1.0])
    return b


def _default_round(plan: Any, K: int, max_seeds: int) -> int:
    """Seeds per round: enough to fill one block of lanes per device over the settings,
    at least 10, as many as one compiled call holds within ``memory_budget`` at most."""
    budget = plan.settings.get("memory_budget") or config.BY_NAME["memory_budget"].default
    fit = max(1, int(budget) // max(1, plan.lane_bytes) // K)
    return max(1, min(max_seeds, fit, max(10, -(-plan.lane_unit // K))))


# --------------------------------------------------------------------------------------
# the decision, between rounds (pure: used by run_adaptive and by the simulations)
# --------------------------------------------------------------------------------------


def setting_level(level: float, K: int) -> float:
    """Level of each setting's sequence, so that all ``K`` cover at once (Bonferroni)."""
    return 1.0 - (1.0 - level) / K


def pair_level(rule: str, level: float, K: int) -> float:
    """Level of each paired-difference sequence: ``best`` compares the true best with at
    most ``K - 1`` others, ``ranking`` needs every one of the ``K (K - 1) / 2`` pairs."""
    pairs = K - 1 if rule == "best" else K * (K - 1) // 2
    return 1.0 - (1.0 - level) / max(1, pairs)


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

    def pair(i: int, j: int):
        lo = min(bounds[i, 0], bounds[j, 0])
        hi = max(bounds[i, 1], bounds[j, 1])
        return paired_difference_cs(stats[i], stats[j], lo, hi,
                                    level=pair_level(rule, level, K), method=method)

    if rule == "halfwidth":
        for i in active:
            if (cs[i].hi - cs[i].lo) / 2.0 <= halfwidth:
                status[i] = f"halfwidth reached {done}"
    elif rule == "best" and active:
        leader = max(active, key=lambda i: (cs[i].estimate, -i))
        record["leader"] = leader
        record["difference"] = {}
        beaten: dict[int, int] = {}
        # every pair of survivors: a setting goes once any survivor beats it (the
        # sequence of each pair is one sequence whichever way round it is computed)
        for a, i in enumerate(active):
            for j in active[a + 1:]:
                d = pair(i, j)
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
    elif rule == "ranking" and active:
        sep = {} if separated is None else separated
        for a, i in enumerate(active):
            for j in active[a + 1:]:
                if f"{i},{j}" in sep:
                    continue
                d = pair(i, j)
                if d.lo > 0 or d.hi < 0:
                    sign = 1 if d.lo > 0 else -1
                    sep[f"{i},{j}"], sep[f"{j},{i}"] = sign, -sign
        for i in active:
            if all(f"{i},{j}" in sep for j in range(K) if j != i):
                rank = 1 + sum(sep[f"{i},{j}"] < 0 for j in range(K) if j != i)
                status[i] = f"ranked {rank} of {K} {done}"
        record["separated"] = sorted(k for k, v in sep.items() if v > 0)
    for i in range(K):
        if status[i] == ACTIVE and len(stats[i]) >= max_seeds:
            status[i] = "budget exhausted"
    record["status"] = list(status)
    return status, record


def guarantee_text(rule: str, level: float, K: int, halfwidth: float | None,
                   statistic: str) -> str:
    """The guarantee of an adaptive run, in words."""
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
                f"survivor's favour: the best setting (highest true mean {statistic}) can "
                f"only be eliminated if one of its {K - 1} sequences against the others "
                f"misses, so (Bonferroni over those {K - 1}) with probability at least "
                f"{level:g} it is never eliminated, and a setting decided 'best' is the "
                f"best with that probability; separately, {sim}.")
    return (f"Stopped a setting once its paired-difference sequences against every other "
            f"setting (same seeds, level {pl:.6g} each, Bonferroni over the "
            f"{K * (K - 1) // 2} pairs) excluded 0: with probability at least {level:g} "
            f"every separated pair, hence every rank given, is in the right order; "
            f"separately, {sim}.")


# --------------------------------------------------------------------------------------
# the state file
# --------------------------------------------------------------------------------------


def _write_state(path: Path, state: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".adaptive-", suffix=".json", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(state, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def read_state(out_dir: str | os.PathLike) -> dict[str, Any]:
    """The state of the adaptive run in ``out_dir`` (its ``adaptive.json``)."""
    path = Path(out_dir) / STATE
    with open(path) as f:
        state = json.load(f)
    if state.get("format") != FORMAT:
        raise ValueError(f"{path} is not a jaxgrid adaptive state file (format "
                         f"{state.get('format')!r}, expected {FORMAT!r})")
    return state


def _jsonable(x: Any) -> Any:
    return json.loads(json.dumps(x, default=lambda o: o.tolist() if hasattr(o, "tolist")
                                 else repr(o)))


# --------------------------------------------------------------------------------------
# the run
# --------------------------------------------------------------------------------------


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
        model = plan.env.model(_setting_params(plan, i))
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


def greedy_bounds(plan: Any) -> np.ndarray:
    """Range ``[K, 2]`` of a policy's exact expected return per setting: from the lowest
    return (:func:`environment_bounds`) to the optimum within ``max_steps``
    (:func:`jaxgrid.report.reference.optimal_returns`, a hair above for rounding)."""
    b = environment_bounds(plan)
    params = [_setting_params(plan, i) for i in range(plan.grid.n_settings)]
    best = np.atleast_1d(optimal_returns(plan.env, params, max_steps=plan.max_steps))
    b[:, 1] = np.minimum(b[:, 1], best + 1e-9 * np.maximum(1.0, np.abs(best)))
    return b


def _check_in_bounds(values: np.ndarray, keep: list[int], bounds: np.ndarray, first: int,
                     plan: Any, statistic: str) -> None:
    for row, i in enumerate(keep):
        lo, hi = (float(v) for v in bounds[i])
        bad = np.flatnonzero((values[row] < lo) | (values[row] > hi) | ~np.isfinite(values[row]))
        if bad.size:
            k = int(bad[0])
            raise ValueError(
                f"seed {first + k} of setting {plan.grid.describe(i)} has {statistic} "
                f"{float(values[row, k])!r}, outside the bounds [{lo!r}, {hi!r}]; the "
                "confidence sequences need bounds that hold for every seed: give wider "
                "bounds=(lo, hi)")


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
    round_seeds = _check_count(round_seeds, "round_seeds")
    if max_seeds < round_seeds:
        raise ValueError(f"max_seeds={max_seeds} is smaller than one round of "
                         f"round_seeds={round_seeds}; raise max_seeds or lower round_seeds")
    if plan.first_seed + max_seeds > 2**32:
        raise ValueError("max_seeds must be below 2**32")
    return round_seeds


def _statistic_bounds(plan: Any, statistic: str, bounds: Any) -> np.ndarray:
    """The range of every seed's statistic: given, or from the environment."""
    if statistic != "greedy_value":
        return _resolve_bounds(plan, bounds)
    try:
        plan.env.model(plan.env.default_params())
    except NotImplementedError:
        raise ValueError(f"statistic='greedy_value' needs an exact model; {plan.env!r} "
                         "has none (use statistic='final_return')") from None
    return greedy_bounds(plan) if bounds is None else _resolve_bounds(plan, bounds)


def _initial_state(path: Path | None, arguments: dict[str, Any], plan: Any) -> dict[str, Any]:
    """The state to go on from: the one in ``path`` (a resumed run, which must have the
    same arguments) or a fresh one."""
    if path is None or not path.exists():
        K = plan.grid.n_settings
        return {"format": FORMAT, "arguments": arguments,
                "stats": [[] for _ in range(K)], "status": [ACTIVE] * K,
                "history": [], "separated": {}, "axes": list(plan.grid.axes),
                "coords": _jsonable(plan.grid.coords)}
    state = read_state(path.parent)
    if state["arguments"] != arguments:
        diff = sorted(k for k in set(arguments) | set(state["arguments"])
                      if arguments.get(k) != state["arguments"].get(k))
        raise ValueError(
            f"{path} holds an adaptive run with other arguments (differing: "
            f"{', '.join(diff)}); rerun with the same arguments to resume it, or use "
            "another out_dir")
    return state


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
    bounds : (float, float), optional
        Range of every seed's statistic, when the environment does not give one.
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
    rule, halfwidth = _check_rule(until_halfwidth, decide)
    level = _check_level(level, "level")
    max_seeds = _check_count(max_seeds, "max_seeds")
    last = _check_count(last, "last")
    if method not in ("eb", "betting"):
        raise ValueError(f"method must be 'eb' or 'betting', got method={method!r}")
    if statistic not in STATISTICS:
        raise ValueError(f"statistic must be 'final_return' or 'greedy_value', got "
                         f"statistic={statistic!r}")
    plan = _adaptive_plan(env, train_settings, rule, last)
    K = plan.grid.n_settings
    round_seeds = _check_round(plan, K, max_seeds, round_seeds)
    b = _statistic_bounds(plan, statistic, bounds)
    arguments = {
        "config": plan.config, "rule": rule, "halfwidth": halfwidth, "max_seeds": max_seeds,
        "round_seeds": round_seeds, "level": level, "last": last, "bounds": b,
        "method": method}
    if statistic != "final_return":  # older state files have no such key
        arguments["statistic"] = statistic
    path = Path(out_dir) / STATE if out_dir is not None else None
    state = _initial_state(path, _jsonable(arguments), plan)
    stats = [list(s) for s in state["stats"]]
    status = list(state["status"])
    say = (lambda m: print(f"jaxgrid adaptive: {m}", file=sys.stderr)) if progress else \
        (lambda m: None)
    while any(s == ACTIVE for s in status):  # one round of seeds of the undecided settings
        keep = [i for i in range(K) if status[i] == ACTIVE]
        first = len(stats[keep[0]])
        n = min(round_seeds, max_seeds - first)
        k = len(state["history"]) + 1
        values = _train_round(env, plan, train_settings, keep, plan.first_seed + first, n,
                              last, None if progress else False, statistic)
        _check_in_bounds(values, keep, b, first, plan,
                         "statistic" if statistic == "final_return" else "greedy value")
        for row, i in enumerate(keep):
            stats[i].extend(float(v) for v in values[row])
        status, record = decide_round(
            [np.asarray(s) for s in stats], status, rule=rule, level=level, bounds=b,
            round_index=k, max_seeds=max_seeds, halfwidth=halfwidth,
            separated=state["separated"], method=method)
        state["history"].append(record)
        state["stats"], state["status"] = stats, status
        if path is not None:
            _write_state(path, state)
        undecided = sum(s == ACTIVE for s in status)
        say(f"round {k}: seeds {first}..{first + n - 1} of {len(keep)} setting(s); "
            f"{undecided} undecided")
    return result_from_state(state, plan)


def result_from_state(state: dict[str, Any], plan: Any = None) -> AdaptiveResult:
    """The :class:`AdaptiveResult` of a state (:func:`read_state`); ``plan`` gives the
    settings' labels (without it they come from the recorded configuration)."""
    args = state["arguments"]
    stats = [np.asarray(s, np.float64) for s in state["stats"]]
    K = len(stats)
    if plan is not None:
        axes, coords = tuple(plan.grid.axes), _jsonable(plan.grid.coords)
    else:
        axes, coords = tuple(state["axes"]), state["coords"]
    shape = tuple(len(coords[a]) for a in axes)
    coordinates = []
    for i in range(K):
        combo = np.unravel_index(i, shape) if axes else ()
        coordinates.append({a: coords[a][int(j)] for a, j in zip(axes, combo, strict=True)})
    labels = [", ".join(f"{a}={v}" for a, v in c.items()) or "the only setting"
              for c in coordinates]
    last_record = state["history"][-1] if state["history"] else None
    lo = np.array(last_record["lo"]) if last_record else np.full(K, np.nan)
    hi = np.array(last_record["hi"]) if last_record else np.full(K, np.nan)
    est = np.array(last_record["estimate"]) if last_record else np.full(K, np.nan)
    rule, level = args["rule"], args["level"]
    statistic = (f"final return (a seed's mean over its last {args['last']} episodes)"
                 if args.get("statistic", "final_return") == "final_return" else
                 "greedy value (the exact expected return of a seed's final greedy policy)")
    return AdaptiveResult(
        rule=rule, level=level, axes=axes, coordinates=coordinates, labels=labels,
        seeds_used=np.array([len(s) for s in stats], np.int64), estimate=est, lo=lo, hi=hi,
        decision=list(state["status"]), statistics=stats,
        bounds=np.asarray(args["bounds"], np.float64), history=list(state["history"]),
        guarantee=guarantee_text(rule, level, K, args["halfwidth"], statistic),
        max_seeds=args["max_seeds"], round_seeds=args["round_seeds"], statistic=statistic,
        method=args.get("method", "eb"))


def report_folder(folder: str | os.PathLike, *, figures: bool = False) -> str:
    """:func:`~jaxgrid.report.adaptive.adaptive_table` of the adaptive run whose state is
    in ``folder``; with ``figures``, also writes ``folder/figures/final_performance.png``
    (:func:`~jaxgrid.report.adaptive.sequences_figure`) and says so."""
    result = result_from_state(read_state(folder))
    text = adaptive_table(result)
    if figures:
        text += f"\nwrote {write_figure(result, Path(folder) / 'figures')}"
    return text


# --------------------------------------------------------------------------------------
# simulation of the decision code: coverage under optional stopping
# --------------------------------------------------------------------------------------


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
    """Feed per-seed statistics ``x`` (``[K, n]``, seed order) to :func:`decide_round` in
    rounds of ``round_seeds``, as :func:`run_adaptive` does, with the budget ``n``.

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
    :func:`decide_round`, with the ``n`` seeds as budget.  ``seeds_used`` then says how
    many seeds would have sufficed per setting, and ``decision`` what would have been
    decided.  ``bounds``: ``(lo, hi)`` or ``[K, 2]``; a value outside is an error."""
    rule, h = _check_rule(until_halfwidth, decide)
    level = _check_level(level, "level")
    round_seeds = _check_count(round_seeds, "round_seeds")
    x = np.asarray(x, np.float64)
    if x.ndim != 2 or x.shape[1] < 1:
        raise ValueError(f"x must be [settings, seeds], got shape {x.shape}")
    K, n = x.shape
    if rule != "halfwidth" and K < 2:
        raise ValueError(f"decide={rule!r} needs at least two settings; the sweep has one")
    if n < round_seeds:
        raise ValueError(f"the sweep has {n} seeds, fewer than one round of "
                         f"round_seeds={round_seeds}; lower round_seeds")
    b = np.asarray(bounds, np.float64)
    b = np.tile(b.reshape(2), (K, 1)) if b.size == 2 else b.reshape(K, 2)
    labels = labels or [f"setting {i}" for i in range(K)]
    for i in range(K):
        bad = np.flatnonzero((x[i] < b[i, 0]) | (x[i] > b[i, 1]) | ~np.isfinite(x[i]))
        if bad.size:
            k = int(bad[0])
            raise ValueError(
                f"seed {k} of setting {labels[i]} has {statistic} {float(x[i, k])!r}, "
                f"outside the bounds [{float(b[i, 0])!r}, {float(b[i, 1])!r}]; give wider "
                "bounds")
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

    * feeds them to :func:`decide_round` round by round exactly as :func:`run_adaptive`
      does (rounds of ``round_seeds`` seeds for the settings still active; the budget
      closes the rest) and records whether a final confidence sequence misses its true
      mean (guaranteed at most :math:`\alpha = 1 -` ``level`` of the runs);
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
    level = _check_level(level, "level")
    rule, h = _check_rule(halfwidth, None)
    round_seeds = _check_count(round_seeds, "round_seeds")
    max_seeds = _check_count(max_seeds, "max_seeds")
    runs = _check_count(runs, "runs")
    b = np.tile(np.asarray(bounds, np.float64).reshape(-1, 2)[:1], (K, 1)) \
        if np.size(bounds) == 2 else np.asarray(bounds, np.float64).reshape(K, 2)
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
