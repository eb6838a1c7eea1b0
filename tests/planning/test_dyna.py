"""Dyna-Q and Dyna-Q+ in a changing maze: step-for-step agreement with a one-agent NumPy
reference on the same random words, the exact special cases, the switch's timing, the seed
contract, agreement in distribution with an independent NumPy sample, and fail-fast
validation."""

from __future__ import annotations

import numpy as np
import pytest

from jaxgrid import planning, stats
from jaxgrid.planning import World
from tests.planning.reference import dyna_run, greedy_length, numpy_draw, threefry_draw

# a small world whose wall moves after step 60: episodes are short, so the switch, the
# goal restarts and the model's overwriting all happen within 200 steps
BEFORE = ("...G", ".#..", "S...")
AFTER = ("...G", "..#.", "S...")
WORLD = World([BEFORE, AFTER], switch_at=[60])
T = 200
COMMON = dict(alpha=0.3, gamma=0.9, epsilon=0.2, n_steps=T, n_runs=3, seed=7)


@pytest.mark.parametrize("learner,untried,kappa", [("dyna_q", False, 0.0),
                                                   ("dyna_q_plus", True, 0.01)])
def test_matches_numpy_reference_step_for_step(learner, untried, kappa):
    kw = {} if learner == "dyna_q" else {"kappa": kappa}
    res = planning.run(learner, WORLD, n=[0, 3], **COMMON, **kw)
    assert res.axes == ("n",)
    for j, n in enumerate((0, 3)):
        for i in range(3):
            cum, eps, q = dyna_run(WORLD, T, threefry_draw(7, i, T, n), n=n, alpha=0.3,
                                   gamma=0.9, epsilon=0.2, kappa=kappa, untried=untried)
            np.testing.assert_array_equal(res.cum_reward[j, i], cum)
            np.testing.assert_array_equal(res.episodes[j, i], eps)
            np.testing.assert_array_equal(res.q[j, i], q)
    # the runs reach the goal, before and after the switch
    assert res.episodes[..., 59].sum() > 0 and (res.episodes[..., -1] > res.episodes[..., 59]).any()


