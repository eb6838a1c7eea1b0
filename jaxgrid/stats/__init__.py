"""Statistics across seeds for batched RL experiments.

Every function reduces over one *sample* axis (the seed axis, ``axis``) and is vectorized
over all other axes with NumPy, so a whole grid of settings is summarised in one call.
Inputs are converted to ``float64`` and NaN inputs are rejected; randomised procedures
(bootstrap) are deterministic for a given ``rng``.  The package depends only on NumPy and
SciPy (imported lazily; install the ``jaxgrid[stats]`` extra) and imports nothing else
from ``jaxgrid`` but its argument checks (:mod:`jaxgrid.validation`).

Modules
-------
``intervals``
    Confidence intervals: Student t (:func:`mean_ci`) and bootstrap percentile and BCa
    (:func:`bootstrap_ci`, :func:`bootstrap_distribution`).
``aggregates``
    Aggregate scores: interquartile mean (:func:`iqm`), :func:`optimality_gap`.
``comparisons``
    Comparing settings: :func:`welch_t`, :func:`mann_whitney`, :func:`paired_difference`,
    :func:`probability_of_improvement`, :func:`compare_paired`, :func:`rate_test`, and the
    Holm-Bonferroni adjustment :func:`holm`.
``curves``
    :func:`learning_curve` with a confidence band, :func:`episodes_to_threshold`.
``summary``
    :func:`summarize`: n, mean, sd, sem, t interval, median, IQM, min and max at once.
``sequences``
    Anytime-valid confidence sequences for bounded means, valid under optional stopping
    (:func:`confidence_sequence`, :func:`paired_difference_cs`).
``planning``
    Planning the number of seeds: :func:`seeds_for_halfwidth`, :func:`seeds_for_difference`,
    :func:`welch_power`, :func:`expected_seeds_cs`.
"""

from __future__ import annotations

# Axis, RNGLike, Statistic and DEFAULT_CHUNK_BYTES are public names outside ``__all__``.
from jaxgrid.stats._inputs import Axis as Axis
from jaxgrid.stats._inputs import RNGLike as RNGLike
from jaxgrid.stats.aggregates import iqm, optimality_gap
from jaxgrid.stats.comparisons import (
    MannWhitneyResult,
    PairedResult,
    WelchResult,
    compare_paired,
    holm,
    mann_whitney,
    paired_difference,
    probability_of_improvement,
    rate_test,
    welch_t,
)
from jaxgrid.stats.curves import LearningCurve, episodes_to_threshold, learning_curve
from jaxgrid.stats.intervals import (
    CI,
    bootstrap_ci,
    bootstrap_distribution,
    mean_ci,
)
from jaxgrid.stats.intervals import DEFAULT_CHUNK_BYTES as DEFAULT_CHUNK_BYTES
from jaxgrid.stats.intervals import Statistic as Statistic
from jaxgrid.stats.planning import (
    ExpectedSeeds,
    expected_seeds_cs,
    seeds_for_difference,
    seeds_for_halfwidth,
    welch_power,
)
from jaxgrid.stats.sequences import CS, confidence_sequence, paired_difference_cs
from jaxgrid.stats.summary import summarize

__all__ = [
    "CI",
    "CS",
    "ExpectedSeeds",
    "LearningCurve",
    "MannWhitneyResult",
    "PairedResult",
    "WelchResult",
    "bootstrap_ci",
    "bootstrap_distribution",
    "compare_paired",
    "confidence_sequence",
    "episodes_to_threshold",
    "expected_seeds_cs",
    "holm",
    "iqm",
    "learning_curve",
    "mann_whitney",
    "mean_ci",
    "optimality_gap",
    "paired_difference",
    "paired_difference_cs",
    "probability_of_improvement",
    "rate_test",
    "seeds_for_difference",
    "seeds_for_halfwidth",
    "summarize",
    "welch_power",
    "welch_t",
]
