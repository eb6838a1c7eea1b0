"""Reporting: plain-text tables and figures of results, shared by ``Result.summary()``, the
``jaxgrid report`` command and the experiments.

* :mod:`jaxgrid.report.tables`: right-aligned text tables (:func:`format_table`), estimates
  with intervals (:func:`format_ci`, :func:`format_rate`), the per-setting tables of a
  :class:`~jaxgrid.Result`;
* :mod:`jaxgrid.report.figures`: learning curves with confidence bands, final-performance
  intervals, majority greedy-policy maps, a band on any axes (:func:`band`); figures are
  built with matplotlib's object API (no backend is forced: inline in notebooks, files in
  scripts) and saved atomically;
* :mod:`jaxgrid.report.grids`: grid environments: value heat maps, majority greedy arrows,
  greedy path lengths and cells of deterministic models.
"""

from jaxgrid.report.tables import (
    format_ci,
    format_rate,
    format_table,
    result_table,
    setting_labels,
    summary_table,
)

__all__ = ["format_ci", "format_rate", "format_table", "result_table", "setting_labels",
           "summary_table"]
