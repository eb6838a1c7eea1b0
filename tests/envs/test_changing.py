"""A world that changes during each run (``jaxgrid.envs.Changing``), through both training
loops, the command line and the report.

Everything here is exact. Before the switch a run is bit for bit the run on the first
phase alone; a world that switches at step 1 to a phase whose moves from the start are the
first phase's is bit for bit the run on that phase alone; and after the blocking maze's
wall moves no episode is shorter than the new shortest path.
"""

from __future__ import annotations

import numpy as np
import pytest

import jaxgrid
from jaxgrid import io, solvers
from jaxgrid.cli import main
from jaxgrid.envs import BlockingMaze, Changing, WindyGridWorld
from jaxgrid.report.reference import exact_reference
from tests.bitwise import ARRAYS

BEFORE, AFTER = BlockingMaze("before"), BlockingMaze("after")
WORLD = Changing([["blocking_maze", {"phase": "before"}], ["blocking_maze", {"phase": "after"}]],
                 switch_at=[1000])
#: q_learning runs in the step loop, mc_control in the episode loop.
KW = {"q_learning": dict(algo="q_learning", alpha=0.5),
      "mc_control": dict(algo="mc_control")}
COMMON = dict(epsilon=0.1, gamma=0.95, n_episodes=120, max_steps=3000, n_seeds=16, seed=4,
              progress=False)


def _starts(lengths: np.ndarray) -> np.ndarray:
    return np.cumsum(lengths, axis=-1) - lengths


@pytest.mark.parametrize("algo", sorted(KW))
def test_before_the_switch_a_run_is_the_first_phases(algo):
    world = jaxgrid.train(WORLD, **KW[algo], **COMMON)
    alone = jaxgrid.train(BEFORE, **KW[algo], **COMMON)
    ends = _starts(world.lengths) + world.lengths
    done = ends <= 1000  # episodes over by the switch
    assert done.sum() >= 5 and not done.all()
    np.testing.assert_array_equal(world.lengths[done], alone.lengths[done])
    np.testing.assert_array_equal(world.returns[done], alone.returns[done])
    # from the switch on, the wall is where it is after: nothing beats its 16 steps
    assert (world.lengths[_starts(world.lengths) >= 1000] >= 16).all()
    assert not np.array_equal(world.lengths, alone.lengths)


@pytest.mark.parametrize("algo", sorted(KW))
def test_a_switch_at_step_one_is_the_second_phase(algo):
    """The blocking maze's start is two rows below the wall, so the first step is the same
    in both phases: a world switching at step 1 trains as the second phase alone."""
    world = jaxgrid.train(Changing([BEFORE, AFTER], switch_at=[1]), **KW[algo], **COMMON)
    alone = jaxgrid.train(AFTER, **KW[algo], **COMMON)
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(world, name), getattr(alone, name))


def test_phase_params_are_a_schedule_of_params():
    """The windy grid's wind stops after step 1 (its start column has no wind): the run is
    the calm grid's; stopping after step 500 changes the runs from there."""
    calm = np.zeros(10, np.int32)
    kw = dict(algo="q_learning", alpha=0.5, epsilon=0.1, gamma=1.0, n_episodes=60,
              max_steps=2000, n_seeds=8, seed=1, progress=False)
    env = WindyGridWorld()
    world = jaxgrid.train(Changing([env, env], [1], phase_params=[{}, {"wind": calm}]), **kw)
    still = jaxgrid.train(env, env_params={"wind": calm}, **kw)
    np.testing.assert_array_equal(world.q, still.q)
    np.testing.assert_array_equal(world.lengths, still.lengths)
    later = Changing([env, env], [500], phase_params=[{}, {"wind": calm}])
    assert repr(later).endswith("phase_params=[{}, {'wind': [0, 0, 0, 0, 0, 0, 0, 0, 0, 0]}])")
    run = jaxgrid.train(later, **kw)
    windy = jaxgrid.train(env, **kw)
    done = _starts(run.lengths) + run.lengths <= 500
    np.testing.assert_array_equal(run.lengths[done], windy.lengths[done])
    # after the wind stops, the calm grid's shortest path (7 steps) becomes possible
    late = _starts(run.lengths) >= 500
    assert run.lengths[late].min() < 15 <= windy.lengths.min()


def test_phase_models_give_the_values_before_and_after():
    before, after = WORLD.phase_models()
    v0 = solvers.value_iteration(before.P, before.R, before.terminal, 0.95)[0]
    v1 = solvers.value_iteration(after.P, after.R, after.terminal, 0.95)[0]
    s = WORLD.start_state
    # the goal reward 1 after the shortest path: 10 steps before, 16 after
    np.testing.assert_allclose([v0[s], v1[s]], [0.95**9, 0.95**15], rtol=1e-12)
    with pytest.raises(NotImplementedError, match="one model per phase"):
        WORLD.model()


def test_sweep_and_report_rebuild_the_world(tmp_path, capsys):
    out = tmp_path / "world"
    envs = '[["blocking_maze", {"phase": "before"}], ["blocking_maze", {"phase": "after"}]]'
    rc = main(["sweep", "--env", "changing", "--env-arg", f"envs={envs}", "--env-arg",
               "switch_at=[1000]", "--alpha", "0.5", "--epsilon", "0.1", "--gamma", "0.95",
               "--episodes", "120", "--max-steps", "3000", "--seed", "4", "--seeds", "16",
               "--out", str(out), "--no-progress"])
    assert rc == 0, capsys.readouterr().err
    loaded = io.load(out)
    direct = jaxgrid.train(WORLD, **KW["q_learning"], **COMMON)
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(loaded, name), getattr(direct, name))
    assert repr(loaded.environment()) == repr(WORLD)
    assert exact_reference(loaded, missing="none") is None
    capsys.readouterr()
    assert main(["report", str(out), "--no-progress", "--last", "10"]) == 0
    assert "return" in capsys.readouterr().out
    assert (out / "figures" / "policy.png").exists()


@pytest.mark.parametrize(("call", "message"), [
    (lambda: Changing([BEFORE], []), "envs must list at least two phases"),
    (lambda: Changing([BEFORE, AFTER], [0]), "switch_at[0] must be"),
    (lambda: Changing([BEFORE, AFTER], [5, 6]), "2 phases need 1"),
    (lambda: Changing([BEFORE, AFTER, BEFORE], [50, 50]), "strictly increasing"),
    (lambda: Changing([BEFORE, jaxgrid.envs.DynaMaze()], [5]), "has start_state"),
    (lambda: Changing([BEFORE, WindyGridWorld()], [5]), "has n_states 70"),
    (lambda: Changing([BEFORE, 3], [5]), "envs[1] must be an Environment"),
    (lambda: Changing([BEFORE, AFTER], [5], phase_params=[{}, {"wind": 1}]),
     "phase_params[1] names 'wind'"),
    (lambda: Changing([BEFORE, AFTER], [5], phase_params=[{}]), "one dict per phase"),
    (lambda: jaxgrid.train(WORLD, n_episodes=10, max_steps=100),
     "switch_at[0] = 1000 is beyond the run: n_episodes x max_steps = 1000 steps at most"),
    (lambda: jaxgrid.predict(WORLD), "jaxgrid.predict does not support a world that changes"),
    (lambda: Changing([jaxgrid.envs.RandomFrozenLake(4), jaxgrid.envs.RandomFrozenLake(4)],
                      [5]), "draws per-run instances"),
])
def test_bad_input_is_a_one_line_error(call, message):
    with pytest.raises(ValueError) as err:
        call()
    assert message in str(err.value) and "\n" not in str(err.value)
