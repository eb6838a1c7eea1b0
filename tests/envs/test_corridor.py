"""The short corridor with switched actions of Sutton & Barto (2018), Example 13.1: the
switched state, the exact value of every state-blind policy against the closed form, and
its optimum, the book's dashed line (v* ~ -11.6 at p ~ 0.59)."""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
import pytest
from scipy import optimize

import jaxgrid
from jaxgrid.envs import ShortCorridor
from jaxgrid.envs import corridor as c
from jaxgrid.solvers import policy_evaluation

ENV = ShortCorridor()


def _start_value(p: float, params=None) -> float:
    m = ENV.model(params)
    pi = np.tile([1.0 - p, p], (ENV.n_states, 1))  # the same in every state
    return float(policy_evaluation(m.P, m.R, m.terminal, pi, 1.0)[ENV.start_state])


def test_the_second_state_switches_the_actions():
    s = jnp.asarray([0, 0, 1, 1, 2, 2, 3, 3], jnp.int32)
    a = jnp.asarray([c.LEFT, c.RIGHT] * 4, jnp.int32)
    params = ENV.default_params()
    s2, event = ENV.transition(s, a, (), params)
    np.testing.assert_array_equal(s2, [0, 1, 2, 0, 1, 3, 3, 3])
    np.testing.assert_array_equal(ENV.reward(s, a, s2, event, params),
                                  [-1, -1, -1, -1, -1, -1, 0, 0])  # the goal step pays -1 too
    assert ENV.is_terminal(s2, params).tolist() == [False] * 5 + [True] * 3


@pytest.mark.parametrize("p", [0.05, 0.25, 0.5, 2 - math.sqrt(2), 0.9, 0.95])
def test_exact_values_match_the_closed_form(p):
    np.testing.assert_allclose(_start_value(p), (2 * p - 4) / (p * (1 - p)), rtol=1e-12)
    np.testing.assert_allclose(ENV.start_value(p), _start_value(p), rtol=1e-12)
    params = ENV.make_params(step_reward=-2.0)
    np.testing.assert_allclose(_start_value(p, params), ENV.start_value(p, -2.0), rtol=1e-12)


def test_the_best_state_blind_policy_is_the_books_dashed_line():
    """Maximising the exact policy_evaluation over p gives p* = 2 - sqrt(2) and
    v* = -(6 + 4 sqrt(2)) = -11.657 (the book: -11.6 at p ~ 0.59)."""
    best = optimize.minimize_scalar(lambda p: -_start_value(p), bounds=(0.01, 0.99),
                                    method="bounded", options={"xatol": 1e-10})
    assert abs(best.x - c.P_OPTIMAL) < 1e-6
    assert abs(-best.fun - c.V_OPTIMAL) < 1e-10
    assert round(c.P_OPTIMAL, 2) == 0.59 and round(c.V_OPTIMAL, 1) == -11.7
    # epsilon-greedy with epsilon = 0.1 is far worse, either way round (the example)
    assert ENV.start_value(0.05) < -82 and ENV.start_value(0.95) < -44


def test_registry_and_bad_input():
    assert jaxgrid.make("short_corridor") == ENV and ENV.name == "short_corridor"
    with pytest.raises(ValueError, match="step_reward"):
        ENV.make_params(step_reward=float("nan"))
    with pytest.raises(ValueError, match=r"p must be in \(0, 1\)"):
        ENV.start_value(0.0)