def test_dyna_q_plus_without_bonus_and_untried_actions_is_dyna_q():
    a = planning.run("dyna_q", WORLD, n=3, **COMMON)
    b = planning.run("dyna_q_plus", WORLD, n=3, kappa=0.0, untried=False, **COMMON)
    for name in ("cum_reward", "episodes", "q"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    # the footnote's untried actions alone change the runs, even without a bonus
    c = planning.run("dyna_q_plus", WORLD, n=3, kappa=0.0, **COMMON)
    assert not np.array_equal(a.q, c.q)


def test_n_zero_is_q_learning_for_both_learners():
    a = planning.run("dyna_q", WORLD, n=0, **COMMON)
    b = planning.run("dyna_q_plus", WORLD, n=0, kappa=0.5, **COMMON)
    np.testing.assert_array_equal(a.q, b.q)  # no planning: neither bonus nor model matter
    cum, eps, q = dyna_run(WORLD, T, threefry_draw(7, 0, T, 0), n=0, alpha=0.3, gamma=0.9,
                           epsilon=0.2)
    np.testing.assert_array_equal(a.q[0], q)


def test_the_map_switches_exactly_after_the_given_step():
    fixed = planning.run("dyna_q", World([BEFORE]), n=3, **COMMON)
    moved = planning.run("dyna_q", WORLD, n=3, **COMMON)
    # steps 0..59 play the first map in both; step 60 on the second map in `moved`
    np.testing.assert_array_equal(fixed.cum_reward[:, :60], moved.cum_reward[:, :60])
    assert not np.array_equal(fixed.episodes, moved.episodes)
    assert WORLD.phase(59) == 0 and WORLD.phase(60) == 1


def test_run_i_depends_only_on_seed_setting_and_index():
    full = planning.run("dyna_q_plus", WORLD, n=[0, 3], kappa=[0.0, 0.01], n_steps=T,
                        n_runs=6, seed=3, record_every=20)
    part = planning.run("dyna_q_plus", WORLD, n=3, kappa=0.01, n_steps=T, n_runs=3,
                        first_run=2, seed=3, record_every=20, chunk_runs=2)
    np.testing.assert_array_equal(full.cum_reward[1, 1, 2:5], part.cum_reward)
    np.testing.assert_array_equal(full.q[1, 1, 2:5], part.q)
    np.testing.assert_array_equal(part.steps, np.arange(20, T + 1, 20))
    # settings share the runs' random numbers, not their outcomes
    assert not np.array_equal(full.q[1, 0], full.q[1, 1])


def test_optimal_values_of_each_phase():
    w = World.blocking()
    v = w.optimal_values(gamma=0.95)[:, w.start_state]
    # the shortest paths take 10 steps before the change and 16 after; the reward arrives
    # on the last step, discounted gamma**(steps - 1)
    np.testing.assert_allclose(v, [0.95**9, 0.95**15], rtol=1e-12)
    v = World.shortcut().optimal_values(gamma=0.95)[:, w.start_state]
    np.testing.assert_allclose(v, [0.95**15, 0.95**9], rtol=1e-12)


# Agreement in distribution with an independent NumPy sample on the blocking maze (switch
# after step 300 of 900, so that both phases matter): Welch's t-test per recorded step
# (300, 600, 900) on Dyna-Q+'s cumulative reward, 64 jaxgrid runs against 12 NumPy runs.
# Under the null each p-value is uniform (the t approximation of Welch's statistic), so
# p > 1e-6 (tests/budget.py's ALPHA) fails falsely with probability 1e-6 per test: 3e-6 at
# most for the three (Bonferroni); the seeds are fixed.
def test_agrees_in_distribution_with_independent_numpy_runs():
    world = World.blocking(switch_at=300)
    res = planning.run("dyna_q_plus", world, n=5, alpha=1.0, kappa=1e-3, n_steps=900,
                       n_runs=64, seed=11, record_every=300)
    gen = np.random.default_rng(2024)
    ref = np.stack([dyna_run(world, 900, numpy_draw(gen), n=5, alpha=1.0, gamma=0.95,
                             epsilon=0.1, kappa=1e-3, untried=True)[0]
                    for _ in range(12)])[:, 299::300]
    for j in range(3):
        p = stats.welch_t(res.cum_reward[:, j], ref[:, j]).pvalue
        assert p > 1e-6, (j, p)
    assert res.cum_reward[:, -1].mean() > 2  # the runs learn: it is not 0 against 0


def test_snapshots_of_q_match_the_reference_after_those_steps():
    # per run and per setting: run i of setting j keeps Q after steps[j, i, :]
    steps = np.array([[[1, 60, 200], [5, 61, 150], [33, 34, 35]],
                      [[2, 2, 200], [7, 99, 100], [60, 120, 180]]])
    res = planning.run("dyna_q", WORLD, n=[0, 3], snapshot_at=steps, **COMMON)
    assert res.q_snapshots.shape == (2, 3, 3, WORLD.n_states, 4)
    for j, n in enumerate((0, 3)):
        for i in range(3):
            trace: list[np.ndarray] = []
            dyna_run(WORLD, T, threefry_draw(7, i, T, n), n=n, alpha=0.3, gamma=0.9,
                     epsilon=0.2, trace=trace)
            for k, step in enumerate(steps[j, i]):
                np.testing.assert_array_equal(res.q_snapshots[j, i, k], trace[step - 1])
    # snapshots change nothing else; one list serves every run
    plain = planning.run("dyna_q", WORLD, n=[0, 3], **COMMON)
    np.testing.assert_array_equal(plain.q, res.q)
    assert plain.q_snapshots is None and plain.solved_step is None
    shared = planning.run("dyna_q", WORLD, n=3, snapshot_at=[T], **COMMON)
    np.testing.assert_array_equal(shared.q_snapshots[:, 0], plain.q[1])


@pytest.mark.parametrize("within", [1.0, 1.5])
def test_dyna_notes_when_the_greedy_path_is_solved(within):
    res = planning.run("dyna_q", WORLD, n=[0, 3], solved_within=within, **COMMON)
    allowed = np.floor(within * WORLD.shortest_paths()[0] + 1e-9)
    tables = WORLD.tables()
    for j, n in enumerate((0, 3)):
        for i in range(3):
            trace: list[np.ndarray] = []
            dyna_run(WORLD, T, threefry_draw(7, i, T, n), n=n, alpha=0.3, gamma=0.9,
                     epsilon=0.2, trace=trace)
            ok = [greedy_length(WORLD, q, int(WORLD.phase(t)), tables) <= allowed
                  for t, q in enumerate(trace)]
            want = ok.index(True) + 1 if any(ok) else -1
            assert res.solved_step[j, i] == want
            assert res.solved_updates[j, i] == (want * (n + 1) if want > 0 else -1)
    assert (res.solved_step > 0).any()
