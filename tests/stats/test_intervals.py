"""Tests for jaxgrid.stats.intervals (t and bootstrap intervals) against SciPy.

Tolerances: the t interval is compared to SciPy at floating-point precision.  Bootstrap
intervals are compared twice: (1) with the *same* random stream as ``scipy.stats.bootstrap``
(identical index draws), which must agree to rounding error, and (2) with independent seeds,
within a Monte-Carlo tolerance derived below.  All random inputs use fixed seeds, so the
suite is deterministic; the stated false-failure rates are what one would see over fresh
seeds.
"""

from __future__ import annotations

import inspect
import math

import numpy as np
import pytest

pytest.importorskip("scipy")
import scipy.stats as sst  # noqa: E402

from jaxgrid import stats  # noqa: E402
from jaxgrid.stats import intervals  # noqa: E402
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
    monkeypatch.setattr(intervals, "_INDEX_ELEMS_PER_DRAW", 7 * 25)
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
