"""jaxgrid.scores: rliable score dicts normalised by the exact optimum.

The references are recomputed here by plain NumPy backward induction on the exact models,
and the dicts are fed to rliable itself: its point estimates must equal jaxgrid.stats'.
Everything is exact (no statistical thresholds).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import jaxgrid
from jaxgrid import scores as js
from jaxgrid import stats

KW = dict(alpha=0.5, gamma=0.99, epsilon=[0.1, 0.3], n_episodes=30, max_steps=30,
          n_seeds=16, progress=False)
GRID = dict(env_params={"p_success": [1.0, 0.8]})
LAKE = jaxgrid.FrozenLake("4x4")


@pytest.fixture(scope="module")
def runs():
    return {
        "Q": [jaxgrid.train("stochastic", **GRID, **KW), jaxgrid.train(LAKE, **KW)],
        "SARSA": [jaxgrid.train("stochastic", algo="sarsa", **GRID, **KW),
                  jaxgrid.train(LAKE, algo="sarsa", **KW)],
    }


def np_references(m, horizon: int) -> tuple[float, float]:
    """(G*, G_random) from the start: NumPy backward induction, undiscounted."""
    best = np.zeros(len(m.terminal))
    rand = np.zeros(len(m.terminal))
    for _ in range(horizon):
        best = np.where(m.terminal, 0.0, (m.R + m.P @ best).max(-1))
        rand = np.where(m.terminal, 0.0, (m.R + m.P @ rand).mean(-1))
    return float(best[m.start]), float(rand[m.start])


def np_policy_return(m, policy: np.ndarray, horizon: int) -> float:
    V = np.zeros(len(m.terminal))
    s = np.arange(len(m.terminal))
    for _ in range(horizon):
        V = np.where(m.terminal, 0.0, m.R[s, policy] + m.P[s, policy] @ V)
    return float(V[m.start])


def task_models(results):
    """The exact model of every task (setting) of a list of results, in order."""
    out = []
    for r in results:
        env = r.environment()
        for setting in r.settings():
            p = {k: v for k, v in setting.items() if k in env.param_names()}
            out.append(env.model(env.make_params(**p)))
    return out


def test_scores_are_normalised_by_the_exact_optimum(runs):
    scores = js.rliable_scores(runs, last=10)
    assert list(scores) == ["Q", "SARSA"]
    grid = "StochasticGridWorld(size=4, slip='different')"
    assert scores.tasks == [f"{grid}: epsilon={e}, p_success={p}"
                            for e in (0.1, 0.3) for p in (1.0, 0.8)] + [
        f"{LAKE!r}: epsilon={e}" for e in (0.1, 0.3)]
    refs = np.array([np_references(m, 30) for m in task_models(runs["Q"])])
    np.testing.assert_allclose(scores.optimum, refs[:, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(scores.random, refs[:, 1], rtol=0, atol=1e-12)
    # 6 steps, 5 of -0.01 and +1 (to float32 precision: the params are float32).
    assert scores.optimum[0] == pytest.approx(0.95, abs=1e-8)
    for name, results in runs.items():
        final = np.concatenate([r.final_return(10).reshape(-1, 16) for r in results]).T
        want = (final.astype(np.float64) - refs[:, 1]) / (refs[:, 0] - refs[:, 1])
        assert scores[name].dtype == np.float64 and scores[name].shape == (16, 6)
        np.testing.assert_allclose(scores[name], want, rtol=1e-12, atol=1e-12)


def test_rliable_estimates_equal_jaxgrid_stats(runs):
    pytest.importorskip("rliable")
    from rliable import library as rly
    from rliable import metrics

    scores = js.rliable_scores(runs, last=10)

    def aggregates(x):
        return np.array([metrics.aggregate_mean(x), metrics.aggregate_median(x),
                         metrics.aggregate_iqm(x), metrics.aggregate_optimality_gap(x, 1.0)])

    points, intervals = rly.get_interval_estimates(scores, aggregates, reps=50)
    for name, x in scores.items():
        # rliable's median is the median over tasks of the mean over runs.
        mine = [x.mean(), np.median(x.mean(0)), stats.iqm(x, axis=None),
                stats.optimality_gap(x, 1.0, axis=None)]
        np.testing.assert_allclose(points[name], mine, rtol=0, atol=1e-12)
        assert intervals[name].shape == (2, 4)
    # Probability of improvement: rliable averages the per-task P(X > Y).
    pairs = {"Q,SARSA": (scores["Q"], scores["SARSA"])}
    poi, _ = rly.get_interval_estimates(pairs, metrics.probability_of_improvement, reps=20)
    x, y = pairs["Q,SARSA"]
    per_task = [stats.probability_of_improvement(x[:, t], y[:, t]) for t in range(x.shape[1])]
    assert poi["Q,SARSA"] == pytest.approx(np.mean(per_task), abs=1e-12)


def test_greedy_measure_is_the_exact_value_of_each_greedy_policy(runs):
    scores = js.rliable_scores(runs, measure="greedy")
    models = task_models(runs["SARSA"])
    policies = np.concatenate([r.greedy_policy().reshape(-1, 16, r.q.shape[-2])
                               for r in runs["SARSA"]])
    for t in range(6):
        for seed in (0, 7, 15):
            G = np_policy_return(models[t], policies[t, seed], 30)
            want = (G - scores.random[t]) / (scores.optimum[t] - scores.random[t])
            assert scores["SARSA"][seed, t] == pytest.approx(want, abs=1e-12)
    assert all(np.all(x <= 1 + 1e-12) for x in scores.values())


def test_the_optimum_scores_one_and_random_play_zero(runs):
    r = runs["Q"][0]
    scores = js.rliable_scores(r)
    values = {}
    for name, target in (("optimal", scores.optimum), ("random", scores.random)):
        fill = np.broadcast_to(target.reshape(r.sweep_shape)[..., None, None], r.returns.shape)
        values[name] = js.rliable_scores(
            {name: dataclasses.replace(r, returns=np.array(fill, np.float64))})[name]
    np.testing.assert_allclose(values["optimal"], 1.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(values["random"], 0.0, rtol=0, atol=1e-12)


def test_selections_sequences_and_algorithm_axes(runs):
    q_grid, q_lake = runs["Q"]
    full = js.rliable_scores(q_grid)
    assert list(full) == ["q_learning"]
    alone = js.rliable_scores(q_grid.sel(epsilon=0.3, p_success=0.8))
    assert alone.tasks == [f"{q_grid.config['env']}: p_success=0.8"]
    np.testing.assert_array_equal(alone["q_learning"][:, 0], full["q_learning"][:, 3])
    both = js.rliable_scores([q_grid, runs["SARSA"][0]])  # grouped by config["algo"]
    assert list(both) == ["q_learning", "sarsa"]
    split = js.rliable_scores({"Q": [q_grid, q_lake]}, algorithm_axis="epsilon")
    assert list(split) == ["Q epsilon=0.1", "Q epsilon=0.3"]
    assert split.tasks == [f"{q_grid.config['env']}: p_success=1.0",
                           f"{q_grid.config['env']}: p_success=0.8", repr(LAKE)]
    whole = js.rliable_scores({"Q": [q_grid, q_lake]})["Q"]
    np.testing.assert_array_equal(split["Q epsilon=0.3"], whole[:, [2, 3, 5]])


def test_an_environment_that_cannot_be_rebuilt_is_passed_in():
    P = np.zeros((3, 2, 3))
    P[0, 0, 1] = P[1, 0, 2] = P[0, 1, 0] = P[1, 1, 1] = P[2, :, 2] = 1.0
    R = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 0.0]])
    env = jaxgrid.TabularMDP(P, R, terminal=[False, False, True])
    r = jaxgrid.train(env, epsilon=0.0, n_episodes=5, max_steps=4, n_seeds=2, progress=False)
    with pytest.raises(ValueError, match=r"cannot rebuild the environment 'TabularMDP"
                                         r".*pass the Environment object"):
        js.rliable_scores(r)
    scores = js.rliable_scores(r, env=env, max_steps=4)
    # Optimal: action 0 twice, 0 -> 1 -> the goal, earning 1; random: NumPy backward induction.
    assert scores.optimum[0] == 1.0 and scores.random[0] == pytest.approx(np_references(
        env.model(), 4)[1], abs=1e-15)
    assert js.reference_returns(env, max_steps=4) == (1.0, scores.random[0])
    with pytest.raises(ValueError, match=r"env=SimpleGridWorld\(size=4\) is not the "
                                         r"environment the result was trained on"):
        js.rliable_scores(r, env=jaxgrid.SimpleGridWorld())


def test_bad_input_fails_fast(runs):
    q_grid, q_lake = runs["Q"]
    with pytest.raises(ValueError, match="unknown measure 'best'.*'final', 'greedy'"):
        js.rliable_scores(q_grid, measure="best")
    with pytest.raises(ValueError, match="last must be a positive integer, got 0"):
        js.rliable_scores(q_grid, last=0)
    with pytest.raises(ValueError, match="max_steps must be a positive integer, got 0"):
        js.rliable_scores(q_grid, max_steps=0)
    with pytest.raises(ValueError, match=r"algorithm_axis='alpha' is not a sweep axis.*"
                                         r"\['epsilon', 'p_success'\]"):
        js.rliable_scores(q_grid, algorithm_axis="alpha")
    with pytest.raises(ValueError, match="algorithm 'lake' has tasks .* every algorithm needs "
                                         "the same tasks"):
        js.rliable_scores({"grid": q_grid, "lake": q_lake})
    fewer = dataclasses.replace(q_lake, **{n: getattr(q_lake, n)[:, :8] for n in (
        "returns", "lengths", "q", "explore_counts", "states_visited")})
    with pytest.raises(ValueError, match=r"different numbers of seeds \(\[8, 16\]\)"):
        js.rliable_scores({"Q": [q_grid, fewer]})
    stale = dataclasses.replace(q_grid.isel(p_success=0), config=q_grid.config)
    with pytest.raises(ValueError, match=r"config\['env_params'\]\['p_success'\] is a sweep "
                                         "list"):
        js.rliable_scores(stale)
    for bad in ([], {}, "q", [q_grid, "q"], {"Q": []}):
        with pytest.raises((TypeError, ValueError), match="results"):
            js.rliable_scores(bad)
    one_action = jaxgrid.TabularMDP(np.eye(2)[[1, 1]][:, None, :], np.zeros((2, 1)),
                                    terminal=[False, True])
    r = jaxgrid.train(one_action, n_episodes=2, max_steps=3, n_seeds=2, progress=False)
    with pytest.raises(ValueError, match=r"task 'TabularMDP.*' cannot be normalised: the "
                                         "optimum and the uniform-random policy both expect 0"):
        js.rliable_scores(r, env=one_action)
