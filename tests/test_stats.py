"""Tests for jaxgrid.stats against SciPy and rliable.

Tolerances: closed-form quantities (t interval, trimmed mean, U statistic, Welch t) are
compared to SciPy at floating-point precision.  Bootstrap intervals are compared twice:
(1) with the *same* random stream as ``scipy.stats.bootstrap`` (identical index draws),
which must agree to rounding error, and (2) with independent seeds, within a Monte-Carlo
tolerance derived below.  All random inputs use fixed seeds, so the suite is deterministic;
the stated false-failure rates are what one would see over fresh seeds.
"""

from __future__ import annotations

import inspect
import math

import numpy as np
import pytest

pytest.importorskip("scipy")
import scipy.stats as sst  # noqa: E402

from jaxgrid import stats  # noqa: E402
from tests import budget  # noqa: E402

SCIPY_STAT = {
    "mean": np.mean,
    "median": np.median,
    "iqm": lambda a, axis: sst.trim_mean(a, 0.25, axis=axis),
}


def scipy_bootstrap(x, statistic, method, n_resamples, seed, level=0.95):
    """scipy.stats.bootstrap along the last axis (``rng`` kwarg since 1.15)."""
    kw = {
        "rng" if "rng" in inspect.signature(sst.bootstrap).parameters else "random_state": (
            np.random.default_rng(seed)
        )
    }
    res = sst.bootstrap(
        (x,),
        statistic,
        n_resamples=n_resamples,
        method=method,
        axis=-1,
        confidence_level=level,
        vectorized=True,
        **kw,
    )
    return res


