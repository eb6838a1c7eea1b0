"""Confidence intervals across seeds: Student t and bootstrap (percentile, BCa).

Randomised procedures (bootstrap) are deterministic for a given ``rng``: pass an ``int``
seed or a :class:`numpy.random.Generator`.  The bootstrap resampling indices depend only on
``rng``, ``n_resamples`` and the number of samples, never on the batch shape, so a batched
call gives the same numbers as looping over the batch with the same seed.

References
----------
.. [ET93] B. Efron and R. J. Tibshirani (1993). *An Introduction to the Bootstrap*.
   Chapman & Hall.  Percentile interval: ch. 13; BCa interval and jackknife
   acceleration: ch. 14 (eqs. 14.9-14.15).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Iterator
from typing import Any, NamedTuple

import numpy as np

from jaxgrid.stats._inputs import (
    Axis,
    RNGLike,
    _as_generator,
    _check_choice,
    _prep,
    _scalar,
)
from jaxgrid.stats.aggregates import _iqm_last
from jaxgrid.validation import check_int, check_level

Statistic = str | Callable[..., Any]

#: Default memory budget (bytes) for one chunk of gathered bootstrap resamples.
DEFAULT_CHUNK_BYTES = 1 << 26  # 64 MiB
# Number of index elements drawn from the rng per call.  Depends only on the number of
# samples n, so the random stream (hence the result) is independent of the batch shape
# and of ``chunk_bytes``.
_INDEX_ELEMS_PER_DRAW = 1 << 22


class CI(NamedTuple):
    """Point estimate with a two-sided confidence interval ``[lo, hi]``."""

    estimate: Any
    lo: Any
    hi: Any


# --------------------------------------------------------------------------------------
# statistics a bootstrap can resample
# --------------------------------------------------------------------------------------


def _median_last(a: np.ndarray) -> np.ndarray:
    return np.median(a, axis=-1)


def _mean_last(a: np.ndarray) -> np.ndarray:
    return a.mean(axis=-1)


_STATISTICS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "mean": _mean_last,
    "iqm": _iqm_last,
    "median": _median_last,
}


def _resolve_statistic(statistic: Statistic) -> Callable[[np.ndarray], np.ndarray]:
    if isinstance(statistic, str):
        if statistic not in _STATISTICS:
            raise ValueError(
                f"statistic must be one of {tuple(_STATISTICS)} or a callable, "
                f"got statistic={statistic!r}"
            )
        return _STATISTICS[statistic]
    if not callable(statistic):
        raise ValueError(f"statistic must be a string or callable, got statistic={statistic!r}")

    def f(a: np.ndarray) -> np.ndarray:
        out = np.asarray(statistic(a, axis=-1), dtype=np.float64)
        if out.shape != a.shape[:-1]:
            raise ValueError(
                "callable statistic must reduce the last axis: statistic(a, axis=-1) "
                f"returned shape {out.shape} for input shape {a.shape}, "
                f"expected {a.shape[:-1]}"
            )
        return out

    return f


# --------------------------------------------------------------------------------------
# t interval
# --------------------------------------------------------------------------------------


def _t_ci_last(a: np.ndarray, level: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from scipy import stats as sst

    n = a.shape[-1]
    m = a.mean(axis=-1)
    sem = a.std(axis=-1, ddof=1) / math.sqrt(n)
    tq = sst.t.ppf(0.5 + level / 2.0, n - 1)
    return m, m - tq * sem, m + tq * sem


def mean_ci(x: Any, axis: Axis = -1, level: float = 0.95) -> CI:
    r"""Sample mean with the Student-t confidence interval.

    .. math:: \bar x \pm t_{(1+\text{level})/2,\; n-1}\, \frac{s}{\sqrt n},
       \qquad s^2 = \frac{1}{n-1}\sum_i (x_i-\bar x)^2 .

    Exact for normal data, asymptotically valid otherwise; for skewed/heavy-tailed
    returns with few seeds prefer :func:`bootstrap_ci` with ``method='bca'``.

    Parameters
    ----------
    x : array_like
        Samples; needs ``n >= 2`` along ``axis``.
    axis : int, tuple of int or None
        Sample axis.
    level : float
        Confidence level in (0, 1).

    Returns
    -------
    CI
        ``(estimate, lo, hi)`` with the sample axis removed.
    """
    level = check_level("level", level)
    a = _prep(x, axis, "x", min_n=2)
    m, lo, hi = _t_ci_last(a, level)
    return CI(_scalar(m), _scalar(lo), _scalar(hi))


# --------------------------------------------------------------------------------------
# bootstrap
# --------------------------------------------------------------------------------------


def _rows_per_draw(n: int) -> int:
    """Resamples of ``n`` indices drawn from the rng per call (depends on ``n`` only)."""
    return max(1, _INDEX_ELEMS_PER_DRAW // n)


def _index_chunks(
    gen: np.random.Generator, n: int, n_resamples: int
) -> Iterator[tuple[int, np.ndarray]]:
    """Yield ``(start, idx)`` with ``idx`` of shape (rows, n); stream depends on n only."""
    rows = _rows_per_draw(n)
    for k in range(0, n_resamples, rows):
        r = min(rows, n_resamples - k)
        yield k, gen.integers(0, n, size=(r, n))


def _sub_rows(batch_size: int, n: int, chunk_bytes: int) -> int:
    return max(1, int(chunk_bytes) // (8 * n * max(1, batch_size)))


def _bootstrap_last(
    a: np.ndarray,
    f: Callable[[np.ndarray], np.ndarray],
    n_resamples: int,
    gen: np.random.Generator,
    chunk_bytes: int,
) -> np.ndarray:
    batch, n = a.shape[:-1], a.shape[-1]
    out = np.empty(batch + (n_resamples,))
    sub = _sub_rows(math.prod(batch), n, chunk_bytes)
    for k, idx in _index_chunks(gen, n, n_resamples):
        for s in range(0, idx.shape[0], sub):
            ii = idx[s : s + sub]
            out[..., k + s : k + s + ii.shape[0]] = f(a[..., ii])
    return out


def _jackknife_last(
    a: np.ndarray, f: Callable[[np.ndarray], np.ndarray], is_mean: bool, chunk_bytes: int
) -> np.ndarray:
    """Leave-one-out statistics, shape ``batch + (n,)``."""
    n = a.shape[-1]
    if is_mean:
        return (a.sum(axis=-1, keepdims=True) - a) / (n - 1)
    batch = a.shape[:-1]
    out = np.empty(batch + (n,))
    sub = _sub_rows(math.prod(batch), n, chunk_bytes)
    base = np.arange(n - 1)
    for s in range(0, n, sub):
        drop = np.arange(s, min(n, s + sub))
        idx = base[None, :] + (base[None, :] >= drop[:, None])
        out[..., drop] = f(a[..., idx])
    return out


def _lerp_quantile(sorted_d: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Per-element linear-interpolation quantile (numpy's default 'linear' method)."""
    b = sorted_d.shape[-1]
    q = np.broadcast_to(q, sorted_d.shape[:-1])
    bad = ~np.isfinite(q)
    h = np.where(bad, 0.0, np.clip(q, 0.0, 1.0)) * (b - 1)
    lo = np.floor(h).astype(np.intp)
    hi = np.minimum(lo + 1, b - 1)
    frac = h - lo
    vlo = np.take_along_axis(sorted_d, lo[..., None], axis=-1)[..., 0]
    vhi = np.take_along_axis(sorted_d, hi[..., None], axis=-1)[..., 0]
    return np.where(bad, np.nan, vlo + frac * (vhi - vlo))


