"""Records after listed episodes only (``predict(..., record=[...])``): the same numbers as
the record of every episode at those counts, bit for bit, in both loops; labelled by their
episode counts; and the checks of the list."""

from __future__ import annotations

import numpy as np
import pytest

import jaxgrid

KW = dict(v_init=0.5, n_episodes=40, n_runs=70, seed=2, states=[3])
POINTS = [1, 2, 5, 17, 40]


@pytest.mark.parametrize("learner,kw", [
    ("td0", {"alpha": [0.1, 0.3]}),  # the step-by-step loop
    ("mc_importance_sampling", {"sampling": ["ordinary", "weighted"]}),  # the episode loop
    ("offline_lambda_return", {"lam": 0.5}),  # the episode loop, on-policy
])
def test_listed_records_are_the_full_records_at_those_counts(learner, kw):
    full = jaxgrid.predict("random_walk", learner, **KW, **kw)
    for points in (POINTS, [0, *POINTS]):
        part = jaxgrid.predict("random_walk", learner, record=points, **KW, **kw)
        np.testing.assert_array_equal(part.episode_counts, points)
        np.testing.assert_array_equal(part.rms, full.rms[..., points])
        np.testing.assert_array_equal(part.named, full.named[..., points, :])
        np.testing.assert_array_equal(part.values, full.values)
        np.testing.assert_array_equal(part.steps, full.steps)
    assert full.every_episode and not part.every_episode


def test_a_result_of_listed_records_is_labelled_by_its_counts(tmp_path):
    res = jaxgrid.predict("random_walk", "td0", record=POINTS, **KW)
    assert "ep 40" in res.summary() and "area" not in res.summary()
    with pytest.raises(ValueError, match="area\\(\\) needs the error after every episode"):
        res.area()
    with pytest.raises(ValueError, match="episode 3 was not recorded"):
        res.summary(episodes=(3,))
    assert list(res.to_xarray().episode.values) == POINTS
    back = jaxgrid.prediction.load(res.save(tmp_path / "r.npz"))
    np.testing.assert_array_equal(back.episode_counts, POINTS)
    before_after = jaxgrid.predict("random_walk", "td0", record=False, **KW)
    np.testing.assert_array_equal(before_after.episode_counts, [0, 40])


@pytest.mark.parametrize("record,message", [
    ([], "non-empty increasing list"),
    ([5, 3], "non-empty increasing list"),
    ([1, 41], "episode count 41 is past n_episodes = 40"),
    ([-1, 2], "record must be an integer >= 0, got -1"),
    ("all", "record must be"),
])
def test_bad_record_lists_are_one_line_errors(record, message):
    with pytest.raises((ValueError, TypeError), match=message):
        jaxgrid.predict("random_walk", "td0", record=record, **KW)
