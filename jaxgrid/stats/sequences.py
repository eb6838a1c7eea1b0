r"""Anytime-valid confidence sequences for bounded means, valid under optional stopping.

A fixed-n interval such as :func:`~jaxgrid.stats.mean_ci` covers the mean with its level
only if the number of seeds was fixed before looking at the data: checked after every
round of seeds, and stopped once it looks narrow (or once two settings look apart), it
misses the mean far more often.  A *confidence sequence* (CS) at confidence
:math:`1-\alpha` is a sequence of intervals :math:`C_1, C_2, \dots` with

.. math:: P\bigl(\mu \in C_n \text{ for all } n \ge 1\bigr) \ge 1 - \alpha ,

so it stays valid at any data-dependent stopping time: look after every seed, stop when
you like, and the final interval still covers the mean with probability
:math:`\ge 1-\alpha`.  The price is width: about :math:`\sqrt{\log n / n}` instead of
:math:`1/\sqrt n`.

The observations must be i.i.d. (seeds are) and bounded in a known range
:math:`[\text{lo}, \text{hi}]` (for returns: the reward range times ``max_steps``); they
are rescaled to :math:`[0, 1]` internally, and a value outside the range is an error.

* :func:`confidence_sequence`: the CS of one setting's mean, ``method='eb'`` (the
  predictable plug-in empirical-Bernstein CS, closed form) or ``method='betting'`` (the
  hedged-capital betting CS, computed on a grid of candidate means; the narrower of the
  two for small samples, slightly the wider for large ones) [WR23]_;
* :func:`paired_difference_cs`: the CS of the mean of paired differences
  :math:`x_i - y_i` (settings trained with the same seeds), to eliminate settings.

Planning the number of seeds (:func:`seeds_for_halfwidth`, :func:`seeds_for_difference`,
:func:`welch_power`, :func:`expected_seeds_cs`, :class:`ExpectedSeeds`) is in
:mod:`jaxgrid.stats.planning`; its names are importable from here too.

Library: the ``confseq`` package (MIT, by the paper's authors) implements these bounds,
but its last release (0.0.11, January 2023, alpha) ships only a source archive whose C++
extension needs Boost headers and pybind11 2.6, so it does not build on a fresh machine,
and its Python part fails to import under NumPy 2 (``np.float_``).  The formulas are short,
so they are implemented here; the tests check them against a plain-Python loop over the
paper's formulas, and against ``confseq`` where it can be imported.

References
----------
.. [WR23] I. Waudby-Smith and A. Ramdas (2023). Estimating means of bounded random
   variables by betting. *J. Royal Statistical Society B* 86(1), 1-27 (arXiv:2010.09686).
   Predictable plug-in empirical-Bernstein CS: Theorem 2 (Sec. 3.2); hedged capital
   process and its CS: Sec. 4 (Theorem 3).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from jaxgrid.stats._bounded import _bounds, _check_truncation, _cs_last, _rescale, _seq_prep
from jaxgrid.stats._inputs import _check_choice, _scalar
from jaxgrid.stats.intervals import DEFAULT_CHUNK_BYTES

# seed planning, importable from here as before it had its own module
from jaxgrid.stats.planning import ExpectedSeeds as ExpectedSeeds
from jaxgrid.stats.planning import expected_seeds_cs as expected_seeds_cs
from jaxgrid.stats.planning import seeds_for_difference as seeds_for_difference
from jaxgrid.stats.planning import seeds_for_halfwidth as seeds_for_halfwidth
from jaxgrid.stats.planning import welch_power as welch_power
from jaxgrid.validation import check_int, check_level


class CS(NamedTuple):
    """A confidence sequence (:func:`confidence_sequence`, :func:`paired_difference_cs`).

    ``estimate``, ``lo`` and ``hi`` are the sample mean and the interval after all ``n``
    observations (the sample axis removed); ``lower`` and ``upper`` are the running bounds
    after each observation, with the sample axis kept where it was in the input.
    """

    estimate: Any
    lo: Any
    hi: Any
    lower: Any
    upper: Any
    n: int


def _cs(
    a: np.ndarray,
    ax: int,
    lo: np.ndarray,
    hi: np.ndarray,
    raw_mean: np.ndarray,
    name: str,
    level: float,
    method: str,
    truncation: float,
    grid: int,
    chunk_bytes: int,
) -> CS:
    level = check_level("level", level)
    method = _check_choice("method", method, ("eb", "betting"))
    c = _check_truncation(truncation)
    grid = check_int("grid", grid, minimum=2)
    z = _rescale(a, lo, hi, name, ax)
    lw, up = _cs_last(z, lo, hi, 1.0 - level, method, c, grid, chunk_bytes)
    return CS(
        _scalar(raw_mean),
        _scalar(lw[..., -1]),
        _scalar(up[..., -1]),
        np.moveaxis(lw, -1, ax),
        np.moveaxis(up, -1, ax),
        int(a.shape[-1]),
    )


# --------------------------------------------------------------------------------------
# public confidence sequences
# --------------------------------------------------------------------------------------


def confidence_sequence(
    x: Any,
    lo: Any,
    hi: Any,
    *,
    level: float = 0.95,
    axis: int = -1,
    method: str = "eb",
    truncation: float = 0.5,
    grid: int = 1000,
    chunk_bytes: int = DEFAULT_CHUNK_BYTES,
) -> CS:
    r"""Anytime-valid confidence sequence for the mean of bounded i.i.d. observations.

    Guarantee: if the observations along ``axis`` are i.i.d. with mean :math:`\mu` and lie
    in ``[lo, hi]``, then with probability at least ``level`` *every* interval
    ``[lower[n], upper[n]]``, n = 1, 2, ..., contains :math:`\mu` at once.  So one may look
    after each observation (or each round of seeds) and stop whenever one likes, e.g. when
    the interval is narrow enough: the interval at the stopping time covers :math:`\mu`
    with probability at least ``level``.

    With the observations rescaled to :math:`X_i \in [0, 1]`, :math:`\alpha = 1 -`
    ``level`` and the regularised plug-in estimates [WR23]_ (eq. 15)

    .. math:: \hat\mu_t = \frac{1/2 + \sum_{i\le t} X_i}{t + 1}, \qquad
       \hat\sigma^2_t = \frac{1/4 + \sum_{i\le t} (X_i - \hat\mu_i)^2}{t + 1}, \qquad
       \lambda_t = \min\Bigl(c,\ \sqrt{\frac{2\log(2/\alpha)}
       {\hat\sigma^2_{t-1}\, t \log(1+t)}}\Bigr),

    ``method='eb'`` is the predictable plug-in empirical-Bernstein CS (PrPl-EB, [WR23]_
    Theorem 2),

    .. math:: C_t = \frac{\sum_{i\le t}\lambda_i X_i}{\sum_{i\le t}\lambda_i} \pm
       \frac{\log(2/\alpha) + \sum_{i\le t} v_i\, \psi_E(\lambda_i)}{\sum_{i\le t}\lambda_i},
       \qquad v_i = 4 (X_i - \hat\mu_{i-1})^2, \quad
       \psi_E(\lambda) = \tfrac14\bigl(-\log(1-\lambda) - \lambda\bigr),

    with ``truncation`` :math:`= c` (the paper suggests 1/2 or 3/4).  ``method='betting'``
    is the hedged-capital CS ([WR23]_ Sec. 4): the set of means :math:`m` for which

    .. math:: \max\Bigl\{\tfrac12\prod_{i\le t}\bigl(1 + \lambda^+_i(m)(X_i - m)\bigr),\
       \tfrac12\prod_{i\le t}\bigl(1 - \lambda^-_i(m)(X_i - m)\bigr)\Bigr\} < 1/\alpha,
       \quad \lambda^+_i(m) = \min(|\dot\lambda_i|, c/m),\
       \lambda^-_i(m) = \min(|\dot\lambda_i|, c/(1-m)),

    with :math:`\dot\lambda_i` the untruncated :math:`\lambda_i` above, computed over
    ``grid + 1`` equally spaced candidates in ``[lo, hi]`` (each bound is the grid point
    just outside the set, so the grid only widens it, by at most one step at each end;
    memory and time grow like ``n * grid`` per sequence, in chunks of ``chunk_bytes``).

    Neither sequence is the narrower at every n.  On Bernoulli(1/2) observations, with
    the defaults (level 0.95, ``truncation=0.5``, ``grid=1000``; 1000 streams), the betting
    sequence is the narrower in all 1000 streams at n = 10 (mean half-widths 0.355 and
    0.499 for EB) and in 994 at n = 100, the EB sequence in most streams from n of about
    330 on (the mean half-widths cross at n = 375) and in 955 at n = 1000 (0.0613 and
    0.0634 for betting; with ``grid=10000`` betting is still the wider), so betting pays
    for few seeds, the closed form for many.

    Both are intersected over time (``lower`` is a running maximum, ``upper`` a running
    minimum), which keeps the guarantee.  If the intersection becomes empty (an event of
    probability at most :math:`\alpha`: the data are then inconsistent with every mean),
    ``lower > upper`` is returned as it is.

    Parameters
    ----------
    x : array_like
        Observations, ordered along ``axis`` (seed 0, 1, ...); the other axes are batch.
    lo, hi : float or array_like
        Known range of every observation, ``lo < hi``; scalars or arrays broadcasting to
        the non-sample axes of ``x``.  An observation outside it is an error.
    level : float
        :math:`1 - \alpha`, in (0, 1).
    axis : int
        Sample axis (a single axis: the order of the observations matters).
    method : {'eb', 'betting'}
        Empirical-Bernstein (closed form) or hedged-capital betting (grid) sequence.
    truncation : float
        :math:`c` in (0, 1), the largest bet.
    grid : int
        Number of grid intervals for ``method='betting'``.
    chunk_bytes : int
        Memory budget of one chunk of the ``'betting'`` computation.

    Returns
    -------
    CS
        ``(estimate, lo, hi, lower, upper, n)``: the sample mean and the final interval
        (sample axis removed), the running bounds (same shape as ``x``), and ``n``.
    """
    a, ax = _seq_prep(x, axis, "x")
    lo_a, hi_a = _bounds(lo, hi, a.shape[:-1])
    return _cs(a, ax, lo_a, hi_a, a.mean(axis=-1), "x", level, method, truncation, grid,
               chunk_bytes)


def paired_difference_cs(
    x: Any,
    y: Any,
    lo: Any,
    hi: Any,
    *,
    level: float = 0.95,
    axis: int = -1,
    method: str = "eb",
    truncation: float = 0.5,
    grid: int = 1000,
    chunk_bytes: int = DEFAULT_CHUNK_BYTES,
) -> CS:
    r"""Anytime-valid confidence sequence for the mean paired difference :math:`E[x_i - y_i]`.

    For two settings trained with the same seeds: ``x`` and ``y`` (identical shapes,
    matched along ``axis``) both lie in ``[lo, hi]``, so :math:`d_i = x_i - y_i` lies in
    :math:`[\text{lo}-\text{hi}, \text{hi}-\text{lo}]` and :func:`confidence_sequence` of
    :math:`d` applies: with probability at least ``level`` every interval contains
    :math:`E[d]`.  A setting whose difference to the leader has an upper bound below 0 at
    any round can be eliminated (it is worse, with that guarantee); with :math:`k`
    comparisons at once, use ``level = 1 - alpha / k`` (Bonferroni) for a family-wise
    guarantee.

    Parameters are those of :func:`confidence_sequence`; ``x`` and ``y`` are both checked
    against ``[lo, hi]``.

    Returns
    -------
    CS
        Of the differences ``x - y``.
    """
    xa, ax = _seq_prep(x, axis, "x")
    ya, _ = _seq_prep(y, axis, "y")
    if np.shape(x) != np.shape(y):
        raise ValueError(
            f"paired samples must have identical shapes, got x.shape={np.shape(x)} "
            f"and y.shape={np.shape(y)}"
        )
    lo_a, hi_a = _bounds(lo, hi, xa.shape[:-1])
    _rescale(ya, lo_a, hi_a, "y", ax)
    _rescale(xa, lo_a, hi_a, "x", ax)
    d = xa - ya
    width = hi_a - lo_a
    d = np.clip(d, -width, width)
    return _cs(d, ax, -width, width, d.mean(axis=-1), "x - y", level, method, truncation,
               grid, chunk_bytes)
