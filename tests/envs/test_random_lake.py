"""The random FrozenLake: a new map for every run, through training and the exact references.

Gymnasium is the oracle of the maps (``generate_random_map`` cell for cell) and of the
model on a map (its transition table from the map's ``desc``). A run's map is checked
end to end: run ``i`` trains bit for bit as ``FrozenLake(desc=...)`` of
``env.instance(seed, i)`` does with ``first_seed=i``, whatever the batch, the chunking
(``chunk_seeds``, ``run_sweep``) and the other settings of the call, and its exact
reference is that fixed lake's. Everything here is exact; the sampled step against the
model is in ``tests/test_envs.py`` (its ``CASES``).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

import jaxgrid
from jaxgrid import io, solvers
from jaxgrid.cli import main
from jaxgrid.envs import FrozenLake, RandomFrozenLake
from jaxgrid.envs.random_lake import FROZEN, GOAL, HOLE, random_tiles, tiles_desc
from jaxgrid.report.reference import exact_reference, optimal_returns, policy_returns
from tests.bitwise import ARRAYS
from tests.test_envs import _gym_model

gym = pytest.importorskip("gymnasium")
from gymnasium.envs.toy_text.frozen_lake import generate_random_map  # noqa: E402

ENV = RandomFrozenLake(size=4)
#: One compiled shape for the sweeps below: 2 settings x 128 seeds, or 300 seeds in calls
#: of 256 lanes (run_sweep's chunks of 128 seeds, train's chunk_seeds=256).
KW = dict(algo="q_learning", alpha=[0.1, 0.5], epsilon=0.2, gamma=0.95, n_episodes=30,
          max_steps=40, seed=7, q_init=1.0, progress=False)
N_SEEDS = 300


@pytest.mark.parametrize(("size", "p"), [(4, 0.8), (8, 0.8), (8, 0.5), (5, 1.0)])
def test_maps_are_gymnasiums_generate_random_map(size, p):
    for n in range(20):
        mine = tiles_desc(random_tiles(np.random.default_rng(n), size, p), size)
        assert mine == tuple(generate_random_map(size, p, seed=n)), n


@pytest.mark.parametrize(("slippery", "success_rate"),
                         [(True, float(np.float32(1 / 3))), (True, 0.5), (False, 1.0)])
def test_model_on_a_runs_map_equals_gymnasiums_table(slippery, success_rate):
    env = RandomFrozenLake(size=8, is_slippery=slippery)
    params = env.instance(3, 11, env.make_params(success_rate=success_rate))
    genv = gym.make("FrozenLake-v1", desc=list(env.desc(params)), is_slippery=slippery,
                    success_rate=success_rate).unwrapped
    P, R, terminal, start = _gym_model(genv, env.n_states, env.n_actions)
    m = env.model(params)
    np.testing.assert_array_equal(m.terminal, terminal)
    assert m.start == start == env.start_state == 0
    np.testing.assert_allclose(m.P, P, rtol=0, atol=1e-12)
    np.testing.assert_allclose(m.R, R, rtol=0, atol=1e-12)
    # the optimal values: value iteration on jaxgrid's model and on Gymnasium's table
    ours = solvers.value_iteration(m.P, m.R, m.terminal, 0.99)[0]
    theirs = solvers.value_iteration(P, R, terminal, 0.99)[0]
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-10)
    # is_terminal and the sampler read the same map: terminal cells absorb with reward 0
    s = jnp.arange(env.n_states, dtype=jnp.int32)
    np.testing.assert_array_equal(np.asarray(env.is_terminal(s, params)), terminal)
    dead = jnp.asarray(np.repeat(np.flatnonzero(terminal), 4), jnp.int32)
    a = jnp.tile(jnp.arange(4, dtype=jnp.int32), int(terminal.sum()))
    s2, event = env.transition(dead, a, (jnp.full(dead.shape, 0.5),), params)
    np.testing.assert_array_equal(np.asarray(s2), np.asarray(dead))
    np.testing.assert_array_equal(np.asarray(env.reward(dead, a, s2, event, params)), 0.0)


def test_runs_have_their_own_maps_a_pure_function_of_seed_and_run():
    env = RandomFrozenLake(size=8)
    tiles = env.instance_params(5, np.arange(50))["tiles"]
    assert tiles.dtype == np.int32 and tiles.shape == (50, 64)
    assert len({t.tobytes() for t in tiles}) == 50  # every run its own map
    assert (tiles[:, 0] == FROZEN).all() and (tiles[:, -1] == GOAL).all()
    assert 0.1 < (tiles == HOLE).mean() < 0.3  # about 1 - p of the cells
    # a run's map does not depend on the other runs drawn with it, nor on their order
    some = env.instance_params(5, np.array([42, 3, 17]))["tiles"]
    np.testing.assert_array_equal(some, tiles[[42, 3, 17]])
    np.testing.assert_array_equal(env.instance(5, 17).tiles, tiles[17])
    assert not np.array_equal(env.instance(6, 17).tiles, tiles[17])  # the seed matters
    # the other params are the given ones
    params = env.instance(5, 17, env.make_params(success_rate=0.5, hole_reward=-1.0))
    assert params.success_rate == np.float32(0.5) and params.hole_reward == np.float32(-1)


@pytest.fixture(scope="module")
def full():
    return jaxgrid.train(ENV, n_seeds=N_SEEDS, chunk_seeds=256, **KW)


def test_a_run_trains_on_its_own_map_whatever_the_batch(full):
    """Run i, trained alone (a batch of 3), in the sweep of 300 seeds in chunks, and in a
    call with another setting: bit for bit the same, and the same as a fixed FrozenLake
    with run i's map (the same keys, the same uniforms, the same step arithmetic)."""
    few = jaxgrid.train(ENV, n_seeds=3, first_seed=120, **KW)
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(few, name), getattr(full, name)[:, 120:123])
    alone = jaxgrid.train(ENV, n_seeds=3, first_seed=120, **{**KW, "alpha": 0.5})
    np.testing.assert_array_equal(alone.returns, full.returns[1, 120:123])
    np.testing.assert_array_equal(alone.q, full.q[1, 120:123])
    run = 121
    lake = FrozenLake(desc=ENV.desc(ENV.instance(KW["seed"], run)))
    fixed = jaxgrid.train(lake, n_seeds=1, first_seed=run, **KW)
    np.testing.assert_array_equal(fixed.returns[:, 0], full.returns[:, run])
    np.testing.assert_array_equal(fixed.q[:, 0], full.q[:, run])
    # and its exact reference is that fixed lake's
    ref = exact_reference(full)
    assert ref.per_run and ref.optimum.shape == ref.greedy.shape == (2, N_SEEDS)
    best = optimal_returns(lake, max_steps=KW["max_steps"])
    np.testing.assert_allclose(ref.optimum[:, run], best, rtol=0, atol=1e-12)
    policies = full.greedy_policy()[:, run]
    greedy = policy_returns(lake.model(), policies, 1.0, KW["max_steps"])
    np.testing.assert_allclose(ref.greedy[:, run], greedy, rtol=0, atol=1e-12)
    assert np.ptp(ref.optimum[0]) > 0.1  # the runs' optima differ with their maps
    np.testing.assert_array_equal(ref.optimum[0], ref.optimum[1])  # the same map per run
    np.testing.assert_allclose(ref.setting_optimum(), ref.optimum.mean(-1))
    gap = ref.greedy_gap()
    assert (gap >= -1e-12).all() and (gap <= ref.optimum + 1e-12).all()


