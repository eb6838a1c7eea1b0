"""Prioritized sweeping: step-for-step agreement with a one-agent NumPy implementation of
the book's box (a dict as the queue) on the same random words, with the unbounded queue
and a bounded one that drops entries."""

from __future__ import annotations

import numpy as np
import pytest

from jaxgrid import planning
from jaxgrid.planning import World
from tests.planning.reference import sweeping_run, threefry_draw
from tests.planning.test_dyna import WORLD

T = 200


@pytest.mark.parametrize("queue_size", [None, 2])
def test_matches_numpy_reference_step_for_step(queue_size):
    kw = dict(n=3, alpha=0.3, gamma=0.9, epsilon=0.2, theta=1e-4)
    res = planning.run("prioritized_sweeping", WORLD, n_steps=T, n_runs=3, seed=5,
                       queue_size=queue_size, **kw)
    for i in range(3):
        cum, eps, ups, q, solved = sweeping_run(WORLD, T, threefry_draw(5, i, T, 0),
                                                queue_size=queue_size, **kw)
        np.testing.assert_array_equal(res.cum_reward[i], cum)
        np.testing.assert_array_equal(res.episodes[i], eps)
        np.testing.assert_array_equal(res.updates[i], ups)
        np.testing.assert_array_equal(res.q[i], q)
        assert res.solved_updates[i] == solved
        assert ups[res.solved_step[i] - 1] == solved  # the step it was solved at
    assert (res.solved_updates > 0).all() and (res.updates[:, -1] > 3 * 10).all()
    np.testing.assert_allclose(res.curve("updates").mean, res.updates.mean(axis=0))
    assert (res.at(T, "updates") == res.updates[:, -1]).all()


def test_a_small_queue_changes_the_sweeps():
    kw = dict(n=3, alpha=0.3, gamma=0.9, epsilon=0.2, theta=1e-4, n_steps=T, n_runs=3, seed=5)
    full = planning.run("prioritized_sweeping", WORLD, **kw)
    small = planning.run("prioritized_sweeping", WORLD, queue_size=2, **kw)
    assert not np.array_equal(full.updates, small.updates)
    # a queue as large as the pairs is the unbounded queue
    same = planning.run("prioritized_sweeping", WORLD, queue_size=WORLD.n_states * 4, **kw)
    np.testing.assert_array_equal(full.q, same.q)


def test_scaled_maze_and_solved_within():
    from jaxgrid.envs.maze import DYNA_MAZE

    w = World.scaled(DYNA_MAZE, 2)
    rows = w.mazes[0].map
    assert (len(rows), len(rows[0])) == (12, 18)
    assert rows[4][0] == "S" and rows[0][16] == "G"  # (2, 0) and (0, 8) scaled by 2
    assert "".join(rows).count("#") == 4 * "".join(DYNA_MAZE).count("#")
    assert World.scaled(DYNA_MAZE, 1).mazes[0].map == DYNA_MAZE
    np.testing.assert_array_equal(w.shortest_paths(), [28])  # 14 steps, each doubled
    # a laxer criterion is met no later, in updates
    kw = dict(n=3, alpha=0.3, gamma=0.9, epsilon=0.2, theta=1e-4, n_steps=T, n_runs=3, seed=5)
    strict = planning.run("prioritized_sweeping", WORLD, **kw)
    lax = planning.run("prioritized_sweeping", WORLD, solved_within=2.0, **kw)
    np.testing.assert_array_equal(strict.q, lax.q)
    assert ((lax.solved_updates <= strict.solved_updates) & (lax.solved_updates >= 0)).all()


@pytest.mark.parametrize("learner", ["prioritized_sweeping", "dyna_q"])
def test_stop_when_solved_is_the_full_run_cut_at_its_solved_step(learner):
    # 11 runs: blocks finish at different steps, and a padded lane joins them
    kw = dict(n=3, alpha=0.3, gamma=0.9, epsilon=0.2, n_steps=T, n_runs=11, seed=5,
              solved_within=1.0)
    if learner == "prioritized_sweeping":
        kw["theta"] = 1e-4
    full = planning.run(learner, WORLD, **kw)
    cut = planning.run(learner, WORLD, record_every=T, stop_when_solved=True, **kw)
    np.testing.assert_array_equal(cut.solved_step, full.solved_step)
    np.testing.assert_array_equal(cut.solved_updates, full.solved_updates)
    solved = full.solved_step > 0
    assert solved.sum() >= 6 and (full.solved_step < T).any()
    at = np.where(solved, full.solved_step, T) - 1  # the records at the step it stopped
    runs = np.arange(11)
    np.testing.assert_array_equal(cut.cum_reward[:, 0], full.cum_reward[runs, at])
    np.testing.assert_array_equal(cut.episodes[:, 0], full.episodes[runs, at])
    if learner == "prioritized_sweeping":
        np.testing.assert_array_equal(cut.updates[:, 0], full.updates[runs, at])


def test_stop_when_solved_needs_one_record_and_a_criterion():
    kw = dict(n=3, n_steps=T, n_runs=2, stop_when_solved=True)
    with pytest.raises(ValueError, match="stop_when_solved=True needs solved_within"):
        planning.run("dyna_q", WORLD, record_every=T, **kw)
    with pytest.raises(ValueError, match="record_every=1"):
        planning.run("prioritized_sweeping", WORLD, **kw)
    with pytest.raises(TypeError, match="stop_when_solved must be True or False"):
        planning.run("dyna_q", WORLD, n_steps=T, stop_when_solved="yes")
