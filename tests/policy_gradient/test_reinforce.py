"""REINFORCE over linear-softmax features (jaxgrid.policy_gradient): episode-for-episode
agreement with a one-agent NumPy reference on the same random numbers, the exact value of
a fixed policy, the seed contract, and fail-fast validation.

False-failure rate: ``test_a_fixed_policy_earns_its_exact_value``, one |z| < 4.89 check
(normal tails of a mean of 10,240 i.i.d. episode totals): 1e-6. The reference comparisons
are exact up to float rounding (float32 here, float64 there): an action flips only when
a uniform falls within the rounding of the probabilities (about 1e-7) of its threshold,
so with these fixed seeds the test is deterministic (a different seed would fail with
probability about 1e-7 per step, below 1e-3 for the ~6,000 steps compared).
"""

from __future__ import annotations

import numpy as np
import pytest

from jaxgrid import policy_gradient as pg
from jaxgrid.envs import ShortCorridor
from jaxgrid.policy_gradient import loop
from tests import budget
from tests.policy_gradient.reference import agent_uniforms, reinforce_run

ENV = ShortCorridor()
BOOK = pg.LinearSoftmax.state_blind(4, [[0, 1], [1, 0]], [-1.47, 1.47], clip=0.05)


@pytest.mark.parametrize("learner,kw", [
    ("reinforce", {"alpha": [2**-12, 2**-13]}),
    ("reinforce_baseline", {"alpha": 2**-9, "alpha_w": [2**-6, 2**-3]}),
])
def test_matches_numpy_reference_episode_for_episode(learner, kw):
    """The book's steps (larger ones bring the policy to the clip, where the gradient
    jumps, so that float32 and float64 rounding part ways within a few dozen episodes)."""
    E, runs = 40, 3
    res = pg.run(learner, ENV, BOOK, n_episodes=E, n_runs=runs, seed=13, **kw)
    axis = res.axes[0]
    assert res.truncated.sum() == 0
    for j, value in enumerate(kw[axis]):
        hp = {**kw, axis: value}
        for i in range(runs):
            u = agent_uniforms(13, i, int(res.steps[j, i]) + 1)
            totals, lengths, theta, w = reinforce_run(
                ENV, BOOK.features.astype(np.float64), BOOK.theta0, 0.05, u, E, hp["alpha"],
                alpha_w=hp.get("alpha_w"))
            np.testing.assert_array_equal(res.lengths[j, i], lengths)
            np.testing.assert_array_equal(res.total_reward[j, i], totals)
            np.testing.assert_allclose(res.theta[j, i], theta, rtol=1e-4, atol=1e-6)
            if res.w is not None:
                np.testing.assert_allclose(res.w[j, i], w, rtol=1e-4, atol=1e-5)
    assert np.all(res.total_reward == -res.lengths)  # -1 on every step, the last included
    # the policy learns: p(right) moves up from 0.05 towards p* = 0.586
    assert res.probs[..., -1, 1].mean() > res.probs[..., 0, 1].mean() > 0.0


def test_general_features_and_discounting_match_the_reference():
    """Features that tell the states apart, a state-dependent baseline and gamma < 1."""
    rng = np.random.default_rng(3)
    x = rng.normal(size=(4, 2, 3)).astype(np.float32)
    x_v = rng.normal(size=(4, 2)).astype(np.float32)
    policy = pg.LinearSoftmax(x, [0.1, -0.2, 0.3])
    assert not policy.blind
    res = pg.run("reinforce_baseline", ENV, policy, n_episodes=25, n_runs=2, seed=5,
                 alpha=0.05, alpha_w=0.02, gamma=0.9, baseline_features=x_v)
    for i in range(2):
        u = agent_uniforms(5, i, int(res.steps[i]) + 1)
        totals, lengths, theta, w = reinforce_run(ENV, x.astype(np.float64), [0.1, -0.2, 0.3],
                                                  0.0, u, 25, 0.05, gamma=0.9, alpha_w=0.02,
                                                  x_v=x_v)
        np.testing.assert_array_equal(res.lengths[i], lengths)
        np.testing.assert_allclose(res.theta[i], theta, rtol=1e-4, atol=1e-5)
        np.testing.assert_allclose(res.w[i], w, rtol=1e-4, atol=1e-5)


