"""The result of a sweep: per-seed, per-episode arrays with labelled sweep axes.

A :class:`Result` holds NumPy arrays and plain Python labels only; xarray and pandas are
optional (``pip install jaxgrid[io]``). Without them, ``sel`` with exact values (one or a
list) and ``isel`` work; with xarray, ``sel`` also takes slices and ``method="nearest"``
(and the other xarray methods), and ``to_xarray``, ``to_dataframe`` and
``summary_frame`` give labelled views of the same numbers.
"""

from __future__ import annotations

import copy
import dataclasses
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from jaxgrid.envs.registry import env_from_config
from jaxgrid.fileformat import (
    EPISODE_VARS,
    SEED_VARS,
    DamagedFileError,
    check_result_attrs,
    loads,
    open_netcdf,
    result_bytes,
    to_dataframe,
    to_xarray,
)
from jaxgrid.memory import format_bytes, require
from jaxgrid.record import SweepRecord
from jaxgrid.report.data import summary_frame
from jaxgrid.report.reference import exact_reference
from jaxgrid.report.tables import summary_table
from jaxgrid.schedules import Schedule, parse
from jaxgrid.util import coord_array, coord_label, require_extra
from jaxgrid.validation import suggest

__all__ = ["SEL_METHODS", "Result", "env_from_config", "from_xarray", "read_result"]

#: ``method`` values of :meth:`Result.sel` (xarray's, which it uses for them).
SEL_METHODS = ("nearest", "pad", "ffill", "backfill", "bfill")


