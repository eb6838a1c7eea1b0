"""The learner landscape beyond the TD family: Dyna-Q, REINFORCE, actor-critic, MC control."""

from __future__ import annotations

import numpy as np
import pytest

import jaxgrid
from jaxgrid import learners, stats
from tests import reference
from tests.budget import Z_MAX
from tests.budget import welch_z as _welch_z

ENV = jaxgrid.make("simple")
#: (algorithm, keyword arguments) that learn the 4x4 grid within 300 episodes.
LEARNERS = [
    ("dyna_q", {"planning_steps": 5}),
    ("mc_control", {"alpha": 0.3}),
    ("reinforce", {"alpha": 0.5}),
    ("actor_critic", {"alpha": 0.5, "alpha_critic": 0.5}),
]
#: Fraction of 100 seeds whose greedy policy must reach the goal in the optimal 6 steps
#: (measured rates and false-failure rates: tests/README.md, ``python -m tests.calibrate``).
OPTIMAL_FRACTION = {"dyna_q": 0.9, "mc_control": 0.7, "reinforce": 0.9, "actor_critic": 0.9}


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


def test_registry_lists_every_learner_and_its_loop():
    assert learners.BUILTINS == (
        "q_learning", "sarsa", "expected_sarsa", "double_q_learning", "dyna_q", "q_lambda",
        "sarsa_lambda", "actor_critic", "reinforce", "mc_control")
    assert list(learners.REGISTRY)[:len(learners.BUILTINS)] == list(learners.BUILTINS)
    episodic = [n for n in learners.BUILTINS if learners.get(n).episodic]
    assert episodic == ["reinforce", "mc_control"]


def test_frozen_learners_keep_their_tables():
    """learn=False runs every learner, the episode learners too, without updating q_init."""
    q0 = np.random.default_rng(0).normal(size=(16, 4)).astype(np.float32)
    for algo in ("reinforce", "mc_control", "actor_critic", "q_lambda"):
        r = jaxgrid.train("simple", algo=algo, n_seeds=8, n_episodes=5, q_init=q0, learn=False)
        np.testing.assert_array_equal(r.q, np.broadcast_to(q0, r.q.shape), algo)
        assert r.config["learn"] is False


@pytest.mark.parametrize(("algo", "kw"), LEARNERS, ids=[a for a, _ in LEARNERS])
def test_greedy_policy_is_optimal_and_seeds_reproducible(algo, kw):
    r = jaxgrid.train("simple", algo=algo, n_seeds=100, n_episodes=300, **kw)
    assert r.returns.shape == (100, 300) and r.q.shape == (100, 16, 4)
    steps = greedy_steps(r.q)
    assert np.mean(steps == 6) >= OPTIMAL_FRACTION[algo], (algo, np.bincount(steps + 1))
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


# --------------------------------------------------------------------------- Dyna-Q = Q-learning


@pytest.mark.parametrize(
    ("env", "kw"),
    [
        ("simple", {}),
        ("windy", {"max_steps": 200}),
        ("stochastic", {"env_params": {"p_success": 0.8}, "tie_break": "random"}),
    ],
)
def test_dyna_q_without_planning_is_bitwise_q_learning(env, kw):
    """Dyna-Q(0) makes exactly Q-learning's updates from exactly its random numbers."""
    args = dict(alpha=0.3, epsilon=0.1, n_seeds=64, n_episodes=40, seed=5, **kw)
    q = jaxgrid.train(env, algo="q_learning", **args)
    d = jaxgrid.train(env, algo="dyna_q", planning_steps=0, **args)
    for name in ("returns", "lengths", "q", "explore_counts", "states_visited"):
        np.testing.assert_array_equal(getattr(d, name), getattr(q, name), name)
    # Planning changes the run, and a planning sweep's 0 column is still Q-learning.
    swept = jaxgrid.train(env, algo="dyna_q", planning_steps=[0, 3], **args)
    np.testing.assert_array_equal(swept.q[0], q.q)
    assert not np.array_equal(swept.q[1], q.q)


# --------------------------------------------------------------------------- NumPy reference

REF_EPISODES = 60
#: learner: (reference run(seed, **changes), train() keywords, reference seeds, a changed
#: setting the check must reject).
AGREEMENT = {
    "dyna_q": (
        lambda s, planning_steps=5: reference.run_dyna_q(
            "simple", REF_EPISODES, 100, 0.5, 0.99, 0.1, planning_steps, s),
        {"alpha": 0.5, "planning_steps": 5}, 200, {"planning_steps": 2}),
    "mc_control": (
        lambda s: reference.run_mc_control("simple", REF_EPISODES, 100, 0.3, 0.99, 0.1, s),
        {"alpha": 0.3}, 200, {"epsilon": 0.2}),
    "reinforce": (
        lambda s: reference.run_reinforce("simple", REF_EPISODES, 100, 0.5, 0.99, 0.1, 1.0, s),
        {"alpha": 0.5}, 100, {"alpha_baseline": 0.0}),
    "actor_critic": (
        lambda s: reference.run_actor_critic("simple", REF_EPISODES, 100, 0.5, 0.99, 0.5, 1.0,
                                             s),
        {"alpha": 0.5, "alpha_critic": 0.5}, 100, {"alpha_critic": 0.1}),
}


def _curve_metrics(lengths: np.ndarray) -> dict[str, np.ndarray]:
    lengths = lengths.astype(float)
    return {"first1": lengths[:, 0], "first20": lengths[:, :20].mean(-1),
            "last20": lengths[:, -20:].mean(-1)}


