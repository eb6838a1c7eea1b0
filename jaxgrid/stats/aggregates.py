"""Aggregate scores across seeds: the interquartile mean and the optimality gap.

References
----------
.. [A21] R. Agarwal, M. Schwarzer, P. S. Castro, A. Courville and M. G. Bellemare (2021).
   Deep reinforcement learning at the edge of the statistical precipice. *NeurIPS*.
   (Interquartile mean, optimality gap; ``rliable``.)
"""

from __future__ import annotations

from typing import Any

import numpy as np

from jaxgrid.stats._inputs import Axis, _as_float, _prep, _scalar, _to_last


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
