"""Tests for jaxgrid.stats.comparisons against SciPy and brute-force definitions.

Closed-form quantities (U statistic, Welch t, paired t) are compared at floating-point
precision.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("scipy")
import scipy.stats as sst  # noqa: E402

from jaxgrid import stats  # noqa: E402
from jaxgrid.stats import comparisons  # noqa: E402

# --------------------------------------------------------------------------------------
# probability of improvement: bootstrap
# --------------------------------------------------------------------------------------


def test_probability_of_improvement_ci_batched_equals_looped():
    rng = np.random.default_rng(3)
    x, y = rng.integers(0, 6, size=(4, 15)), rng.integers(0, 6, size=(4, 12))
    est, lo, hi = stats.probability_of_improvement(x, y, ci=True, n_resamples=200, rng=8)
    for i in range(4):
        r = stats.probability_of_improvement(x[i], y[i], ci=True, n_resamples=200, rng=8)
        np.testing.assert_allclose(r, (est[i], lo[i], hi[i]), rtol=1e-13)
    assert np.all((lo <= est) & (est <= hi))
    again = stats.probability_of_improvement(x, y, ci=True, n_resamples=200, rng=8)
    np.testing.assert_array_equal(again, (est, lo, hi))


def test_probability_of_improvement_fast_bootstrap_equals_reranking():
    """The O(n+m) weighted-prefix-sum bootstrap equals re-ranking each resample."""
    rng = np.random.default_rng(10)
    x = rng.integers(0, 4, size=(2, 3, 9)).astype(float)
    y = rng.normal(size=(2, 3, 7)).round(1)
    fast = comparisons._poi_bootstrap(x, y, 50, np.random.default_rng(4), 1 << 20)
    g = np.random.default_rng(4)
    ix, iy = g.integers(0, 9, size=(50, 9)), g.integers(0, 7, size=(50, 7))
    slow = comparisons._poi_last(x[..., ix], y[..., iy])
    np.testing.assert_allclose(fast, slow, rtol=1e-14)


# --------------------------------------------------------------------------------------
# two-sample tests
# --------------------------------------------------------------------------------------


def test_probability_of_improvement_matches_definition_and_mannwhitney():
    rng = np.random.default_rng(0)
    x = rng.integers(0, 5, size=(3, 2, 11)).astype(float)  # many ties
    y = rng.integers(0, 5, size=(3, 2, 8)).astype(float)
    p = stats.probability_of_improvement(x, y)
    brute = (x[..., :, None] > y[..., None, :]).mean((-1, -2)) + 0.5 * (
        x[..., :, None] == y[..., None, :]
    ).mean((-1, -2))
    np.testing.assert_allclose(p, brute, rtol=1e-13)
    u = sst.mannwhitneyu(x, y, axis=-1).statistic
    np.testing.assert_allclose(p, u / (11 * 8), rtol=1e-13)
    np.testing.assert_allclose(stats.probability_of_improvement(y, x), 1 - p, rtol=1e-13)
    assert stats.probability_of_improvement([1, 2, 3], [1, 2, 3]) == 0.5


@pytest.mark.parametrize("alternative", ["two-sided", "less", "greater"])
def test_welch_t_matches_scipy(alternative):
    rng = np.random.default_rng(1)
    x, y = rng.normal(0.3, 1.0, size=(5, 12)), rng.normal(0.0, 2.0, size=(5, 20))
    r = stats.welch_t(x, y, alternative=alternative)
    ref = sst.ttest_ind(x, y, axis=-1, equal_var=False, alternative=alternative)
    np.testing.assert_allclose(r.statistic, ref.statistic, rtol=1e-13)
    np.testing.assert_allclose(r.pvalue, ref.pvalue, rtol=1e-12)
    if hasattr(ref, "df"):
        np.testing.assert_allclose(r.df, ref.df, rtol=1e-12)
    sp = np.sqrt((11 * x.var(-1, ddof=1) + 19 * y.var(-1, ddof=1)) / 30)
    d = (x.mean(-1) - y.mean(-1)) / sp
    np.testing.assert_allclose(r.cohens_d, d, rtol=1e-13)
    np.testing.assert_allclose(r.mean_diff, x.mean(-1) - y.mean(-1), rtol=1e-13)
    # exact J vs the classic approximation 1 - 3/(4k - 1): agree to O(k^-2)
    np.testing.assert_allclose(r.hedges_g, d * (1 - 3 / (4 * 30 - 1)), rtol=1e-4)
    assert np.all(np.abs(r.hedges_g) < np.abs(r.cohens_d))


@pytest.mark.parametrize("alternative", ["two-sided", "less", "greater"])
def test_mann_whitney_matches_scipy(alternative):
    rng = np.random.default_rng(2)
    x, y = rng.integers(0, 10, size=(4, 30)), rng.integers(2, 12, size=(4, 25))
    r = stats.mann_whitney(x, y, alternative=alternative)
    ref = sst.mannwhitneyu(x, y, axis=-1, alternative=alternative)
    np.testing.assert_array_equal(r.statistic, ref.statistic)
    np.testing.assert_allclose(r.pvalue, ref.pvalue, rtol=1e-13)
    np.testing.assert_allclose(r.cles, stats.probability_of_improvement(x, y), rtol=1e-13)
    np.testing.assert_allclose(r.rank_biserial, 2 * r.cles - 1, rtol=1e-13)
    small = stats.mann_whitney([1.0, 4.0, 5.0], [2.0, 3.0], method="exact")
    ref = sst.mannwhitneyu([1.0, 4.0, 5.0], [2.0, 3.0], method="exact")
    assert small.statistic == ref.statistic and small.pvalue == ref.pvalue


@pytest.mark.parametrize("test", ["t", "wilcoxon"])
def test_paired_difference(test):
    rng = np.random.default_rng(4)
    common = rng.normal(size=(3, 40))  # common random numbers shared by seed index
    x = common + 0.5 + 0.3 * rng.normal(size=(3, 40))
    y = common + 0.3 * rng.normal(size=(3, 40))
    r = stats.paired_difference(x, y, test=test, level=0.9)
    m, lo, hi = stats.mean_ci(x - y, level=0.9)
    np.testing.assert_allclose((r.mean_diff, r.lo, r.hi), (m, lo, hi), rtol=1e-13)
    ref = sst.ttest_rel(x, y, axis=-1) if test == "t" else sst.wilcoxon(x - y, axis=-1)
    np.testing.assert_allclose(r.statistic, ref.statistic, rtol=1e-13)
    np.testing.assert_allclose(r.pvalue, ref.pvalue, rtol=1e-12)
    np.testing.assert_allclose(r.cohens_dz, m / (x - y).std(-1, ddof=1), rtol=1e-13)
    assert r.n == 40
    # Pairing is far more powerful than an unpaired test on the same data: the common
    # part cancels in the pairs (paired p about 1e-8) but not in Welch's variances (p about
    # 0.03). In 500,000 simulated rows the paired p (t or Wilcoxon) was at most 0.055 times
    # Welch's, so a false failure is far rarer than 1e-6.
    assert np.all(r.pvalue < stats.welch_t(x, y).pvalue)
    with pytest.raises(ValueError, match="paired samples must have identical shapes"):
        stats.paired_difference(x, y[:, :-1])

