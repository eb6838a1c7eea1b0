"""The result of a prediction study: error curves as labelled arrays."""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from jaxgrid import stats
from jaxgrid.fileformat import load_arrays, save_arrays
from jaxgrid.result import _label_positions, _merge_indexers, _positions

#: The file format of a saved :class:`PredictionResult` (an ``.npz`` of its arrays and a
#: JSON header): its name and version.
FORMAT, FORMAT_VERSION = "jaxgrid-prediction", 1
#: The arrays of a result and the position of their run axis from the end.
RUN_AXIS = {"rms": 2, "values": 2, "named": 3, "steps": 1}


@dataclasses.dataclass(frozen=True)
class PredictionResult:
    """Error curves of every run of every setting of :func:`jaxgrid.predict`.

    ``rms[*settings, run, episode]``: the RMS error against the exact ``v_pi`` after
    ``episode`` episodes (episode 0: the initial values; ``E + 1`` records, or 2, before
    and after, when the run did not record per episode). The sweep axes are those given
    as lists (``dims[:-2]``, values in ``coords``), in the order policy, alpha, gamma,
    then the learner's hyperparameters. ``values[*settings, run, S]`` are the final
    tables, ``v_true[*settings, S]`` the exact values (float64),
    ``named[*settings, run, episode, k]`` the estimates of ``states[k]`` after each
    episode, ``steps[*settings, run]`` the environment steps each run took. ``episodes``
    holds the episode count of each record (``0 .. E``; ``[0, E]`` without per-episode
    records; the listed counts of ``predict(..., record=[...])``).
    """

    rms: np.ndarray
    dims: tuple[str, ...]
    coords: dict[str, list[Any]]
    v_true: np.ndarray
    values: np.ndarray
    named: np.ndarray
    states: tuple[int, ...]
    steps: np.ndarray
    config: dict[str, Any]
    runs: np.ndarray
    episodes: np.ndarray | None = None  # None: every episode, 0 .. E

    @property
    def episode_counts(self) -> np.ndarray:
        """int64 ``[records]``: the episode count after which each record was made."""
        if self.episodes is None:
            return np.arange(self.rms.shape[-1])
        return np.asarray(self.episodes)

    @property
    def every_episode(self) -> bool:
        """Whether the error was recorded after every episode (and before the first)."""
        return bool(np.array_equal(self.episode_counts, np.arange(self.rms.shape[-1])))

    @property
    def sweep_dims(self) -> tuple[str, ...]:
        return self.dims[:-2]

    @property
    def n_runs(self) -> int:
        return self.rms.shape[-2]

    # --- selection ----------------------------------------------------------------------
    def isel(self, indexers: Mapping[str, Any] | None = None, **kw: Any) -> PredictionResult:
        """The sub-result at positions along sweep axes.

        As for a control result's ``isel``: an integer drops the axis, a list, slice or
        mask keeps it."""
        sel = {}
        for name, value in _merge_indexers(indexers, kw, "isel").items():
            self._check_axis(name)
            sel[name] = _positions(name, value, len(self.coords[name]))
        return self._take(sel)

    def sel(self, indexers: Mapping[str, Any] | None = None, **kw: Any) -> PredictionResult:
        """The sub-result at values of sweep axes.

        E.g. ``result.sel(alpha=0.1)``: numbers match within a relative 1e-6, a single
        value drops the axis, a list keeps it."""
        sel = {}
        for name, value in _merge_indexers(indexers, kw, "sel").items():
            self._check_axis(name)
            sel[name] = _label_positions(name, value, self.coords[name], None, None)
        return self._take(sel)

    def _check_axis(self, name: str) -> None:
        if name not in self.sweep_dims:
            raise ValueError(f"{name!r} is not a sweep axis of this result; its axes are "
                             f"{list(self.sweep_dims)}")

    def _take(self, sel: dict[str, Any]) -> PredictionResult:
        dims, coords = list(self.dims), dict(self.coords)
        arrays = {k: getattr(self, k) for k in ("rms", "v_true", "values", "named", "steps")}
        for name, pos in sel.items():
            ax = dims.index(name)
            arrays = {k: np.take(a, pos, axis=ax) for k, a in arrays.items()}
            if np.ndim(pos) == 0:
                dims.pop(ax)
                config_value = coords.pop(name)[int(pos)]
                cfg = dict(self.config, **{name: config_value})
            else:
                coords[name] = [coords[name][int(i)] for i in pos]
                cfg = self.config
        else:
            cfg = self.config if not sel else cfg
        return dataclasses.replace(self, dims=tuple(dims), coords=coords, config=cfg,
                                   **arrays)

    # --- statistics -------------------------------------------------------------------
    def curve(self, level: float = 0.95) -> stats.CI:
        """The mean error curve across runs with its t interval: ``[*settings, episode]``."""
        return stats.mean_ci(self.rms, axis=-2, level=level)

    def area(self) -> np.ndarray:
        """``[*settings, run]``: each run's area under its error curve per episode.

        The mean of its errors after episodes 1 to E (Sutton & Barto's "average RMS
        error over the first E episodes", Figures 7.2 and 12.3); it needs the error after
        every episode."""
        if not self.every_episode:
            raise ValueError("area() needs the error after every episode; this result "
                             f"recorded {len(self.episode_counts)} episode counts only "
                             "(predict(..., record=True))")
        return self.rms[..., 1:].mean(axis=-1)

    def area_ci(self, level: float = 0.95) -> stats.CI:
        """The mean of :meth:`area` across runs with its t interval: ``[*settings]``."""
        return stats.mean_ci(self.area(), axis=-1, level=level)

    def summary(self, episodes: tuple[int, ...] | None = None, level: float = 0.95) -> str:
        """A table: per setting, the mean error at a few episodes (default: 0, 1, 10%,
        50% and the last) and the area under the curve, with ``level`` t intervals across
        runs (needs at least 2 runs)."""
        counts = self.episode_counts
        E = int(counts[-1])
        if episodes is None:
            if self.every_episode:
                episodes = tuple(sorted({0, 1, max(1, E // 10), max(1, E // 2), E}))
            else:  # five of the recorded counts, evenly spread over the records
                episodes = tuple(int(counts[i]) for i in
                                 sorted({round(j * (len(counts) - 1) / 4) for j in range(5)}))
        pos = {int(e): i for i, e in enumerate(counts)}
        missing = [e for e in episodes if e not in pos]
        if missing:
            raise ValueError(f"summary: episode {missing[0]} was not recorded (recorded: "
                             f"{counts[:5].tolist()} ...)")
        curve = self.curve(level)
        area = self.area_ci(level) if self.every_episode else None
        shape = self.rms.shape[:-2]
        head = [*self.sweep_dims, *(f"ep {e}" for e in episodes)]
        head += [f"area (ep 1-{E})"] if area is not None else []
        rows = []
        for idx in np.ndindex(*shape):
            label = [_fmt(self.coords[d][i]) for d, i in zip(self.sweep_dims, idx, strict=True)]
            cells = [_ci(curve.estimate[idx][pos[e]], curve.lo[idx][pos[e]],
                         curve.hi[idx][pos[e]]) for e in episodes]
            if area is not None:
                cells.append(_ci(area.estimate[idx], area.lo[idx], area.hi[idx]))
            rows.append([*label, *cells])
        widths = [max(len(r[j]) for r in [head, *rows]) for j in range(len(head))]
        title = (f"{self.config['learner']} on {self.config['env']}: RMS error against the "
                 f"exact v_pi, mean of {self.n_runs} runs [{level:.0%} CI]")
        lines = [title, "  ".join(h.rjust(w) for h, w in zip(head, widths, strict=True))]
        lines += ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
        return "\n".join(lines)

    def to_xarray(self):
        """An ``xarray.Dataset`` with ``rms`` ``(*sweep, run, episode)``, ``values``
        ``(*sweep, run, state)`` and ``v_true`` ``(*sweep, state)`` (needs xarray)."""
        import xarray as xr

        sweep = list(self.sweep_dims)
        coords = {d: self.coords[d] for d in sweep}
        coords.update(run=self.runs, episode=self.episode_counts,
                      state=np.arange(self.values.shape[-1]))
        data = {"rms": ([*sweep, "run", "episode"], self.rms),
                "values": ([*sweep, "run", "state"], self.values),
                "v_true": ([*sweep, "state"], self.v_true)}
        if self.states:
            coords["named_state"] = list(self.states)
            data["named"] = ([*sweep, "run", "episode", "named_state"], self.named)
        return xr.Dataset(data, coords=coords,
                          attrs={k: str(v) for k, v in self.config.items()})

    def plot(self, ax: Any = None, level: float = 0.95) -> Any:
        """Every setting's mean error curve with its ``level`` band (needs matplotlib);
        returns the axes."""
        import matplotlib.pyplot as plt

        if ax is None:
            ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)[1]
        curve = self.curve(level)
        x = self.episode_counts
        for idx in np.ndindex(*self.rms.shape[:-2]):
            label = ", ".join(f"{d}={_fmt(self.coords[d][i])}"
                              for d, i in zip(self.sweep_dims, idx, strict=True))
            line, = ax.plot(x, curve.estimate[idx], label=label or self.config["learner"])
            ax.fill_between(x, curve.lo[idx], curve.hi[idx], color=line.get_color(), alpha=0.2)
        ax.set_xlabel("episodes")
        ax.set_ylabel("RMS error against v_pi")
        ax.set_title(f"{self.config['learner']} on {self.config['env']} ({self.n_runs} runs; "
                     f"{level:.0%} bands)")
        ax.legend(fontsize=8)
        return ax

    # --- files ------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> Path:
        """Write the result to ``path`` (an ``.npz``, written atomically: a reader sees the
        old file or the whole new one); :func:`load` reads it back exactly."""
        header = {"dims": self.dims, "coords": self.coords, "states": self.states,
                  "config": self.config}
        return save_arrays(path, FORMAT, FORMAT_VERSION, header,
                           {k: getattr(self, k) for k in (*RUN_AXIS, "v_true", "runs")}
                           | {"episodes": self.episode_counts})

    def __repr__(self) -> str:
        shape = ", ".join(f"{d}={n}" for d, n in zip(self.dims, self.rms.shape, strict=True))
        return f"PredictionResult({self.config['learner']}, rms: ({shape}))"


def _fmt(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _ci(m: float, lo: float, hi: float) -> str:
    return f"{m:.4f} ±{(hi - lo) / 2:.4f}"


def load(path: str | os.PathLike) -> PredictionResult:
    """The :class:`PredictionResult` saved at ``path`` by :meth:`PredictionResult.save`."""
    header, data = load_arrays(path, FORMAT, FORMAT_VERSION, "a jaxgrid prediction result")
    return PredictionResult(dims=tuple(header["dims"]), coords=dict(header["coords"]),
                            states=tuple(header["states"]), config=dict(header["config"]),
                            **data)


def concat_runs(parts: Sequence[PredictionResult]) -> PredictionResult:
    """The results of consecutive run ranges of one call as one result (its ``config``
    counts all their runs)."""
    first = parts[0]
    runs = np.concatenate([p.runs for p in parts])
    if (np.diff(runs) != 1).any():
        raise ValueError("concat_runs: the parts' runs are not consecutive")
    arrays = {k: np.concatenate([getattr(p, k) for p in parts], axis=-ax)
              for k, ax in RUN_AXIS.items()}
    config = dict(first.config, n_runs=len(runs), first_run=int(runs[0]))
    return dataclasses.replace(first, runs=runs, config=config, **arrays)
