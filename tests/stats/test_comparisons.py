"""Tests for jaxgrid.stats.comparisons against SciPy and brute-force definitions.

Closed-form quantities (U statistic, Welch t, paired t, binomial tails, Holm's adjustment)
are compared at floating-point precision.
"""

from __future__ import annotations

import itertools
import math
from fractions import Fraction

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


# --------------------------------------------------------------------------------------
# compare_paired, rate_test, holm (exact: no statistical check, no false-failure rate)
# --------------------------------------------------------------------------------------


def _compare_paired_cases():
    rng = np.random.default_rng(21)
    common = rng.normal(size=40)  # common random numbers shared by seed index
    yield common + 0.2 + 0.5 * rng.normal(size=40), common + 0.5 * rng.normal(size=40)
    yield rng.integers(0, 6, size=25).astype(float), rng.integers(0, 6, size=25).astype(float)
    yield rng.exponential(size=8), rng.exponential(size=8) + 0.3


@pytest.mark.parametrize("case", range(3))
def test_compare_paired_matches_scipy(case):
    x, y = list(_compare_paired_cases())[case]
    r = stats.compare_paired(x, y)
    assert set(r) == {"diff", "lo", "hi", "p_paired", "p_welch", "p_mw", "dz", "poi",
                      "identical"}
    assert r["identical"] is False
    assert all(type(v) is float for k, v in r.items() if k != "identical")
    d = x - y
    lo, hi = sst.t.interval(0.95, d.size - 1, loc=d.mean(), scale=sst.sem(d))
    np.testing.assert_allclose([r["diff"], r["lo"], r["hi"]], [d.mean(), lo, hi], rtol=1e-12)
    np.testing.assert_allclose(
        r["p_paired"], sst.ttest_rel(x, y, alternative="greater").pvalue, rtol=1e-12
    )
    np.testing.assert_allclose(
        r["p_welch"],
        sst.ttest_ind(x, y, equal_var=False, alternative="greater").pvalue,
        rtol=1e-12,
    )
    np.testing.assert_allclose(
        r["p_mw"], sst.mannwhitneyu(x, y, alternative="greater").pvalue, rtol=1e-12
    )
    np.testing.assert_allclose(r["dz"], d.mean() / d.std(ddof=1), rtol=1e-12)
    brute = (x[:, None] > y[None, :]).mean() + 0.5 * (x[:, None] == y[None, :]).mean()
    np.testing.assert_allclose(r["poi"], brute, rtol=1e-13)


@pytest.mark.filterwarnings("ignore:Precision loss:RuntimeWarning")  # scipy, constant data
def test_compare_paired_degenerate_samples():
    same = stats.compare_paired(np.full(6, 2.0), [2.0] * 6)
    assert same == {"diff": 0.0, "lo": 0.0, "hi": 0.0, "p_paired": 1.0, "p_welch": 1.0,
                    "p_mw": 1.0, "dz": 0.0, "poi": 0.5, "identical": True}
    # both samples constant: Welch's t is undefined, its p is 0 or 1 by the means' order
    up = stats.compare_paired(np.full(6, 3.0), np.full(6, 1.0))
    down = stats.compare_paired(np.full(6, 1.0), np.full(6, 3.0))
    assert (up["p_welch"], down["p_welch"]) == (0.0, 1.0)
    assert (up["poi"], down["poi"]) == (1.0, 0.0) and up["diff"] == 2.0
    with pytest.raises(ValueError, match="1-D samples of the same length"):
        stats.compare_paired(np.ones((2, 5)), np.zeros((2, 5)))
    with pytest.raises(ValueError, match="1-D samples of the same length"):
        stats.compare_paired(np.ones(5), np.zeros(4))


