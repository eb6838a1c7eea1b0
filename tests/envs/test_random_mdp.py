"""Random MDPs with b branches (Figure 8.8's tasks): a new task for every run, through
training, the exact references and the command line.

The oracle of a run's task is :func:`jaxgrid.planning.trajectory.task` under the run's key
(the planner's draw), and of the model the planner's own policy evaluation
(:func:`~jaxgrid.planning.trajectory.start_values`, written independently of
``RandomMDP.model``). The sampled step against the model is in ``tests/test_envs.py`` (its
``CASES``).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

import jaxgrid
from jaxgrid import io, rng
from jaxgrid.cli import main
from jaxgrid.envs import RandomMDP
from jaxgrid.planning import trajectory
from jaxgrid.report.reference import exact_reference, optimal_returns, policy_returns
from tests.bitwise import ARRAYS

ENV = RandomMDP(n_states=12, branches=3)
#: One compiled shape for the calls below: 2 settings x 128 seeds (300 seeds in calls of
#: 256 lanes, or run_sweep's chunks of 128 seeds).
KW = dict(algo="q_learning", alpha=[0.1, 0.5], epsilon=0.2, gamma=1.0, n_episodes=40,
          max_steps=60, seed=3, progress=False)
N_SEEDS = 300


def test_a_runs_task_is_the_planners_and_a_pure_function_of_seed_and_run():
    drawn = ENV.instance_params(9, np.arange(40))
    assert drawn["next_states"].dtype == np.int32 and drawn["rewards"].dtype == np.float32
    assert drawn["next_states"].shape == drawn["rewards"].shape == (40, ENV.n_entries)
    keys = rng.lane_keys(9, np.array([17]))
    nxt, rew = trajectory.task(keys[0, 0], keys[0, 1], 12, 3)
    np.testing.assert_array_equal(drawn["next_states"][17], np.asarray(nxt).reshape(-1))
    np.testing.assert_array_equal(drawn["rewards"][17], np.asarray(rew).reshape(-1))
    some = ENV.instance_params(9, np.array([31, 2, 17]))
    np.testing.assert_array_equal(some["rewards"], drawn["rewards"][[31, 2, 17]])
    np.testing.assert_array_equal(ENV.instance(9, 2).next_states, drawn["next_states"][2])
    assert not np.array_equal(ENV.instance(10, 2).rewards, drawn["rewards"][2])
    assert len({r.tobytes() for r in drawn["rewards"]}) == 40
    params = ENV.instance(9, 2, ENV.make_params(termination=0.3))
    assert params.termination == np.float32(0.3)


@pytest.mark.parametrize("branches", [1, 3])
def test_the_model_values_policies_as_the_planner_does(branches):
    """v_pi(0) of random policies: the model's finite-horizon evaluation (horizon long
    enough for 0.9^H to vanish) against trajectory.start_values (its own recursion)."""
    env = RandomMDP(n_states=30, branches=branches)
    params = env.instance(4, 1)
    policies = np.random.default_rng(0).integers(0, 2, (5, env.n_states))
    ours = policy_returns(env.model(params), policies, 1.0, 400)
    nxt = params.next_states.reshape(30, 2, branches)
    rew = params.rewards.reshape(30, 2, branches)
    term = float(params.termination)  # float32 0.1, as the model reads it
    theirs = trajectory.start_values(nxt, rew, policies[:, :30], term, tol=1e-12)
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-9)


@pytest.fixture(scope="module")
def full():
    return jaxgrid.train(ENV, n_seeds=N_SEEDS, chunk_seeds=256, **KW)


def test_a_run_trains_on_its_own_task_whatever_the_batch(full):
    few = jaxgrid.train(ENV, n_seeds=3, first_seed=120, **KW)
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(few, name), getattr(full, name)[:, 120:123])
    alone = jaxgrid.train(ENV, n_seeds=3, first_seed=120, **{**KW, "alpha": 0.5})
    np.testing.assert_array_equal(alone.q, full.q[1, 120:123])
    ref = exact_reference(full)
    assert ref.per_run and ref.optimum.shape == ref.greedy.shape == (2, N_SEEDS)
    run = 121
    model = ENV.model(ENV.instance(KW["seed"], run))
    best = optimal_returns(jaxgrid.envs.TabularMDP(model.P, model.R, model.terminal),
                           max_steps=KW["max_steps"])
    np.testing.assert_allclose(ref.optimum[:, run], best, rtol=0, atol=1e-9)
    greedy = policy_returns(model, full.greedy_policy()[:, run], 1.0, KW["max_steps"])
    np.testing.assert_allclose(ref.greedy[:, run], greedy, rtol=0, atol=1e-12)
    assert np.ptp(ref.optimum[0]) > 1.0  # the runs' optima differ with their tasks
    gap = ref.greedy_gap()
    assert (gap >= -1e-9).all()


def test_uniform_behaviour_returns_are_each_runs_exact_value():
    """epsilon = 1: every run acts uniformly at random on its own task (what it learns does
    not change its behaviour), so its
    mean return estimates its own v_uniform(0) (horizon 60, as trained). The z of the sum
    over the runs of (mean - exact) is N(0, 1) to within the CLT's error at 64 x 400
    episodes; |z| < 4.9 fails falsely with probability about 1e-6."""
    r = jaxgrid.train(ENV, algo="q_learning", alpha=0.1, epsilon=1.0, gamma=1.0,
                      n_episodes=400, max_steps=60, seed=5, n_seeds=64, progress=False)
    exact = np.empty(64)
    for i in range(64):
        m = ENV.model(ENV.instance(5, i))
        P, R = m.P.mean(axis=1), m.R.mean(axis=1)  # the uniform policy's chain
        v = np.zeros(ENV.n_states)
        for _ in range(60):
            v = np.where(m.terminal, 0.0, R + P @ v)
        exact[i] = v[0]
    returns = r.returns.astype(np.float64)
    diff = (returns.mean(axis=1) - exact).sum()
    se = np.sqrt((returns.var(axis=1, ddof=1) / returns.shape[1]).sum())
    assert abs(diff / se) < stats.norm.isf(1e-6 / 2)
    assert np.ptp(exact) > 1.0  # the runs' tasks really differ


def test_sweep_and_report_from_the_command_line(full, tmp_path, capsys):
    out = tmp_path / "mdp"
    rc = main(["sweep", "--env", "random_mdp", "--env-arg", "n_states=12", "--env-arg",
               "branches=3", "--alpha", "0.1,0.5", "--epsilon", "0.2", "--gamma", "1",
               "--episodes", "40", "--max-steps", "60", "--seed", "3", "--seeds",
               str(N_SEEDS), "--chunk-seeds", "128", "--out", str(out), "--no-progress"])
    assert rc == 0, capsys.readouterr().err
    loaded = io.load(out)
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(loaded, name), getattr(full, name))
    assert loaded.config["instance_fields"] == ["next_states", "rewards"]
    capsys.readouterr()
    assert main(["report", str(out), "--no-progress", "--last", "10"]) == 0
    text = capsys.readouterr().out
    assert "optimum (runs' mean)" in text
    frame = full.summary_frame(last=10, gaps=True)
    np.testing.assert_allclose(frame["optimum"], exact_reference(full).optimum.mean(-1))


@pytest.mark.parametrize(("call", "message"), [
    (lambda: RandomMDP(n_states=0), "n_states must be"),
    (lambda: RandomMDP(branches=0), "branches must be"),
    (lambda: RandomMDP(n_actions=0), "n_actions must be"),
    (lambda: ENV.make_params(termination=0.0), "termination must be"),
    (lambda: ENV.make_params(termination=1.5), "termination must be"),
    (lambda: ENV.make_params(next_states=np.zeros(5, np.int32)),
     "must have shape (72,)"),
    (lambda: ENV.make_params(next_states=np.full(72, 12, np.int32)),
     "next_states must be non-terminal states 0 .. 11"),
    (lambda: ENV.make_params(rewards=np.full(72, np.nan, np.float32)),
     "rewards must be finite"),
    (lambda: ENV.instance_params(0, [[1]]), "runs must be a 1-D array"),
    (lambda: jaxgrid.train(ENV, env_params={"rewards": np.zeros(72, np.float32)}),
     "draws rewards anew for every run"),
    (lambda: jaxgrid.predict(ENV), "jaxgrid.predict does not support per-run instances"),
])
def test_bad_input_is_a_one_line_error(call, message):
    with pytest.raises(ValueError) as err:
        call()
    assert message in str(err.value) and "\n" not in str(err.value)
