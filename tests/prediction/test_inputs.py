"""Bad input to jaxgrid.predict fails fast: a one-line error naming the argument, raised
before anything is compiled."""

from __future__ import annotations

import numpy as np
import pytest

import jaxgrid
from jaxgrid.envs.base import Environment
from jaxgrid.prediction import loop

S, A = 7, 2


@pytest.fixture(autouse=True)
def no_compilation(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("compiled before the inputs were checked")
    monkeypatch.setattr(loop, "compiled", refuse)


class NoModel(Environment):
    """An environment with a sampler and no outcomes (no finite model)."""

    n_states, n_actions, start_state = 3, 2, 0

    def transition(self, s, a, u, params):
        return s, s

    def reward(self, s, a, s2, event, params):
        return s * 0.0

    def is_terminal(self, s, params):
        return s == 2

    def terminal_mask(self):
        return np.array([False, False, True])


uniform = np.full((S, A), 0.5)
negative = uniform.copy()
negative[2] = [1.5, -0.5]
unnormalised = uniform.copy()
unnormalised[3] = [0.5, 0.6]
only_left = np.tile([1.0, 0.0], (S, 1))

CASES = [
    (dict(policy=negative), "policy has a negative probability -0.5 at state 2"),
    (dict(policy=unnormalised), "policy: the probabilities of state 3 sum to 1.1"),
    (dict(policy=np.full((S, 3), 1 / 3)), "policy must have shape [S, A] = [7, 2]"),
    (dict(policy=np.array([0, 1, 2, 1, 0, 1, 0])), "policy: action 2 of state 2"),
    (dict(policy="greedy"), "policy must be 'uniform'"),
    (dict(learner="nstep", n=0), "n must be a positive integer, got 0"),
    (dict(learner="nstep", n=[1, 2.5]), "n must be an integer"),
    (dict(learner="td_lambda", lam=1.5), "lam must be in [0, 1], got 1.5"),
    (dict(learner="td_lambda", lam=[0.5, -0.1]), "lam must be in [0, 1], got -0.1"),
    (dict(learner="td_lambda", trace="dutchy"), "unknown trace 'dutchy'"),
    (dict(v_init=np.zeros(5)), "v_init must be a finite number or an array of shape [S] = [7]"),
    (dict(weighting=np.r_[1.0, np.zeros(5), 1.0]), "weighting sums to 0"),
    (dict(weighting="mu"), "unknown weighting 'mu'"),
    (dict(alpha=0.0), "alpha must be in (0, 1], got 0"),
    (dict(gamma=1.2), "gamma must be in [0, 1], got 1.2"),
    (dict(learner="td9"), "unknown learner 'td9'"),
    (dict(lam=0.5), "'lam', which learner 'td0' does not take"),
    (dict(target_policy="uniform"), "target_policy is used by the off-policy learners only"),
    (dict(learner="mc_importance_sampling", policy=only_left, target_policy="uniform"),
     "target_policy takes action 1 in state 1 (probability 0.5) which the behaviour policy "
     "never takes"),
    (dict(learner="mc_importance_sampling", alpha=0.1), "alpha is not used by"),
    (dict(policy=np.array([0, 0, 1, 0, 0, 0, 0])),  # 2 -> 3 -> 2 -> ...
     "the policy may never reach a terminal state"),
    (dict(states=[7]), "states: state 7 is not in [0, 7)"),
    (dict(n_runs=0), "n_runs must be a positive integer, got 0"),
    (dict(env=NoModel()), "has no finite model"),
]


@pytest.mark.parametrize("kwargs,message", CASES, ids=[m[:30] for _, m in CASES])
def test_bad_input_is_a_one_line_error_before_compiling(kwargs, message):
    kwargs = dict(kwargs)
    env = kwargs.pop("env", "random_walk")
    learner = kwargs.pop("learner", "td0")
    with pytest.raises((ValueError, TypeError)) as err:
        jaxgrid.predict(env, learner, n_episodes=2, **kwargs)
    text = str(err.value)
    assert message in text, text
    assert "\n" not in text
