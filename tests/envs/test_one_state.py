"""The one-state MDP of Sutton & Barto (2018), Example 5.5: exact values of every policy
against the closed form, and the sampled step against the model.

False-failure rate: the sampled step, 2 settings x 3 families at ``budget.ALPHA`` (1e-6):
6e-6 (tests/test_envs.py's check).
"""

from __future__ import annotations

import jax
import numpy as np
import pytest

import jaxgrid
from jaxgrid.envs import OneStateMDP
from jaxgrid.envs import one_state as os1
from jaxgrid.solvers import policy_evaluation, value_iteration
from tests.test_envs import _check_sampled_against_model

ENV = OneStateMDP()


def _policy(p_left: float) -> np.ndarray:
    return np.array([[p_left, 1.0 - p_left], [1.0, 0.0]])


@pytest.mark.parametrize("p_stay", [0.9, 0.5, 0.0])
def test_values_of_every_policy_match_the_closed_form(p_stay):
    """v(s) = p (1 - p_stay) r / (1 - p p_stay) with gamma = 1; the target policy
    (always left) has v = 1 at the book's p_stay = 0.9; the optimum is always left."""
    params = ENV.make_params(p_stay=p_stay, left_reward=2.0)
    m = ENV.model(params)
    q = float(np.float32(p_stay))  # the model keeps the float32 parameter
    for p in (0.0, 0.25, 0.5, 1.0):
        v = policy_evaluation(m.P, m.R, m.terminal, _policy(p), 1.0)
        np.testing.assert_allclose(v, [p * (1 - q) * 2.0 / (1 - p * q), 0.0], rtol=1e-12)
    V, _, pol = value_iteration(m.P, m.R, m.terminal, 1.0)
    np.testing.assert_allclose(V[0], 2.0, rtol=1e-9)
    assert pol[0] == os1.LEFT
    book = ENV.model()
    np.testing.assert_allclose(policy_evaluation(book.P, book.R, book.terminal, _policy(1.0),
                                                 1.0), [1.0, 0.0], rtol=1e-12)


def test_always_left_never_ends_when_left_always_stays():
    """With p_stay = 1 the value of always-left is undefined (gamma = 1): refused."""
    m = ENV.model(ENV.make_params(p_stay=1.0))
    with pytest.raises(ValueError, match="never reach a terminal state"):
        policy_evaluation(m.P, m.R, m.terminal, _policy(1.0), 1.0)
    np.testing.assert_allclose(policy_evaluation(m.P, m.R, m.terminal, _policy(0.5), 1.0),
                               [0.0, 0.0])


@pytest.mark.parametrize("p_stay", [0.9, 0.3])
def test_sampled_step_matches_model(sample_step, p_stay):
    params = ENV.make_params(p_stay=p_stay)
    s, a = np.meshgrid(np.arange(2), np.arange(2), indexing="ij")
    _check_sampled_against_model(sample_step, ENV, params, s.ravel(), a.ravel(), 20_000,
                                 jax.random.PRNGKey(55))


def test_registry_training_and_bad_params():
    env = jaxgrid.make("one_state")
    assert env == ENV and env.name == "one_state"
    result = jaxgrid.train(env, env_params={"p_stay": [0.9, 0.0]}, epsilon=0.1, alpha=0.1,
                           gamma=1.0, n_episodes=8, max_steps=50, n_seeds=4)
    returns, lengths = np.asarray(result.returns), np.asarray(result.lengths)
    assert set(np.unique(returns)) <= {0.0, 1.0}
    assert np.all(lengths[..., 1, :, :] == 1)  # p_stay = 0: every episode one step
    with pytest.raises(ValueError, match="p_stay"):
        ENV.make_params(p_stay=1.5)
