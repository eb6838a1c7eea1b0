r"""Prediction studies that add runs in rounds until decided: the adaptive rules of
:mod:`jaxgrid.sweep.adaptive` on a run's RMS error.

A run's statistic is its error after the last episode (``statistic="final"``) or its area
under the error curve per episode, the mean of its errors after episodes 1 to E
(``"area"``, the book's "average RMS error over the first E episodes"). Round ``k`` runs
runs ``k * round_runs ..`` of every setting (:meth:`~jaxgrid.prediction.PredictionPlan.run`,
so the numbers are those of one :func:`jaxgrid.predict` call), and the rule of
:func:`jaxgrid.sweep.rule.decide_round` decides between rounds, with lower errors better:
``until_halfwidth=H`` stops a setting once its anytime-valid confidence sequence is
narrower than :math:`\pm H`, ``decide="best"`` eliminates a setting once another's error
is lower beyond doubt (paired by run: settings share their runs' random numbers),
``decide="ranking"`` until every pair is ordered. Every round runs every setting (runs
are cheap; a decided setting's new runs are not counted), within ``max_runs`` per setting.

The confidence sequences need a range that every run's statistic lies in:
:func:`error_bounds` derives one where the learner's values stay within the range of
``v_init`` and the returns an episode can have (``ValueLearner.bounded``), else
``bounds=(0, B)`` must be given.
"""

from __future__ import annotations

import os
import sys
import types
from pathlib import Path
from typing import Any

import numpy as np

from jaxgrid.prediction.api import PredictionPlan, prepare
from jaxgrid.sweep.bounds import per_setting_bounds
from jaxgrid.sweep.rule import ACTIVE, check_rule, decide_round
from jaxgrid.sweep.state import STATE as STATE
from jaxgrid.sweep.state import (
    AdaptiveResult,
    initial_state,
    jsonable,
    result_from_state,
    write_state,
)
from jaxgrid.validation import check_choice, check_int, check_level

#: A run's statistic (``statistic=``): its area under the error curve, or its last error.
STATISTICS = ("area", "final")
_GIVE = "bounds=(0, B) (on the command line --bounds 0,B)"


def value_range(plan: PredictionPlan, gamma: float) -> tuple[np.ndarray, np.ndarray]:
    r"""float64 ``[S]`` each: the lowest and highest value a bounded learner's estimate of
    each state can take. Its targets are rewards along a path of outcomes of positive
    probability, ending where the episode ends (0), is cut, or bootstraps (an earlier
    estimate), so the range is the fixed point of

    .. math:: H(s) = \max\bigl(v_0(s),\ 0,\ \max_{a, s'} r(s, a, s') + \gamma H(s')\bigr)

    (``H`` 0 at terminal states; ``L`` with min). A ``ValueError`` where it does not
    exist (a cycle of rewards with ``gamma = 1``)."""
    env = plan.spec.env
    live = ~np.asarray(env.terminal_mask(), bool)
    # every outcome of positive probability (the exact outcomes, not the model's expected
    # rewards): from, to, reward
    edges = np.array([(s, s2, r) for s in np.flatnonzero(live) for a in range(env.n_actions)
                      for p, s2, r in env.outcomes(int(s), a, plan.params) if p > 0], float)
    src, dst, rew = edges[:, 0].astype(int), edges[:, 1].astype(int), edges[:, 2]
    v0 = np.where(live, plan.v0.astype(np.float64), 0.0)
    lo, hi = np.minimum(v0, 0.0), np.maximum(v0, 0.0)
    for _ in range(10 * len(live) + 10_000):
        up, down = np.full(len(live), -np.inf), np.full(len(live), np.inf)
        np.maximum.at(up, src, rew + gamma * np.where(live[dst], hi[dst], 0.0))
        np.minimum.at(down, src, rew + gamma * np.where(live[dst], lo[dst], 0.0))
        new_hi = np.where(live, np.maximum(hi, up), 0.0)
        new_lo = np.where(live, np.minimum(lo, down), 0.0)
        step = max(np.abs(new_hi - hi).max(), np.abs(new_lo - lo).max())
        lo, hi = new_lo, new_hi
        if step == 0.0:
            return lo, hi
    if gamma < 1.0:  # what the remaining iterations can add: a geometric tail
        slack = step * gamma / (1.0 - gamma)
        return lo - slack, hi + slack
    raise ValueError("the values have no finite range (rewards along a cycle with gamma = 1); "
                     f"give {_GIVE}")


