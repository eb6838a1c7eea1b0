"""Bridges from jaxgrid results to other libraries' formats.

:func:`rliable_scores` turns results into the score dicts of `rliable
<https://github.com/google-research/rliable>`_ (Agarwal et al., 2021),
``{algorithm: scores[runs, tasks]}``, with every score normalised by the exact optimum
that only a tabular trainer can compute: on each task (one setting of one environment)

    score = (G - G_random) / (G* - G_random),

where ``G*`` is the best expected undiscounted return from the start state within the
run's ``max_steps`` steps (backward induction, :func:`jaxgrid.solvers.finite_horizon_value`)
and ``G_random`` that of the uniform-random policy
(:func:`jaxgrid.solvers.finite_horizon_evaluation`), both from the environment's exact
model in float64, so 1.0 is optimal and 0.0 is random. The environment is rebuilt from
``result.config`` (or passed in). The dicts go straight into
``rliable.library.get_interval_estimates`` and ``rliable.metrics``::

    from rliable import library as rly, metrics
    scores = jaxgrid.scores.rliable_scores({"Q-learning": r_q, "SARSA": r_sarsa})
    points, intervals = rly.get_interval_estimates(
        scores, lambda x: np.array([metrics.aggregate_iqm(x)]), reps=2000)

This module needs only NumPy; rliable is not imported here.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from jaxgrid import solvers
from jaxgrid.envs.base import require_one_model
from jaxgrid.report import reference
from jaxgrid.report.reference import optimal_returns
from jaxgrid.result import Result
from jaxgrid.validation import check_choice, check_int

__all__ = ["MEASURES", "Scores", "reference_returns", "rliable_scores"]

#: What a run's score on a task is made of (see :func:`rliable_scores`).
MEASURES = ("final", "greedy")


class Scores(dict):
    """``{algorithm: float64 scores[runs, tasks]}``, the dict rliable takes.

    Attributes say what the columns are: ``tasks`` (labels, ``"<env>: <setting>"``),
    ``optimum`` and ``random`` (``G*`` and ``G_random`` per task, the raw returns that
    map to 1 and 0), ``max_steps`` (the horizon of each task) and ``measure``.
    """

    def __init__(self, scores: dict[str, np.ndarray], tasks: list[str], optimum: np.ndarray,
                 random: np.ndarray, max_steps: np.ndarray, measure: str) -> None:
        super().__init__(scores)
        self.tasks = tasks
        self.optimum = optimum
        self.random = random
        self.max_steps = max_steps
        self.measure = measure

    def __repr__(self) -> str:
        shapes = ", ".join(f"{k!r}: {v.shape}" for k, v in self.items())
        return f"Scores({{{shapes}}}, tasks={self.tasks!r})"


def reference_returns(env: Any, params: Any = None, *, max_steps: int) -> tuple[Any, Any]:
    """``(G*, G_random)``: exact expected undiscounted returns from the start state.

    ``G*`` is the best any policy can expect within ``max_steps`` steps, ``G_random``
    what the uniform-random policy expects. ``params`` is one params object (floats are
    returned) or a sequence of them (arrays, one entry each, solved in one batched call);
    ``None`` means the environment's defaults.
    """
    max_steps = check_int("max_steps", max_steps, minimum=1)
    single = params is None or not isinstance(params, list | tuple)
    best = optimal_returns(env, params, max_steps=max_steps)
    models = [env.model(p) for p in ([params] if single else params)]
    P = np.stack([m.P for m in models])
    R = np.stack([m.R for m in models])
    T = np.stack([m.terminal for m in models])
    starts = np.stack([m.start_probs for m in models])  # [models, S]
    uniform = np.full(R.shape, 1.0 / R.shape[-1])
    V = solvers.finite_horizon_evaluation(P, R, T, uniform, 1.0, max_steps)
    rand = np.einsum("ms,ms->m", V, starts)
    return (best, float(rand[0])) if single else (best, rand)


def rliable_scores(
    results: Result | Sequence[Result] | Mapping[str, Result | Sequence[Result]],
    *,
    last: int = 100,
    measure: str = "final",
    env: Any = None,
    max_steps: int | None = None,
    algorithm_axis: str | None = None,
) -> Scores:
    """rliable's ``{algorithm: scores[runs, tasks]}`` from jaxgrid results, normalised.

    Runs are seeds; tasks are the settings of each result's sweep (e.g. every
    ``p_success``), and, where an algorithm has several results, their tasks one after
    the other (e.g. one result per environment). Every score is ``(G - G_random) /
    (G* - G_random)`` on its task (see the module docstring): 1.0 is the exact optimum
    within ``max_steps`` steps, 0.0 the uniform-random policy.

    Args:
      results: a :class:`~jaxgrid.result.Result`; a sequence of results, grouped into
        algorithms by ``config["algo"]`` (results of one algorithm are concatenated as
        tasks, in order); or a mapping ``{name: result or sequence of results}`` that
        names the algorithms (use it to compare two runs of the same learner).
      last: ``measure="final"`` scores a run by its mean return over its last ``last``
        episodes (:meth:`~jaxgrid.result.Result.final_return`).
      measure: ``"final"`` (the training returns above, under the behaviour policy) or
        ``"greedy"``: the exact expected return of each seed's final greedy policy
        (first maximum of its Q-table, as ``np.argmax``) within ``max_steps``, free of
        sampling noise.
      env: the :class:`~jaxgrid.envs.Environment` the results were trained on; by
        default each result's is rebuilt from its config (pass it for a
        :class:`~jaxgrid.envs.TabularMDP`). Settings' params come from the config and
        the sweep coordinates.
      max_steps: the horizon of the references; by default each result's
        ``config["max_steps"]``, the truncation its episodes had.
      algorithm_axis: a sweep axis whose values are separate algorithms instead of
        tasks, e.g. ``"epsilon"``: ``"q_learning epsilon=0.1"``, ...

    Returns:
      :class:`Scores`, a ``dict`` of float64 arrays ``[seeds, tasks]`` whose ``tasks``,
      ``optimum`` and ``random`` attributes describe the columns. Every algorithm must
      have the same tasks (same labels, same references).
    """
    last = check_int("last", last, minimum=1)
    check_choice("measure", measure, MEASURES)
    if max_steps is not None:
        max_steps = check_int("max_steps", max_steps, minimum=1)
    columns: dict[str, list[_Tasks]] = {}
    for name, group in _algorithms(results):
        for result in group:
            for label, part in _split(result, algorithm_axis, name):
                columns.setdefault(label, []).append(
                    _tasks(part, env=env, max_steps=max_steps, last=last, measure=measure))
    scores: dict[str, np.ndarray] = {}
    reference: _Tasks | None = None
    for name, parts in columns.items():
        runs = {p.scores.shape[0] for p in parts}
        if len(runs) > 1:
            raise ValueError(f"algorithm {name!r}: its results have different numbers of "
                             f"seeds ({sorted(runs)}); a score matrix needs one per task")
        merged = _Tasks.concat(parts)
        if reference is None:
            reference = merged
        else:
            reference.check_same(merged, name, next(iter(scores)))
        scores[name] = merged.scores
    assert reference is not None
    return Scores(scores, reference.labels, reference.optimum, reference.random,
                  reference.max_steps, measure)


# --- internals ------------------------------------------------------------------------------
class _Tasks:
    """The score columns of one result (or several, concatenated)."""

    def __init__(self, scores, labels, optimum, random, max_steps) -> None:
        self.scores = scores  # [seeds, tasks]
        self.labels = labels
        self.optimum = optimum
        self.random = random
        self.max_steps = max_steps

    @staticmethod
    def concat(parts: list[_Tasks]) -> _Tasks:
        return _Tasks(np.concatenate([p.scores for p in parts], axis=1),
                      [lab for p in parts for lab in p.labels],
                      np.concatenate([p.optimum for p in parts]),
                      np.concatenate([p.random for p in parts]),
                      np.concatenate([p.max_steps for p in parts]))

    def check_same(self, other: _Tasks, name: str, first: str) -> None:
        if other.labels != self.labels:
            mine, theirs = set(self.labels), set(other.labels)
            diff = sorted(theirs ^ mine) or "their order"
            raise ValueError(f"algorithm {name!r} has tasks {other.labels}, but {first!r} has "
                             f"{self.labels} (they differ in {diff}); every algorithm needs "
                             "the same tasks in the same order")
        same = (np.array_equal(other.max_steps, self.max_steps)
                and np.allclose(other.optimum, self.optimum, rtol=1e-12, atol=1e-12)
                and np.allclose(other.random, self.random, rtol=1e-12, atol=1e-12))
        if not same:
            raise ValueError(f"algorithm {name!r} and {first!r} have tasks of the same names "
                             "but different references (max_steps or environment params "
                             "differ); compare runs on the same tasks")


def _algorithms(results: Any) -> list[tuple[str, list[Result]]]:
    def as_list(name: str, value: Any) -> list[Result]:
        group = [value] if isinstance(value, Result) else value
        if (isinstance(group, str | bytes) or not isinstance(group, Sequence)
                or not group or not all(isinstance(r, Result) for r in group)):
            raise TypeError(f"results[{name!r}] must be a Result or a non-empty sequence of "
                            f"Results, got {value!r}")
        return list(group)

    if isinstance(results, Result):
        return [(_algo(results), [results])]
    if isinstance(results, Mapping):
        if not results:
            raise ValueError("results is an empty mapping; give at least one Result")
        return [(str(k), as_list(str(k), v)) for k, v in results.items()]
    if isinstance(results, Sequence) and not isinstance(results, str | bytes):
        if not results or not all(isinstance(r, Result) for r in results):
            raise TypeError("results must be a Result, a non-empty sequence of Results or a "
                            f"mapping of names to them, got {results!r}")
        groups: dict[str, list[Result]] = {}
        for r in results:
            groups.setdefault(_algo(r), []).append(r)
        return list(groups.items())
    raise TypeError("results must be a Result, a sequence of Results or a mapping of "
                    f"algorithm names to them, got {type(results).__name__}")


def _algo(result: Result) -> str:
    return str(result.config.get("algo", "algorithm"))


def _split(result: Result, axis: str | None, name: str) -> list[tuple[str, Result]]:
    if axis is None:
        return [(name, result)]
    if axis not in result.axes:
        raise ValueError(f"algorithm_axis={axis!r} is not a sweep axis of {name!r}'s result; "
                         f"its axes are {list(result.axes)}")
    return [(f"{name} {axis}={_text(v)}", result.isel({axis: i}))
            for i, v in enumerate(result.coords[axis])]


def _text(v: Any) -> str:
    if isinstance(v, tuple | list):
        return "(" + ",".join(map(str, v)) + ")"
    return str(v)


def _tasks(result: Result, *, env: Any, max_steps: int | None, last: int,
           measure: str) -> _Tasks:
    if env is None:
        env = reference.result_environment(result)
        label = str(result.config.get("env", repr(env)))
    else:
        env = reference.result_environment(result, env)
        label = repr(env)
    require_one_model(env, "rliable_scores (one normalisation per task)")
    max_steps = reference.max_steps_of(result, max_steps)
    params = reference.setting_params(result, env)
    best, rand = reference_returns(env, params, max_steps=max_steps)
    n = result.n_seeds
    if measure == "final":
        raw = result.final_return(last).reshape(-1, n).astype(np.float64)
    else:
        raw = reference.greedy_returns(result, env, params, max_steps=max_steps)
    span = best - rand
    # Labels name the environment, the params the run fixed and the setting, so that a
    # setting selected from a sweep is the same task as a run with that setting alone.
    fixed = [f"{k}={_text(v)}" for k, v in (result.config.get("env_params") or {}).items()
             if k not in result.axes]
    names = [", ".join([*fixed, *(f"{a}={_text(s[a])}" for a in result.axes)])
             for s in (result.settings() if result.axes else [{}])]
    labels = [f"{label}: {s}" if s else label for s in names]
    flat = np.flatnonzero(~(span > 1e-12 * np.maximum(1.0, np.abs(best))))
    if flat.size:
        i = int(flat[0])
        raise ValueError(f"task {labels[i]!r} cannot be normalised: the optimum and the "
                         f"uniform-random policy both expect {best[i]:.6g} within "
                         f"max_steps={max_steps} steps")
    scores = (raw - rand[:, None]) / span[:, None]
    return _Tasks(np.ascontiguousarray(scores.T), labels, best, rand,
                  np.full(len(labels), max_steps))
