"""Reporting: plain-text tables and figures of results, shared by ``Result.summary()``, the
``jaxgrid report`` command and the experiments.

* :mod:`jaxgrid.report.tables`: right-aligned text tables (:func:`format_table`), estimates
  with intervals (:func:`format_ci`, :func:`format_rate`), the per-setting tables of a
  :class:`~jaxgrid.Result`;
* :mod:`jaxgrid.report.figures`: learning curves with confidence bands (and the exact
  optimum of each setting dashed, :func:`~jaxgrid.report.figures.optimum_line`),
  final-performance intervals, majority greedy-policy maps, a band on any axes
  (:func:`~jaxgrid.report.figures.band`); figures are built with matplotlib's object API
  (no backend is forced: inline in notebooks, files in scripts) and saved atomically;
* :mod:`jaxgrid.report.grids`: grid environments: value heat maps, majority greedy arrows,
  greedy path lengths and cells of deterministic models;
* :mod:`jaxgrid.report.reference`: the exact optimum of the plotted quantity per setting
  and each seed's exact greedy value (:func:`exact_reference`), from which the online and
  greedy gaps of ``jaxgrid report`` come.
"""

from jaxgrid.report.reference import NoExactModel, Reference, exact_reference
from jaxgrid.report.tables import (
    format_ci,
    format_rate,
    format_table,
    result_table,
    setting_labels,
    summary_table,
)

__all__ = ["NoExactModel", "Reference", "exact_reference", "format_ci", "format_rate",
           "format_table", "result_table", "setting_labels", "summary_table"]
