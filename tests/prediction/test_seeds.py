"""The seed contract of jaxgrid.predict: run i's numbers depend only on (seed, setting, i),
bit for bit, not on the runs or settings beside it nor on chunking."""

from __future__ import annotations

import numpy as np

import jaxgrid

KW = dict(alpha=[0.1, 0.3], v_init=0.5, n_episodes=8, seed=11, states=[3])


def test_a_run_is_the_same_in_batches_of_3_and_300_and_chunked():
    big = jaxgrid.predict("random_walk", "td_lambda", lam=0.7, n_runs=300, **KW)
    small = jaxgrid.predict("random_walk", "td_lambda", lam=0.7, n_runs=3, first_run=150,
                            **KW)
    np.testing.assert_array_equal(small.rms, big.rms[:, 150:153])
    np.testing.assert_array_equal(small.named, big.named[:, 150:153])
    np.testing.assert_array_equal(small.values, big.values[:, 150:153])
    np.testing.assert_array_equal(small.steps, big.steps[:, 150:153])
    chunked = jaxgrid.predict("random_walk", "td_lambda", lam=0.7, n_runs=300, chunk=64, **KW)
    np.testing.assert_array_equal(chunked.rms, big.rms)
    np.testing.assert_array_equal(chunked.values, big.values)
    # one setting alone, or beside others: the same numbers (settings share runs' streams)
    alone = jaxgrid.predict("random_walk", "td_lambda", lam=0.7, n_runs=3, first_run=150,
                            **{**KW, "alpha": 0.3})
    np.testing.assert_array_equal(alone.rms, small.rms[1])
    assert (big.steps[0] == big.steps[1]).all()  # common random numbers: the same walks
    assert len(np.unique(big.rms[0, :, -1])) > 200  # and different runs differ


def test_the_step_loop_and_the_episode_loop_agree_bitwise():
    # an online learner runs lane by lane; without its step it runs in the episode loop,
    # replaying the episodes with the same step function: the same numbers
    from jaxgrid.prediction import LEARNERS

    learner = LEARNERS["td_lambda"]
    kw = dict(lam=0.7, n_runs=3, first_run=150, **KW)
    online = jaxgrid.predict("random_walk", learner, **kw)
    episodic = jaxgrid.predict("random_walk", learner._replace(step=None), **kw)
    np.testing.assert_array_equal(online.rms, episodic.rms)
    np.testing.assert_array_equal(online.values, episodic.values)
    np.testing.assert_array_equal(online.steps, episodic.steps)
