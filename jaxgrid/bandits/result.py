"""The result of a bandit study: per-step records (or their aggregates) with labelled axes.

Every array's leading axes are the sweep axes (the hyperparameters given as lists, in the
learner's order), then ``run``, then ``step`` (or ``arm``):

* ``per_run``: ``reward`` (mean over the steps), ``optimal`` (fraction of optimal
  actions), ``regret`` (mean per step): float64 ``(*sweep, run)``, for any records mode;
* ``records="full"``: ``reward``, ``regret`` float32 and ``optimal`` bool ``(*sweep, run,
  step)``, ``action`` int32 ``(*sweep, run, step)``, ``values`` float32 ``(*sweep, run,
  arm)`` (the final ``Q`` or ``H``) and ``q_star`` float32 ``(run, arm)``: each run's
  instance ``q*_0`` (the same for every setting); these arrays are read-only (with one
  compiled call they are its output buffers, not copied);
* ``records="aggregate"``: per step across runs, ``step_mean[q]`` and ``step_var[q]``
  (ddof 1) float64 ``(*sweep, step)`` for ``q`` in ``reward``, ``optimal``, ``regret``;
* ``tail > 0`` (any records mode): ``tail_mean[q]``, each run's mean of ``q`` over its
  last ``tail`` steps, float64 ``(*sweep, run)``, like ``per_run`` over all steps.

Confidence intervals are Student t across runs (:func:`jaxgrid.stats.mean_ci` where the
runs are held; the same formula from the merged moments otherwise).
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

import numpy as np

from jaxgrid import stats
from jaxgrid.bandits.testbed import Testbed
from jaxgrid.fileformat import load_arrays, save_arrays
from jaxgrid.util import require_extra
from jaxgrid.validation import suggest

QUANTITIES = ("reward", "optimal", "regret")
RECORD_FIELDS = ("reward", "optimal", "regret", "action", "values")


class Study(dict):
    """The parameter study (:meth:`BanditResult.study`): ``{"mean", "lo", "hi"}`` arrays
    over the sweep grid, with ``axes``, ``coords`` and the steps averaged: the first
    ``first`` (``last`` None) or the last ``last`` (``first`` None)."""

    axes: tuple[str, ...]
    coords: dict[str, list[Any]]
    first: int | None
    last: int | None


@dataclasses.dataclass
class BanditResult:
    """Output of :func:`jaxgrid.bandits.run` (see the module docstring for the fields)."""

    axes: tuple[str, ...]
    coords: dict[str, list[Any]]
    config: dict[str, Any]
    testbed: Testbed
    per_run: dict[str, np.ndarray]
    records: dict[str, np.ndarray] | None = None
    q_star: np.ndarray | None = None
    step_mean: dict[str, np.ndarray] | None = None
    step_var: dict[str, np.ndarray] | None = None
    tail_mean: dict[str, np.ndarray] | None = None
    wall_time: float = float("nan")

    # --- building ---------------------------------------------------------------------
    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], axes: list[str],
                    coords: dict[str, list[Any]], shape: tuple[int, ...],
                    config: dict[str, Any], testbed: Testbed, wall: float) -> BanditResult:
        R, T = config["n_runs"], config["n_steps"]
        lead = (*shape, R)
        per_run = {"reward": arrays["reward_total"].astype(np.float64).reshape(lead) / T,
                   "optimal": arrays["optimal_count"].astype(np.float64).reshape(lead) / T,
                   "regret": arrays["regret_total"].astype(np.float64).reshape(lead) / T}
        kw: dict[str, Any] = {}
        tail = config.get("tail", 0)
        if tail:
            kw["tail_mean"] = {q: arrays[f"{q}_tail"].astype(np.float64).reshape(lead) / tail
                               for q in QUANTITIES}
        if "reward" in arrays:
            kw["records"] = {n: arrays[n].reshape(*lead, -1) for n in RECORD_FIELDS}
            kw["q_star"] = arrays["q_star"][:R]
        else:
            kw["step_mean"] = {q: arrays[f"{q}_mean"].reshape(*shape, T) for q in QUANTITIES}
            p = kw["step_mean"]["optimal"]
            kw["step_var"] = {
                "reward": arrays["reward_m2"].reshape(*shape, T) / (R - 1),
                "regret": arrays["regret_m2"].reshape(*shape, T) / (R - 1),
                # Bernoulli: the sum of squared deviations is R p (1 - p), exactly.
                "optimal": p * (1 - p) * (R / (R - 1))}
        return cls(tuple(axes), dict(coords), config, testbed, per_run, wall_time=wall, **kw)

    # --- shape ------------------------------------------------------------------------
    @property
    def n_runs(self) -> int:
        return int(self.config["n_runs"])

    @property
    def n_steps(self) -> int:
        return int(self.config["n_steps"])

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(self.coords[a]) for a in self.axes)

    def instance(self, i: int) -> np.ndarray:
        """``q*_0`` of run ``i`` of this result (re-derived from the seed: bitwise the
        instance it played)."""
        return self.testbed.instance(self.config["seed"], self.config["first_run"] + i)

    def optimal_arm(self, i: int) -> int:
        """The best arm of run ``i``'s instance at step 0 (the first of equal ones)."""
        return int(np.argmax(self.instance(i)))

    # --- selection --------------------------------------------------------------------
    def sel(self, **indexers: Any) -> BanditResult:
        """The sub-result at the given hyperparameter values (``res.sel(epsilon=0.1)``;
        a list keeps the axis, in its order). Numbers match within a relative 1e-6."""
        positions = {}
        for name, value in indexers.items():
            if name not in self.axes:
                raise ValueError(f"{name!r} is not a sweep axis{suggest(name, self.axes)}; "
                                 f"axes: {', '.join(map(repr, self.axes)) or 'none'}")
            labels = self.coords[name]
            many = isinstance(value, list | tuple)
            found = [_position(name, labels, v) for v in (value if many else [value])]
            positions[name] = found if many else found[0]
        return self.isel(**positions)

    def isel(self, **indexers: Any) -> BanditResult:
        """The sub-result at positions along sweep axes (an int drops the axis)."""
        index: list[Any] = []
        axes, coords = [], {}
        for a in self.axes:
            pos = indexers.get(a, slice(None))
            index.append(pos)
            if not isinstance(pos, int | np.integer):
                axes.append(a)
                coords[a] = list(np.asarray(self.coords[a], dtype=object)[pos])
        config = dict(self.config)
        for a in self.axes:
            if a not in axes:
                config[a] = self.coords[a][indexers[a]]
            else:
                config[a] = coords[a]
        ix = tuple(index)

        def take(d: dict[str, np.ndarray] | None) -> dict[str, np.ndarray] | None:
            return None if d is None else {n: v[ix] for n, v in d.items()}

        return dataclasses.replace(
            self, axes=tuple(axes), coords=coords, config=config, per_run=take(self.per_run),
            records=take(self.records), step_mean=take(self.step_mean),
            step_var=take(self.step_var), tail_mean=take(self.tail_mean))

    # --- statistics -------------------------------------------------------------------
    def curve(self, quantity: str = "reward", level: float = 0.95) -> stats.LearningCurve:
        """Per-step mean across runs with its pointwise t-interval, ``(*sweep, step)``
        arrays (``episodes`` holds the 1-based steps); ``optimal`` as a fraction."""
        _check_quantity(quantity)
        if self.records is not None:
            x = self.records[quantity].astype(np.float64)
            return stats.learning_curve(x, axis_seed=-2, level=level)
        from scipy import stats as sst

        mean, var = self.step_mean[quantity], self.step_var[quantity]
        half = sst.t.ppf(0.5 + level / 2, self.n_runs - 1) * np.sqrt(var / self.n_runs)
        return stats.LearningCurve(np.arange(1, self.n_steps + 1), mean, mean - half,
                                   mean + half)

    def study(self, first: int | None = None, quantity: str = "reward",
              level: float = 0.95, *, last: int | None = None) -> Study:
        """Figure 2.6's parameter study: per setting, the mean over runs of each run's mean
        ``quantity`` over its first ``first`` steps (default all), or over its last
        ``last`` steps (Exercise 2.11: ``last=100_000`` of 200,000), with a t-interval
        across runs. Aggregate results hold per-run means over all steps, and over the
        last ``tail`` steps where the run kept them (``bandits.run(..., tail=...)``)."""
        _check_quantity(quantity)
        if first is not None and last is not None:
            raise ValueError("give first or last (the steps averaged), not both")
        name = "first" if last is None else "last"
        given = first if last is None else last
        n = self.n_steps if given is None else int(given)
        if not 1 <= n <= self.n_steps:
            raise ValueError(f"{name} must be in [1, {self.n_steps}] (the steps), got {n}")
        tail = int(self.config.get("tail", 0))
        if n == self.n_steps:
            x = self.per_run[quantity]
        elif name == "last" and n == tail:
            x = self.tail_mean[quantity]
        elif self.records is not None:
            part = slice(None, n) if name == "first" else slice(self.n_steps - n, None)
            x = self.records[quantity][..., part].astype(np.float64).mean(axis=-1)
        else:
            kept = f" and the last {tail}" if tail else ""
            fix = f"n_steps={n}" if name == "first" else f"tail={n}"
            raise ValueError(f"{name}={n}: an aggregate result holds per-run means over all "
                             f"{self.n_steps} steps{kept} only; run with {fix} instead")
        ci = stats.mean_ci(x, axis=-1, level=level)
        out = Study(mean=np.asarray(ci.estimate), lo=np.asarray(ci.lo), hi=np.asarray(ci.hi))
        out.axes, out.coords = self.axes, self.coords
        out.first, out.last = (n, None) if last is None else (None, n)
        return out

    def summary(self, level: float = 0.95) -> str:
        """A text table, one row per setting: the mean over steps of the reward and of the
        % optimal action, each with its t-interval across runs (per-run means over all
        steps), and the mean regret per step."""
        head = [*self.axes, "runs", "reward", f"{level:.0%} CI", "% optimal",
                f"{level:.0%} CI", "regret/step"]
        cis = {q: stats.mean_ci(self.per_run[q], axis=-1, level=level) for q in QUANTITIES}
        rows = []
        for idx in np.ndindex(*self.shape):
            r, o, g = (np.asarray(cis[q].estimate)[idx] for q in QUANTITIES)
            lo_r, hi_r = np.asarray(cis["reward"].lo)[idx], np.asarray(cis["reward"].hi)[idx]
            lo_o, hi_o = np.asarray(cis["optimal"].lo)[idx], np.asarray(cis["optimal"].hi)[idx]
            labels = [str(self.coords[a][i]) for a, i in zip(self.axes, idx, strict=True)]
            rows.append([*labels, str(self.n_runs), f"{r:.4f}", f"[{lo_r:.4f}, {hi_r:.4f}]",
                         f"{100 * o:.2f}", f"[{100 * lo_o:.2f}, {100 * hi_o:.2f}]", f"{g:.4f}"])
        widths = [max(len(c) for c in col) for col in zip(head, *rows, strict=True)]
        lines = ["  ".join(c.rjust(w) for c, w in zip(line, widths, strict=True))
                 for line in [head, *rows]]
        title = (f"{self.config['learner']} on {self.testbed.k}-armed testbed, "
                 f"{self.n_steps} steps (means over steps; CIs across runs)")
        return "\n".join([title, *lines])

    def plot(self, quantity: str = "reward", ax: Any = None, level: float = 0.95) -> Any:
        """Per-step curves with their CI bands, one per setting (needs matplotlib)."""
        plt = require_extra("matplotlib.pyplot", "plot")
        if ax is None:
            ax = plt.subplots()[1]
        c = self.curve(quantity, level)
        scale = 100.0 if quantity == "optimal" else 1.0
        for idx in np.ndindex(*self.shape):
            label = ", ".join(f"{a}={self.coords[a][i]}"
                              for a, i in zip(self.axes, idx, strict=True)) or None
            ax.plot(c.episodes, scale * c.mean[idx], label=label)
            ax.fill_between(c.episodes, scale * c.lo[idx], scale * c.hi[idx], alpha=0.25)
        ax.set_xlabel("step")
        ax.set_ylabel({"reward": "average reward", "optimal": "% optimal action",
                       "regret": "regret per step"}[quantity])
        if self.axes:
            ax.legend()
        return ax

    def plot_study(self, first: int | None = None, quantity: str = "reward", ax: Any = None,
                   level: float = 0.95) -> Any:
        """Figure 2.6's parameter study of a sweep over one hyperparameter: the mean of
        :meth:`study` with its CI band against the parameter on a log2 axis (matplotlib)."""
        if len(self.axes) != 1:
            raise ValueError(f"plot_study needs a sweep over one hyperparameter, got axes "
                             f"{self.axes}")
        plt = require_extra("matplotlib.pyplot", "plot_study")
        if ax is None:
            ax = plt.subplots()[1]
        st = self.study(first, quantity, level)
        x = np.asarray(self.coords[self.axes[0]], np.float64)
        line, = ax.plot(x, st["mean"], marker="o", label=self.config["learner"])
        ax.fill_between(x, st["lo"], st["hi"], color=line.get_color(), alpha=0.25)
        ax.set_xscale("log", base=2)
        ax.set_xlabel(self.axes[0])
        ax.set_ylabel(f"average {quantity} over the first {st.first} steps")
        return ax

    # --- files ------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> Path:
        """Write the result to ``path`` (an ``.npz``, atomically); :func:`load` reads it
        back exactly (the testbed rebuilt from the config)."""
        arrays = {}
        for group in _GROUPS:
            for name, arr in (getattr(self, group) or {}).items():
                arrays[f"{group}.{name}"] = arr
        if self.q_star is not None:
            arrays["q_star"] = self.q_star
        header = {"axes": self.axes, "coords": self.coords, "config": self.config,
                  "wall_time": self.wall_time}
        return save_arrays(path, FORMAT, FORMAT_VERSION, header, arrays)

    def __repr__(self) -> str:
        sweep = ", ".join(f"{a}={len(self.coords[a])}" for a in self.axes) or "no sweep"
        mode = "full" if self.records is not None else "aggregate"
        return (f"BanditResult({self.config['learner']}; {sweep}; runs={self.n_runs}, "
                f"steps={self.n_steps}, k={self.testbed.k}, {mode} records)")


