"""The numbers of a report, from a result in memory or streamed over a result on disk.

:func:`collect` gives a :class:`ReportData`: per seed, the mean return and length of the
last episodes, the mean length of the first ones and the exploration actions (kept in
memory: 28 bytes a seed and setting); per setting, the learning curve with its 95% band
and the greedy-action counts behind the policy maps. The tables
(:mod:`jaxgrid.report.tables`) and figures (:mod:`jaxgrid.report.figures`) are drawn from it.

From a :class:`~jaxgrid.Result` the numbers are computed on its arrays. From a
:class:`~jaxgrid.lazy.LazyResult` they are computed in one pass over its seed blocks:

* per-seed summaries are computed block by block with the same NumPy reductions, so the
  table (means, t-intervals and IQMs across seeds, which need every seed's value) is
  bitwise the in-memory one;
* the learning curve's mean and variance across seeds are merged block by block with Chan
  et al.'s pairwise update (the in-memory path sums all seeds at once): equal to float64
  rounding, not bitwise;
* greedy-action counts are integer sums: equal exactly.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from jaxgrid import stats
from jaxgrid.memory import require
from jaxgrid.record import SweepRecord
from jaxgrid.stats.curves import LearningCurve
from jaxgrid.util import coord_array, require_extra
from jaxgrid.validation import check_int

__all__ = ["LEVEL", "ReportData", "SweepHeader", "collect", "summary_columns", "summary_frame"]

#: Confidence level of every interval of a report.
LEVEL = 0.95
#: Bytes kept per seed and setting by a streamed report (final return float32, two mean
#: lengths float64, explore counts int64).
SEED_BYTES = 28
#: Blocks' worth of memory a streamed pass holds: the block and its temporaries (the
#: float64 copy of its returns for the curve, the greedy actions of its Q-tables).
BLOCK_COPIES = 2


@dataclasses.dataclass(frozen=True)
class SweepHeader:
    """The fields a sweep's records start with: its axes, their coordinates, its config,
    and the number of seeds and episodes per setting.

    :class:`ReportData` and the header of a result file (:class:`jaxgrid.io.ResultHeader`,
    which adds the table sizes and the wall time) are both made of these, in this order.
    """

    axes: tuple[str, ...]
    coords: dict[str, list[Any]]
    config: dict[str, Any]
    n_seeds: int
    n_episodes: int

    @property
    def sweep_shape(self) -> tuple[int, ...]:
        return tuple(len(self.coords[a]) for a in self.axes)

    @property
    def n_settings(self) -> int:
        return int(np.prod(self.sweep_shape, dtype=np.int64))


@dataclasses.dataclass(frozen=True)
class ReportData(SweepHeader, SweepRecord):
    """What the report of a result shows; arrays have one row per setting (C order of
    the sweep axes).

    The :class:`SweepHeader` fields, then ``final``: each seed's mean return over the last
    ``last`` episodes (float32, as :meth:`jaxgrid.Result.final_return`); ``length_last`` /
    ``length_first``: each seed's mean episode length over the last ``last`` / first
    ``first`` episodes (float64); ``explore``: exploration actions per seed (int64);
    ``curve``: the mean return per block of ``window`` episodes with its pointwise 95%
    t-band across seeds (``None`` if not collected; with one seed the band is the curve);
    ``policy_counts``: ``(setting, state, action)`` number of seeds whose final greedy
    action (first maximum) is that action (``None`` if not collected).  Frozen, like a
    result file's header: a report's numbers are read, never changed.
    """

    last: int
    first: int
    final: np.ndarray
    length_last: np.ndarray
    length_first: np.ndarray
    explore: np.ndarray
    window: int | None = None
    curve: LearningCurve | None = None
    policy_counts: np.ndarray | None = None

    def summary_frame(self):
        """:meth:`jaxgrid.Result.summary_frame`'s rows (needs pandas)."""
        return summary_frame(self)