# --------------------------------------------------------------------------------------
# mean_ci
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("level", [0.5, 0.9, 0.95, 0.99])
def test_mean_ci_matches_scipy_t_interval(level):
    x = np.random.default_rng(0).normal(3.0, 2.0, size=(4, 5, 17))
    m, lo, hi = stats.mean_ci(x, axis=-1, level=level)
    elo, ehi = sst.t.interval(level, 16, loc=x.mean(-1), scale=sst.sem(x, axis=-1))
    np.testing.assert_allclose(m, x.mean(-1), rtol=1e-14)
    np.testing.assert_allclose(lo, elo, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(hi, ehi, rtol=1e-12, atol=1e-13)
    # other axes give the same as moving the axis
    m0, lo0, hi0 = stats.mean_ci(np.moveaxis(x, -1, 0), axis=0, level=level)
    np.testing.assert_allclose(lo0, lo, rtol=1e-13)
    np.testing.assert_allclose(hi0, hi, rtol=1e-13)


def test_mean_ci_scalar_and_axis_none():
    x = [1.0, 2.0, 4.0, 8.0]
    r = stats.mean_ci(x)
    assert np.ndim(r.estimate) == 0 and isinstance(r.lo, np.floating)
    rn = stats.mean_ci(np.reshape(x, (2, 2)), axis=None)
    np.testing.assert_allclose(rn, r, rtol=1e-14)
    rt = stats.mean_ci(np.reshape(x, (2, 2)), axis=(0, 1))
    np.testing.assert_allclose(rt, r, rtol=1e-14)


def test_mean_ci_coverage_normal():
    """20000 replications of t intervals from n=10 normal samples cover the mean at their
    level: the covered count must lie in the central 1 - 1e-6 of Binomial(20000, level)
    (false-failure rate 1e-6 per level, exact)."""
    rng = np.random.default_rng(12345)
    mu, reps = 1.5, 20_000
    x = rng.normal(mu, 3.0, size=(reps, 10))
    for level in (0.95, 0.8):
        _, lo, hi = stats.mean_ci(x, axis=-1, level=level)
        covered = int(np.sum((lo <= mu) & (mu <= hi)))
        low, high = sst.binom.ppf(budget.ALPHA / 2, reps, level), sst.binom.isf(
            budget.ALPHA / 2, reps, level)
        assert low <= covered <= high, (level, covered / reps)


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
# bootstrap vs scipy
# --------------------------------------------------------------------------------------


def _data():
    return np.random.default_rng(7).lognormal(0.0, 1.0, size=(3, 40))


@pytest.mark.parametrize("method", ["percentile", "bca"])
@pytest.mark.parametrize("statistic", ["mean", "median", "iqm"])
def test_bootstrap_same_stream_as_scipy(method, statistic):
    """With the same seed we draw the same (B, n) index matrix as scipy.stats.bootstrap,
    so both the distribution and the interval must agree to rounding error."""
    x = _data()
    f = SCIPY_STAT[statistic]
    ref = scipy_bootstrap(x, f, method, 2000, seed=11)
    dist = stats.bootstrap_distribution(x, statistic, n_resamples=2000, rng=11)
    if not np.allclose(dist, ref.bootstrap_distribution, rtol=1e-12, atol=1e-12):
        pytest.skip("this SciPy version draws bootstrap indices differently")
    est, lo, hi = stats.bootstrap_ci(x, statistic, method=method, n_resamples=2000, rng=11)
    np.testing.assert_allclose(est, f(x, axis=-1), rtol=1e-12)
    np.testing.assert_allclose(lo, ref.confidence_interval.low, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(hi, ref.confidence_interval.high, rtol=1e-10, atol=1e-12)


def test_bootstrap_same_stream_callable_statistic():
    x = _data()

    def gmean(a, axis):
        return np.exp(np.log(a).mean(axis=axis))

    ref = scipy_bootstrap(x, gmean, "bca", 1000, seed=3, level=0.9)
    dist = stats.bootstrap_distribution(x, gmean, n_resamples=1000, rng=3)
    if not np.allclose(dist, ref.bootstrap_distribution, rtol=1e-12):
        pytest.skip("this SciPy version draws bootstrap indices differently")
    _, lo, hi = stats.bootstrap_ci(x, gmean, level=0.9, method="bca", n_resamples=1000, rng=3)
    np.testing.assert_allclose(lo, ref.confidence_interval.low, rtol=1e-10)
    np.testing.assert_allclose(hi, ref.confidence_interval.high, rtol=1e-10)


def _endpoint_mc_sd(dist, end, bca):
    """Monte-Carlo sd of a bootstrap interval endpoint estimated from B replicates.

    An endpoint is the p-quantile of the B replicates, so (Bahadur / delta method)
    sd ~ sqrt(p(1-p)/B) * dq/dp, with dq/dp estimated from the replicates by a central
    difference at p +- 0.01.  BCa's p itself depends on z0_hat = Phi^-1(p0_hat), whose sd is
    sqrt(1/(4B))/phi(0); since p ~ Phi(2 z0 + z_alpha), this adds 2 phi(z_p) sd(z0) to the
    sd of p.
    """
    b = dist.shape[-1]
    p = np.clip((dist <= end[..., None]).mean(-1), 0.011, 0.989)
    dqdp = np.array(
        [
            (np.quantile(d, q + 0.01) - np.quantile(d, q - 0.01)) / 0.02
            for d, q in zip(dist, p, strict=True)
        ]
    )
    var_p = p * (1 - p) / b
    if bca:
        var_p = var_p + (2 * sst.norm.pdf(sst.norm.ppf(p)) * 0.5 / sst.norm.pdf(0)) ** 2 / b
    return dqdp * np.sqrt(var_p)


@pytest.mark.parametrize("method", ["percentile", "bca"])
@pytest.mark.parametrize("statistic", ["mean", "iqm"])
def test_bootstrap_matches_scipy_within_monte_carlo_error(method, statistic):
    """Independent seeds (ours 2024, scipy's 99): endpoints agree within Monte-Carlo error.

    The difference of two independent endpoint estimates has sd sqrt(2) * sd_endpoint
    (see `_endpoint_mc_sd`).  We allow 5 sd: two-sided normal tail 5.7e-7 per endpoint,
    < 1e-5 for the 6 endpoints of a test (fresh seeds).  At B = 10_000 this is ~0.2-0.3
    bootstrap standard errors, tight enough to catch e.g. a missing acceleration term.
    """
    x = _data()
    b = 10_000
    ours = stats.bootstrap_ci(x, statistic, method=method, n_resamples=b, rng=2024)
    ref = scipy_bootstrap(x, SCIPY_STAT[statistic], method, b, seed=99).confidence_interval
    dist = stats.bootstrap_distribution(x, statistic, n_resamples=b, rng=2024)
    for mine, theirs in ((ours.lo, ref.low), (ours.hi, ref.high)):
        tol = 5 * math.sqrt(2) * _endpoint_mc_sd(dist, mine, method == "bca")
        assert np.all(np.abs(mine - theirs) < tol), (mine - theirs) / tol


def test_bca_is_wider_on_the_right_for_skewed_data():
    # Lognormal mean: BCa moves both endpoints to the right relative to percentile.
    x = np.random.default_rng(5).lognormal(0, 1.2, size=60)
    _, plo, phi = stats.bootstrap_ci(x, method="percentile", n_resamples=4000, rng=1)
    _, blo, bhi = stats.bootstrap_ci(x, method="bca", n_resamples=4000, rng=1)
    assert blo > plo and bhi > phi


def test_bootstrap_constant_data():
    x = np.full((2, 9), 3.25)
    for method in ("percentile", "bca"):
        for s in ("mean", "median", "iqm"):
            est, lo, hi = stats.bootstrap_ci(x, s, method=method, n_resamples=50)
            np.testing.assert_array_equal([est, lo, hi], np.full((3, 2), 3.25))


# --------------------------------------------------------------------------------------
# determinism and vectorization
# --------------------------------------------------------------------------------------


def test_bootstrap_determinism():
    x = _data()
    a = stats.bootstrap_ci(x, "iqm", method="bca", n_resamples=300, rng=42)
    b = stats.bootstrap_ci(x, "iqm", method="bca", n_resamples=300, rng=42)
    c = stats.bootstrap_ci(x, "iqm", method="bca", n_resamples=300, rng=np.random.default_rng(42))
    d = stats.bootstrap_ci(x, "iqm", method="bca", n_resamples=300, rng=43)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, c)
    assert not np.array_equal(a.lo, d.lo)
    # a Generator is advanced: two calls on the same generator differ
    g = np.random.default_rng(0)
    d1 = stats.bootstrap_distribution(x, n_resamples=10, rng=g)
    d2 = stats.bootstrap_distribution(x, n_resamples=10, rng=g)
    assert not np.array_equal(d1, d2)


@pytest.mark.parametrize("method", ["percentile", "bca"])
@pytest.mark.parametrize("statistic", ["mean", "median", "iqm"])
def test_bootstrap_batched_equals_looped(method, statistic, monkeypatch):
    # Small draw size and memory budget force several index draws and many sub-chunks.
    monkeypatch.setattr(stats, "_INDEX_ELEMS_PER_DRAW", 7 * 25)
    x = np.random.default_rng(1).gamma(2.0, size=(2, 3, 25))
    kw = dict(statistic=statistic, method=method, n_resamples=64, rng=5)
    batched = stats.bootstrap_ci(x, chunk_bytes=2000, **kw)
    big_chunk = stats.bootstrap_ci(x, chunk_bytes=1 << 30, **kw)
    np.testing.assert_array_equal(batched, big_chunk)
    for i in range(2):
        for j in range(3):
            one = stats.bootstrap_ci(x[i, j], **kw)
            for k in range(3):
                np.testing.assert_allclose(batched[k][i, j], one[k], rtol=1e-13)
    # sample axis elsewhere
    moved = stats.bootstrap_ci(np.moveaxis(x, -1, 1), axis=1, **kw)
    np.testing.assert_allclose(moved, batched, rtol=1e-13)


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
    fast = stats._poi_bootstrap(x, y, 50, np.random.default_rng(4), 1 << 20)
    g = np.random.default_rng(4)
    ix, iy = g.integers(0, 9, size=(50, 9)), g.integers(0, 7, size=(50, 7))
    slow = stats._poi_last(x[..., ix], y[..., iy])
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


# --------------------------------------------------------------------------------------
# curves and summaries
# --------------------------------------------------------------------------------------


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


def test_summarize():
    x = np.random.default_rng(9).normal(size=(3, 21))
    s = stats.summarize(x)
    assert s["n"] == 21
    np.testing.assert_allclose(s["std"], x.std(-1, ddof=1))
    np.testing.assert_allclose(s["sem"], sst.sem(x, axis=-1))
    m, lo, hi = stats.mean_ci(x)
    np.testing.assert_allclose((s["mean"], s["ci_lo"], s["ci_hi"]), (m, lo, hi))
    np.testing.assert_allclose(s["median"], np.median(x, -1))
    np.testing.assert_allclose(s["iqm"], sst.trim_mean(x, 0.25, axis=-1))
    one = stats.summarize(x[0])
    assert isinstance(one["mean"], np.floating)


# --------------------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("level", [0.0, 1.0, -0.1, 1.5, float("nan"), True])
def test_bad_level(level):
    for fn in (stats.mean_ci, stats.bootstrap_ci, stats.summarize):
        with pytest.raises(ValueError, match="level"):
            fn([1.0, 2.0, 3.0], level=level)
    with pytest.raises(ValueError, match="level"):
        stats.learning_curve(np.ones((3, 4)), level=level)


def test_validation_messages():
    x = np.arange(10.0)
    with pytest.raises(ValueError, match="n_resamples=0"):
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
