r"""Bounded means on :math:`[0, 1]`: the checks and the running bounds behind the
confidence sequences.

The observations of :mod:`jaxgrid.stats.sequences` (and the pilot streams of
:func:`jaxgrid.stats.expected_seeds_cs`) are checked against their known range
:math:`[\text{lo}, \text{hi}]` and rescaled to :math:`[0, 1]`; the predictable plug-in
empirical-Bernstein bounds and the hedged-capital betting bounds of [WR23]_ are computed
there, along the last axis, and mapped back to the scale of the data.  The formulas are
documented in :func:`jaxgrid.stats.confidence_sequence`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from jaxgrid.stats._inputs import _as_float, _norm_axis

# --------------------------------------------------------------------------------------
# checks
# --------------------------------------------------------------------------------------


def _check_truncation(truncation: float) -> float:
    try:
        c = float(truncation)
    except (TypeError, ValueError):
        c = math.nan
    if isinstance(truncation, (bool, np.bool_)) or not (0.0 < c < 1.0):
        raise ValueError(
            f"truncation must be a float in the open interval (0, 1), got truncation={truncation!r}"
        )
    return c


def _bounds(lo: Any, hi: Any, batch: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """``lo`` and ``hi`` broadcast to ``batch + (1,)``, checked finite with ``lo < hi``."""
    out = []
    for name, v in (("lo", lo), ("hi", hi)):
        a = _as_float(v, name)
        if not np.isfinite(a).all():
            raise ValueError(f"{name} must be finite, got {name}={v!r}")
        try:
            a = np.broadcast_to(a, batch)
        except ValueError:
            raise ValueError(
                f"{name} of shape {a.shape} does not broadcast to the non-sample axes "
                f"{batch} of the data"
            ) from None
        out.append(a[..., None])
    lo_a, hi_a = out
    if not (lo_a < hi_a).all():
        i = np.argwhere(~(lo_a < hi_a))[0]
        raise ValueError(
            f"the range must have lo < hi, got lo={float(lo_a[tuple(i)])!r} and "
            f"hi={float(hi_a[tuple(i)])!r}"
            + (f" at index {tuple(int(k) for k in i[:-1])}" if len(batch) else "")
        )
    return lo_a, hi_a


def _seq_prep(x: Any, axis: int, name: str) -> tuple[np.ndarray, int]:
    a = _as_float(x, name)
    if a.ndim == 0:
        raise ValueError(f"{name} is 0-d; a confidence sequence needs a sample axis")
    if axis is None or isinstance(axis, tuple):
        raise ValueError(
            f"axis must be one int (the observations are ordered along it), got axis={axis!r}"
        )
    ax = _norm_axis(axis, a.ndim)
    return np.moveaxis(a, ax, -1), ax


def _rescale(a: np.ndarray, lo: np.ndarray, hi: np.ndarray, name: str, ax: int) -> np.ndarray:
    bad = (a < lo) | (a > hi)
    if bad.any():
        i = tuple(int(k) for k in np.argwhere(bad)[0])
        lo_i = float(np.broadcast_to(lo, a.shape)[i])
        hi_i = float(np.broadcast_to(hi, a.shape)[i])
        rest = f" at index {i[:-1]} of the other axes" if len(i) > 1 else ""
        raise ValueError(
            f"{name} has {int(bad.sum())} value(s) outside the range [lo, hi]: "
            f"{name}={float(a[i])!r} at position {i[-1]} along axis={ax}{rest}, "
            f"range [{lo_i!r}, {hi_i!r}]; the bounds must hold for every observation"
        )
    return np.clip((a - lo) / (hi - lo), 0.0, 1.0)


# --------------------------------------------------------------------------------------
# the bounds on [0, 1]
# --------------------------------------------------------------------------------------


def _plugin(z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Regularised running mean and variance of [WR23] eq. (15), and their lagged forms.

    Returns ``mu_prev`` (:math:`\\hat\\mu_{i-1}`), ``var_prev`` (:math:`\\hat\\sigma^2_{i-1}`)
    and ``t`` (:math:`i = 1..n`), each of the shape of ``z``.
    """
    n = z.shape[-1]
    t = np.arange(1, n + 1, dtype=np.float64)
    mu = (0.5 + np.cumsum(z, axis=-1)) / (t + 1.0)
    var = (0.25 + np.cumsum((z - mu) ** 2, axis=-1)) / (t + 1.0)
    pad = [(0, 0)] * (z.ndim - 1) + [(1, 0)]
    mu_prev = np.pad(mu[..., :-1], pad, constant_values=0.5)
    var_prev = np.pad(var[..., :-1], pad, constant_values=0.25)
    return mu_prev, var_prev, np.broadcast_to(t, z.shape)


