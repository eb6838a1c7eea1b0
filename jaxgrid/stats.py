"""Statistics across seeds for batched RL experiments.

Every function reduces over one *sample* axis (the seed axis) and is vectorized over all
other (leading/trailing) axes with NumPy, so a whole grid of settings can be summarised in
one call.  Randomised procedures (bootstrap) are deterministic for a given ``rng``: pass an
``int`` seed or a :class:`numpy.random.Generator`.  The bootstrap resampling indices depend
only on ``rng``, ``n_resamples`` and the number of samples, never on the batch shape, so a
batched call gives the same numbers as looping over the batch with the same seed.

This module depends only on NumPy and SciPy (SciPy is imported lazily; install the
``jaxgrid[stats]`` extra).  It deliberately imports nothing else from ``jaxgrid``.

Conventions
-----------
``axis`` selects the sample (seed) axis.  Where documented, ``axis=None`` pools all
elements and a tuple of axes pools those axes.  Inputs are converted to ``float64``.  NaN
inputs are rejected (drop or impute failed runs explicitly); infinities are not checked.
0-d results are returned as NumPy scalars.

References
----------
.. [ET93] B. Efron and R. J. Tibshirani (1993). *An Introduction to the Bootstrap*.
   Chapman & Hall.  Percentile interval: ch. 13; BCa interval and jackknife
   acceleration: ch. 14 (eqs. 14.9-14.15).
.. [A21] R. Agarwal, M. Schwarzer, P. S. Castro, A. Courville and M. G. Bellemare (2021).
   Deep reinforcement learning at the edge of the statistical precipice. *NeurIPS*.
   (Interquartile mean, optimality gap, probability of improvement; ``rliable``.)
.. [H81] L. V. Hedges (1981). Distribution theory for Glass's estimator of effect size
   and related estimators. *J. Educational Statistics* 6(2), 107-128.
.. [MG92] K. O. McGraw and S. P. Wong (1992). A common language effect size statistic.
   *Psychological Bulletin* 111(2), 361-365.
.. [W47] B. L. Welch (1947). The generalization of "Student's" problem when several
   different population variances are involved. *Biometrika* 34, 28-35.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

__all__ = [
    "CI",
    "LearningCurve",
    "MannWhitneyResult",
    "PairedResult",
    "WelchResult",
    "bootstrap_ci",
    "bootstrap_distribution",
    "episodes_to_threshold",
    "iqm",
    "learning_curve",
    "mann_whitney",
    "mean_ci",
    "optimality_gap",
    "paired_difference",
    "probability_of_improvement",
    "summarize",
    "welch_t",
]

Axis = int | tuple[int, ...] | None
RNGLike = int | np.random.Generator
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


class LearningCurve(NamedTuple):
    """Result of :func:`learning_curve` (arrays ready for ``fill_between``)."""

    episodes: np.ndarray
    mean: np.ndarray
    lo: np.ndarray
    hi: np.ndarray


# --------------------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------------------


def _scalar(a: np.ndarray) -> Any:
    a = np.asarray(a)
    return a[()] if a.ndim == 0 else a


def _check_level(level: float) -> float:
    if isinstance(level, (bool, np.bool_)):
        raise ValueError(f"level must be a float in (0, 1), got level={level!r}")
    try:
        lv = float(level)
    except (TypeError, ValueError):
        raise ValueError(f"level must be a float in (0, 1), got level={level!r}") from None
    if not (0.0 < lv < 1.0):  # also rejects NaN
        raise ValueError(f"level must be in the open interval (0, 1), got level={level!r}")
    return lv


def _check_n_resamples(n_resamples: int) -> int:
    if isinstance(n_resamples, (bool, np.bool_)) or not isinstance(n_resamples, (int, np.integer)):
        raise ValueError(f"n_resamples must be a positive integer, got n_resamples={n_resamples!r}")
    if n_resamples < 1:
        raise ValueError(f"n_resamples must be >= 1, got n_resamples={n_resamples!r}")
    return int(n_resamples)


def _check_choice(name: str, value: Any, choices: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in choices:
        raise ValueError(f"{name} must be one of {choices}, got {name}={value!r}")
    return value


def _as_generator(rng: RNGLike) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, (bool, np.bool_)):
        if rng < 0:
            raise ValueError(f"rng seed must be non-negative, got rng={rng!r}")
        return np.random.default_rng(int(rng))
    raise TypeError(f"rng must be an int seed or a numpy.random.Generator, got {type(rng)!r}")


def _as_float(x: Any, name: str) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name} must be a real numeric array: {e}") from None
    if a.size == 0:
        raise ValueError(f"{name} is empty (shape={a.shape}); need at least one value")
    nan = np.isnan(a)
    if nan.any():
        first = tuple(int(i) for i in np.argwhere(nan)[0])
        raise ValueError(
            f"{name} contains {int(nan.sum())} NaN value(s) out of {a.size} "
            f"(first at index {first if a.ndim else ()}); drop or impute failed runs "
            "before computing statistics"
        )
    return a


def _norm_axis(axis: int, ndim: int, name: str = "axis") -> int:
    if isinstance(axis, (bool, np.bool_)) or not isinstance(axis, (int, np.integer)):
        raise ValueError(f"{name} must be an int, got {name}={axis!r}")
    if not -ndim <= axis < ndim:
        raise ValueError(f"{name}={axis} is out of range for an array with ndim={ndim}")
    return int(axis) % ndim


def _to_last(a: np.ndarray, axis: Axis, name: str) -> np.ndarray:
    """Move the sample axis (or axes, merged) of ``a`` to the end."""
    if axis is None:
        return a.reshape(-1)
    axes = axis if isinstance(axis, tuple) else (axis,)
    if len(axes) == 0:
        raise ValueError(f"axis must not be an empty tuple (for {name})")
    if a.ndim == 0:
        raise ValueError(f"{name} is 0-d; cannot reduce over axis={axis!r} (use axis=None)")
    norm = [_norm_axis(ax, a.ndim) for ax in axes]
    if len(set(norm)) != len(norm):
        raise ValueError(f"axis={axis!r} contains repeated axes")
    k = len(norm)
    moved = np.moveaxis(a, norm, list(range(a.ndim - k, a.ndim)))
    return moved.reshape(moved.shape[: a.ndim - k] + (-1,))


def _prep(x: Any, axis: Axis, name: str, min_n: int = 1) -> np.ndarray:
    a = _to_last(_as_float(x, name), axis, name)
    n = a.shape[-1]
    if n < min_n:
        raise ValueError(f"{name} has {n} sample(s) along axis={axis!r}; at least {min_n} required")
    return a


def _prep_two(
    x: Any, y: Any, axis: Axis, min_n: int = 1, paired: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    xa = _as_float(x, "x")
    ya = _as_float(y, "y")
    if paired and xa.shape != ya.shape:
        raise ValueError(
            f"paired samples must have identical shapes, got x.shape={xa.shape} "
            f"and y.shape={ya.shape}"
        )
    xl = _to_last(xa, axis, "x")
    yl = _to_last(ya, axis, "y")
    try:
        batch = np.broadcast_shapes(xl.shape[:-1], yl.shape[:-1])
    except ValueError:
        raise ValueError(
            f"x and y have incompatible shapes x.shape={xa.shape}, y.shape={ya.shape}: "
            f"the non-sample axes {xl.shape[:-1]} and {yl.shape[:-1]} do not broadcast"
        ) from None
    for nm, arr in (("x", xl), ("y", yl)):
        if arr.shape[-1] < min_n:
            raise ValueError(
                f"{nm} has {arr.shape[-1]} sample(s) along axis={axis!r}; at least {min_n} required"
            )
    xl = np.broadcast_to(xl, batch + xl.shape[-1:])
    yl = np.broadcast_to(yl, batch + yl.shape[-1:])
    return xl, yl


# --------------------------------------------------------------------------------------
# point estimators
# --------------------------------------------------------------------------------------


def _iqm_last(a: np.ndarray) -> np.ndarray:
    n = a.shape[-1]
    g = int(0.25 * n)  # same cut as scipy.stats.trim_mean(a, 0.25)
    if g == 0:
        return a.mean(axis=-1)
    part = np.partition(a, (g, n - g - 1), axis=-1)
    return part[..., g : n - g].mean(axis=-1)


def iqm(x: Any, axis: Axis = -1) -> Any:
    r"""Interquartile mean (IQM): the 25 % trimmed mean [A21]_.

    With the samples sorted, :math:`x_{(1)} \le \dots \le x_{(n)}`, and
    :math:`g = \lfloor n/4 \rfloor`,

    .. math:: \mathrm{IQM} = \frac{1}{n - 2g} \sum_{i=g+1}^{n-g} x_{(i)}.

    This is exactly ``scipy.stats.trim_mean(x, 0.25, axis)`` (and ``rliable``'s
    ``aggregate_iqm`` for ``axis=None``).  It is robust to outlier seeds while being far
    less noisy than the median.

    Parameters
    ----------
    x : array_like
        Scores.
    axis : int, tuple of int or None
        Sample axis (or axes, pooled).  ``None`` pools everything.
    """
    return _scalar(_iqm_last(_prep(x, axis, "x")))


def optimality_gap(x: Any, optimum: Any = 1.0, axis: Axis = -1) -> Any:
    r"""Optimality gap [A21]_: the mean shortfall below ``optimum``.

    .. math:: \mathrm{OG} = \frac{1}{n}\sum_i \max(\gamma - x_i, 0), \qquad \gamma=\text{optimum},

    equivalently ``gamma - mean(minimum(x, gamma))`` (``rliable.metrics.
    aggregate_optimality_gap`` with threshold ``gamma``).  Lower is better; scores above
    the optimum earn no credit.

    Parameters
    ----------
    x : array_like
        Scores.
    optimum : float or array_like
        Threshold :math:`\gamma`, broadcastable against ``x`` (e.g. one value per task).
    axis : int, tuple of int or None
        Sample axis (or axes, pooled).
    """
    xa = _as_float(x, "x")
    opt = _as_float(optimum, "optimum")
    try:
        xb, ob = np.broadcast_arrays(xa, opt)
    except ValueError:
        raise ValueError(
            f"optimum with shape {opt.shape} does not broadcast against x.shape={xa.shape}"
        ) from None
    if xb.shape != xa.shape:
        raise ValueError(
            f"optimum with shape {opt.shape} would enlarge x.shape={xa.shape}; "
            "it must broadcast to x's shape"
        )
    gap = np.maximum(ob - xb, 0.0)
    return _scalar(_to_last(gap, axis, "x").mean(axis=-1))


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
    level = _check_level(level)
    a = _prep(x, axis, "x", min_n=2)
    m, lo, hi = _t_ci_last(a, level)
    return CI(_scalar(m), _scalar(lo), _scalar(hi))


# --------------------------------------------------------------------------------------
# bootstrap
# --------------------------------------------------------------------------------------


def _index_chunks(gen: np.random.Generator, n: int, n_resamples: int):
    """Yield ``(start, idx)`` with ``idx`` of shape (rows, n); stream depends on n only."""
    rows = max(1, _INDEX_ELEMS_PER_DRAW // n)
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
    n_resamples = _check_n_resamples(n_resamples)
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
    level = _check_level(level)
    n_resamples = _check_n_resamples(n_resamples)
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

    from scipy.special import ndtr, ndtri

    th = theta[..., None]
    p0 = (np.count_nonzero(dist < th, axis=-1) + np.count_nonzero(dist <= th, axis=-1)) / (
        2.0 * n_resamples
    )
    jack = _jackknife_last(a, f, statistic == "mean", chunk_bytes)
    d = jack.mean(axis=-1, keepdims=True) - jack
    num = np.sum(d**3, axis=-1)
    den = np.sum(d**2, axis=-1) ** 1.5
    with np.errstate(divide="ignore", invalid="ignore"):
        acc = np.where(den > 0, num / (6.0 * np.where(den > 0, den, 1.0)), 0.0)
        z0 = ndtri(p0)
        zl, zh = ndtri(alpha / 2.0), ndtri(1.0 - alpha / 2.0)
        a1 = ndtr(z0 + (z0 + zl) / (1.0 - acc * (z0 + zl)))
        a2 = ndtr(z0 + (z0 + zh) / (1.0 - acc * (z0 + zh)))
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
    rows = max(1, _INDEX_ELEMS_PER_DRAW // (n + m))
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
    level = _check_level(level)
    n_resamples = _check_n_resamples(n_resamples)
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

    level = _check_level(level)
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


# --------------------------------------------------------------------------------------
# curves
# --------------------------------------------------------------------------------------


def learning_curve(
    returns: Any,
    axis_seed: int = -2,
    window: int = 1,
    level: float = 0.95,
    method: str = "t",
    *,
    n_resamples: int = 2000,
    rng: RNGLike = 0,
    chunk_bytes: int = DEFAULT_CHUNK_BYTES,
) -> LearningCurve:
    r"""Mean learning curve across seeds with a pointwise confidence band.

    ``returns`` has the episode axis **last** and the seed axis at ``axis_seed`` (any other
    axis); remaining axes are batch axes, e.g. ``(settings, seeds, episodes)``.  Each seed's
    curve is first block-averaged over non-overlapping windows of ``window`` episodes
    (a trailing incomplete block is dropped), then per block

    * ``method='t'``: :func:`mean_ci` (Student t across seeds);
    * ``method='bootstrap'``: percentile :func:`bootstrap_ci` of the mean, resampling
      whole seeds (same resamples for every episode).

    The band is pointwise (per episode), not simultaneous over the curve.

    Returns
    -------
    LearningCurve
        ``episodes`` (shape ``(n_blocks,)``, the centre episode index of each block,
        ``start + (window-1)/2``, as float), and ``mean``, ``lo``, ``hi`` of shape
        ``batch + (n_blocks,)``.
    """
    level = _check_level(level)
    method = _check_choice("method", method, ("t", "bootstrap"))
    if isinstance(window, (bool, np.bool_)) or not isinstance(window, (int, np.integer)):
        raise ValueError(f"window must be a positive integer, got window={window!r}")
    if window < 1:
        raise ValueError(f"window must be >= 1, got window={window!r}")
    r = _as_float(returns, "returns")
    if r.ndim < 2:
        raise ValueError(
            f"returns must have at least 2 axes (seeds, episodes), got shape {r.shape}"
        )
    ax = _norm_axis(axis_seed, r.ndim, "axis_seed")
    if ax == r.ndim - 1:
        raise ValueError(
            f"axis_seed={axis_seed} refers to the last axis, which is the episode axis"
        )
    r = np.moveaxis(r, ax, -2)  # (..., S, E)
    n_seeds, n_ep = r.shape[-2], r.shape[-1]
    if n_seeds < 2:
        raise ValueError(f"returns has {n_seeds} seed(s) along axis_seed; at least 2 required")
    nb = n_ep // window
    if nb == 0:
        raise ValueError(f"window={window} exceeds the number of episodes ({n_ep})")
    blocks = r[..., : nb * window].reshape(r.shape[:-1] + (nb, window)).mean(axis=-1)
    blocks = np.swapaxes(blocks, -1, -2)  # (..., nb, S)
    if method == "t":
        m, lo, hi = _t_ci_last(blocks, level)
    else:
        m, lo, hi = bootstrap_ci(
            blocks,
            "mean",
            axis=-1,
            level=level,
            n_resamples=n_resamples,
            method="percentile",
            rng=rng,
            chunk_bytes=chunk_bytes,
        )
    episodes = np.arange(nb) * window + (window - 1) / 2.0
    return LearningCurve(episodes, np.asarray(m), np.asarray(lo), np.asarray(hi))


def episodes_to_threshold(
    curve: Any,
    threshold: Any,
    axis: int = -1,
    window: int = 1,
    direction: str = "above",
) -> Any:
    r"""First episode index at which a (smoothed) curve reaches ``threshold``, else -1.

    With a trailing moving average of ``window`` episodes,
    :math:`\tilde c_t = \frac1w\sum_{s=t-w+1}^{t} c_s` (defined for :math:`t \ge w-1`), the
    result is :math:`\min\{t : \tilde c_t \ge \text{threshold}\}` (``direction='above'``)
    or :math:`\min\{t : \tilde c_t \le \text{threshold}\}` (``'below'``, e.g. for episode
    lengths), in the original episode indexing; ``-1`` if never reached.

    Parameters
    ----------
    curve : array_like
        Curves with episodes along ``axis`` (e.g. per-seed returns, or a mean curve).
    threshold : float or array_like
        Broadcastable against the batch shape (``curve`` without ``axis``).
    axis : int
        Episode axis.
    window : int
        Smoothing window ``w >= 1`` (1 = no smoothing).
    direction : {'above', 'below'}

    Returns
    -------
    int or ndarray of int64
        Shape of ``curve`` without ``axis``.
    """
    direction = _check_choice("direction", direction, ("above", "below"))
    if isinstance(window, (bool, np.bool_)) or not isinstance(window, (int, np.integer)):
        raise ValueError(f"window must be a positive integer, got window={window!r}")
    if window < 1:
        raise ValueError(f"window must be >= 1, got window={window!r}")
    c = _as_float(curve, "curve")
    if c.ndim == 0:
        raise ValueError("curve must have at least one (episode) axis")
    c = np.moveaxis(c, _norm_axis(axis, c.ndim), -1)
    thr = _as_float(threshold, "threshold")
    try:
        thr = np.broadcast_to(thr, c.shape[:-1])
    except ValueError:
        raise ValueError(
            f"threshold with shape {thr.shape} does not broadcast to the batch shape "
            f"{c.shape[:-1]} of curve"
        ) from None
    n_ep = c.shape[-1]
    if window > n_ep:
        raise ValueError(f"window={window} exceeds the number of episodes ({n_ep})")
    if window > 1:
        c = np.lib.stride_tricks.sliding_window_view(c, window, axis=-1).mean(axis=-1)
    hit = c >= thr[..., None] if direction == "above" else c <= thr[..., None]
    first = np.argmax(hit, axis=-1).astype(np.int64) + (window - 1)
    return _scalar(np.where(hit.any(axis=-1), first, np.int64(-1)))


def summarize(x: Any, axis: Axis = -1, level: float = 0.95) -> dict[str, Any]:
    r"""Summary statistics across seeds (no pandas needed).

    Returns a dict with keys ``n``, ``mean``, ``std`` (:math:`s`, ``ddof=1``), ``sem``
    (:math:`s/\sqrt n`), ``ci_lo``, ``ci_hi`` (Student-t interval at ``level``, see
    :func:`mean_ci`), ``median``, ``iqm`` (:func:`iqm`), ``min``, ``max`` and ``level``.
    Values are scalars or arrays of the batch shape.  Needs ``n >= 2``.
    """
    level = _check_level(level)
    a = _prep(x, axis, "x", min_n=2)
    n = a.shape[-1]
    m, lo, hi = _t_ci_last(a, level)
    sd = a.std(axis=-1, ddof=1)
    return {
        "n": int(n),
        "mean": _scalar(m),
        "std": _scalar(sd),
        "sem": _scalar(sd / math.sqrt(n)),
        "ci_lo": _scalar(lo),
        "ci_hi": _scalar(hi),
        "median": _scalar(np.median(a, axis=-1)),
        "iqm": _scalar(_iqm_last(a)),
        "min": _scalar(a.min(axis=-1)),
        "max": _scalar(a.max(axis=-1)),
        "level": level,
    }