def error_bounds(plan: PredictionPlan) -> np.ndarray:
    """``[K, 2]``: the range of a run's RMS error (and of its area), per setting, for a
    learner whose values stay in :func:`value_range` (``ValueLearner.bounded``): every
    estimate and every true value lie in it, so no weighted RMS error exceeds its widest
    width over the weighted states."""
    vl = plan.spec.learner
    if not vl.bounded:
        raise ValueError(f"the values of learner {vl.name!r} are not confined to the range "
                         "of the returns (traces, importance sampling ratios, batch sweeps), "
                         f"so a run's error has no known bound; give {_GIVE}")
    gi = [name for name, _, _ in plan.axes].index("gamma")
    out, cache = np.zeros((len(plan.settings), 2)), {}
    for k, setting in enumerate(plan.settings):
        g = float(setting[gi])
        if g not in cache:
            cache[g] = value_range(plan, g)
        lo, hi = cache[g]
        out[k, 1] = (hi - lo)[plan.weights[k] > 0].max()
    if (out[:, 1] <= 0).any():
        raise ValueError("the returns and v_init leave a run's error no room (every bound is "
                         f"0); give {_GIVE}")
    return out


def run_statistics(rms: np.ndarray, statistic: str) -> np.ndarray:
    """``[K, runs]``: each run's statistic from its error curves ``[K, runs, E + 1]``."""
    return rms[..., -1] if statistic == "final" else rms[..., 1:].mean(axis=-1)


def run_prediction_adaptive(env: Any = "random_walk", learner: Any = "td0",
                            out_dir: str | os.PathLike | None = None, *,
                            until_halfwidth: float | None = None, decide: str | None = None,
                            max_runs: int, round_runs: int = 100, level: float = 0.95,
                            statistic: str = "area", bounds: Any = None, method: str = "eb",
                            progress: bool = True, **predict_kwargs: Any) -> AdaptiveResult:
    """Run :func:`jaxgrid.predict` ``(env, learner, **predict_kwargs)`` in rounds of
    ``round_runs`` runs until the rule decides (see the module docstring), at most
    ``max_runs`` runs per setting. With ``out_dir`` the state is written to
    ``out_dir/adaptive.json`` after every round and a rerun resumes it. Returns the
    :class:`~jaxgrid.sweep.AdaptiveResult` (its "seeds" are runs, its estimates errors)."""
    rule, halfwidth = check_rule(until_halfwidth, decide)
    level = check_level("level", level)
    max_runs = check_int("max_runs", max_runs, minimum=1)
    round_runs = min(check_int("round_runs", round_runs, minimum=1), max_runs)
    check_choice("statistic", statistic, STATISTICS)
    check_choice("method", method, ("eb", "betting"))
    for key in ("n_runs", "first_run", "record"):  # area and final need every episode
        if key in predict_kwargs:
            raise TypeError(f"run_prediction_adaptive sets {key} itself; leave it out")
    plan = prepare(env, learner, n_runs=max_runs, **predict_kwargs)
    K = len(plan.settings)
    b = error_bounds(plan) if bounds is None else per_setting_bounds(bounds, K)
    arguments = jsonable({"config": plan.config, "axes": plan.sweep_axes, "rule": rule,
                          "halfwidth": halfwidth, "max_seeds": max_runs,
                          "round_seeds": round_runs, "level": level, "bounds": b,
                          "method": method, "statistic": statistic, "unit": "runs",
                          "lower_is_better": True})
    grid = types.SimpleNamespace(n_settings=K, axes=tuple(plan.sweep_axes),
                                 coords=plan.sweep_axes)
    holder = types.SimpleNamespace(grid=grid)
    path = Path(out_dir) / STATE if out_dir is not None else None
    state = initial_state(path, arguments, holder)
    while any(s == ACTIVE for s in state["status"]):
        _round(plan, state, arguments, b, path, progress)
    return result_from_state(state, holder)


def _round(plan: PredictionPlan, state: dict[str, Any], args: dict[str, Any],
           bounds: np.ndarray, path: Path | None, progress: bool) -> None:
    """Run the next round of runs, add the active settings' statistics, decide, save."""
    k = len(state["history"])
    first = k * args["round_seeds"]
    n = min(args["round_seeds"], args["max_seeds"] - first)
    res = plan.run(first_run=plan.first_run + first, n_runs=n)
    stats = run_statistics(res.rms.reshape(len(plan.settings), n, -1), args["statistic"])
    for i, status in enumerate(state["status"]):
        if status == ACTIVE:
            state["stats"][i] += [float(v) for v in stats[i]]
    outside = [(i, v) for i, s in enumerate(state["stats"]) for v in s
               if not bounds[i, 0] <= v <= bounds[i, 1]]
    if outside:
        i, v = outside[0]
        raise ValueError(f"a run of setting {i} has statistic {v:g}, outside bounds "
                         f"[{bounds[i, 0]:g}, {bounds[i, 1]:g}]; give wider bounds")
    status, record = decide_round([np.asarray(s) for s in state["stats"]], state["status"],
                                  rule=args["rule"], level=args["level"], bounds=bounds,
                                  round_index=k, max_seeds=args["max_seeds"],
                                  halfwidth=args["halfwidth"], separated=state["separated"],
                                  method=args["method"], lower_is_better=True)
    state["status"] = status
    state["history"].append(jsonable(record))
    if path is not None:
        write_state(path, state)
    if progress:
        active = sum(s == ACTIVE for s in status)
        print(f"jaxgrid predict: round {k}: {first + n} runs, {active} of {len(status)} "
              "settings undecided", file=sys.stderr)
