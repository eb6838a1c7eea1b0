"""Tests for jaxgrid.stats.aggregates (IQM, optimality gap) against SciPy and rliable."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("scipy")
import scipy.stats as sst  # noqa: E402

from jaxgrid import stats  # noqa: E402

# --------------------------------------------------------------------------------------
# iqm / optimality gap
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 7, 8, 10, 33, 100])
def test_iqm_matches_trim_mean(n):
    x = np.random.default_rng(n).standard_cauchy(size=(3, n, 2))
    np.testing.assert_allclose(
        stats.iqm(x, axis=1), sst.trim_mean(x, 0.25, axis=1), rtol=1e-13, atol=1e-13
    )
    np.testing.assert_allclose(
        stats.iqm(x, axis=None), sst.trim_mean(x, 0.25, axis=None), rtol=1e-13, atol=1e-13
    )


def test_iqm_with_ties_and_integers():
    x = np.array([[0, 0, 1, 1, 1, 5, 5, 9], [3, 3, 3, 3, 3, 3, 3, 3]])
    np.testing.assert_allclose(stats.iqm(x), sst.trim_mean(x, 0.25, axis=-1), rtol=1e-15)


def test_optimality_gap():
    x = np.array([[0.2, 1.3, 0.9], [1.0, 0.5, 0.0]])
    np.testing.assert_allclose(stats.optimality_gap(x, 1.0), [(0.8 + 0.1) / 3, 1.5 / 3])
    # per-task optimum broadcast along the sample axis
    np.testing.assert_allclose(
        stats.optimality_gap(x, np.array([1.0, 0.5, 1.0]), axis=0),
        [0.4, 0.0, 0.55],
    )
    with pytest.raises(ValueError, match="optimum"):
        stats.optimality_gap(x, np.ones((3, 3)))


# --------------------------------------------------------------------------------------
# rliable oracle
# --------------------------------------------------------------------------------------


def test_against_rliable():
    from rliable import metrics  # in the test extra: a missing rliable fails, not skips
    rng = np.random.default_rng(0)
    scores = rng.gamma(2.0, 0.4, size=(25, 6))  # (runs, tasks)
    other = rng.gamma(2.0, 0.35, size=(20, 6))
    np.testing.assert_allclose(
        stats.iqm(scores, axis=None), metrics.aggregate_iqm(scores), rtol=1e-13
    )
    for gamma in (1.0, 0.5):
        np.testing.assert_allclose(
            stats.optimality_gap(scores, gamma, axis=None),
            metrics.aggregate_optimality_gap(scores, gamma),
            rtol=1e-12,
        )
    per_task = stats.probability_of_improvement(scores, other, axis=0)
    np.testing.assert_allclose(
        per_task.mean(), metrics.probability_of_improvement(scores, other), rtol=1e-13
    )
    ints = rng.integers(0, 3, size=(10, 4)).astype(float)  # heavy ties
    ints2 = rng.integers(0, 3, size=(9, 4)).astype(float)
    np.testing.assert_allclose(
        stats.probability_of_improvement(ints, ints2, axis=0).mean(),
        metrics.probability_of_improvement(ints, ints2),
        rtol=1e-13,
    )
