"""Comparisons of two settings across seeds, and corrections for testing many at once.

Two-sample tests with effect sizes (Welch t, Mann-Whitney U, probability of improvement),
paired comparisons of settings trained with the same seeds (:func:`paired_difference`,
:func:`compare_paired`), the exact test of a success rate (:func:`rate_test`) and the
Holm-Bonferroni adjustment for a family of tests (:func:`holm`).

References
----------
.. [A21] R. Agarwal, M. Schwarzer, P. S. Castro, A. Courville and M. G. Bellemare (2021).
   Deep reinforcement learning at the edge of the statistical precipice. *NeurIPS*.
   (Probability of improvement; ``rliable``.)
.. [H79] S. Holm (1979). A simple sequentially rejective multiple test procedure.
   *Scandinavian Journal of Statistics* 6(2), 65-70.
.. [H81] L. V. Hedges (1981). Distribution theory for Glass's estimator of effect size
   and related estimators. *J. Educational Statistics* 6(2), 107-128.
.. [MG92] K. O. McGraw and S. P. Wong (1992). A common language effect size statistic.
   *Psychological Bulletin* 111(2), 361-365.
.. [W47] B. L. Welch (1947). The generalization of "Student's" problem when several
   different population variances are involved. *Biometrika* 34, 28-35.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from jaxgrid.stats._inputs import (
    Axis,
    RNGLike,
    _as_generator,
    _check_choice,
    _prep_two,
    _scalar,
)
from jaxgrid.stats.intervals import (
    CI,
    DEFAULT_CHUNK_BYTES,
    _rows_per_draw,
    _sub_rows,
    _t_ci_last,
)
from jaxgrid.validation import check_int, check_level


class WelchResult(NamedTuple):
    """Result of :func:`welch_t`."""

    statistic: Any
    pvalue: Any
    df: Any
    mean_diff: Any
    cohens_d: Any
    hedges_g: Any


class MannWhitneyResult(NamedTuple):
    """Result of :func:`mann_whitney`."""

    statistic: Any
    pvalue: Any
    cles: Any
    rank_biserial: Any


class PairedResult(NamedTuple):
    """Result of :func:`paired_difference`."""

    mean_diff: Any
    lo: Any
    hi: Any
    statistic: Any
    pvalue: Any
    cohens_dz: Any
    n: int


# --------------------------------------------------------------------------------------
# two-sample comparisons
# --------------------------------------------------------------------------------------


def _poi_last(xl: np.ndarray, yl: np.ndarray) -> np.ndarray:
    from scipy.stats import rankdata

    n, m = xl.shape[-1], yl.shape[-1]
    ranks = rankdata(np.concatenate([xl, yl], axis=-1), method="average", axis=-1)
    u = ranks[..., :n].sum(axis=-1) - n * (n + 1) / 2.0
    return u / (n * m)


def _poi_bootstrap(
    xl: np.ndarray, yl: np.ndarray, n_resamples: int, gen: np.random.Generator, chunk_bytes: int
) -> np.ndarray:
    """Bootstrap distribution of U/(nm), resampling x and y independently.

    A resample is a pair of multiplicity vectors w (over x) and v (over y), shared by the
    whole batch, and U* = sum_i w_i (V_<(x_i) + V_<=(x_i)) / 2 where V_<(t) = sum of v_j over
    y_j < t.  With y sorted once per batch element, V_< and V_<= are prefix sums of v read
    at fixed positions, so each resample costs O(n + m) (no re-ranking) and is exact in
    integer arithmetic.
    """
    from scipy.stats import rankdata

    batch, n, m = xl.shape[:-1], xl.shape[-1], yl.shape[-1]
    comb = np.concatenate([xl, yl], axis=-1)
    # number of y strictly below / at-or-below each x_i
    lo = (rankdata(comb, "min", axis=-1)[..., :n] - rankdata(xl, "min", axis=-1)).astype(np.intp)
    hi = (rankdata(comb, "max", axis=-1)[..., :n] - rankdata(xl, "max", axis=-1)).astype(np.intp)
    order = np.argsort(yl, axis=-1, kind="stable")
    dist = np.empty(batch + (n_resamples,))
    rows = _rows_per_draw(n + m)
    sub = _sub_rows(math.prod(batch), 3 * (n + m), chunk_bytes)
    for k in range(0, n_resamples, rows):
        r = min(rows, n_resamples - k)
        ix = gen.integers(0, n, size=(r, n))
        iy = gen.integers(0, m, size=(r, m))
        off = np.arange(r)[:, None]
        w = np.bincount((ix + off * n).ravel(), minlength=r * n).reshape(r, n)
        v = np.bincount((iy + off * m).ravel(), minlength=r * m).reshape(r, m)
        for s in range(0, r, sub):
            e = min(r, s + sub)
            vs = v[s:e][..., order]  # (r', batch..., m) -> move r' next to m
            vs = np.moveaxis(vs, 0, -2)  # (batch..., r', m)
            cv = np.zeros(vs.shape[:-1] + (m + 1,), dtype=np.int64)
            np.cumsum(vs, axis=-1, out=cv[..., 1:])
            g_lo = np.take_along_axis(cv, lo[..., None, :], axis=-1)
            g_hi = np.take_along_axis(cv, hi[..., None, :], axis=-1)
            u2 = np.sum(w[s:e] * (g_lo + g_hi), axis=-1)
            dist[..., k + s : k + e] = u2 / (2.0 * n * m)
    return dist


def probability_of_improvement(
    x: Any,
    y: Any,
    axis: Axis = -1,
    *,
    ci: bool = False,
    level: float = 0.95,
    n_resamples: int = 2000,
    rng: RNGLike = 0,
    chunk_bytes: int = DEFAULT_CHUNK_BYTES,
) -> Any:
    r"""Probability of improvement of ``x`` over ``y`` [A21]_.

    .. math::
        P(X > Y) = \frac{1}{nm}\sum_{i=1}^n\sum_{j=1}^m
                   \big(\mathbb 1[x_i > y_j] + \tfrac12 \mathbb 1[x_i = y_j]\big)
                 = \frac{U_x}{nm},

    where :math:`U_x` is the Mann-Whitney U statistic of ``x`` (computed from mid-ranks in
    :math:`O((n+m)\log(n+m))`).  For one task this equals ``rliable``'s
    ``probability_of_improvement``; average the result over a task axis to get rliable's
    aggregate.  Samples are independent (``n`` and ``m`` may differ); batch axes broadcast.

    Parameters
    ----------
    x, y : array_like
        Scores of the two algorithms.
    axis : int, tuple of int or None
        Sample axis.
    ci : bool
        If true, return a :class:`CI` with a percentile bootstrap interval that resamples
        ``x`` and ``y`` independently (as rliable does, per task).
    level, n_resamples, rng, chunk_bytes
        Bootstrap options (see :func:`bootstrap_ci`).

    Returns
    -------
    float or ndarray, or CI if ``ci=True``
    """
    xl, yl = _prep_two(x, y, axis)
    est = _poi_last(xl, yl)
    if not ci:
        return _scalar(est)
    level = check_level("level", level)
    n_resamples = check_int("n_resamples", n_resamples, minimum=1)
    gen = _as_generator(rng)
    dist = _poi_bootstrap(xl, yl, n_resamples, gen, chunk_bytes)
    alpha = 1.0 - level
    q = np.quantile(dist, [alpha / 2.0, 1.0 - alpha / 2.0], axis=-1)
    return CI(_scalar(est), _scalar(q[0]), _scalar(q[1]))


def welch_t(x: Any, y: Any, axis: Axis = -1, alternative: str = "two-sided") -> WelchResult:
    r"""Welch's unequal-variance t-test [W47]_ with standardized effect sizes.

    Thin wrapper around ``scipy.stats.ttest_ind(x, y, equal_var=False)``:

    .. math::
        t = \frac{\bar x - \bar y}{\sqrt{s_x^2/n + s_y^2/m}}, \qquad
        \nu = \frac{(s_x^2/n + s_y^2/m)^2}{\frac{(s_x^2/n)^2}{n-1} + \frac{(s_y^2/m)^2}{m-1}}.

    Effect sizes: Cohen's :math:`d = (\bar x - \bar y)/s_p` with pooled
    :math:`s_p^2 = \frac{(n-1)s_x^2 + (m-1)s_y^2}{n+m-2}`, and Hedges' :math:`g = J d`
    with the exact small-sample correction [H81]_
    :math:`J = \Gamma(\tfrac{k}{2}) / (\sqrt{k/2}\,\Gamma(\tfrac{k-1}{2}))`, :math:`k=n+m-2`
    (:math:`\approx 1 - 3/(4k-1)`).  ``d`` is ±inf/NaN if both samples are constant.

    Returns
    -------
    WelchResult
        ``(statistic, pvalue, df, mean_diff, cohens_d, hedges_g)``.
    """
    from scipy import special
    from scipy import stats as sst

    alternative = _check_choice("alternative", alternative, ("two-sided", "less", "greater"))
    xl, yl = _prep_two(x, y, axis, min_n=2)
    n, m = xl.shape[-1], yl.shape[-1]
    res = sst.ttest_ind(xl, yl, axis=-1, equal_var=False, alternative=alternative)
    vx, vy = xl.var(axis=-1, ddof=1), yl.var(axis=-1, ddof=1)
    diff = xl.mean(axis=-1) - yl.mean(axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ax, ay = vx / n, vy / m
        df = (ax + ay) ** 2 / (ax**2 / (n - 1) + ay**2 / (m - 1))
        k = n + m - 2
        sp = np.sqrt(((n - 1) * vx + (m - 1) * vy) / k)
        d = diff / sp
    j = math.exp(special.gammaln(k / 2) - 0.5 * math.log(k / 2) - special.gammaln((k - 1) / 2))
    return WelchResult(
        _scalar(res.statistic),
        _scalar(res.pvalue),
        _scalar(df),
        _scalar(diff),
        _scalar(d),
        _scalar(j * d),
    )


def mann_whitney(
    x: Any,
    y: Any,
    axis: Axis = -1,
    alternative: str = "two-sided",
    method: str = "auto",
    use_continuity: bool = True,
) -> MannWhitneyResult:
    r"""Mann-Whitney U test with the common-language effect size.

    Thin wrapper around ``scipy.stats.mannwhitneyu(x, y, ...)``; ``statistic`` is
    :math:`U_x`.  Effect sizes: common-language effect size [MG92]_
    :math:`\mathrm{CLES} = U_x/(nm) = P(X>Y) + \tfrac12 P(X=Y)` (identical to
    :func:`probability_of_improvement`) and the rank-biserial correlation
    :math:`r = 2\,\mathrm{CLES} - 1 \in [-1, 1]`.

    Returns
    -------
    MannWhitneyResult
        ``(statistic, pvalue, cles, rank_biserial)``.
    """
    from scipy import stats as sst

    alternative = _check_choice("alternative", alternative, ("two-sided", "less", "greater"))
    method = _check_choice("method", method, ("auto", "asymptotic", "exact"))
    xl, yl = _prep_two(x, y, axis)
    n, m = xl.shape[-1], yl.shape[-1]
    res = sst.mannwhitneyu(
        xl, yl, axis=-1, alternative=alternative, method=method, use_continuity=use_continuity
    )
    u = np.asarray(res.statistic, dtype=np.float64)
    cles = u / (n * m)
    return MannWhitneyResult(
        _scalar(u), _scalar(res.pvalue), _scalar(cles), _scalar(2.0 * cles - 1.0)
    )


def paired_difference(
    x: Any,
    y: Any,
    axis: Axis = -1,
    level: float = 0.95,
    test: str = "t",
    alternative: str = "two-sided",
) -> PairedResult:
    r"""Paired comparison of ``x`` and ``y`` (matched by seed index, e.g. common random numbers).

    With :math:`d_i = x_i - y_i`:

    * ``mean_diff``, ``lo``, ``hi``: :math:`\bar d \pm t_{(1+\text{level})/2,n-1}\, s_d/\sqrt n`;
    * ``test='t'``: paired t-test ``scipy.stats.ttest_rel`` (:math:`t=\bar d\sqrt n/s_d`);
    * ``test='wilcoxon'``: Wilcoxon signed-rank test ``scipy.stats.wilcoxon(d)`` (zero
      differences dropped, scipy's default ``zero_method='wilcox'``); ``statistic`` is
      scipy's (for two-sided: the smaller of the signed-rank sums);
    * ``cohens_dz``: :math:`\bar d / s_d`.

    Pairing removes shared seed-level noise, so this is much more powerful than
    :func:`welch_t` when settings were trained with the same seeds.

    Returns
    -------
    PairedResult
        ``(mean_diff, lo, hi, statistic, pvalue, cohens_dz, n)``.
    """
    from scipy import stats as sst

    level = check_level("level", level)
    test = _check_choice("test", test, ("t", "wilcoxon"))
    alternative = _check_choice("alternative", alternative, ("two-sided", "less", "greater"))
    xl, yl = _prep_two(x, y, axis, min_n=2, paired=True)
    d = xl - yl
    n = d.shape[-1]
    m, lo, hi = _t_ci_last(d, level)
    if test == "t":
        res = sst.ttest_rel(xl, yl, axis=-1, alternative=alternative)
    else:
        res = sst.wilcoxon(d, axis=-1, alternative=alternative)
    with np.errstate(divide="ignore", invalid="ignore"):
        dz = m / d.std(axis=-1, ddof=1)
    return PairedResult(
        _scalar(m),
        _scalar(lo),
        _scalar(hi),
        _scalar(res.statistic),
        _scalar(res.pvalue),
        _scalar(dz),
        int(n),
    )


def compare_paired(x: Any, y: Any) -> dict[str, float | bool]:
    r"""One-sided comparison "``x`` is better than ``y``" of two 1-D samples matched by seed.

    A summary of :func:`paired_difference`, :func:`welch_t` and :func:`mann_whitney` with
    the alternative "``x`` greater", as plain floats.  With :math:`d_i = x_i - y_i`, the
    returned dict has

    * ``diff``, ``lo``, ``hi``: :math:`\bar d` and its 95% Student-t interval;
    * ``p_paired``: one-sided paired t-test (``scipy.stats.ttest_rel``), H1:
      :math:`E[d] > 0` (a NaN p-value is reported as 1);
    * ``p_welch``: one-sided Welch t-test, unpaired [W47]_; where both samples are
      constant it is 0 if :math:`\bar x > \bar y`, else 1;
    * ``p_mw``: one-sided Mann-Whitney U test, unpaired;
    * ``dz``: Cohen's :math:`d_z = \bar d / s_d` (NaN is reported as 0);
    * ``poi``: probability of improvement :math:`P(X > Y) + \tfrac12 P(X = Y)` [A21]_;
    * ``identical``: whether every :math:`d_i` is 0.  The tests are then undefined: the
      p-values are reported as 1, ``diff``, ``lo``, ``hi`` and ``dz`` as 0 and ``poi``
      as 0.5.

    Needs at least 2 pairs.
    """
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    if x.ndim != 1 or x.shape != y.shape:
        raise ValueError(
            "compare_paired takes two 1-D samples of the same length (matched by seed), "
            f"got x.shape={x.shape} and y.shape={y.shape}"
        )
    d = x - y
    if np.all(d == 0):
        return {"diff": 0.0, "lo": 0.0, "hi": 0.0, "p_paired": 1.0, "p_welch": 1.0,
                "p_mw": 1.0, "dz": 0.0, "poi": 0.5, "identical": True}
    pr = paired_difference(x, y, alternative="greater")
    if np.std(x) == 0 and np.std(y) == 0:
        p_welch = 0.0 if x.mean() > y.mean() else 1.0
    else:
        p_welch = float(welch_t(x, y, alternative="greater").pvalue)
    mw = mann_whitney(x, y, alternative="greater")
    return {
        "diff": float(pr.mean_diff), "lo": float(pr.lo), "hi": float(pr.hi),
        "p_paired": float(np.nan_to_num(pr.pvalue, nan=1.0)), "p_welch": p_welch,
        "p_mw": float(mw.pvalue), "dz": float(np.nan_to_num(pr.cohens_dz, nan=0.0)),
        "poi": float(mw.cles), "identical": False,
    }


def rate_test(k: int, n: int, threshold: float) -> float:
    r"""One-sided exact binomial test that a success rate exceeds ``threshold``.

    With :math:`k` successes in :math:`n` independent trials (e.g. seeds that learned the
    task), tests H0: :math:`p \le \theta` against H1: :math:`p > \theta`,
    :math:`\theta` = ``threshold``, and returns the p-value

    .. math:: P(K \ge k) = \sum_{j=k}^{n} \binom{n}{j} \theta^j (1-\theta)^{n-j},
       \qquad K \sim \mathrm{Binomial}(n, \theta)

    (``scipy.stats.binomtest(k, n, threshold, alternative="greater")``).  The test is
    exact: under H0 the p-value is at most :math:`\alpha` with probability at most
    :math:`\alpha`.  It reads a claim about "the" learned agent as "more than
    ``threshold`` of the seeds show it".
    """
    from scipy import stats as sst

    return float(sst.binomtest(int(k), int(n), threshold, alternative="greater").pvalue)


# --------------------------------------------------------------------------------------
# multiple comparisons
# --------------------------------------------------------------------------------------


def holm(pvalues: Sequence[float] | np.ndarray) -> np.ndarray:
    r"""Holm-Bonferroni adjusted p-values of a family of tests [H79]_.

    With the :math:`m` p-values sorted, :math:`p_{(1)} \le \dots \le p_{(m)}`,

    .. math:: \tilde p_{(i)} = \min\Big(1,\ \max_{j \le i}\, (m - j + 1)\, p_{(j)}\Big).

    Rejecting the hypotheses with :math:`\tilde p \le \alpha` is Holm's step-down
    procedure (reject :math:`H_{(1)}, H_{(2)}, \dots` while
    :math:`p_{(i)} \le \alpha / (m - i + 1)`), which controls the family-wise error rate
    at :math:`\alpha` under any dependence between the tests and rejects at least what
    Bonferroni rejects.  Tied p-values get the same adjusted value.  A NaN p-value (a test
    on constant data) is treated as 1.  SciPy has no Holm adjustment
    (``scipy.stats.false_discovery_control`` is Benjamini-Hochberg, which controls the
    false discovery rate instead).

    Parameters
    ----------
    pvalues : sequence of float
        The family's p-values, 1-D, in [0, 1] or NaN.

    Returns
    -------
    numpy.ndarray
        Adjusted p-values in the input order.
    """
    p = np.nan_to_num(np.asarray(pvalues, float), nan=1.0)
    if p.ndim != 1:
        raise ValueError(f"pvalues must be 1-D (one family of tests), got shape {p.shape}")
    if np.any((p < 0) | (p > 1)):
        raise ValueError(f"pvalues must lie in [0, 1] (or be NaN), got {p}")
    order = np.argsort(p)
    adj = np.empty_like(p)
    adj[order] = np.minimum(1.0, np.maximum.accumulate((p.size - np.arange(p.size)) * p[order]))
    return adj