@dataclasses.dataclass
class Result(SweepRecord):
    """Output of :func:`jaxgrid.train` (and :func:`jaxgrid.load`).

    Arrays are NumPy arrays whose leading axes are the sweep axes, in the order the
    swept arguments were given (``alpha``, ``gamma``, ``epsilon``, then ``env_params``
    keys), followed by ``seed``:

    * ``returns`` float32 ``(*sweep, seed, episode)``: undiscounted return per episode.
    * ``lengths`` int32 ``(*sweep, seed, episode)``: steps per episode.
    * ``q`` float32 ``(*sweep, seed, state, action)``: final Q-table (states are flat
      indices ``row * cols + col``; Double Q-learning reports the mean of its tables).
    * ``explore_counts`` int64 ``(*sweep, seed)``: exploration actions taken.
    * ``states_visited`` int32 ``(*sweep, seed)``: distinct states seen.
    * ``discounted_returns``: like ``returns`` when requested, else ``None``.

    ``axes`` names the sweep axes and ``coords`` holds their values (labels for
    schedules), ``config`` the full configuration of the run.
    """

    returns: np.ndarray
    lengths: np.ndarray
    q: np.ndarray
    explore_counts: np.ndarray
    states_visited: np.ndarray
    axes: tuple[str, ...]
    coords: dict[str, list[Any]]
    config: dict[str, Any]
    discounted_returns: np.ndarray | None = None
    total_steps: int = 0
    wall_time: float = 0.0

    # --- shape helpers ------------------------------------------------------------
    @property
    def sweep_shape(self) -> tuple[int, ...]:
        return self.returns.shape[: len(self.axes)]

    @property
    def n_seeds(self) -> int:
        return int(self.returns.shape[len(self.axes)])

    @property
    def n_episodes(self) -> int:
        return int(self.returns.shape[-1])

    @property
    def dims(self) -> tuple[str, ...]:
        return (*self.axes, "seed", "episode")

    def isel(self, indexers: Mapping[str, Any] | None = None, **indexers_kwargs: Any) -> Result:
        """The sub-result at the given positions along sweep axes, as ``xarray``'s ``isel``.

        Each value is an integer (the axis is dropped), a slice, a list or array of
        integers, or a boolean mask over the axis (the axis is kept, in the order given),
        e.g. ``result.isel(p_success=0)``, ``result.isel(alpha=[2, 0])``,
        ``result.isel(epsilon=slice(1, None))``. Negative positions count from the end.
        ``config`` is narrowed to the selection, as :func:`jaxgrid.train` would have
        recorded it for those settings (each seed's numbers depend only on its seed
        index and setting, so the sub-result is what that call returns).
        """
        selections = {}
        for name, value in _merge_indexers(indexers, indexers_kwargs, "isel").items():
            self._check_axis(name, "isel")
            selections[name] = _positions(name, value, len(self.coords[name]))
        return self._take(selections, "isel")

    def sel(self, indexers: Mapping[str, Any] | None = None, *, method: str | None = None,
            tolerance: Any = None, **indexers_kwargs: Any) -> Result:
        """The sub-result at the given sweep-axis values, as ``xarray``'s ``sel``.

        A single value drops its axis (``result.sel(p_success=0.8)``); a list keeps it,
        in the order given (``result.sel(p_success=[0.8, 0.5])``). Numbers match within a
        relative 1e-6 (sweep values are float32 settings), schedules by their label
        (``epsilon="linear:1:0.01:500"``), vector settings such as a ``wind`` by their
        tuple (a list of tuples selects several). With xarray installed, a value may
        also be a slice of labels (inclusive at both ends, in the axis's order:
        ``alpha=slice(0.1, 0.5)``), and ``method`` (one of ``SEL_METHODS``, e.g.
        ``"nearest"``, with an optional ``tolerance``) picks inexact matches, both with
        xarray's semantics. ``config`` is narrowed as in :meth:`isel`.
        """
        if method is not None and method not in SEL_METHODS:
            raise ValueError(f"sel: method must be None or one of {SEL_METHODS}, got "
                             f"method={method!r}")
        if tolerance is not None and method is None:
            raise ValueError(f"sel: tolerance={tolerance!r} needs a method (one of "
                             f"{SEL_METHODS}); exact selection has no tolerance")
        selections = {}
        for name, value in _merge_indexers(indexers, indexers_kwargs, "sel").items():
            self._check_axis(name, "sel")
            selections[name] = _label_positions(name, value, self.coords[name], method,
                                                tolerance)
        return self._take(selections, "sel")

    def _check_axis(self, name: str, what: str) -> None:
        if name not in self.axes:
            hint = suggest(name, self.axes) if isinstance(name, str) else ""
            extra = ("; select seeds and episodes on the arrays or on result.to_xarray()"
                     if name in ("seed", "episode", "state", "action") else "")
            raise ValueError(f"{what}: no sweep axis {name!r}{hint}; axes are "
                             f"{list(self.axes)}{extra}")

    def _take(self, selections: dict[str, int | np.ndarray], what: str) -> Result:
        """Orthogonal selection: an int drops its axis, an index array keeps it."""
        coords = dict(self.coords)
        config = copy.deepcopy(self.config)
        for name, pos in selections.items():
            options = self.coords[name]
            if isinstance(pos, np.ndarray) and pos.size == 0:
                raise ValueError(f"{what}: {name} selection is empty; values are {options}")
            if isinstance(pos, np.ndarray):
                coords[name] = [options[int(i)] for i in pos]
            else:
                coords.pop(name)
            _narrow_config(config, name, pos, len(options))
        # Last axis first, so that dropping an axis does not move the ones still to do.
        order = sorted(selections, key=self.axes.index, reverse=True)

        def take(arr):
            if arr is None:
                return None
            for name in order:
                k, pos = self.axes.index(name), selections[name]
                if isinstance(pos, np.ndarray):
                    arr = np.take(arr, pos, axis=k)
                else:
                    arr = arr[(slice(None),) * k + (pos,)]
            return arr

        lengths = take(self.lengths)
        return dataclasses.replace(
            self,
            returns=take(self.returns),
            lengths=lengths,
            q=take(self.q),
            explore_counts=take(self.explore_counts),
            states_visited=take(self.states_visited),
            discounted_returns=take(self.discounted_returns),
            axes=tuple(a for a in self.axes if a in coords),
            coords={a: coords[a] for a in self.axes if a in coords},
            config=config,
            total_steps=self._selected_steps(lengths),
        )

    def _selected_steps(self, lengths: np.ndarray) -> int:
        """``total_steps`` of a selection: its episodes' steps, where the whole result's
        count is the sum of its episode lengths (as ``train`` records it)."""
        if self.total_steps != int(self.lengths.sum(dtype=np.int64)):
            return self.total_steps
        return int(lengths.sum(dtype=np.int64))

    # --- labelled views (xarray / pandas) ----------------------------------------------
    def to_xarray(self):
        """This result as an :class:`xarray.Dataset` (see :func:`jaxgrid.io.to_xarray`)."""
        return to_xarray(self)

    def to_dataframe(self, what: str = "returns", last: int = 100, value_name: str = "value"):
        """Tidy long-format :class:`pandas.DataFrame` of one quantity, for seaborn and
        rliable (see :func:`jaxgrid.io.to_dataframe`)."""
        return to_dataframe(self, what, last, value_name)

    def summary_frame(self, last: int = 100, *, gaps: bool = False, env: Any = None):
        """One row per setting: the numbers :meth:`summary` prints, as a DataFrame.

        Columns: one per sweep axis (schedule and vector labels as strings, as in
        :meth:`to_dataframe`), ``seeds``; the mean final return (each seed's mean over
        the last ``last`` episodes) ``return_mean`` with its 95% Student-t interval
        ``return_lo``, ``return_hi`` (NaN with one seed) and interquartile mean
        ``return_iqm`` across seeds; ``length_mean``, the mean episode length over the
        same last episodes; ``length_first``, over the first ``min(100, n_episodes)``
        episodes; ``explore_mean``, the mean number of exploration actions per seed.
        ``attrs`` records ``last``, ``first`` and ``level``. Needs pandas.

        ``gaps=True`` adds the columns of ``jaxgrid report`` that need the exact model
        (:mod:`jaxgrid.report.reference`; ``env`` as there, rebuilt from the config by
        default): ``optimum``, the best expected undiscounted return within
        ``max_steps``; ``online_gap_mean``/``_lo``/``_hi``, the optimum minus the final
        return; ``greedy_gap_mean``/``_lo``/``_hi``, the optimum minus the exact return of
        each seed's greedy policy (means across seeds with 95% t-intervals). For an
        environment with a new instance for every run (``env.instance_fields``) each seed's
        gaps are to its own run's optimum and ``optimum`` is the mean of the runs' optima.
        """
        require_extra("pandas", "summary_frame")
        if not isinstance(gaps, bool | np.bool_):
            raise TypeError(f"gaps must be True or False, got {gaps!r}")
        if env is not None and not gaps:
            raise ValueError("env= is used only with gaps=True (the exact model of the gaps)")
        return summary_frame(self, last, exact_reference(self, env) if gaps else None)

    # --- common summaries -------------------------------------------------------------
    def final_return(self, last: int = 100) -> np.ndarray:
        """Mean return over the last ``last`` episodes, per setting and seed."""
        return self.returns[..., -last:].mean(axis=-1)

    def greedy_policy(self) -> np.ndarray:
        """Greedy action per state (first maximum), ``(*sweep, seed, state)``."""
        return np.argmax(self.q, axis=-1)

    def summary(self, last: int = 100) -> str:
        """A plain-text table of :meth:`summary_frame`'s numbers: the mean final return
        with its 95% t-interval, the IQM, the mean length of the first episodes and the
        exploration actions per setting (needs SciPy, not pandas)."""
        return summary_table(self, last)

    def __repr__(self) -> str:
        sweep = ", ".join(f"{a}={len(self.coords[a])}" for a in self.axes) or "no sweep"
        return (
            f"Result({sweep}; seeds={self.n_seeds}, episodes={self.n_episodes}, "
            f"env={self.config.get('env')!s}, algo={self.config.get('algo')!s})"
        )


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, str) or isinstance(b, str):
        return str(a) == str(b)
    try:
        return bool(np.all(np.isclose(np.asarray(a, float), np.asarray(b, float), rtol=1e-6)))
    except (TypeError, ValueError):
        return a == b