@pytest.mark.parametrize(
    ("k", "n", "threshold"),
    [(10, 10, 0.5), (0, 7, 0.3), (17, 20, 0.6), (97, 100, 0.9), (190, 200, 0.95), (3, 4, 0.0)],
)
def test_rate_test_is_the_exact_binomial_upper_tail(k, n, threshold):
    p = stats.rate_test(k, n, threshold)
    assert type(p) is float
    ref = sst.binomtest(k, n, threshold, alternative="greater").pvalue
    np.testing.assert_allclose(p, ref, rtol=1e-13)
    # P(K >= k) under Binomial(n, threshold), summed exactly in rationals
    t = Fraction(threshold)
    tail = sum(math.comb(n, j) * t**j * (1 - t) ** (n - j) for j in range(k, n + 1))
    np.testing.assert_allclose(p, float(tail), rtol=1e-10, atol=1e-300)


def test_rate_test_is_valid_at_every_rate_of_the_null():
    """Exact enumeration: under H0 (rate <= threshold) the test rejects at 0.05 with
    probability at most 0.05, and at the boundary rate it uses almost all of it."""
    n, threshold, alpha = 40, 0.8, 0.05
    reject = np.array([stats.rate_test(k, n, threshold) <= alpha for k in range(n + 1)])
    for rate in (0.8, 0.7, 0.5):
        size = sst.binom.pmf(np.arange(n + 1), n, rate)[reject].sum()
        assert size <= alpha
    assert sst.binom.pmf(np.arange(n + 1), n, threshold)[reject].sum() > 0.02


def _holm_closed_testing(p):
    """Brute force: closed testing with Bonferroni tests of every intersection (Holm 1979,
    the procedure it shortcuts): H_i's adjusted p is the largest Bonferroni p,
    min(1, |S| min_{j in S} p_j), over all sets S of hypotheses that contain i."""
    p = [1.0 if math.isnan(v) else v for v in p]
    m = len(p)
    adj = []
    for i in range(m):
        others = [j for j in range(m) if j != i]
        best = 0.0
        for size in range(m):
            for rest in itertools.combinations(others, size):
                s = (i, *rest)
                best = max(best, min(1.0, len(s) * min(p[j] for j in s)))
        adj.append(best)
    return np.array(adj)


def _holm_step_down(p, alpha):
    """Holm's procedure at level alpha: reject the smallest p-values in turn while
    p_(k) <= alpha / (m - k + 1); return which hypotheses are rejected."""
    p = np.nan_to_num(np.asarray(p, float), nan=1.0)
    m = p.size
    rejected = np.zeros(m, bool)
    for k, i in enumerate(np.argsort(p, kind="stable")):
        if p[i] > alpha / (m - k):
            break
        rejected[i] = True
    return rejected


def _holm_families():
    rng = np.random.default_rng(5)
    for m in range(1, 9):
        yield rng.uniform(size=m) ** 3
    yield [0.01, 0.04, 0.03]
    yield [0.02, 0.02, 0.02, 0.5, 0.02]  # ties
    yield [0.3, float("nan"), 0.001, 0.0, 0.9]  # NaN counts as 1; a p of exactly 0
    yield [0.6, 0.7, 0.8]  # every adjusted value capped at 1
    yield rng.uniform(0, 0.02, size=8).round(3)  # ties among small p-values


@pytest.mark.parametrize("p", list(_holm_families()))
def test_holm_matches_closed_testing_and_the_step_down_procedure(p):
    adj = stats.holm(p)
    assert adj.shape == (len(p),)
    np.testing.assert_allclose(adj, _holm_closed_testing(p), rtol=1e-15, atol=0)
    # rejecting adj <= alpha is Holm's step-down procedure at alpha (levels strictly
    # between the adjusted values, below 1 where the cap makes the two differ)
    edges = np.unique(np.concatenate([[0.0], adj, [1.0]]))
    for alpha in (edges[:-1] + edges[1:]) / 2:
        np.testing.assert_array_equal(adj <= alpha, _holm_step_down(p, alpha), err_msg=alpha)


def test_holm_small_example_and_validation():
    np.testing.assert_allclose(stats.holm([0.01, 0.04, 0.03]), [0.03, 0.06, 0.06], rtol=1e-15)
    assert stats.holm([]).shape == (0,)
    with pytest.raises(ValueError, match="1-D"):
        stats.holm([[0.1, 0.2]])
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        stats.holm([0.1, 1.5])