def _check_window(window: int | None, n_episodes: int) -> int:
    """``window`` as the figures use it: default about 100 points, at most every episode."""
    if window is None:
        return max(1, n_episodes // 100)
    return min(check_int("window", window, minimum=1), n_episodes)


def collect(result: Any, last: int = 100, window: int | None = None, *, curves: bool = True,
            policy: bool = True, progress: bool = False) -> ReportData:
    """The :class:`ReportData` of a :class:`~jaxgrid.Result` or
    :class:`~jaxgrid.lazy.LazyResult` (streamed, one seed block in memory at a time).

    ``last`` (>= 1, at most the number of episodes) episodes make the final return;
    ``window`` episodes each point of the learning curve (default: about 100 points);
    ``curves`` / ``policy`` say whether to compute the curve and greedy-action counts;
    ``progress`` shows a bar over the blocks of a lazy result. A ``ReportData`` passes
    through unchanged. Raises :class:`~jaxgrid.memory.InsufficientMemoryError` before a
    streamed pass whose per-seed summaries do not fit in memory.
    """
    if isinstance(result, ReportData):
        return result
    last = min(check_int("last", last, minimum=1), result.n_episodes)
    window = _check_window(window, result.n_episodes) if curves else None
    if hasattr(result, "blocks"):  # a LazyResult: one block of seeds at a time
        return _streamed(result, last, window, policy, progress)
    return _in_memory(result, last, window, policy)


def _header(result: Any, last: int, window: int | None) -> dict[str, Any]:
    """The :class:`SweepHeader` fields of ``result``, with the report's ``last``, ``first``
    and ``window``."""
    head = {f.name: getattr(result, f.name) for f in dataclasses.fields(SweepHeader)}
    head["axes"] = tuple(head["axes"])
    return dict(head, last=last, first=min(100, result.n_episodes), window=window)


def seed_summaries(arrays: dict[str, np.ndarray], last: int, first: int) -> dict[str, np.ndarray]:
    """Per-seed summaries of arrays ``(setting, seed, ...)``: the reductions the in-memory
    report makes, row by row (so a block gives the same values as the whole result)."""
    returns, lengths = arrays["returns"], arrays["lengths"]
    return {"final": returns[..., -last:].mean(axis=-1),
            "length_last": lengths[..., -last:].mean(-1),
            "length_first": lengths[..., :first].mean(-1),
            "explore": np.asarray(arrays["explore_counts"], np.int64)}


def greedy_counts(q: np.ndarray) -> np.ndarray:
    """``(setting, state, action)``: seeds whose greedy action (first maximum) is each
    action, from Q-tables ``(setting, seed, state, action)``."""
    greedy = np.argmax(q, axis=-1)
    return np.stack([(greedy == a).sum(1, dtype=np.int64) for a in range(q.shape[-1])], -1)


def _in_memory(result: Any, last: int, window: int | None, policy: bool) -> ReportData:
    n, E = result.n_seeds, result.n_episodes
    flat = {name: getattr(result, name).reshape(-1, n, *getattr(result, name).shape[
        len(result.axes) + 1:]) for name in ("returns", "lengths", "explore_counts", "q")}
    curve = None
    if window is not None:
        if n >= 2:
            parts = [stats.learning_curve(r, axis_seed=0, window=window, level=LEVEL)
                     for r in flat["returns"]]
            curve = LearningCurve(parts[0].episodes, *(np.stack([getattr(p, f) for p in parts])
                                                       for f in ("mean", "lo", "hi")))
        else:
            curve = _single_seed_curve(flat["returns"], window)
    counts = greedy_counts(flat["q"]) if policy else None
    return ReportData(**_header(result, last, window), **seed_summaries(flat, last, min(100, E)),
                      curve=curve, policy_counts=counts)


def _single_seed_curve(returns: np.ndarray, window: int) -> LearningCurve:
    """The curve of a one-seed result (no band): block means of its only seed."""
    nb = returns.shape[-1] // window
    mean = returns[:, 0, : nb * window].astype(np.float64).reshape(-1, nb, window).mean(-1)
    return LearningCurve(np.arange(nb) * window + (window - 1) / 2, mean, mean, mean)


class CurveAccumulator:
    """Mean and sum of squared deviations across seeds of each seed's block-averaged
    curve, merged block by block (Chan et al.'s update, as summary-only sweeps)."""

    def __init__(self, n_settings: int, n_episodes: int, window: int) -> None:
        self.window, self.nb = window, n_episodes // window
        self.count = 0
        self.mean = np.zeros((n_settings, self.nb))
        self.m2 = np.zeros((n_settings, self.nb))

    def add(self, returns: np.ndarray) -> None:
        """Add the seeds of ``returns`` ``(setting, seed, episode)``."""
        w, nb, k = self.window, self.nb, returns.shape[1]
        blocks = returns[..., : nb * w].astype(np.float64).reshape(
            returns.shape[0], k, nb, w).mean(-1)
        mean = blocks.mean(1)
        m2 = ((blocks - mean[:, None]) ** 2).sum(1)
        self.count, self.mean, self.m2 = chan_merge(self.count, self.mean, self.m2, k, mean, m2)

    def curve(self) -> LearningCurve:
        """The mean curve with the pointwise Student-t band of :func:`jaxgrid.stats.mean_ci`."""
        from scipy import stats as sst  # optional (the stats extra): imported when used

        episodes = np.arange(self.nb) * self.window + (self.window - 1) / 2.0
        n = self.count
        if n < 2:
            return LearningCurve(episodes, self.mean, self.mean, self.mean)
        sem = np.sqrt(self.m2 / (n - 1)) / math.sqrt(n)
        tq = sst.t.ppf(0.5 + LEVEL / 2.0, n - 1)
        return LearningCurve(episodes, self.mean, self.mean - tq * sem, self.mean + tq * sem)


def _add_block(block: Any, out: dict[str, np.ndarray], acc: CurveAccumulator | None,
               counts: np.ndarray | None, last: int, first: int) -> None:
    """One seed block into the per-seed summaries ``out``, the curve and the counts."""
    for key, v in seed_summaries(block.arrays, last, first).items():
        out[key][:, block.lo:block.hi] = v
    if acc is not None:
        acc.add(block.arrays["returns"])
    if counts is not None:
        counts += greedy_counts(block.arrays["q"])


def _streamed(lazy: Any, last: int, window: int | None, policy: bool,
              progress: bool) -> ReportData:
    n_set, n, first = lazy.n_settings, lazy.n_seeds, min(100, lazy.n_episodes)
    need = SEED_BYTES * n_set * n + BLOCK_COPIES * lazy.block_nbytes()
    require(need, f"the report of {lazy.path} ({n_set} settings x {n} seeds, streamed: "
                  f"{SEED_BYTES} bytes a seed and setting, and one block of seeds)",
            "report it on a machine with more memory, or select fewer settings with "
            "xarray.open_dataset(path, engine='h5netcdf')")
    out = {"final": np.empty((n_set, n), np.float32),
           "length_last": np.empty((n_set, n)), "length_first": np.empty((n_set, n)),
           "explore": np.empty((n_set, n), np.int64)}
    acc = CurveAccumulator(n_set, lazy.n_episodes, window) if window is not None else None
    counts = np.zeros((n_set, lazy.header.n_states, lazy.header.n_actions), np.int64)
    names = ("returns", "lengths", "explore_counts") + (("q",) if policy else ())
    for block in lazy.blocks(progress=progress, variables=names):
        _add_block(block, out, acc, counts if policy else None, last, first)
        del block  # hold one block: the next is read after this one is dropped
    return ReportData(**_header(lazy, last, window), **out,
                      curve=acc.curve() if acc is not None else None,
                      policy_counts=counts if policy else None)


def chan_merge(n_a: int, mean_a, m2_a, n_b: int, mean_b, m2_b):
    """Combine (count, mean, sum of squared deviations) of two disjoint samples."""
    n = n_a + n_b
    delta = mean_b - mean_a
    mean = mean_a + delta * (n_b / n)
    m2 = m2_a + m2_b + delta**2 * (n_a * n_b / n)
    return n, mean, m2


# --- the summary of a result: its numbers, and as a data frame ---------------------------


def summary_columns(result: Any, last: int = 100, reference: Any = None) -> dict[str, Any]:
    """The per-setting summary numbers of a result (plain NumPy; no pandas needed).

    ``result`` is a :class:`~jaxgrid.Result`, a :class:`~jaxgrid.lazy.LazyResult` (read
    in one streamed pass) or a :class:`~jaxgrid.report.data.ReportData` (its own
    ``last``). ``{"columns": {axis labels..., seeds, return_mean, return_lo, return_hi,
    return_iqm, length_mean, length_first, explore_mean}, "last", "first", "level"}``: the
    mean final return (each seed's mean over the last ``last`` episodes) with its 95%
    t-interval (NaN with one seed) and IQM across seeds, the mean length over the same
    episodes and over the first ``min(100, n_episodes)``, and the mean exploration
    actions per seed.

    With a ``reference`` (:func:`jaxgrid.report.reference.exact_reference` of this result,
    ``quantity="return"``) the columns go on with ``optimum`` (``G*_H``, the best expected
    undiscounted return within ``max_steps``), the online gap ``G*_H - final return``
    (``online_gap_mean``, ``_lo``, ``_hi``) and the greedy gap ``G*_H - G^{pi}_H`` of each
    seed's greedy policy (``greedy_gap_mean``, ``_lo``, ``_hi``), each a mean across seeds
    with the same 95% t-interval as the return. For an environment with a new instance for
    every run (``reference.per_run``) each seed's gaps are to its own run's optimum, and
    ``optimum`` is the mean of the runs' optima.
    """
    data = collect(result, last, curves=False, policy=False)
    final = data.final
    mean, lo, hi = _mean_ci(final)
    columns: dict[str, Any] = {}
    shape = data.sweep_shape
    for i, name in enumerate(data.axes):
        labels = coord_array(list(data.coords[name]))
        columns[name] = labels[np.indices(shape).reshape(len(data.axes), -1)[i]]
    columns.update(
        seeds=np.full(len(mean), data.n_seeds, np.int64), return_mean=mean, return_lo=lo,
        return_hi=hi,
        return_iqm=np.atleast_1d(np.asarray(stats.iqm(final, axis=-1), np.float64)),
        length_mean=data.length_last.mean(-1), length_first=data.length_first.mean(-1),
        explore_mean=data.explore.mean(-1),
    )
    if reference is not None:
        columns.update(gap_columns(data, reference))
    return {"columns": columns, "last": data.last, "first": data.first, "level": LEVEL}


def gap_columns(data: Any, reference: Any) -> dict[str, np.ndarray]:
    """``optimum``, ``online_gap_{mean,lo,hi}`` and ``greedy_gap_{mean,lo,hi}`` per setting
    (see :func:`summary_columns`) from a :class:`~jaxgrid.report.data.ReportData` (its
    per-seed final returns) and a reference; the greedy columns are NaN without greedy
    values."""
    if reference.quantity != "return":
        raise ValueError(f"reference: the table compares undiscounted returns, but the "
                         f"reference is of quantity={reference.quantity!r}; use "
                         "exact_reference(result, quantity='return')")
    reference.check_matches(data)
    optimum = reference.setting_optimum().reshape(-1).astype(np.float64)
    own = reference.seed_optimum(data.n_seeds).reshape(len(optimum), -1)  # per run or shared
    online = _mean_ci(own - data.final.astype(np.float64))
    greedy = (_mean_ci(reference.greedy_gap().reshape(len(optimum), -1))
              if reference.greedy is not None else (np.full(len(optimum), np.nan),) * 3)
    out = {"optimum": optimum}
    for name, (m, lo, hi) in (("online_gap", online), ("greedy_gap", greedy)):
        out.update({f"{name}_mean": m, f"{name}_lo": lo, f"{name}_hi": hi})
    return out


def _mean_ci(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over the last axis with its 95% t-interval (NaN bounds with one sample)."""
    if x.shape[-1] >= 2:
        return tuple(np.atleast_1d(np.asarray(v, np.float64))
                     for v in stats.mean_ci(x, axis=-1, level=LEVEL))
    mean = x.astype(np.float64).mean(-1)
    return mean, np.full_like(mean, np.nan), np.full_like(mean, np.nan)


def summary_frame(result: Any, last: int = 100, reference: Any = None):
    """:func:`summary_columns` as a :class:`pandas.DataFrame` (``attrs``: ``last``,
    ``first``, ``level``): the rows of :meth:`jaxgrid.Result.summary_frame`."""
    pd = require_extra("pandas", "summary_frame")
    table = summary_columns(result, last, reference)
    frame = pd.DataFrame(table.pop("columns"))
    frame.attrs.update(table)
    return frame