def test_run_sweep_and_report_from_the_command_line(full, tmp_path, capsys):
    out = tmp_path / "lake"
    rc = main(["sweep", "--env", "random_frozenlake", "--env-arg", "size=4", "--alpha",
               "0.1,0.5", "--epsilon", "0.2", "--gamma", "0.95", "--episodes", "30",
               "--max-steps", "40", "--seed", "7", "--q-init", "1", "--seeds", str(N_SEEDS),
               "--chunk-seeds", "128", "--out", str(out), "--no-progress"])
    assert rc == 0, capsys.readouterr().err
    loaded = io.load(out)
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(loaded, name), getattr(full, name))
    assert loaded.config["instance_fields"] == ["tiles"]
    eager = exact_reference(full)
    lazy = exact_reference(io.load(out, lazy=True))
    np.testing.assert_array_equal(lazy.optimum, eager.optimum)
    np.testing.assert_array_equal(lazy.greedy, eager.greedy)
    capsys.readouterr()
    assert main(["report", str(out), "--no-progress", "--last", "10"]) == 0
    text = capsys.readouterr().out
    assert "optimum (runs' mean)" in text and "optimum: per run" in text
    frame = full.summary_frame(last=10, gaps=True)
    np.testing.assert_allclose(frame["optimum"], eager.optimum.mean(-1))
    np.testing.assert_allclose(frame["online_gap_mean"], eager.online_gap(full, 10).mean(-1))
    np.testing.assert_allclose(frame["greedy_gap_mean"], eager.greedy_gap().mean(-1))
    row = text.split("alpha")[1].splitlines()[1].split()  # the first setting's row
    assert f"{frame['optimum'][0]:.4f}" in row
    assert "every seed on its own instance" in full.summary()
    figures = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert figures == ["final_performance.png", "learning_curves.png", "policy.png"]


