"""Input checks shared by the jaxgrid.stats modules: levels, shapes, NaN, choices, seeds."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("scipy")

from jaxgrid import stats  # noqa: E402


@pytest.mark.parametrize("level", [0.0, 1.0, -0.1, 1.5, float("nan"), True])
def test_bad_level(level):
    for fn in (stats.mean_ci, stats.bootstrap_ci, stats.summarize):
        with pytest.raises(ValueError, match="level"):
            fn([1.0, 2.0, 3.0], level=level)
    with pytest.raises(ValueError, match="level"):
        stats.learning_curve(np.ones((3, 4)), level=level)


def test_validation_messages():
    x = np.arange(10.0)
    with pytest.raises(ValueError, match="n_resamples must be a positive integer, got 0"):
        stats.bootstrap_ci(x, n_resamples=0)
    with pytest.raises(ValueError, match="n_resamples"):
        stats.probability_of_improvement(x, x, ci=True, n_resamples=-5)
    with pytest.raises(ValueError, match=r"x is empty"):
        stats.mean_ci([])
    with pytest.raises(ValueError, match=r"y is empty"):
        stats.welch_t(x, np.zeros((0,)))
    bad = x.copy()
    bad[[3, 7]] = np.nan
    with pytest.raises(ValueError, match=r"x contains 2 NaN value\(s\).*first at index \(3,\)"):
        stats.iqm(bad)
    with pytest.raises(ValueError, match=r"y contains 2 NaN"):
        stats.mann_whitney(x, bad)
    with pytest.raises(ValueError, match=r"returns contains 2 NaN"):
        stats.learning_curve(bad.reshape(2, 5))
    with pytest.raises(ValueError, match=r"curve contains"):
        stats.episodes_to_threshold(bad, 1.0)
    with pytest.raises(ValueError, match="do not broadcast"):
        stats.welch_t(np.ones((3, 5)), np.ones((4, 5)))
    with pytest.raises(ValueError, match="threshold"):
        stats.episodes_to_threshold(np.ones((3, 5)), np.ones(4))
    with pytest.raises(ValueError, match="at least 2"):
        stats.mean_ci([1.0])
    with pytest.raises(ValueError, match=r"method must be one of .*method='basic'"):
        stats.bootstrap_ci(x, method="basic")
    with pytest.raises(ValueError, match="statistic='trimmed'"):
        stats.bootstrap_ci(x, statistic="trimmed")
    with pytest.raises(ValueError, match="callable statistic must reduce"):
        stats.bootstrap_ci(x, statistic=lambda a, axis: a)
    with pytest.raises(ValueError, match="axis=2 is out of range"):
        stats.iqm(x, axis=2)
    with pytest.raises(ValueError, match="test must be one of"):
        stats.paired_difference(x, x, test="sign")
    with pytest.raises(ValueError, match="window"):
        stats.episodes_to_threshold(x, 1.0, window=0)
    with pytest.raises(TypeError, match="rng"):
        stats.bootstrap_ci(x, rng="seed")