def _bca_levels(
    a: np.ndarray,
    f: Callable[[np.ndarray], np.ndarray],
    is_mean: bool,
    theta: np.ndarray,
    dist: np.ndarray,
    alpha: float,
    chunk_bytes: int,
) -> tuple[np.ndarray, np.ndarray]:
    """BCa's quantile levels ``(alpha_1, alpha_2)`` ([ET93]_ eqs. 14.9-14.15; see
    :func:`bootstrap_ci`): bias correction ``z0`` from ``dist`` with half-weight ties,
    acceleration from the jackknife; NaN where undefined."""
    from scipy.special import ndtr, ndtri

    th = theta[..., None]
    p0 = (np.count_nonzero(dist < th, axis=-1) + np.count_nonzero(dist <= th, axis=-1)) / (
        2.0 * dist.shape[-1]
    )
    jack = _jackknife_last(a, f, is_mean, chunk_bytes)
    d = jack.mean(axis=-1, keepdims=True) - jack
    num = np.sum(d**3, axis=-1)
    den = np.sum(d**2, axis=-1) ** 1.5
    with np.errstate(divide="ignore", invalid="ignore"):
        acc = np.where(den > 0, num / (6.0 * np.where(den > 0, den, 1.0)), 0.0)
        z0 = ndtri(p0)
        zl, zh = ndtri(alpha / 2.0), ndtri(1.0 - alpha / 2.0)
        a1 = ndtr(z0 + (z0 + zl) / (1.0 - acc * (z0 + zl)))
        a2 = ndtr(z0 + (z0 + zh) / (1.0 - acc * (z0 + zh)))
    return a1, a2