@pytest.mark.parametrize("algo", list(AGREEMENT))
def test_agrees_with_sequential_reference(algo):
    """Per-seed learning-curve summaries match the one-agent NumPy implementation.

    jaxgrid runs 20x the reference's seeds, so the Welch z is dominated by the reference's
    noise. Each |z| < Z_MAX check fails falsely with probability 4e-6 (t tails at 99
    degrees of freedom). A summary on which the reference has no spread (Monte Carlo
    control's first episode: truncated at 100 steps in all but about 1e-4 of seeds) says
    nothing about agreement and is left out. The same check must reject a run with one
    setting changed; expected |z| of the most sensitive summary (``python -m
    tests.calibrate``): planning 2 instead of 5 z = 11, epsilon 0.2 for Monte Carlo control
    z = 15, no baseline z = 20, critic step 0.1 instead of 0.5 z = 15; each power
    check fails falsely with probability below 1e-6.
    """
    run, kw, n_ref, changed = AGREEMENT[algo]
    ref = _curve_metrics(np.array([run(s)["lengths"] for s in range(n_ref)]))
    common = dict(algo=algo, gamma=0.99, epsilon=0.1, n_episodes=REF_EPISODES, max_steps=100,
                  n_seeds=20 * n_ref, seed=3)
    ours = _curve_metrics(jaxgrid.train("simple", **{**common, **kw}).lengths)
    informative = [k for k in ours if ref[k].var() > 0]
    for key in informative:
        z = _welch_z(ours[key], ref[key])
        assert abs(z) < Z_MAX, (key, ours[key].mean(), ref[key].mean(), z)
    other = _curve_metrics(jaxgrid.train("simple", **{**common, **kw, **changed}).lengths)
    zs = {k: _welch_z(other[k], ref[k]) for k in informative}
    assert max(abs(z) for z in zs.values()) > Z_MAX, (changed, zs)


# --------------------------------------------------------------------------- exact solutions


def _greedy_gap(env, params, policies: np.ndarray, horizon: int) -> np.ndarray:
    """``(V* - V^pi) / (V* - V^uniform)`` from the start, exact over ``horizon`` steps."""
    m = env.model(params)
    solvers = jaxgrid.solvers
    v_star = float(solvers.finite_horizon_value(m.P, m.R, m.terminal, 1.0, horizon)[0][m.start])
    uniform = np.full((env.n_states, env.n_actions), 1.0 / env.n_actions)
    v_rand = float(np.asarray(solvers.finite_horizon_evaluation(
        m.P, m.R, m.terminal, uniform, 1.0, horizon))[m.start])
    v_pi = np.asarray(solvers.finite_horizon_evaluation(
        m.P, m.R, m.terminal, np.eye(env.n_actions)[policies], 1.0, horizon))[:, m.start]
    return (v_star - v_pi) / (v_star - v_rand)


#: learner: minimum fraction of 200 seeds whose greedy policy is within 5% of optimal on
#: the stochastic grid (p_success=0.8, 300 episodes); per-seed rates and false-failure
#: rates in tests/README.md.
STOCHASTIC_MIN = {"dyna_q": 0.6, "mc_control": 0.55, "reinforce": 0.9, "actor_critic": 0.95}


@pytest.mark.parametrize(("algo", "kw"), LEARNERS, ids=[a for a, _ in LEARNERS])
def test_stochastic_grid_greedy_policies_near_optimal(algo, kw):
    env = jaxgrid.make("stochastic")
    params = env.make_params(p_success=0.8)
    r = jaxgrid.train(env, algo=algo, env_params={"p_success": 0.8}, n_seeds=200,
                      n_episodes=300, seed=11, **kw)
    gap = _greedy_gap(env, params, r.greedy_policy(), 100)
    assert np.all(gap >= -1e-6)  # nothing beats the optimum
    assert np.mean(gap <= 0.05) >= STOCHASTIC_MIN[algo], (algo, np.quantile(gap, [0.5, 0.9]))


#: Fraction of 200 seeds that must learn the windy grid (see the test below).
WINDY_MIN = {"dyna_q": 0.95, "actor_critic": 0.85}


def test_windy_grid_dyna_q_and_actor_critic_learn():
    """On the windy grid (150 episodes of at most 200 steps) Dyna-Q(5) finds the optimal
    15-step path, and actor-critic's greedy policy comes within 5% of optimal, in at least
    WINDY_MIN of 200 seeds (per-seed rates and false-failure rates: tests/README.md).

    Monte Carlo control and REINFORCE are left out: with -1 per step and episodes
    truncated at 200 steps they do not learn this task in 500 episodes (the NumPy
    reference agrees), the difficulty Sutton & Barto (Example 6.5) give for using Monte
    Carlo methods here.
    """
    env = jaxgrid.make("windy")
    for algo, kw in (("dyna_q", {"alpha": 0.5, "planning_steps": 5}),
                     ("actor_critic", {"alpha": 0.5, "alpha_critic": 0.5})):
        r = jaxgrid.train(env, algo=algo, n_seeds=200, n_episodes=150, max_steps=200, seed=11,
                          **kw)
        gap = _greedy_gap(env, None, r.greedy_policy(), 200)
        tol = 1e-6 if algo == "dyna_q" else 0.05
        assert np.mean(gap <= tol) >= WINDY_MIN[algo], (algo, np.quantile(gap, [0.5, 0.9]))


def test_episodic_lanes_do_not_depend_on_the_device_count():
    one = jaxgrid.train("simple", algo="reinforce", n_seeds=300, n_episodes=20, devices=1)
    two = jaxgrid.train("simple", algo="reinforce", n_seeds=300, n_episodes=20, devices=2)
    for name in ("returns", "lengths", "q", "explore_counts", "states_visited"):
        np.testing.assert_array_equal(getattr(one, name), getattr(two, name), name)