# --- selection helpers ----------------------------------------------------------------
def _merge_indexers(indexers: Any, kwargs: dict[str, Any], what: str) -> dict[str, Any]:
    if indexers is None:
        return dict(kwargs)
    if not isinstance(indexers, Mapping):
        raise TypeError(f"{what}: indexers must be a mapping of sweep axis names to "
                        f"selections, got {indexers!r}")
    both = sorted(set(indexers) & set(kwargs))
    if both:
        raise ValueError(f"{what}: {both} given both in indexers and as keywords")
    return {**indexers, **kwargs}


def _is_int(v: Any) -> bool:
    return isinstance(v, int | np.integer) and not isinstance(v, bool | np.bool_)


def _positions(name: str, value: Any, n: int) -> int | np.ndarray:
    """``isel`` positions: an int (drops the axis) or an int64 index array (keeps it)."""
    allowed = (f"an integer in [-{n}, {n - 1}], a slice, a list of such integers or a "
               f"boolean mask of length {n}")
    if _is_int(value):
        if not -n <= value < n:
            raise IndexError(f"isel: {name}={value!r} is out of range; {name} has {n} "
                             f"settings, so positions are {allowed}")
        return int(value) % n
    if isinstance(value, slice):
        for part in ("start", "stop", "step"):
            bound = getattr(value, part)
            if bound is not None and not _is_int(bound):
                raise TypeError(f"isel: {name}={value!r}: slice {part} must be an integer "
                                f"or None (use sel for labels)")
        return np.arange(n)[value]
    if isinstance(value, list | tuple | range) or getattr(value, "ndim", None) == 1:
        arr = np.asarray(value)
        if arr.size == 0:
            return np.zeros(0, np.int64)
        if arr.ndim == 1 and arr.dtype == np.bool_:
            if arr.shape != (n,):
                raise IndexError(f"isel: {name} mask has length {arr.size}; {name} has "
                                 f"{n} settings")
            return np.flatnonzero(arr)
        if arr.ndim == 1 and np.issubdtype(arr.dtype, np.integer):
            bad = arr[(arr < -n) | (arr >= n)]
            if bad.size:
                raise IndexError(f"isel: {name} position {int(bad[0])} is out of range; "
                                 f"{name} has {n} settings, so positions are {allowed}")
            return (arr % n).astype(np.int64)
    raise TypeError(f"isel: {name}={value!r} is not a position; give {allowed} "
                    f"(use sel for values)")


