r"""Known bounds on a seed's statistic, per setting: what the confidence sequences need.

The anytime-valid sequences of :mod:`jaxgrid.stats.sequences` hold for observations in a
known range :math:`[\text{lo}, \text{hi}]`.  An adaptive run takes that range from the
environment (:func:`environment_bounds` for a seed's mean return, :func:`greedy_bounds`
for the exact value of its greedy policy) or from the caller (:func:`per_setting_bounds`),
always as one row ``(lo, hi)`` per setting of the flattened grid (C order): an array
``[K, 2]``.  :func:`check_within` refuses a seed whose statistic falls outside.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from jaxgrid.report.reference import optimal_returns


def setting_params(plan: Any, index: int) -> Any:
    """The environment's params of setting ``index`` of the plan's grid (its swept
    environment parameters applied to the defaults)."""
    arrays = plan.setting_arrays
    params = plan.env.default_params()
    fields = {n: arrays[n][index] for n in plan.env.param_names() if n in arrays}
    return dataclasses.replace(params, **fields) if fields else params


def _return_range(env: Any, params: Any, terminal: np.ndarray, T: int) -> tuple[float, float]:
    """The range of an episode's return under ``params`` (see :func:`environment_bounds`)."""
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
    return min(lo), max(hi)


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
    cache: dict[str, tuple[float, float]] = {}  # settings with equal params share a range
    for i in range(plan.grid.n_settings):
        params = setting_params(plan, i)
        key = repr(params)
        if key not in cache:
            cache[key] = _return_range(env, params, terminal, T)
        out[i] = cache[key]
    return out


def greedy_bounds(plan: Any) -> np.ndarray:
    """Range ``[K, 2]`` of a policy's exact expected return per setting: from the lowest
    return (:func:`environment_bounds`) to the optimum within ``max_steps``
    (:func:`jaxgrid.report.reference.optimal_returns`, a hair above for rounding)."""
    b = environment_bounds(plan)
    params = [setting_params(plan, i) for i in range(plan.grid.n_settings)]
    best = np.atleast_1d(optimal_returns(plan.env, params, max_steps=plan.max_steps))
    b[:, 1] = np.minimum(b[:, 1], best + 1e-9 * np.maximum(1.0, np.abs(best)))
    return b


def per_setting_bounds(bounds: Any, K: int, name: str = "bounds") -> np.ndarray:
    """Given bounds as ``[K, 2]`` float64 rows ``(lo, hi)``: one pair ``(lo, hi)`` for
    every setting (repeated) or one pair per setting; each finite with ``lo < hi``."""
    try:
        b = np.asarray(bounds, np.float64)
    except (TypeError, ValueError):
        b = None
    if b is None or (b.size != 2 and b.shape != (K, 2)):
        raise ValueError(f"{name} must be a pair (lo, hi) of numbers or one pair per setting "
                         f"([{K}, 2]), got {name}={bounds!r}")
    b = np.tile(b.reshape(2), (K, 1)) if b.size == 2 else b.copy()
    bad = ~(np.isfinite(b).all(axis=1) & (b[:, 0] < b[:, 1]))
    if bad.any():
        row = "" if np.size(bounds) == 2 else f" (setting {int(np.argmax(bad))})"
        raise ValueError(f"{name} must be finite with lo < hi, got {name}={bounds!r}{row}")
    return b


def resolve_bounds(plan: Any, bounds: Any) -> np.ndarray:
    """The range ``[K, 2]`` of every seed's mean return: ``bounds`` where given
    (:func:`per_setting_bounds`), else :func:`environment_bounds`, where a constant return
    (``lo == hi``) is widened by 1 on each side (the sequences need ``lo < hi``)."""
    K = plan.grid.n_settings
    if bounds is not None:
        return per_setting_bounds(bounds, K)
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


def statistic_bounds(plan: Any, statistic: str, bounds: Any) -> np.ndarray:
    """The range ``[K, 2]`` of every seed's ``statistic`` (``'final_return'`` or
    ``'greedy_value'``): given, or from the environment (:func:`resolve_bounds`,
    :func:`greedy_bounds`)."""
    if statistic != "greedy_value":
        return resolve_bounds(plan, bounds)
    try:
        plan.env.model(plan.env.default_params())
    except NotImplementedError:
        raise ValueError(f"statistic='greedy_value' needs an exact model; {plan.env!r} "
                         "has none (use statistic='final_return')") from None
    return greedy_bounds(plan) if bounds is None else resolve_bounds(plan, bounds)


def check_within(values: np.ndarray, bounds: np.ndarray, labels: Sequence[str], *,
                 first: int = 0, statistic: str = "statistic") -> None:
    """Refuse a seed whose statistic lies outside its setting's bounds (or is not finite).

    ``values[row]`` holds the statistics of seeds ``first, first + 1, ...`` of the setting
    named ``labels[row]``, whose range is ``bounds[row]``; the error names the first seed
    outside, its value and the range.
    """
    for row, label in enumerate(labels):
        lo, hi = (float(v) for v in bounds[row])
        v = values[row]
        bad = np.flatnonzero((v < lo) | (v > hi) | ~np.isfinite(v))
        if bad.size:
            k = int(bad[0])
            raise ValueError(
                f"seed {first + k} of setting {label} has {statistic} {float(v[k])!r}, "
                f"outside the bounds [{lo!r}, {hi!r}]; the confidence sequences need bounds "
                "that hold for every seed: give wider bounds=(lo, hi)")