#: The file format of a saved :class:`BanditResult`, and its groups of arrays.
FORMAT, FORMAT_VERSION = "jaxgrid-bandits", 1
_GROUPS = ("per_run", "records", "step_mean", "step_var", "tail_mean")


def load(path: str | os.PathLike) -> BanditResult:
    """The :class:`BanditResult` saved at ``path`` by :meth:`BanditResult.save`."""
    header, arrays = load_arrays(path, FORMAT, FORMAT_VERSION, "a jaxgrid bandit result")
    groups: dict[str, Any] = {g: {} for g in _GROUPS}
    for key, arr in arrays.items():
        if "." in key:
            group, name = key.split(".", 1)
            groups[group][name] = arr
    config = dict(header["config"])
    return BanditResult(tuple(header["axes"]), dict(header["coords"]), config,
                        Testbed(**config["testbed"]), groups["per_run"],
                        records=groups["records"] or None, q_star=arrays.get("q_star"),
                        step_mean=groups["step_mean"] or None,
                        step_var=groups["step_var"] or None,
                        tail_mean=groups["tail_mean"] or None,
                        wall_time=float(header["wall_time"]))


def _check_quantity(quantity: str) -> None:
    if quantity not in QUANTITIES:
        raise ValueError(f"quantity must be one of {', '.join(map(repr, QUANTITIES))}, got "
                         f"{quantity!r}")


def _position(name: str, labels: list[Any], value: Any) -> int:
    for i, label in enumerate(labels):
        if isinstance(label, str) or isinstance(value, str):
            if label == value:
                return i
        elif np.isclose(float(label), float(value), rtol=1e-6, atol=0.0):
            return i
    raise KeyError(f"{name}={value!r} is not on the axis; values: {labels}")
