r"""Planning the number of seeds: fixed-n designs, and the seeds of the adaptive rule.

Before a sweep, from a pilot's standard deviations (or a pilot sample):

* :func:`seeds_for_halfwidth`: the seeds whose Student-t interval is narrower than
  :math:`\pm H`, and :func:`seeds_for_difference` (with :func:`welch_power`): the seeds
  per setting for Welch's t-test to detect a difference with a given power, both fixed-n
  designs as in [C18]_;
* :func:`expected_seeds_cs`: the seeds the adaptive rule "stop when the confidence
  sequence is narrower than :math:`\pm H`" needs (:func:`jaxgrid.stats.confidence_sequence`,
  which stays valid at that data-dependent stop), estimated by resampling a pilot sample.

The numbers of seeds of a fixed-n design hold only if the seeds are fixed in advance; the
adaptive rule may look after every round.

References
----------
.. [C18] C. Colas, O. Sigaud and P.-Y. Oudeyer (2018). How many random seeds?
   Statistical power analysis in deep reinforcement learning experiments.
   arXiv:1806.08295.

Welch's test [W47]_ is cited from :mod:`jaxgrid.stats.comparisons`, the sequences
[WR23]_ from :mod:`jaxgrid.stats.sequences`.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from jaxgrid.stats._bounded import _bounds, _check_truncation, _cs_last, _rescale, _seq_prep
from jaxgrid.stats._inputs import RNGLike, _as_float, _as_generator, _check_choice, _scalar
from jaxgrid.stats.intervals import DEFAULT_CHUNK_BYTES
from jaxgrid.validation import check_int, check_level


class ExpectedSeeds(NamedTuple):
    """Result of :func:`expected_seeds_cs` (the sample axis of the pilot removed).

    ``mean`` and ``sem``: mean and its standard error over the simulated runs of the
    number of seeds used; ``median`` and ``p90``: its median and 90th percentile;
    ``reached``: the fraction of runs that reached the half-width within ``max_seeds``
    (the others count as ``max_seeds``, so where ``reached < 1`` the mean is a lower bound).
    """

    mean: Any
    sem: Any
    median: Any
    p90: Any
    reached: Any


def _check_positive(value: Any, name: str, allow_zero: bool = False) -> np.ndarray:
    a = _as_float(value, name)
    bad = ~np.isfinite(a) | ((a < 0) if allow_zero else (a <= 0))
    if bad.any():
        first = float(a[bad].flat[0])
        what = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be finite and {what}, got {name}={first!r}")
    return a


def _t_halfwidth(n: np.ndarray, sd: np.ndarray, level: float) -> np.ndarray:
    from scipy import stats as sst

    return sst.t.ppf(0.5 + level / 2.0, n - 1) * sd / np.sqrt(n)


def seeds_for_halfwidth(
    sd: Any, halfwidth: Any, level: float = 0.95, *, max_n: int = 10**9
) -> Any:
    r"""Smallest number of seeds whose t-interval is narrower than :math:`\pm H` (fixed n).

    The smallest :math:`n \ge 2` with

    .. math:: t_{(1+\text{level})/2,\; n-1}\, \frac{\sigma}{\sqrt n} \le H ,

    taking the standard deviation :math:`\sigma` (of one seed's return, e.g. from a pilot
    sweep) as known ([C18]_, Sec. 4).  Since :math:`t_{q,n-1} > z_q`, the answer is at
    least :math:`\lceil (z_q \sigma / H)^2 \rceil`; the search goes up from there.  This is
    the design the number of seeds must be fixed for in advance; see
    :func:`expected_seeds_cs` for the adaptive rule.

    Parameters
    ----------
    sd : float or array_like
        Standard deviation(s) across seeds, ``>= 0`` (``0`` gives 2).
    halfwidth : float or array_like
        Target half-width(s) :math:`H > 0`, broadcasting against ``sd``.
    level : float
        Level of the t-interval, in (0, 1).
    max_n : int
        Largest answer searched; a larger requirement is an error.

    Returns
    -------
    int or numpy.ndarray of int
    """
    from scipy import stats as sst

    level = check_level("level", level)
    s = _check_positive(sd, "sd", allow_zero=True)
    h = _check_positive(halfwidth, "halfwidth")
    max_n = check_int("max_n", max_n, minimum=2)
    s, h = np.broadcast_arrays(s, h)
    z = sst.norm.ppf(0.5 + level / 2.0)
    # the half-width decreases with n and exceeds z * sd / sqrt(n), so the answer is at
    # least n0: search upwards by doubling steps, then bisect (elementwise)
    n0 = np.maximum(2.0, np.ceil((z * s / h) ** 2))
    lo_n, hi_n, step = n0 - 1.0, n0.copy(), 1.0
    bad = _t_halfwidth(hi_n, s, level) > h
    while bad.any():
        if (hi_n[bad] > max_n).any():
            raise ValueError(
                f"more than max_n={max_n} seeds are needed (at least {int(hi_n[bad].max())})"
            )
        lo_n = np.where(bad, hi_n, lo_n)
        hi_n = np.where(bad, hi_n + step, hi_n)
        step *= 2.0
        bad = bad & (_t_halfwidth(hi_n, s, level) > h)
    while (gap := hi_n - lo_n > 1).any():
        mid = np.floor((lo_n + hi_n) / 2)
        ok = _t_halfwidth(mid, s, level) <= h
        hi_n = np.where(gap & ok, mid, hi_n)
        lo_n = np.where(gap & ~ok, mid, lo_n)
    if (hi_n > max_n).any():
        raise ValueError(f"more than max_n={max_n} seeds are needed (at least {int(hi_n.max())})")
    return _scalar(hi_n.astype(np.int64))


def welch_power(
    n: Any,
    sd_a: Any,
    sd_b: Any,
    delta: Any,
    alpha: float = 0.05,
    alternative: str = "two-sided",
) -> Any:
    r"""Power of Welch's t-test with ``n`` seeds per setting, for a true difference ``delta``.

    With :math:`\sigma^2 = \sigma_a^2 + \sigma_b^2`, the statistic is approximately
    noncentral t with noncentrality :math:`\delta \sqrt{n} / \sigma` and the
    Welch-Satterthwaite degrees of freedom at the true variances [W47]_,
    :math:`\nu = (n-1)\,\sigma^4 / (\sigma_a^4 + \sigma_b^4)`:

    .. math:: 1-\beta = P(T_{\nu,\,\delta\sqrt n/\sigma} > t_{1-\alpha/2,\nu})
       + P(T_{\nu,\,\delta\sqrt n/\sigma} < -t_{1-\alpha/2,\nu})

    (one-sided ``'greater'``: the first term with :math:`t_{1-\alpha,\nu}`).  For
    :math:`\sigma_a = \sigma_b` this is exact for the pooled t-test, which then has the
    same statistic.
    """
    from scipy import stats as sst

    alpha = check_level("alpha", alpha)
    alternative = _check_choice("alternative", alternative, ("two-sided", "greater"))
    n = _check_positive(n, "n")
    sa = _check_positive(sd_a, "sd_a", allow_zero=True)
    sb = _check_positive(sd_b, "sd_b", allow_zero=True)
    d = _as_float(delta, "delta")
    return _scalar(_welch_power(n, sa, sb, d, alpha, alternative, sst))


def _welch_power(n, sa, sb, d, alpha, alternative, sst):
    var = sa**2 + sb**2
    df = (n - 1.0) * var**2 / (sa**4 + sb**4)
    nc = d * np.sqrt(n / var)
    if alternative == "greater":
        return sst.nct.sf(sst.t.isf(alpha, df), df, nc)
    crit = sst.t.isf(alpha / 2.0, df)
    return sst.nct.sf(crit, df, nc) + sst.nct.cdf(-crit, df, nc)


def seeds_for_difference(
    sd_a: Any,
    sd_b: Any,
    delta: Any,
    alpha: float = 0.05,
    power: float = 0.8,
    *,
    alternative: str = "two-sided",
    max_n: int = 10**7,
) -> Any:
    r"""Seeds per setting for Welch's t-test to detect a difference ``delta`` (fixed n).

    Colas et al.'s procedure [C18]_: given the standard deviations of the two settings
    (from a pilot), the smallest :math:`n \ge 2` seeds per setting whose power
    :func:`welch_power` (level ``alpha``, noncentral t) is at least ``power`` against a
    true difference ``delta`` of the means.  The search starts from the normal
    approximation :math:`n \approx (z_{1-\alpha/2} + z_{1-\beta})^2
    (\sigma_a^2 + \sigma_b^2)/\delta^2` and steps to the exact answer (the power grows
    with n).

    Parameters
    ----------
    sd_a, sd_b : float
        Standard deviations across seeds of the two settings, ``>= 0``, not both 0.
    delta : float
        Difference of the means to detect, ``> 0`` (``'greater'``: a = b + delta).
    alpha : float
        Level of the test, in (0, 1).
    power : float
        Target power :math:`1-\beta`, in (alpha, 1).
    alternative : {'two-sided', 'greater'}
    max_n : int
        Largest answer searched; a larger requirement is an error.

    Returns
    -------
    int
    """
    from scipy import stats as sst

    alpha = check_level("alpha", alpha)
    power = check_level("power", power)
    if power <= alpha:
        raise ValueError(f"power must exceed alpha={alpha!r}, got power={power!r}")
    alternative = _check_choice("alternative", alternative, ("two-sided", "greater"))
    sa = float(_check_positive(sd_a, "sd_a", allow_zero=True))
    sb = float(_check_positive(sd_b, "sd_b", allow_zero=True))
    if sa == 0.0 and sb == 0.0:
        raise ValueError("sd_a and sd_b are both 0: any difference is detected with n = 2")
    d = float(_check_positive(delta, "delta"))
    max_n = check_int("max_n", max_n, minimum=2)

    def pw(k: int) -> float:
        return float(_welch_power(float(k), sa, sb, d, alpha, alternative, sst))

    za = sst.norm.isf(alpha / 2.0 if alternative == "two-sided" else alpha)
    zb = sst.norm.ppf(power)
    n = max(2, math.ceil((za + zb) ** 2 * (sa**2 + sb**2) / d**2))
    if n > max_n:
        raise ValueError(f"more than max_n={max_n} seeds per setting are needed (about {n})")
    while n > 2 and pw(n - 1) >= power:
        n -= 1
    while pw(n) < power:
        n += 1
        if n > max_n:
            raise ValueError(f"more than max_n={max_n} seeds per setting are needed")
    return n


def expected_seeds_cs(
    pilot: Any,
    lo: Any,
    hi: Any,
    halfwidth: float,
    *,
    level: float = 0.95,
    axis: int = -1,
    method: str = "eb",
    round_size: int = 1,
    max_seeds: int = 10_000,
    n_sim: int = 200,
    rng: RNGLike = 0,
    truncation: float = 0.5,
    grid: int = 1000,
    chunk_bytes: int = DEFAULT_CHUNK_BYTES,
) -> ExpectedSeeds:
    r"""Seeds the adaptive rule needs to reach half-width ``halfwidth``, by resampling a pilot.

    The rule: run seeds in rounds of ``round_size``, and stop after the first round at which
    :func:`confidence_sequence` is narrower than :math:`\pm H`, i.e.
    :math:`(\text{upper}_n - \text{lower}_n)/2 \le H` (or at ``max_seeds``).  Its number of
    seeds is random; this simulates it ``n_sim`` times on streams drawn with replacement
    from the pilot sample (the pilot's empirical distribution stands in for the unknown
    one).  The resampling indices depend only on ``rng``, ``n_sim``, ``max_seeds`` and the
    pilot size, so a batched call equals a loop over the batch with the same ``rng``.
    Compare with :func:`seeds_for_halfwidth`, the fixed-n design.

    Parameters
    ----------
    pilot : array_like
        Pilot sample (one value per seed along ``axis``; other axes are settings).
    lo, hi, level, method, truncation, grid, chunk_bytes
        As in :func:`confidence_sequence`.
    halfwidth : float
        Target half-width :math:`H > 0`, on the scale of the data.
    round_size : int
        Seeds per round (the rule looks only after whole rounds).
    max_seeds : int
        Budget, a multiple of ``round_size``.
    n_sim : int
        Number of simulated runs.
    rng : int or numpy.random.Generator

    Returns
    -------
    ExpectedSeeds
        ``(mean, sem, median, p90, reached)``.
    """
    level = check_level("level", level)
    h = float(_check_positive(halfwidth, "halfwidth"))
    round_size = check_int("round_size", round_size, minimum=1)
    max_seeds = check_int("max_seeds", max_seeds, minimum=1)
    if max_seeds < round_size or max_seeds % round_size:
        raise ValueError(
            f"max_seeds must be a positive multiple of round_size={round_size}, "
            f"got max_seeds={max_seeds}"
        )
    n_sim = check_int("n_sim", n_sim, minimum=1)
    method = _check_choice("method", method, ("eb", "betting"))
    c = _check_truncation(truncation)
    grid = check_int("grid", grid, minimum=2)
    gen = _as_generator(rng)
    a, ax = _seq_prep(pilot, axis, "pilot")
    batch = a.shape[:-1]
    lo_a, hi_a = _bounds(lo, hi, batch)
    z = _rescale(a, lo_a, hi_a, "pilot", ax)
    h_unit = h / (hi_a[..., 0] - lo_a[..., 0])
    used, reached = _simulate_rule(z, h_unit, gen, 1.0 - level, method, c, grid, chunk_bytes,
                                   round_size, max_seeds, n_sim)
    mean = used.mean(axis=-1)
    sem = used.std(axis=-1, ddof=1) / math.sqrt(n_sim) if n_sim > 1 else np.zeros(batch)
    return ExpectedSeeds(
        _scalar(mean),
        _scalar(sem),
        _scalar(np.median(used, axis=-1)),
        _scalar(np.quantile(used, 0.9, axis=-1)),
        _scalar(reached / n_sim),
    )


def _simulate_rule(z: np.ndarray, h_unit: np.ndarray, gen: np.random.Generator, alpha: float,
                   method: str, c: float, grid: int, chunk_bytes: int, round_size: int,
                   max_seeds: int, n_sim: int) -> tuple[np.ndarray, np.ndarray]:
    """Seeds used by each of ``n_sim`` runs of the rule on streams resampled from the pilot
    ``z`` (on [0, 1], sample axis last), ``batch + (n_sim,)``, and the number of runs per
    setting that reached ``h_unit``.  The runs go in chunks of rows within ``chunk_bytes``,
    their resampling indices drawn from ``gen`` chunk after chunk, in order."""
    batch, m = z.shape[:-1], z.shape[-1]
    looks = np.arange(round_size, max_seeds + 1, round_size) - 1
    used = np.empty(batch + (n_sim,))
    reached = np.zeros(batch)
    rows = max(1, int(chunk_bytes) // (8 * 8 * max_seeds * max(1, math.prod(batch))))
    for s in range(0, n_sim, rows):
        r = min(rows, n_sim - s)
        idx = gen.integers(0, m, size=(r, max_seeds))
        stream = z[..., idx]  # batch + (r, max_seeds)
        one = np.zeros(batch + (1, 1))
        lw, up = _cs_last(stream, one, one + 1.0, alpha, method, c, grid, chunk_bytes)
        narrow = ((up - lw) / 2.0)[..., looks] <= h_unit[..., None, None]
        first = np.argmax(narrow, axis=-1)
        used[..., s : s + r] = np.where(narrow.any(axis=-1), (first + 1) * round_size, max_seeds)
        reached += narrow.any(axis=-1).sum(axis=-1)
    return used, reached