def _is_vector_axis(options: list[Any]) -> bool:
    return any(isinstance(v, tuple | list) for v in options)


def _is_label_list(value: Any, vector: bool) -> bool:
    """Whether ``value`` is a list of labels (keeps the axis) rather than one label."""
    if isinstance(value, str | bytes) or getattr(value, "ndim", None) == 0:
        return False
    if vector:  # one label is itself a sequence: a list of them selects several
        if not isinstance(value, list | tuple | np.ndarray):
            return False
        return all(isinstance(v, list | tuple | np.ndarray) for v in value)
    return isinstance(value, list | tuple | range) or getattr(value, "ndim", None) == 1


def _label_positions(name: str, value: Any, options: list[Any], method: str | None,
                     tolerance: Any) -> int | np.ndarray:
    vector = _is_vector_axis(options)
    if isinstance(value, slice) or method is not None:
        return _xarray_positions(name, value, options, method, tolerance, vector)
    several = _is_label_list(value, vector)
    out = []
    for label in (list(value) if several else [value]):
        canonical = _schedule_label(label) if name == "epsilon" else label
        matches = [i for i, v in enumerate(options) if _same(v, label) or _same(v, canonical)]
        if not matches:
            raise ValueError(f"sel: {name}={label!r} is not in the sweep; values are {options}"
                             " (slices and method='nearest' pick inexact matches)")
        out.append(matches[0])
    return np.asarray(out, np.int64) if several else out[0]


def _schedule_label(label: Any) -> Any:
    """An epsilon schedule as its sweep label (``"linear:1.0:0.01:20"`` -> its label)."""
    try:
        schedule = label if isinstance(label, Schedule) else parse(label)
    except (ValueError, TypeError):
        return label
    try:
        return float(schedule.label)
    except ValueError:
        return schedule.label


