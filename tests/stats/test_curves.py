"""Tests for jaxgrid.stats.curves (learning curves, episodes to a threshold)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("scipy")

from jaxgrid import stats  # noqa: E402


def test_learning_curve_t_and_window():
    rng = np.random.default_rng(6)
    r = rng.normal(size=(2, 8, 23))  # (settings, seeds, episodes)
    lc = stats.learning_curve(r, axis_seed=-2, window=1)
    np.testing.assert_array_equal(lc.episodes, np.arange(23))
    m, lo, hi = stats.mean_ci(r, axis=1)
    np.testing.assert_allclose((lc.mean, lc.lo, lc.hi), (m, lo, hi), rtol=1e-13)
    lc5 = stats.learning_curve(r, window=5, level=0.9)
    assert lc5.mean.shape == (2, 4)
    np.testing.assert_allclose(lc5.episodes, [2, 7, 12, 17])
    blocks = r[..., :20].reshape(2, 8, 4, 5).mean(-1)
    m, lo, hi = stats.mean_ci(blocks, axis=1, level=0.9)
    np.testing.assert_allclose((lc5.mean, lc5.lo, lc5.hi), (m, lo, hi), rtol=1e-13)
    # seed axis first
    lc0 = stats.learning_curve(np.moveaxis(r, 1, 0), axis_seed=0)
    np.testing.assert_allclose(lc0.lo, lc.lo, rtol=1e-13)
    with pytest.raises(ValueError, match="axis_seed"):
        stats.learning_curve(r, axis_seed=-1)
    with pytest.raises(ValueError, match="window"):
        stats.learning_curve(r, window=24)


def test_learning_curve_bootstrap():
    r = np.random.default_rng(6).exponential(size=(10, 30))
    a = stats.learning_curve(r, window=3, method="bootstrap", n_resamples=500, rng=1)
    b = stats.learning_curve(r, window=3, method="bootstrap", n_resamples=500, rng=1)
    np.testing.assert_array_equal(a.lo, b.lo)
    assert a.mean.shape == (10,) and np.all((a.lo <= a.mean) & (a.mean <= a.hi))
    blocks = r.reshape(10, 10, 3).mean(-1)
    ref = stats.bootstrap_ci(blocks.T, n_resamples=500, rng=1)
    np.testing.assert_allclose((a.mean, a.lo, a.hi), ref, rtol=1e-13)


def test_episodes_to_threshold():
    c = np.array([[0.0, 0.5, 1.0, 0.2, 1.0, 1.0], [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]])
    np.testing.assert_array_equal(stats.episodes_to_threshold(c, 1.0), [2, -1])
    np.testing.assert_array_equal(stats.episodes_to_threshold(c, [1.0, 0.3]), [2, 3])
    # trailing 2-episode average: [.25, .75, .6, .6, 1.0] -> first >= 0.9 at episode 5
    np.testing.assert_array_equal(stats.episodes_to_threshold(c, 0.9, window=2), [5, -1])
    assert stats.episodes_to_threshold(c[1], 0.0) == 0
    assert stats.episodes_to_threshold(c[1], 0.05, direction="below") == 0
    assert stats.episodes_to_threshold(-c[1], -0.25, direction="below") == 3
    # vectorized == looped, episode axis elsewhere
    rng = np.random.default_rng(0)
    curves = np.cumsum(rng.uniform(size=(4, 5, 50)), axis=-1) / 25
    thr = rng.uniform(0.2, 2.5, size=(4, 5))
    out = stats.episodes_to_threshold(curves, thr, window=4)
    assert out.dtype == np.int64
    for i in range(4):
        for j in range(5):
            assert out[i, j] == stats.episodes_to_threshold(curves[i, j], thr[i, j], window=4)
    out0 = stats.episodes_to_threshold(np.moveaxis(curves, -1, 0), thr, axis=0, window=4)
    np.testing.assert_array_equal(out0, out)