def bootstrap_distribution(
    x: Any,
    statistic: Statistic = "mean",
    axis: Axis = -1,
    n_resamples: int = 2000,
    rng: RNGLike = 0,
    *,
    chunk_bytes: int = DEFAULT_CHUNK_BYTES,
) -> np.ndarray:
    r"""Nonparametric bootstrap distribution :math:`\hat\theta^{*1},\dots,\hat\theta^{*B}`.

    One matrix of resampling indices (``B x n``, drawn with replacement, [ET93]_ ch. 6) is
    drawn and applied to every element of the batch, so all settings share the same
    resamples.  The gathered resamples are processed in chunks of at most ``chunk_bytes``
    bytes; the result does not depend on ``chunk_bytes`` or the batch shape.

    Parameters
    ----------
    x : array_like
        Samples.
    statistic : {'mean', 'iqm', 'median'} or callable
        A callable is called as ``statistic(a, axis=-1)`` on arrays of shape
        ``(..., k, n)`` and must return shape ``(..., k)`` (vectorized).
    axis : int, tuple of int or None
        Sample axis.
    n_resamples : int
        Number of bootstrap resamples ``B >= 1``.
    rng : int or numpy.random.Generator
        Seed or generator (a generator is advanced).

    Returns
    -------
    numpy.ndarray
        Shape ``batch + (n_resamples,)``.
    """
    n_resamples = check_int("n_resamples", n_resamples, minimum=1)
    f = _resolve_statistic(statistic)
    gen = _as_generator(rng)
    a = _prep(x, axis, "x")
    return _bootstrap_last(a, f, n_resamples, gen, chunk_bytes)


