"""The maximization-bias MDP of Sutton & Barto (2018), Example 6.7: the reward distribution,
the exact values, the sampled step against the model, and training with the states'
different action sets.

False-failure rate: the sampled rewards, 2 settings x 3 checks at ``budget.ALPHA`` (1e-6)
each; the sampled step against the model, 3 families at ALPHA (tests/test_envs.py's
check); the exploration frequencies, 2 checks at ALPHA: 1.1e-5 in all. The moments of the
quantile distribution and the exact values are deterministic.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

import jaxgrid
from jaxgrid.envs import MaximizationBias
from jaxgrid.envs import maximization_bias as mb
from jaxgrid.rng import uniform24
from jaxgrid.solvers import policy_evaluation, value_iteration
from tests import budget
from tests.test_envs import _check_sampled_against_model

ENV = MaximizationBias()
N_REWARDS = 200_000


def _b_rewards(env: MaximizationBias, params, u: np.ndarray) -> np.ndarray:
    """The rewards of B's action 0 for the uniforms ``u`` (the sampled step's)."""
    s = jnp.full(u.shape, mb.B, jnp.int32)
    a = jnp.zeros(u.shape, jnp.int32)
    s2, event = env.transition(s, a, (jnp.asarray(u),), params)
    assert np.all(np.asarray(s2) == mb.END)
    return np.asarray(env.reward(s, a, s2, event, params), np.float64)


def test_the_quantile_distribution_has_the_normals_mean_and_sd():
    """Every one of the 2**23 equally likely rewards, computed by the environment: mean
    -0.1 (symmetric quantiles, to float32 rounding) and sd 1 within 1e-5 relative."""
    assert ENV.reward_bits == 23 and ENV.n_events == 2**23
    u = (np.arange(2**23, dtype=np.float64) / 2**23).astype(np.float32)
    r = _b_rewards(ENV, ENV.default_params(), u)
    assert abs(r.mean() - (-0.1)) < 1e-6
    assert abs(r.std() - 1.0) < 1e-5
    assert np.all(np.diff(r) >= 0)  # the quantiles in order (float32: some equal)
    assert r.max() < 5.4 and r.min() > -5.6


@pytest.mark.parametrize("mean, sd", [(-0.1, 1.0), (2.0, 0.5)])
def test_sampled_rewards_follow_the_normal(mean, sd):
    """N_REWARDS rewards from 24-bit uniforms of a fixed key: the mean (z-test), the
    variance (its normal approximation, var(s^2) = 2 sd^4 / (n - 1)) and a KS test against
    N(mean, sd), each at two-sided level ALPHA."""
    params = ENV.make_params(reward_mean=mean, reward_sd=sd)
    bits = jax.random.bits(jax.random.PRNGKey(67), (N_REWARDS,), jnp.uint32)
    r = _b_rewards(ENV, params, np.asarray(uniform24(bits)))
    n = len(r)
    assert abs(r.mean() - mean) / (sd / np.sqrt(n)) < budget.Z_MAX
    assert abs(r.var(ddof=1) - sd**2) / (sd**2 * np.sqrt(2 / (n - 1))) < budget.Z_MAX
    assert stats.kstest(r, "norm", args=(mean, sd)).pvalue > budget.ALPHA


def test_exact_values_from_the_solvers():
    """V*(A) = 0 (right), V*(B) = -0.1; an epsilon-greedy policy around the optimum goes
    left with probability epsilon / 2 and has V(A) = -0.1 epsilon / 2."""
    m = ENV.model()
    V, Q, pol = value_iteration(m.P, m.R, m.terminal, 1.0)
    np.testing.assert_allclose(V, [0.0, -0.1, 0.0], atol=1e-7)
    assert pol[mb.A] == mb.RIGHT
    np.testing.assert_allclose(m.R[mb.B], np.float32(-0.1))
    eps = 0.1
    pi = np.zeros((3, ENV.n_actions))
    pi[mb.A, :2] = [eps / 2, 1 - eps / 2]
    pi[mb.B] = 1 / ENV.n_actions
    pi[mb.END, 0] = 1.0
    v = policy_evaluation(m.P, m.R, m.terminal, pi, 1.0)
    np.testing.assert_allclose(v[:2], [-0.1 * eps / 2, -0.1], rtol=1e-6)


def test_model_and_action_sets():
    m = ENV.model()
    assert m.P.shape == (3, 10, 3) and m.start == mb.A
    np.testing.assert_array_equal(m.terminal, [False, False, True])
    assert m.P[mb.A, mb.LEFT, mb.B] == 1.0
    np.testing.assert_array_equal(m.P[mb.A, 1:, mb.END], 1.0)  # right, and its copies
    np.testing.assert_array_equal(m.P[mb.B, :, mb.END], 1.0)
    offered = ENV.available_actions()
    np.testing.assert_array_equal(offered.sum(axis=1), [2, 10, 10])
    one = MaximizationBias(n_b_actions=1)
    assert one.n_actions == 2
    np.testing.assert_array_equal(one.available_actions(), [[1, 1], [1, 0], [1, 1]])
    big = MaximizationBias(n_b_actions=100)
    assert big.reward_bits == 21 and big.available_actions()[mb.B].sum() == 100
    assert jaxgrid.make("maximization_bias", n_b_actions=4) == MaximizationBias(4)


def test_sampled_step_matches_model(sample_step):
    s = np.array([mb.A, mb.A, mb.A, mb.B, mb.B])
    a = np.array([mb.LEFT, mb.RIGHT, 5, 0, 9])
    _check_sampled_against_model(sample_step, ENV, None, s, a, 20_000,
                                 jax.random.PRNGKey(607))


def test_training_explores_only_the_offered_actions():
    """epsilon = 1: every action is random, from A's two (left with probability 1/2, not
    1/10) and from B's ten; the unavailable actions keep -inf and are never taken."""
    runs, episodes = 128, 200
    res = jaxgrid.train(ENV, algo="q_learning", epsilon=1.0, alpha=0.1, gamma=1.0,
                        n_episodes=episodes, max_steps=2, n_seeds=runs, seed=5,
                        progress=False)
    left = (res.lengths == 2).mean()
    n = runs * episodes
    assert abs(left - 0.5) / np.sqrt(0.25 / n) < budget.Z_MAX
    q = np.asarray(res.q).reshape(runs, 3, 10)
    assert np.all(q[:, mb.A, 2:] == -np.inf) and np.all(np.isfinite(q[:, mb.A, :2]))
    assert np.all(np.isfinite(q[:, mb.B])) and np.all(q[:, mb.END] == 0.0)
    # B's actions are explored uniformly, not only the first: an action untried in ~100
    # visits to B has probability 0.9^100 (3e-5 of the 1280 pairs expected untried), so
    # 1% of them untried is out of reach for a correct sampler
    assert (q[:, mb.B] != 0.0).mean() > 0.99
    # Double Q-learning's behaviour policy too (Q1 + Q2)
    dq = jaxgrid.train(ENV, algo="double_q_learning", epsilon=1.0, alpha=0.1, gamma=1.0,
                       n_episodes=episodes, max_steps=2, n_seeds=runs, seed=5, progress=False)
    left = (dq.lengths == 2).mean()
    assert abs(left - 0.5) / np.sqrt(0.25 / n) < budget.Z_MAX


@pytest.mark.parametrize("call, message", [
    (lambda: MaximizationBias(n_b_actions=0), "n_b_actions must be a positive integer, got 0"),
    (lambda: MaximizationBias(n_b_actions=5000), "n_b_actions must be at most 4096"),
    (lambda: ENV.make_params(reward_sd=-1.0), "reward_sd must be >= 0"),
    (lambda: ENV.make_params(reward_mean=float("nan")), "reward_mean must be finite"),
    (lambda: jaxgrid.train(ENV, algo="expected_sarsa", n_episodes=2, progress=False),
     "offers different actions in different states; algo='expected_sarsa' does not"),
])
def test_bad_input_fails_fast_with_one_line(call, message):
    with pytest.raises((ValueError, TypeError)) as err:
        call()
    assert "\n" not in str(err.value)
    assert err.match(message)