def _xarray_positions(name: str, value: Any, options: list[Any], method: str | None,
                      tolerance: Any, vector: bool) -> int | np.ndarray:
    """Positions picked by xarray's own ``sel`` on an index of the axis's labels."""
    form = "a slice" if isinstance(value, slice) else f"method={method!r}"
    xr = require_extra("xarray", f"Result.sel with {form}")
    labels = coord_array(list(options))
    as_text = labels.dtype == object  # schedules, vectors: match their string labels

    def key(v: Any) -> Any:
        if v is None or not as_text:
            return v
        return coord_label(tuple(v) if isinstance(v, list | np.ndarray) else v)

    if isinstance(value, slice):
        k: Any = slice(key(value.start), key(value.stop), value.step)
    elif _is_label_list(value, vector):
        k = [key(v) for v in value]
    else:
        k = key(value)
    index = xr.DataArray(np.arange(len(options)), dims=[name], coords={name: labels})
    try:
        picked = np.asarray(index.sel({name: k}, method=method, tolerance=tolerance).values)
    except (KeyError, ValueError, TypeError, NotImplementedError, IndexError) as err:
        how = f" with method={method!r}" if method else ""
        raise ValueError(f"sel: {name}={value!r}{how} selects nothing ({err}); values are "
                         f"{options}") from None
    if picked.ndim == 1 and picked.size == 0 and isinstance(value, slice):
        raise ValueError(f"sel: {name}={value!r} selects nothing; a slice runs in the axis's "
                         f"order, whose values are {options}")
    return int(picked) if picked.ndim == 0 else picked.astype(np.int64)


def _narrow_config(config: dict[str, Any], name: str, pos: int | np.ndarray, n: int) -> None:
    """Narrow the sweep list of axis ``name`` in ``config`` (in place) to ``pos``."""
    params = config.get("env_params")
    holder = params if isinstance(params, dict) and name in params else config
    values = holder.get(name)
    if isinstance(values, list) and len(values) == n:
        holder[name] = (values[pos] if not isinstance(pos, np.ndarray)
                        else [values[int(i)] for i in pos])


# --- reading a result file into memory ---------------------------------------------------

def from_xarray(ds, path: str | os.PathLike = "<dataset>") -> Result:
    """The :class:`~jaxgrid.result.Result` stored in a dataset made by :func:`to_xarray`.

    ``path`` names the dataset's file in error messages.
    """
    check_result_attrs(ds, Path(path))
    try:
        axes = tuple(loads(ds.attrs["axes"]))
        coords = loads(ds.attrs["coords"])
        config = loads(ds.attrs["config"])
    except (KeyError, ValueError, TypeError) as err:
        raise DamagedFileError(path, f"the result's metadata is unreadable ({err})") from None
    order = {
        "q": (*axes, "seed", "state", "action"),
        **{v: (*axes, "seed") for v in SEED_VARS},
        **{v: (*axes, "seed", "episode") for v in EPISODE_VARS},
    }
    missing = [v for v in ("returns", "lengths", "q", *SEED_VARS) if v not in ds]
    if missing:
        raise DamagedFileError(path, f"the result lacks the variables {missing}")

    def get(name: str) -> np.ndarray | None:
        if name not in ds:
            return None
        return np.ascontiguousarray(ds[name].transpose(*order[name]).values)

    return Result(
        returns=get("returns"),
        lengths=get("lengths"),
        q=get("q"),
        explore_counts=get("explore_counts"),
        states_visited=get("states_visited"),
        discounted_returns=get("discounted_returns"),
        axes=axes,
        coords={a: list(coords[a]) for a in axes},
        config=config,
        total_steps=int(ds.attrs.get("total_steps", 0)),
        wall_time=float(ds.attrs.get("wall_time", 0.0)),
    )


def read_result(path: Path) -> Result:
    """The result file ``path`` read into memory, refused (naming the bytes) where its
    arrays do not fit in the available memory (see :func:`jaxgrid.io.load`)."""
    with open_netcdf(path) as ds:
        check_result_attrs(ds, path)
        need = result_bytes(ds)
        # The arrays, plus one variable's worth for a transpose to jaxgrid's axis order.
        largest = max((v.nbytes for v in ds.data_vars.values()), default=0)
        require(need + largest, f"loading {path} ({format_bytes(need)} of arrays)",
                "load it on a machine with more memory, or select the variables you need "
                "with xarray.open_dataset(path, engine='h5netcdf')")
        try:
            ds.load()
        except (OSError, ValueError, RuntimeError) as err:
            raise DamagedFileError(path, f"damaged or truncated: reading its arrays failed "
                                         f"({' '.join(str(err).split())})") from None
        return from_xarray(ds, path)