def test_environments_without_instances_never_call_the_hook(monkeypatch):
    from jaxgrid.engine import lanes
    from jaxgrid.envs import Environment

    def boom(self, seed, runs):
        raise AssertionError("instance_params called")

    monkeypatch.setattr(Environment, "instance_params", boom)
    env = FrozenLake("4x4")
    x = lanes.lane_inputs(env, {"epsilon": np.zeros(1, np.int32)}, (), np.zeros(4, int),
                          np.arange(4), 0, np.zeros((1, 64), np.float32), np.ones(4, bool))
    assert np.asarray(x.env_params.success_rate).shape == (4,)


@pytest.mark.parametrize(("call", "message"), [
    (lambda: ENV.make_params(tiles=np.zeros(9)), "env_params['tiles'] must have shape (16,)"),
    (lambda: ENV.make_params(tiles=[0] * 15 + [3]), "tiles must hold the codes 0 (frozen)"),
    (lambda: ENV.make_params(tiles=[1] + [0] * 14 + [2]), "tiles[0] is the start"),
    (lambda: ENV.make_params(tiles=[0, 1, 0, 0, 1] + [0] * 10 + [2]),
     "tiles has no path from the start to a goal: SHFF/HFFF/FFFF/FFFG"),
    (lambda: ENV.make_params(tiles=[0] * 16), "tiles has no path"),
    (lambda: RandomFrozenLake(size=1), "size must be"),
    (lambda: RandomFrozenLake(p=0.0), "p (the probability of a frozen cell) must be"),
    (lambda: RandomFrozenLake(p=True), "p (the probability of a frozen cell) must be"),
    (lambda: RandomFrozenLake(size=12, p=0.05).instance(0, 0), "no 12x12 map with a path"),
    (lambda: ENV.instance(0, -1), "run must be"),
    (lambda: ENV.instance_params(0, [[1]]), "runs must be a 1-D array"),
    (lambda: FrozenLake().instance(0, 0), "has no per-run instances"),
    (lambda: jaxgrid.train(ENV, env_params={"tiles": [0] * 15 + [2]}),
     "env_params['tiles']: RandomFrozenLake(size=4, p=0.8, is_slippery=True) draws tiles "
     "anew for every run"),
    (lambda: jaxgrid.train(ENV, env_params={"tiles": [[0] * 15 + [2]] * 2}),
     "cannot be set or swept"),
    (lambda: jaxgrid.predict(ENV), "jaxgrid.predict does not support per-run instances"),
])
def test_bad_input_is_a_one_line_error(call, message):
    with pytest.raises(ValueError) as err:
        call()
    assert message in str(err.value) and "\n" not in str(err.value)
