"""The false-failure budget of the suite's statistical checks, in one place.

A statistical check passes or fails on sampled data: with fixed seeds it is repeatable,
but a *correct* implementation would fail it on some fraction of seeds, its false-failure
rate. Each check's rate is worked out in its test and listed in tests/README.md; their
sum, a bound on the chance that a correct implementation fails a run of the suite, is
held below 1e-3.
"""

from __future__ import annotations

import numpy as np
from scipy import stats

#: Two-sided false-failure rate of one z-check (and of one family of Bonferroni-corrected
#: checks: pairs of an environment, rows of a table).
ALPHA = 1e-6
#: ``|z| < Z_MAX`` fails falsely with probability ALPHA for a normal statistic (4.89); for
#: a Welch statistic against a reference of 100 seeds (t tails at 99 degrees of freedom)
#: with probability 4e-6.
Z_MAX = float(stats.norm.isf(ALPHA / 2))


def welch_z(x: np.ndarray, y: np.ndarray) -> float:
    """Welch's two-sample statistic of the means of ``x`` and ``y``."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    se = np.sqrt(x.var(ddof=1) / x.size + y.var(ddof=1) / y.size)
    return float((x.mean() - y.mean()) / se)