def _prpl_lambda(var_prev: np.ndarray, t: np.ndarray, log_term: float, c: float) -> np.ndarray:
    """Predictable plug-in bets :math:`\\lambda_i = \\min(c, \\sqrt{2L/(\\hat\\sigma^2_{i-1}
    i \\log(1+i))})`, [WR23] eq. (14) with :math:`L = \\log(2/\\alpha)`."""
    return np.minimum(c, np.sqrt(2.0 * log_term / (var_prev * t * np.log1p(t))))


def _eb_unit(z: np.ndarray, alpha: float, c: float) -> tuple[np.ndarray, np.ndarray]:
    """PrPl-EB lower and upper bounds on [0, 1], before the running intersection."""
    log_term = math.log(2.0 / alpha)
    mu_prev, var_prev, t = _plugin(z)
    lam_t = _prpl_lambda(var_prev, t, log_term, c)
    psi = -np.log1p(-lam_t) - lam_t  # 4 * psi_E(lambda)
    v = (z - mu_prev) ** 2  # v_i / 4
    sum_lam_t = np.cumsum(lam_t, axis=-1)
    centre = np.cumsum(lam_t * z, axis=-1) / sum_lam_t
    margin = (log_term + np.cumsum(v * psi, axis=-1)) / sum_lam_t
    return np.maximum(centre - margin, 0.0), np.minimum(centre + margin, 1.0)


def _betting_unit(
    z: np.ndarray, alpha: float, c: float, grid: int, chunk_bytes: int
) -> tuple[np.ndarray, np.ndarray]:
    """Hedged-capital CS on [0, 1] over ``grid + 1`` candidate means, intersected in time.

    A candidate m is rejected at time t when the hedged capital
    :math:`\\max\\{\\tfrac12 K^+_t(m), \\tfrac12 K^-_t(m)\\}` has reached :math:`1/\\alpha`;
    the bounds are the grid points just outside the smallest and largest candidates not
    rejected so far (so the grid only widens the interval).  An empty set gives
    ``lower = 1 > upper = 0``.
    """
    batch, n = z.shape[:-1], z.shape[-1]
    flat = z.reshape(-1, n)
    m = np.linspace(0.0, 1.0, grid + 1)
    with np.errstate(divide="ignore"):
        cap_plus = np.where(m > 0, c / m, np.inf)
        cap_minus = np.where(m < 1, c / (1.0 - m), np.inf)
    _, var_prev, t = _plugin(flat)
    lam_t = np.abs(_prpl_lambda(var_prev, t, math.log(2.0 / alpha), math.inf))
    threshold = math.log(1.0 / alpha) - math.log(0.5)
    lower = np.empty_like(flat)
    upper = np.empty_like(flat)
    # chunks of rows and, for long sequences, blocks of time carrying the running state
    per = 8 * 6 * (grid + 1)
    rows = max(1, int(chunk_bytes) // (per * n))
    block = n if rows > 1 else max(1, int(chunk_bytes) // per)
    for s in range(0, flat.shape[0], rows):
        r = min(rows, flat.shape[0] - s)
        log_kp = np.zeros((r, 1, grid + 1))
        log_km = np.zeros((r, 1, grid + 1))
        kept = np.ones((r, 1, grid + 1), dtype=bool)
        for b in range(0, n, block):
            zz = flat[s : s + r, b : b + block, None]
            ll = lam_t[s : s + r, b : b + block, None]
            d = zz - m
            log_kp = log_kp[:, -1:] + np.cumsum(np.log1p(np.minimum(ll, cap_plus) * d), axis=1)
            log_km = log_km[:, -1:] + np.cumsum(np.log1p(-np.minimum(ll, cap_minus) * d), axis=1)
            rejected = np.maximum(log_kp, log_km) >= threshold
            kept = kept[:, -1:] & ~np.logical_or.accumulate(rejected, axis=1)
            any_kept = kept.any(axis=-1)
            first = np.argmax(kept, axis=-1)
            last = grid - np.argmax(kept[..., ::-1], axis=-1)
            lower[s : s + r, b : b + block] = np.where(any_kept, m[np.maximum(first - 1, 0)], 1.0)
            upper[s : s + r, b : b + block] = np.where(any_kept, m[np.minimum(last + 1, grid)], 0.0)
    return lower.reshape(batch + (n,)), upper.reshape(batch + (n,))


def _cs_last(
    a: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    alpha: float,
    method: str,
    c: float,
    grid: int,
    chunk_bytes: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Running (intersected) bounds on the scale of the data; ``a`` already in [0, 1]."""
    if method == "eb":
        lw, up = _eb_unit(a, alpha, c)
        lw, up = np.maximum.accumulate(lw, axis=-1), np.minimum.accumulate(up, axis=-1)
    else:
        lw, up = _betting_unit(a, alpha, c, grid, chunk_bytes)
    return lo + (hi - lo) * lw, lo + (hi - lo) * up
