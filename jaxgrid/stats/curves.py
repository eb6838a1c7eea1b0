"""Learning curves across seeds and the episode at which a curve reaches a threshold."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from jaxgrid.stats._inputs import (
    RNGLike,
    _as_float,
    _check_choice,
    _norm_axis,
    _scalar,
)
from jaxgrid.stats.intervals import DEFAULT_CHUNK_BYTES, _t_ci_last, bootstrap_ci
from jaxgrid.validation import check_int, check_level


class LearningCurve(NamedTuple):
    """Result of :func:`learning_curve` (arrays ready for ``fill_between``)."""

    episodes: np.ndarray
    mean: np.ndarray
    lo: np.ndarray
    hi: np.ndarray


def _block_means(returns: Any, axis_seed: int, window: int) -> np.ndarray:
    """Each seed's curve averaged over blocks of ``window`` episodes, ``(..., blocks, seeds)``."""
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
    return np.swapaxes(blocks, -1, -2)  # (..., nb, S)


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
    level = check_level("level", level)
    method = _check_choice("method", method, ("t", "bootstrap"))
    window = check_int("window", window, minimum=1)
    blocks = _block_means(returns, axis_seed, window)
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
    episodes = np.arange(blocks.shape[-2]) * window + (window - 1) / 2.0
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
    window = check_int("window", window, minimum=1)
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
