"""The learner landscape beyond the TD family: Dyna-Q, REINFORCE, actor-critic, MC control."""

from __future__ import annotations

import numpy as np
import pytest

import jaxgrid
from jaxgrid import algorithms, stats

ENV = jaxgrid.make("simple")
#: (algorithm, keyword arguments) that learn the 4x4 grid within 300 episodes.
LEARNERS = [
    ("dyna_q", {"planning_steps": 5}),
    ("mc_control", {"alpha": 0.3}),
    ("reinforce", {"alpha": 0.5}),
    ("actor_critic", {"alpha": 0.5, "alpha_critic": 0.5}),
]
#: Fraction of seeds whose greedy policy must reach the goal in the optimal 6 steps.
OPTIMAL_FRACTION = 0.9


def greedy_steps(q: np.ndarray, limit: int = 30) -> np.ndarray:
    """Steps the greedy policy of each table in ``q [..., S, A]`` needs (-1: never arrives)."""
    model = ENV.model()
    out = []
    for table in q.reshape(-1, ENV.n_states, ENV.n_actions):
        policy = table.argmax(-1)
        s, n = ENV.start_state, 0
        while not model.terminal[s] and n < limit:
            s, n = int(model.P[s, policy[s]].argmax()), n + 1
        out.append(n if model.terminal[s] else -1)
    return np.asarray(out)


def test_algorithm_lists():
    assert jaxgrid.learners.ALGORITHMS == (
        "q_learning", "sarsa", "expected_sarsa", "double_q_learning"
    )
    assert algorithms.LOOP_ALGORITHMS == jaxgrid.learners.ALGORITHMS + ("dyna_q",)
    assert algorithms.EPISODIC_ALGORITHMS == ("reinforce", "actor_critic", "mc_control")


@pytest.mark.parametrize(("algo", "kw"), LEARNERS, ids=[a for a, _ in LEARNERS])
def test_greedy_policy_is_optimal_and_seeds_reproducible(algo, kw):
    r = jaxgrid.train("simple", algo=algo, n_seeds=100, n_episodes=300, **kw)
    assert r.returns.shape == (100, 300) and r.q.shape == (100, 16, 4)
    steps = greedy_steps(r.q)
    assert np.mean(steps == 6) >= OPTIMAL_FRACTION, (algo, np.bincount(steps + 1))
    assert np.all(r.lengths >= 6) and np.all(r.lengths <= 100)
    assert r.total_steps == int(r.lengths.sum())
    assert np.all(r.states_visited <= 16) and np.all(r.explore_counts >= 0)
    # Returns and lengths agree on the deterministic grid: +1 at the goal, -0.01 per step.
    done = r.lengths < 100
    np.testing.assert_allclose(r.returns[done], 1.0 - 0.01 * (r.lengths[done] - 1), atol=1e-5)
    # Per-seed reproducibility: seed 37 alone is bitwise seed 37 of the batch.
    alone = jaxgrid.train("simple", algo=algo, n_seeds=1, first_seed=37, n_episodes=300, **kw)
    for name in ("returns", "lengths", "q", "explore_counts", "states_visited"):
        np.testing.assert_array_equal(getattr(alone, name)[0], getattr(r, name)[37], name)
    assert not np.array_equal(r.returns[0], r.returns[1])


def test_dyna_planning_is_more_sample_efficient():
    """planning_steps=10 reaches 95% of the optimal return in fewer episodes than 0.

    Over 120 seeds each: the median of episodes-to-threshold (5-episode moving average of
    the return >= 0.95 * optimal, never = n_episodes) must be lower, with a one-sided
    Mann-Whitney p-value below 1e-6.
    """
    model = ENV.model()
    v = jaxgrid.solvers.value_iteration(model.P, model.R, model.terminal, 1.0)[0]
    optimum = float(np.asarray(v)[model.start])
    assert optimum == pytest.approx(0.95, abs=1e-6)
    n_ep = 60
    r = jaxgrid.train("simple", algo="dyna_q", n_seeds=120, n_episodes=n_ep,
                      planning_steps=[0, 10])
    assert r.axes == ("planning_steps",) and r.coords["planning_steps"] == [0, 10]
    e = stats.episodes_to_threshold(r.returns, 0.95 * optimum, window=5)
    e = np.where(e < 0, n_ep, e)
    assert np.median(e[1]) < np.median(e[0])
    assert stats.mann_whitney(e[1], e[0], alternative="less").pvalue < 1e-6


def test_sweeps_of_new_arguments():
    r = jaxgrid.train("simple", algo="reinforce", n_seeds=4, n_episodes=5,
                      temperature=[0.5, 2.0], alpha_baseline=[0.0, 0.1, 0.2], alpha=[0.1, 0.2])
    assert r.axes == ("alpha", "temperature", "alpha_baseline")
    assert r.returns.shape == (2, 2, 3, 4, 5)
    one = jaxgrid.train("simple", algo="reinforce", n_seeds=4, n_episodes=5,
                        temperature=2.0, alpha_baseline=0.2, alpha=0.1)
    np.testing.assert_array_equal(r.q[0, 1, 2], one.q)
    assert one.config["temperature"] == 2.0 and one.config["alpha_baseline"] == 0.2


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"algo": "q_learning", "planning_steps": 5}, "planning_steps is not used"),
        ({"algo": "sarsa", "temperature": 1.0}, "temperature is not used"),
        ({"algo": "dyna_q", "alpha_critic": 0.1}, "alpha_critic is not used"),
        ({"algo": "actor_critic", "alpha_baseline": 0.1}, "alpha_baseline is not used"),
        ({"algo": "mc_control", "temperature": 0.5}, "temperature is not used"),
        ({"algo": "dyna_q", "planning_steps": -1}, "planning_steps must be"),
        ({"algo": "dyna_q", "planning_steps": [0, -2]}, r"planning_steps\[1\]"),
        ({"algo": "dyna_q", "planning_steps": []}, "empty"),
        ({"algo": "reinforce", "temperature": 0.0}, "temperature must be in"),
        ({"algo": "reinforce", "temperature": float("nan")}, "temperature must be in"),
        ({"algo": "reinforce", "alpha_baseline": 1.5}, "alpha_baseline must be in"),
        ({"algo": "actor_critic", "alpha_critic": 0.0}, "alpha_critic must be in"),
        ({"algo": "actor_critic", "epsilon": [0.1, 0.2]}, "epsilon is not used"),
        ({"algo": "reinforce", "_learn": False}, "_learn=False"),
        ({"algo": "dyna_qq"}, "did you mean 'dyna_q'"),
    ],
)
def test_validation_errors(kw, match):
    with pytest.raises(ValueError, match=match):
        jaxgrid.train("simple", n_seeds=2, n_episodes=2, **kw)


def test_validation_type_errors():
    with pytest.raises(TypeError, match="planning_steps must be an integer"):
        jaxgrid.train("simple", algo="dyna_q", planning_steps=1.5, n_seeds=2, n_episodes=2)
    with pytest.raises(TypeError, match="temperature must be a real number"):
        jaxgrid.train("simple", algo="reinforce", temperature="hot", n_seeds=2, n_episodes=2)