def test_a_fixed_policy_earns_its_exact_value():
    """With a step so small that the policy cannot move, the mean total reward is the
    exact v(p) of the start state (the closed form, and policy_evaluation on the model)."""
    res = pg.run("reinforce", ENV, BOOK, alpha=1e-30, n_episodes=40, n_runs=256, seed=2)
    p = float(BOOK.probs(BOOK.theta0, 0)[1])
    v = ENV.start_value(p)
    totals = res.total_reward.astype(np.float64).ravel()
    z = (totals.mean() - v) / (totals.std(ddof=1) / np.sqrt(totals.size))
    assert abs(z) < budget.Z_MAX, (totals.mean(), v, z)
    np.testing.assert_array_equal(res.probs[..., 1], np.float32(p))


def test_run_i_is_the_same_whatever_runs_beside_it():
    """Bitwise: a run's numbers depend only on (seed, setting, run index)."""
    common = dict(n_episodes=30, seed=11)
    big = pg.run("reinforce", ENV, BOOK, alpha=[2**-12, 2**-10], n_runs=70, **common)
    one = pg.run("reinforce", ENV, BOOK, alpha=2**-10, n_runs=1, first_run=66, **common)
    few = pg.run("reinforce", ENV, BOOK, alpha=[2**-12, 2**-10], n_runs=70, chunk_runs=50,
                 devices=1, **common)
    for name in ("total_reward", "lengths", "probs", "theta", "steps"):
        np.testing.assert_array_equal(getattr(one, name)[0], getattr(big, name)[1, 66])
        np.testing.assert_array_equal(getattr(few, name), getattr(big, name))


def test_a_baseline_is_common_random_numbers_with_reinforce():
    """Both learners draw the same numbers by run: their first episodes are the same."""
    a = pg.run("reinforce", ENV, BOOK, n_episodes=3, n_runs=8, seed=4)
    b = pg.run("reinforce_baseline", ENV, BOOK, n_episodes=3, n_runs=8, seed=4)
    np.testing.assert_array_equal(a.lengths[:, 0], b.lengths[:, 0])


def test_episodes_are_cut_at_max_steps():
    res = pg.run("reinforce", ENV, BOOK, n_episodes=5, n_runs=4, max_steps=3)
    assert res.lengths.max() == 3 and res.truncated.sum() == np.sum(res.lengths == 3)


@pytest.mark.parametrize("call,match", [
    (lambda: pg.run("reinforce", ENV, BOOK, alpha=0.0, n_episodes=1), r"alpha must be in \(0"),
    (lambda: pg.run("reinforce", ENV, BOOK, alpha=[0.1, -1], n_episodes=1), r"alpha\[1\]"),
    (lambda: pg.run("reinforce_baseline", ENV, BOOK, alpha_w=0, n_episodes=1), "alpha_w"),
    (lambda: pg.run("reinforce", ENV, BOOK, alpha_w=0.1, n_episodes=1),
     "unexpected hyperparameter 'alpha_w'"),
    (lambda: pg.run("reinforce", ENV, BOOK, gamma=1.5, n_episodes=1), "gamma"),
    (lambda: pg.run("reinfroce", ENV, BOOK, n_episodes=1), "did you mean 'reinforce'"),
    (lambda: pg.run("reinforce", ENV, BOOK, n_episodes=0), "n_episodes"),
    (lambda: pg.run("reinforce", ENV, BOOK, n_episodes=1, max_steps=0), "max_steps"),
    (lambda: pg.run("reinforce", ENV, BOOK, n_episodes=1, record_state=4), "record_state"),
    (lambda: pg.run("reinforce_baseline", ENV, BOOK, n_episodes=1,
                    baseline_features=np.ones((3, 1))), "baseline_features"),
    (lambda: pg.run("reinforce", ENV, pg.LinearSoftmax(np.ones((5, 2, 1)), [0.0]),
                    n_episodes=1), "5 states x 2 actions"),
    (lambda: pg.LinearSoftmax.state_blind(4, [[0, 1], [1, 0]], [0.0, 0.0], clip=0.5), "clip"),
    (lambda: pg.LinearSoftmax.state_blind(4, [[0, 1], [1, 0]], [0.0, 0.0], clip=-0.1),
     "clip"),
    (lambda: pg.LinearSoftmax.state_blind(4, [[0, 1], [1, 0]], [0.0, 0.0, 1.0]), "theta0"),
    (lambda: pg.LinearSoftmax(np.ones((4, 3, 1)), [0.0], clip=0.1), "needs two actions"),
    (lambda: pg.LinearSoftmax(np.ones((4, 2)), [0.0]), "features"),
])
def test_bad_input_fails_before_compiling(call, match):
    before = len(loop._COMPILED)
    with pytest.raises((ValueError, TypeError), match=match) as info:
        call()
    assert "\n" not in str(info.value)
    assert len(loop._COMPILED) == before
