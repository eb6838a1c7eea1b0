"""Every bad input is rejected on the host, before compilation, with a message that names it.

Each case is (callable, exception type, fragment the message must contain). The check that
nothing was compiled is structural: the compile cache of the training loop must not grow.
"""

from __future__ import annotations

import numpy as np
import pytest

import jaxgrid
from jaxgrid import schedules
from jaxgrid.engine import lanes
from jaxgrid.envs import FrozenLake, StochasticGridWorld, TabularMDP, WindyGridWorld

SMALL = dict(n_episodes=5, max_steps=5, n_seeds=2)


def train(env="simple", **kw):
    args = dict(SMALL)
    args.update(kw)
    return lambda: jaxgrid.train(env, **args)


P_OK = np.full((2, 2, 2), 0.5)
R_OK = np.zeros((2, 2))

CASES = [
    # p_success
    (train("stochastic", env_params={"p_success": 1.5}), ValueError, "p_success must be in [0, 1]"),
    (train("stochastic", env_params={"p_success": -0.1}), ValueError, "got -0.1"),
    (train("stochastic", env_params={"p_success": float("nan")}), ValueError, "p_success"),
    (train("stochastic", env_params={"p_success": [1.0, 0.8, 2.0]}), ValueError, "sweep item 2"),
    (train("stochastic", env_params={"p_success": []}), ValueError, "sweep list is empty"),
    # env_params keys
    (train("stochastic", env_params={"p_sucess": 0.5}), ValueError, "did you mean 'p_success'"),
    (train("simple", env_params={"wind": [0] * 10}), ValueError, "unknown env_params key 'wind'"),
    # learning hyperparameters
    (train(alpha=0.0), ValueError, "alpha must be in (0, 1]"),
    (train(alpha=1.5), ValueError, "alpha must be in (0, 1]"),
    (train(alpha=[0.1, -1.0]), ValueError, "alpha[1]"),
    (train(alpha=[]), ValueError, "alpha sweep list is empty"),
    (train(gamma=1.01), ValueError, "gamma must be in [0, 1]"),
    (train(gamma=float("nan")), ValueError, "gamma must be in [0, 1], got nan"),
    (train(epsilon=-0.2), ValueError, "epsilon must be in [0, 1]"),
    (train(epsilon=[0.1, 1.2]), ValueError, "epsilon must be in [0, 1], got 1.2"),
    (train(epsilon=[]), ValueError, "epsilon sweep list is empty"),
    (train(epsilon=np.full(7, 0.1)), ValueError, "length 7 but n_episodes is 5"),
    (train(epsilon=np.array([0.1, 0.2, 0.3, 0.4, 1.5])), ValueError, "at episode 4"),
    (train(epsilon="linear:1.0:0.01"), ValueError, "cannot parse epsilon schedule"),
    (train(epsilon="exp:1.0:1.5"), ValueError, "exponential schedule rate must be in (0, 1]"),
    (train(epsilon=True), TypeError, "epsilon must be a number"),
    # sizes
    (train(n_seeds=0), ValueError, "n_seeds must be a positive integer, got 0"),
    (train(n_seeds=2.5), TypeError, "n_seeds must be an integer, got 2.5"),
    (train(n_episodes=-3), ValueError, "n_episodes must be a positive integer, got -3"),
    (train(max_steps=0), ValueError, "max_steps must be a positive integer, got 0"),
    (train(max_steps="100"), TypeError, "max_steps must be an integer"),
    (train(seed=-1), ValueError, "seed must be an integer >= 0"),
    (train(n_episodes=100_000, max_steps=100_000), ValueError, "below 2**31"),
    # names
    (train("simpel"), ValueError, "did you mean 'simple'"),
    (train("gridworld"), ValueError, "known: 'simple', 'windy'"),
    (train(algo="qlearning"), ValueError, "did you mean 'q_learning'"),
    (train(algo="ppo"), ValueError, "known: 'q_learning', 'sarsa'"),
    (train(tie_break="last"), ValueError, "unknown tie_break 'last'"),
    (train(devices=5), ValueError, "devices must be between 1 and"),
    # memory
    (train(memory_budget=1000), ValueError, "memory_budget=1000 bytes is too small"),
    (train(memory_budget="1GB"), TypeError, "memory_budget must be an integer"),
    (train(memory_budget=0), ValueError, "memory_budget must be"),
    # the episodic learners' episode buffers count too: even one device's smallest call,
    # 64 lanes x 2 x 16 x 10^4 B, is over 16 MiB
    (train(algo="mc_control", max_steps=10_000, memory_budget=2**24), ValueError,
     "memory_budget=16777216 bytes is too small"),
    (train(first_seed=2**32 - 1), ValueError, "first_seed + n_seeds must be at most 2**32"),
    (train(q_init=float("inf")), ValueError, "q_init must be finite"),
    (train(q_init=np.zeros((3, 4))), ValueError, "trailing shape (16, 4)"),
    # environment constructors
    (lambda: jaxgrid.SimpleGridWorld(1), ValueError, "size must be an integer >= 2, got 1"),
    (lambda: jaxgrid.SimpleGridWorld(3.5), TypeError, "size must be an integer, got 3.5"),
    (lambda: WindyGridWorld(rows=1), ValueError, "rows must be an integer >= 2"),
    (lambda: WindyGridWorld(goal=(9, 9)), ValueError, "goal must be a (row, col) cell inside"),
    (lambda: WindyGridWorld(start=(-1, 0)), ValueError, "start must be a (row, col) cell"),
    (lambda: WindyGridWorld(start=(3, 7)), ValueError, "start and goal must differ"),
    (lambda: StochasticGridWorld(slip="sideways"), ValueError, "unknown slip model 'sideways'"),
    (lambda: FrozenLake(map_name="5x5"), ValueError, "unknown map_name '5x5'"),
    (lambda: FrozenLake(desc=["SFX", "FFG"]), ValueError, "may only contain S, F, H, G"),
    (lambda: FrozenLake(desc=["SF", "FFF"]), ValueError, "equal-length"),
    (lambda: jaxgrid.make("windy", rows=0), ValueError, "rows must be an integer >= 2, got 0"),
    # env params values
    (train("windy", env_params={"wind": [0, 1, 2]}), ValueError, "must have shape (10,)"),
    (train("windy", env_params={"wind": [0] * 9 + [-1]}), ValueError, "wind must be non-negative"),
    (train("windy", env_params={"wind": [0.5] * 10}), ValueError, "must hold integers"),
    (train("frozenlake", env_params={"success_rate": 1.2}), ValueError, "success_rate must be in"),
    (train("cliffwalking", env_params={"cliff_reward": float("inf")}), ValueError, "finite"),
    # tabular MDPs
    (lambda: TabularMDP(-P_OK, R_OK), ValueError, "P must be non-negative"),
    (lambda: TabularMDP(P_OK * 0.9, R_OK), ValueError, "must sum to 1, got sum 0.9"),
    (lambda: TabularMDP(P_OK, np.zeros((3, 2))), ValueError, "R must have shape [S, A] = (2, 2)"),
    (lambda: TabularMDP(P_OK, np.array([[0, np.nan], [0, 0]])), ValueError, "R must be finite"),
    (lambda: TabularMDP(P_OK, np.array([[0, np.inf], [0, 0]])), ValueError, "R[0, 1] = inf"),
    (lambda: TabularMDP(np.ones((2, 2)), R_OK), ValueError, "P must have shape [S, A, S]"),
    (lambda: TabularMDP(P_OK, R_OK, start=2), ValueError, "start must be a state index in [0, 1]"),
    (lambda: TabularMDP(P_OK, R_OK, terminal=[True, False]), ValueError, "start state 0 is term"),
    # schedules
    (lambda: schedules.linear(1.0, 0.0, 0), ValueError, "linear schedule episodes must be a pos"),
    (lambda: schedules.constant(2.0), ValueError, "epsilon must be in [0, 1], got 2.0"),
    (lambda: schedules.from_array([[0.1]]), ValueError, "must be 1-D"),
]


@pytest.mark.parametrize(("fn", "exc", "fragment"), CASES, ids=[c[2][:40] for c in CASES])
def test_bad_input_is_rejected_before_compiling(fn, exc, fragment):
    compiled = len(lanes._COMPILED)
    with pytest.raises(exc) as info:
        fn()
    assert fragment in str(info.value), str(info.value)
    assert len(lanes._COMPILED) == compiled, "an invalid call must not compile anything"


def test_case_count():
    # The closing note of the reliability work quotes this number.
    assert len(CASES) >= 60
