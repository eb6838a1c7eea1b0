"""Summary statistics across seeds in one call (no pandas needed)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from jaxgrid.stats._inputs import Axis, _prep, _scalar
from jaxgrid.stats.aggregates import _iqm_last
from jaxgrid.stats.intervals import _t_ci_last
from jaxgrid.validation import check_level


def summarize(x: Any, axis: Axis = -1, level: float = 0.95) -> dict[str, Any]:
    r"""Summary statistics across seeds (no pandas needed).

    Returns a dict with keys ``n``, ``mean``, ``std`` (:math:`s`, ``ddof=1``), ``sem``
    (:math:`s/\sqrt n`), ``ci_lo``, ``ci_hi`` (Student-t interval at ``level``, see
    :func:`mean_ci`), ``median``, ``iqm`` (:func:`iqm`), ``min``, ``max`` and ``level``.
    Values are scalars or arrays of the batch shape.  Needs ``n >= 2``.
    """
    level = check_level("level", level)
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
