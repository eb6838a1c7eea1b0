"""Tests for jaxgrid.stats.sequences: confidence sequences and seed planning.

The bounds are checked against plain-Python loops over the formulas of Waudby-Smith &
Ramdas (2023) (to rounding error), against ``confseq`` where it is installed, and by
simulation: coverage under optional stopping, and the failure of a t-interval peeked at
after every round.  All random inputs use fixed seeds; each statistical check states its
false-failure rate (what a correct implementation would see over fresh seeds).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("scipy")
import scipy.stats as sst  # noqa: E402

from jaxgrid import stats  # noqa: E402
from tests import budget  # noqa: E402

# --------------------------------------------------------------------------------------
# plain-Python references (one stream, [0, 1] scale)
# --------------------------------------------------------------------------------------


def eb_reference(xs, alpha, c=0.5):
    """PrPl-EB CS, [WR23] Theorem 2, one observation at a time, running intersection."""
    big_l = math.log(2.0 / alpha)
    mu_prev, var_prev = 0.5, 0.25
    sum_x = sum_sq = sum_lam = sum_lx = sum_vpsi = 0.0
    low, up, lows, ups = 0.0, 1.0, [], []
    for t, x in enumerate(xs, start=1):
        lam = min(c, math.sqrt(2.0 * big_l / (var_prev * t * math.log(1.0 + t))))
        v = 4.0 * (x - mu_prev) ** 2
        psi_e = (-math.log(1.0 - lam) - lam) / 4.0
        sum_lam += lam
        sum_lx += lam * x
        sum_vpsi += v * psi_e
        centre, margin = sum_lx / sum_lam, (big_l + sum_vpsi) / sum_lam
        low, up = max(low, centre - margin, 0.0), min(up, centre + margin, 1.0)
        lows.append(low)
        ups.append(up)
        sum_x += x
        mu = (0.5 + sum_x) / (t + 1)
        sum_sq += (x - mu) ** 2
        mu_prev, var_prev = mu, (0.25 + sum_sq) / (t + 1)
    return np.array(lows), np.array(ups)


def betting_reference(xs, alpha, grid, c=0.5):
    """Hedged-capital CS over the grid m = k / grid, [WR23] Sec. 4: m is out from the
    first time max(K+/2, K-/2) >= 1/alpha; bounds are the grid points outside the set."""
    big_l = math.log(2.0 / alpha)
    ms = [k / grid for k in range(grid + 1)]
    lams, mu, var_prev, sum_x, sum_sq = [], 0.5, 0.25, 0.0, 0.0
    for t, x in enumerate(xs, start=1):
        lams.append(math.sqrt(2.0 * big_l / (var_prev * t * math.log(1.0 + t))))
        sum_x += x
        mu = (0.5 + sum_x) / (t + 1)
        sum_sq += (x - mu) ** 2
        var_prev = (0.25 + sum_sq) / (t + 1)
    out_since = []
    for m in ms:
        kp = km = 1.0
        out = len(xs)
        for i, (x, lam) in enumerate(zip(xs, lams, strict=True)):
            lp = lam if m == 0 else min(lam, c / m)
            ln = lam if m == 1 else min(lam, c / (1 - m))
            kp *= 1 + lp * (x - m)
            km *= 1 - ln * (x - m)
            if max(kp, km) / 2 >= 1 / alpha:
                out = i
                break
        out_since.append(out)
    lows, ups = [], []
    for t in range(len(xs)):
        kept = [k for k in range(grid + 1) if out_since[k] > t]
        lows.append(ms[max(kept[0] - 1, 0)] if kept else 1.0)
        ups.append(ms[min(kept[-1] + 1, grid)] if kept else 0.0)
    return np.array(lows), np.array(ups)


# --------------------------------------------------------------------------------------
# agreement with the formulas
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("confidence", [0.8, 0.95, 0.999])
def test_eb_matches_plain_python_formulas(confidence):
    rng = np.random.default_rng(3)
    x = np.stack([rng.beta(0.5, 0.5, 300), rng.binomial(1, 0.1, 300), np.full(300, 0.7)])
    cs = stats.confidence_sequence(x, 0.0, 1.0, level=confidence, axis=1)
    for row in range(3):
        lw, up = eb_reference(list(x[row]), 1 - confidence)
        np.testing.assert_allclose(cs.lower[row], lw, rtol=0, atol=1e-12)
        np.testing.assert_allclose(cs.upper[row], up, rtol=0, atol=1e-12)
    np.testing.assert_allclose(cs.estimate, x.mean(axis=1))
    np.testing.assert_array_equal(cs.lo, cs.lower[:, -1])
    assert cs.n == 300


def test_betting_matches_plain_python_formulas():
    rng = np.random.default_rng(4)
    x = np.stack([rng.beta(2, 5, 60), rng.binomial(1, 0.5, 60).astype(float)])
    cs = stats.confidence_sequence(x, 0, 1, level=0.9, method="betting", grid=40)
    for row in range(2):
        lw, up = betting_reference(list(x[row]), 0.1, 40)
        np.testing.assert_allclose(cs.lower[row], lw, atol=1e-12)
        np.testing.assert_allclose(cs.upper[row], up, atol=1e-12)
    # the sample axis can be any one axis
    t = stats.confidence_sequence(x.T, 0, 1, level=0.9, method="betting", grid=40, axis=0)
    np.testing.assert_array_equal(t.lower, cs.lower.T)


def test_rescaling_axes_batch_and_chunks():
    """The range is applied by rescaling; any axis, batch and chunk size give the same
    numbers as one stream at a time."""
    rng = np.random.default_rng(5)
    x = -3.0 + 10.0 * rng.beta(2, 3, size=(4, 50, 3))
    for method in ("eb", "betting"):
        cs = stats.confidence_sequence(x, -3, 7, axis=1, method=method, grid=100)
        small = stats.confidence_sequence(x, -3, 7, axis=1, method=method, grid=100,
                                          chunk_bytes=1)
        np.testing.assert_array_equal(cs.lower, small.lower)
        assert cs.lower.shape == x.shape and cs.lo.shape == (4, 3)
        one = stats.confidence_sequence((x[2, :, 1] + 3) / 10, 0, 1, method=method, grid=100)
        np.testing.assert_allclose(cs.lower[2, :, 1], -3 + 10 * one.lower, atol=1e-12)
        np.testing.assert_allclose(cs.upper[2, :, 1], -3 + 10 * one.upper, atol=1e-12)
    # per-setting bounds broadcast over the non-sample axes
    lo = np.array([-3.0, -5.0, -3.0])
    per = stats.confidence_sequence(x, lo, 7, axis=1)
    ref = stats.confidence_sequence(x[..., 1], -5, 7, axis=1)
    np.testing.assert_allclose(per.lower[..., 1], ref.lower, atol=1e-12)


def test_paired_difference_cs_is_the_cs_of_the_differences():
    rng = np.random.default_rng(6)
    x, y = rng.uniform(0, 5, size=(2, 200))
    cs = stats.paired_difference_cs(x, y, 0, 5)
    ref = stats.confidence_sequence(x - y, -5, 5)
    np.testing.assert_allclose(cs.lower, ref.lower, atol=1e-12)
    np.testing.assert_allclose(cs.estimate, np.mean(x - y))


def test_confseq_oracle():
    """Against the ``confseq`` package (Waudby-Smith & Ramdas' code) where it is installed:
    the PrPl-EB bounds to rounding error (its ``predmix_lower_cs`` given the paper's
    variance increments), and the betting CS within one grid step (confseq reports the
    extreme grid points inside the set, this module the ones just outside)."""
    try:  # its 0.0.11 release does not import under NumPy 2 (np.float_)
        from confseq import betting, predmix
        from confseq import betting_strategies as strategies
    except Exception as e:
        pytest.skip(f"confseq is not importable: {e!r}")
    rng = np.random.default_rng(8)
    z = rng.beta(2, 5, 400)
    alpha = 0.05

    def lower(v):
        mu = (0.5 + np.cumsum(v)) / (np.arange(1, v.size + 1) + 1)
        v_inc = (v - np.append(0.5, mu[:-1])) ** 2
        return predmix.predmix_lower_cs(
            v, v=v_inc,
            lambdas_fn=lambda y: strategies.lambda_predmix_eb(y, truncation=0.5,
                                                              alpha=alpha / 2),
            psi_fn=lambda lam: -np.log(1 - lam) - lam,
            alpha=alpha / 2, running_intersection=True,
        )

    cs = stats.confidence_sequence(z, 0, 1, level=1 - alpha)
    np.testing.assert_allclose(cs.lower, lower(z), atol=1e-12)
    np.testing.assert_allclose(cs.upper, 1 - lower(1 - z), atol=1e-12)

    zb = z[:150]
    bl, bu = betting.betting_cs(zb, alpha=alpha, breaks=200, running_intersection=True)
    ours = stats.confidence_sequence(zb, 0, 1, level=1 - alpha, method="betting",
                                     grid=200)
    step = 1 / 200 + 1e-9
    assert np.all(ours.lower <= bl + 1e-9) and np.all(bl <= ours.lower + 2 * step)
    assert np.all(ours.upper >= bu - 1e-9) and np.all(bu >= ours.upper - 2 * step)


# --------------------------------------------------------------------------------------
# coverage under optional stopping, and the peeked t-interval
# --------------------------------------------------------------------------------------

R, N = 2000, 500  # streams and seeds per stream
LOOKS = np.arange(10, N + 1, 10)  # a look after every round of 10 seeds


def _streams(rng):
    """Three cases (data, true mean, lo, hi): symmetric-ish and skewed Bernoulli, and a
    Beta(2, 5) on a range that is not [0, 1]."""
    return [
        (rng.binomial(1, 0.3, size=(R, N)).astype(float), 0.3, 0.0, 1.0),
        (rng.binomial(1, 0.05, size=(R, N)).astype(float), 0.05, 0.0, 1.0),
        (-10.0 + 100.0 * rng.beta(2, 5, size=(R, N)), -10.0 + 100.0 * 2 / 7, -10.0, 90.0),
    ]


def _peeked_t_misses(x, mu, looks, confidence=0.95):
    """Per stream: does the fixed-n t-interval exclude ``mu`` at any of ``looks``?"""
    n = np.arange(1, x.shape[-1] + 1)
    mean = np.cumsum(x, axis=-1) / n
    var = np.maximum(np.cumsum(x * x, axis=-1) - n * mean**2, 0.0) / np.maximum(n - 1, 1)
    i = looks - 1
    half = sst.t.ppf(0.5 + confidence / 2, looks - 1) * np.sqrt(var[:, i] / looks)
    return (np.abs(mean[:, i] - mu) > half).any(axis=-1)


def test_coverage_under_optional_stopping_and_the_peeked_t_interval():
    """2000 streams of 500 seeds for each of 3 cases, 95% confidence.

    (a) The CS: the fraction of streams whose sequence *ever* excludes the true mean (the
    miscoverage of the worst stopping rule, the one that stops as soon as it misses) must
    be <= alpha = 0.05: the count must not exceed k_max = binom.isf(1e-6 / 3, 2000, 0.05),
    a false-failure rate <= 1e-6 for the 3 checks together (the binomial tail grows with
    the true rate, which is at most alpha).  The rule "stop once the half-width is below
    0.05 of the range" then misses at most as often (checked too, it is implied).

    (b) The fixed-n t-interval looked at after every round of 10 seeds (50 looks): its
    miscoverage must exceed 2 * alpha: the count must reach k_min = binom.isf(1e-6 / 3,
    2000, 0.10).  On other seeds (1 and 2) it was 0.32-0.35, 0.69-0.70 and 0.32-0.34 for
    the three cases; at rate 0.30 the chance of a count below k_min is < 1e-40.
    """
    alpha, checks = 0.05, 3
    k_max = int(sst.binom.isf(budget.ALPHA / checks, R, alpha))
    assert sst.binom.sf(k_max, R, alpha) <= budget.ALPHA / checks
    k_min = int(sst.binom.isf(budget.ALPHA / checks, R, 2 * alpha)) + 1
    assert sst.binom.cdf(k_min - 1, R, 0.30) < 1e-40
    rng = np.random.default_rng(20260101)
    lines = []
    for x, mu, lo, hi in _streams(rng):
        cs = stats.confidence_sequence(x, lo, hi, level=1 - alpha, axis=1)
        ever = ((cs.lower > mu) | (cs.upper < mu)).any(axis=1)
        half = (cs.upper - cs.lower) / 2
        narrow = half <= 0.05 * (hi - lo)
        stop = np.where(narrow.any(axis=1), np.argmax(narrow, axis=1), N - 1)
        rows = np.arange(R)
        at_stop = (cs.lower[rows, stop] > mu) | (cs.upper[rows, stop] < mu)
        peeked = _peeked_t_misses(x, mu, LOOKS, 1 - alpha)
        fixed = _peeked_t_misses(x, mu, np.array([N]), 1 - alpha)
        lines.append(
            f"mean {mu:.4g}: CS ever misses {ever.mean():.4f}, at the halfwidth stop "
            f"{at_stop.mean():.4f}; t-interval peeked every 10 seeds {peeked.mean():.4f}, "
            f"at n={N} only {fixed.mean():.4f}"
        )
        assert ever.sum() <= k_max, lines[-1]
        assert at_stop.sum() <= ever.sum()
        assert peeked.sum() >= k_min, lines[-1]
    print("\n".join(lines))


def test_betting_coverage_under_optional_stopping():
    """1000 streams of 200 seeds, 2 cases, 90% confidence, grid of 200: the count of
    streams ever excluding the mean must not exceed binom.isf(1e-6 / 2, 1000, 0.10)
    (false-failure rate <= 1e-6 for both checks together)."""
    alpha, r, n = 0.10, 1000, 200
    k_max = int(sst.binom.isf(budget.ALPHA / 2, r, alpha))
    rng = np.random.default_rng(77)
    for x, mu in ((rng.binomial(1, 0.3, size=(r, n)).astype(float), 0.3),
                  (rng.beta(2, 5, size=(r, n)), 2 / 7)):
        cs = stats.confidence_sequence(x, 0, 1, level=1 - alpha, axis=1,
                                       method="betting", grid=200)
        ever = ((cs.lower > mu) | (cs.upper < mu)).any(axis=1)
        assert ever.sum() <= k_max, ever.mean()


# --------------------------------------------------------------------------------------
# shape of the sequence
# --------------------------------------------------------------------------------------


def test_monotone_and_width_shrinks_like_sqrt_log_n_over_n():
    """Running bounds are monotone; the width shrinks, at the rate sqrt(log n / n): its
    ratio to sqrt(log n / n) stays within [1, 2.5] from n = 100 to 100,000 on a fair coin
    (deterministic for this seed; it is 1.49-1.74), while width * sqrt(n) keeps
    growing (the price of anytime validity over a fixed-n interval)."""
    x = np.random.default_rng(9).binomial(1, 0.5, 100_000).astype(float)
    cs = stats.confidence_sequence(x, 0, 1)
    assert np.all(np.diff(cs.lower) >= 0) and np.all(np.diff(cs.upper) <= 0)
    ns = np.array([100, 1000, 10_000, 100_000])
    w = cs.upper[ns - 1] - cs.lower[ns - 1]
    assert np.all(np.diff(w) < 0)
    ratio = w / np.sqrt(np.log(ns) / ns)
    assert np.all((ratio > 1.0) & (ratio < 2.5)), ratio
    assert np.all(np.diff(w * np.sqrt(ns)) > 0)
    # the betting CS is monotone too, and inside the range
    b = stats.confidence_sequence(x[:2000], 0, 1, method="betting", grid=500)
    assert np.all(np.diff(b.lower) >= 0) and np.all(np.diff(b.upper) <= 0)
    assert b.lower[-1] <= 0.5 <= b.upper[-1]
    # a constant stream narrows towards the constant
    c = stats.confidence_sequence(np.full(5000, 0.25), 0, 1)
    assert c.lo <= 0.25 <= c.hi and c.hi - c.lo < 0.01


def test_betting_is_the_narrower_for_few_observations_and_eb_for_many():
    """The claim of confidence_sequence's docstring: on Bernoulli(1/2) observations, with
    the defaults, the betting sequence is the narrower at n = 10 and n = 100, the EB
    sequence at n = 1000, each in most of 32 streams.

    Per-stream rates measured on 1000 other streams (seed 20261225): betting narrower in
    1000/1000 at n = 10 and 994/1000 at n = 100, EB narrower in 955/1000 at n = 1000;
    at the lower ends of their 99.9% intervals (0.992, 0.981, 0.929) the counts needed
    (binom.ppf(1e-6 / 3, 32, p): 27, 25 and 20 of 32) are missed with probability
    <= 1e-6 / 3 each (1.4e-7, 1.2e-7, 1.1e-7: 3.6e-7 in all).  Were the claim false at
    n = 1000 (EB the narrower in at most half the streams), 20 of 32 would be reached
    with probability < 0.11.
    """
    r, checks = 32, 3
    x = (np.random.default_rng(7).random((r, 1000)) < 0.5).astype(float)
    eb = stats.confidence_sequence(x, 0, 1)
    bet = stats.confidence_sequence(x, 0, 1, method="betting")
    half_eb, half_bet = (eb.upper - eb.lower) / 2, (bet.upper - bet.lower) / 2
    for n, measured, betting_narrower in ((10, 1000, True), (100, 994, True),
                                          (1000, 955, False)):
        p = sst.beta.ppf(0.0005, measured, 1000 - measured + 1)
        need = int(sst.binom.ppf(budget.ALPHA / checks, r, p))
        assert sst.binom.cdf(need - 1, r, p) <= budget.ALPHA / checks and need > r / 2
        narrower = half_bet[:, n - 1] < half_eb[:, n - 1]
        count = int(narrower.sum() if betting_narrower else (~narrower).sum())
        assert count >= need, (n, count, need)


# --------------------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"level": 1.0}, r"in the open interval \(0, 1\), got level=1.0"),
        ({"level": 0}, "level=0"),
        ({"level": float("nan")}, "level=nan"),
        ({"level": True}, "level=True"),
        ({"method": "hoeffding"}, "method must be one of"),
        ({"truncation": 1.0}, "truncation=1.0"),
        ({"grid": 1}, "grid must be an integer >= 2, got 1"),
        ({"axis": (0, 1)}, "axis must be one int"),
        ({"axis": 3}, "out of range"),
    ],
)
def test_validation_of_options(kwargs, match):
    with pytest.raises(ValueError, match=match):
        stats.confidence_sequence(np.full((5, 2), 0.5), 0, 1, **kwargs)


def test_validation_of_data_and_bounds():
    x = np.full((2, 6), 0.5)
    x[1, 4] = 1.5
    with pytest.raises(ValueError, match=r"x=1.5 at position 4 along axis=1 at index \(1,\)"):
        stats.confidence_sequence(x, 0, 1)
    with pytest.raises(ValueError, match="lo < hi"):
        stats.confidence_sequence([0.5], 1, 1)
    with pytest.raises(ValueError, match="hi must be finite"):
        stats.confidence_sequence([0.5], 0, np.inf)
    with pytest.raises(ValueError, match="NaN"):
        stats.confidence_sequence([0.5, np.nan], 0, 1)
    with pytest.raises(ValueError, match="does not broadcast"):
        stats.confidence_sequence(np.zeros((2, 3)), [0, 0, 0], 1)
    with pytest.raises(ValueError, match="0-d"):
        stats.confidence_sequence(0.5, 0, 1)
    with pytest.raises(ValueError, match="y=-1.0 at position 1"):
        stats.paired_difference_cs([0.5, 0.5], [0.5, -1.0], 0, 1)
    with pytest.raises(ValueError, match="identical shapes"):
        stats.paired_difference_cs([0.5, 0.5], [0.5], 0, 1)


def test_validation_of_planning():
    with pytest.raises(ValueError, match="halfwidth must be finite and > 0, got halfwidth=0.0"):
        stats.seeds_for_halfwidth(1.0, 0.0)
    with pytest.raises(ValueError, match="sd must be finite and >= 0, got sd=-1.0"):
        stats.seeds_for_halfwidth(-1.0, 0.1)
    with pytest.raises(ValueError, match="level=1.5"):
        stats.seeds_for_halfwidth(1.0, 0.1, 1.5)
    with pytest.raises(ValueError, match="max_n=100"):
        stats.seeds_for_halfwidth(1.0, 0.01, max_n=100)
    with pytest.raises(ValueError, match="power must exceed alpha"):
        stats.seeds_for_difference(1, 1, 0.5, alpha=0.05, power=0.04)
    with pytest.raises(ValueError, match="delta must be finite and > 0"):
        stats.seeds_for_difference(1, 1, -0.5)
    with pytest.raises(ValueError, match="both 0"):
        stats.seeds_for_difference(0, 0, 0.5)
    pilot = np.linspace(0, 1, 20)
    with pytest.raises(ValueError, match="halfwidth must be finite and > 0"):
        stats.expected_seeds_cs(pilot, 0, 1, -0.1)
    with pytest.raises(ValueError, match="max_seeds must be a positive multiple of round_size=10"):
        stats.expected_seeds_cs(pilot, 0, 1, 0.1, round_size=10, max_seeds=5)
    with pytest.raises(ValueError, match="pilot=2.0"):
        stats.expected_seeds_cs(np.append(pilot, 2.0), 0, 1, 0.1)


# --------------------------------------------------------------------------------------
# planning
# --------------------------------------------------------------------------------------


def test_seeds_for_halfwidth_is_the_smallest_n():
    sd = np.array([0.1, 1.0, 3.0, 10.0, 1.0])
    h = np.array([0.5, 0.5, 0.1, 0.25, 2.0])
    for conf in (0.9, 0.95, 0.99):
        n = stats.seeds_for_halfwidth(sd, h, conf)
        assert n.dtype.kind == "i"

        def half(k, conf=conf):
            return sst.t.ppf((1 + conf) / 2, k - 1) * sd / np.sqrt(k)

        assert np.all(half(n) <= h)
        assert np.all((n == 2) | (half(n - 1) > h))
    assert stats.seeds_for_halfwidth(1.0, 0.5) == 18  # t_{17} / sqrt(18) = 0.497
    assert stats.seeds_for_halfwidth(0.0, 0.5) == 2


def test_seeds_for_difference_is_the_smallest_n_with_the_power():
    # the textbook value: d = 0.5, two-sided 5%, power 80% -> 64 per group
    assert stats.seeds_for_difference(1.0, 1.0, 0.5) == 64
    for sa, sb, d, alt in ((1.0, 1.0, 0.5, "two-sided"), (1.0, 3.0, 1.0, "two-sided"),
                           (2.0, 0.5, 0.3, "greater")):
        n = stats.seeds_for_difference(sa, sb, d, 0.05, 0.9, alternative=alt)

        def power(k, sa=sa, sb=sb, d=d, alt=alt):
            df = (k - 1) * (sa**2 + sb**2) ** 2 / (sa**4 + sb**4)
            nc = d / math.sqrt((sa**2 + sb**2) / k)
            if alt == "greater":
                return sst.nct.sf(sst.t.isf(0.05, df), df, nc)
            crit = sst.t.isf(0.025, df)
            return sst.nct.sf(crit, df, nc) + sst.nct.cdf(-crit, df, nc)

        assert power(n) >= 0.9 > power(n - 1)
        assert stats.welch_power(n, sa, sb, d, 0.05, alt) == pytest.approx(power(n), abs=1e-12)


def test_power_by_simulation():
    """At n = 64 per group (d = 0.5, sd 1 and 1) the pooled t-test has the same statistic
    as Welch's and its power is exactly the noncentral t value: the count of rejections
    in 20,000 simulated experiments must lie in the central 1 - 1e-6 of
    Binomial(20000, power).  With sd 1 and 3 (n from seeds_for_difference for d = 1)
    Welch's test estimates its degrees of freedom, which the power formula takes at the
    true variances; the simulated power must be within that band widened by 0.01 (the
    approximation; measured on other seeds it was within 0.004).  Both checks at 1e-6
    (false-failure rate 2e-6 together)."""
    rng = np.random.default_rng(2018)
    reps = 20_000
    for sa, sb, d, equal_var, slack in ((1.0, 1.0, 0.5, True, 0.0), (1.0, 3.0, 1.0, False, 0.01)):
        n = stats.seeds_for_difference(sa, sb, d)
        p = stats.welch_power(n, sa, sb, d)
        a = rng.normal(d, sa, size=(reps, n))
        b = rng.normal(0.0, sb, size=(reps, n))
        rej = int((sst.ttest_ind(a, b, axis=1, equal_var=equal_var).pvalue < 0.05).sum())
        low = sst.binom.ppf(budget.ALPHA / 2, reps, p) - slack * reps
        high = sst.binom.isf(budget.ALPHA / 2, reps, p) + slack * reps
        assert low <= rej <= high, (n, p, rej / reps)


def test_expected_seeds_cs():
    rng = np.random.default_rng(11)
    pilot = rng.beta(2, 5, size=(2, 40))
    kw = {"round_size": 10, "max_seeds": 3000, "n_sim": 60, "rng": 5}
    res = stats.expected_seeds_cs(pilot, 0, 1, 0.03, **kw)
    again = [stats.expected_seeds_cs(pilot[i], 0, 1, 0.03, **kw) for i in range(2)]
    np.testing.assert_allclose(res.mean, [r.mean for r in again])
    assert np.all(res.reached == 1.0)
    # one simulated run by hand: the same resampling indices, the same stopping rule
    idx = np.random.default_rng(5).integers(0, 40, size=(60, 3000))
    cs = stats.confidence_sequence(pilot[0, idx[0]], 0, 1)
    half = ((cs.upper - cs.lower) / 2)[9::10]
    first = (int(np.argmax(half <= 0.03)) + 1) * 10
    used = []
    for k in range(60):
        c = stats.confidence_sequence(pilot[0, idx[k]], 0, 1)
        hw = ((c.upper - c.lower) / 2)[9::10]
        used.append((int(np.argmax(hw <= 0.03)) + 1) * 10)
    assert used[0] == first
    assert res.mean[0] == pytest.approx(np.mean(used), abs=1e-9)
    assert res.median[0] == np.median(used)
    # the adaptive rule pays for anytime validity: more seeds than the fixed-n design
    fixed = stats.seeds_for_halfwidth(pilot.std(axis=1, ddof=1), 0.03)
    assert np.all(res.mean > fixed)
    # a budget that is too small is reported, not hidden
    short = stats.expected_seeds_cs(pilot, 0, 1, 0.03, round_size=10, max_seeds=50, n_sim=20)
    assert np.all(short.reached == 0.0) and np.all(short.mean == 50)