def bootstrap_ci(
    x: Any,
    statistic: Statistic = "mean",
    axis: Axis = -1,
    level: float = 0.95,
    n_resamples: int = 2000,
    method: str = "percentile",
    rng: RNGLike = 0,
    *,
    chunk_bytes: int = DEFAULT_CHUNK_BYTES,
) -> CI:
    r"""Bootstrap confidence interval for ``statistic``, vectorized over the batch.

    Let :math:`\hat\theta` be the statistic on the data, :math:`\hat\theta^{*b}`
    (:math:`b=1..B`) on the bootstrap resamples (see :func:`bootstrap_distribution`),
    :math:`\alpha = 1-\text{level}` and :math:`\hat G^{-1}` the empirical quantile
    function of the :math:`\hat\theta^{*b}` (linear interpolation).

    *percentile* ([ET93]_ eq. 13.5): :math:`[\hat G^{-1}(\alpha/2),\ \hat G^{-1}(1-\alpha/2)]`.

    *bca* ([ET93]_ eqs. 14.9-14.15): :math:`[\hat G^{-1}(\alpha_1),\ \hat G^{-1}(\alpha_2)]`
    with

    .. math::
        \alpha_{1,2} = \Phi\Big(\hat z_0 + \frac{\hat z_0 + z_{\alpha/2,\,1-\alpha/2}}
                                 {1 - \hat a(\hat z_0 + z_{\alpha/2,\,1-\alpha/2})}\Big),
        \qquad
        \hat z_0 = \Phi^{-1}\Big(\frac{\#\{\hat\theta^{*b} < \hat\theta\}
                   + \tfrac12\#\{\hat\theta^{*b} = \hat\theta\}}{B}\Big),

    and the jackknife acceleration, with :math:`\hat\theta_{(i)}` the statistic leaving
    out sample :math:`i` and :math:`\hat\theta_{(\cdot)}` their mean,

    .. math::
        \hat a = \frac{\sum_i (\hat\theta_{(\cdot)} - \hat\theta_{(i)})^3}
                      {6\,[\sum_i (\hat\theta_{(\cdot)} - \hat\theta_{(i)})^2]^{3/2}}

    (:math:`\hat a = 0` when the jackknife values are all equal).  The half-weight for ties
    in :math:`\hat z_0` matches ``scipy.stats.bootstrap``; it matters for discrete returns.
    BCa is second-order accurate and is recommended for skewed return distributions; it
    needs ``n`` extra statistic evaluations for the jackknife (closed form for the mean).
    Where BCa is undefined (e.g. every :math:`\hat\theta^{*b}` lies on one side of
    :math:`\hat\theta`) the bounds are NaN and a ``RuntimeWarning`` is issued.

    Parameters
    ----------
    x : array_like
        Samples; needs ``n >= 2`` along ``axis``.
    statistic : {'mean', 'iqm', 'median'} or callable
        See :func:`bootstrap_distribution`.
    axis : int, tuple of int or None
        Sample axis.
    level : float
        Confidence level in (0, 1).
    n_resamples : int
        Number of resamples ``B``.  Monte-Carlo error of an endpoint is roughly
        :math:`\sqrt{p(1-p)/B}/\phi(z_p)` standard errors, i.e. ~0.06 SE at B=2000, p=0.025.
    method : {'percentile', 'bca'}
        Interval type.
    rng : int or numpy.random.Generator
        Seed or generator.
    chunk_bytes : int
        Memory budget for one chunk of gathered resamples.

    Returns
    -------
    CI
        ``(estimate, lo, hi)``; ``estimate`` is the statistic on the original data.
    """
    level = check_level("level", level)
    n_resamples = check_int("n_resamples", n_resamples, minimum=1)
    method = _check_choice("method", method, ("percentile", "bca"))
    f = _resolve_statistic(statistic)
    gen = _as_generator(rng)
    a = _prep(x, axis, "x", min_n=2)
    theta = f(a)
    dist = _bootstrap_last(a, f, n_resamples, gen, chunk_bytes)
    alpha = 1.0 - level
    if method == "percentile":
        q = np.quantile(dist, [alpha / 2.0, 1.0 - alpha / 2.0], axis=-1)
        return CI(_scalar(theta), _scalar(q[0]), _scalar(q[1]))
    a1, a2 = _bca_levels(a, f, statistic == "mean", theta, dist, alpha, chunk_bytes)
    sd = np.sort(dist, axis=-1)
    lo = _lerp_quantile(sd, a1)
    hi = _lerp_quantile(sd, a2)
    if np.isnan(lo).any() or np.isnan(hi).any():
        warnings.warn(
            "BCa interval undefined for some elements (degenerate bootstrap distribution, "
            "all resamples on one side of the estimate); returned NaN there. "
            "Use method='percentile' or more samples.",
            RuntimeWarning,
            stacklevel=2,
        )
    return CI(_scalar(theta), _scalar(lo), _scalar(hi))
