"""The result of a planning study: per-run records over time with labelled axes.

Every array's leading axes are the sweep axes (the hyperparameters given as lists, in the
order ``n, alpha, gamma, epsilon, kappa``), then ``run``, then ``record``:

* ``cum_reward`` float32 ``(*sweep, run, record)``: the cumulative reward received up to
  and including time step ``steps[j]`` (1-based: ``steps[j]`` time steps played);
* ``episodes`` int32 ``(*sweep, run, record)``: episodes completed by then;
* ``q`` float32 ``(*sweep, run, S, A)``: the final action values;
* prioritized sweeping only: ``updates`` int32 ``(*sweep, run, record)``, the updates made
  by then;
* prioritized sweeping, and Dyna given ``solved_within``: ``solved_step`` ``(*sweep,
  run)``, the time steps played when the greedy policy's path first was within
  ``solved_within`` times the shortest, and ``solved_updates`` ``(*sweep, run)``, the
  updates made by then (-1: never; Example 8.4's measure);
* given ``snapshot_at``: ``q_snapshots`` float32 ``(*sweep, run, K, S, A)``, ``Q`` after
  each of the run's ``K`` snapshot steps.

Confidence intervals are Student t across runs (:func:`jaxgrid.stats.learning_curve`).
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

import numpy as np

from jaxgrid import stats
from jaxgrid.fileformat import load_arrays, save_arrays
from jaxgrid.planning.world import World
from jaxgrid.util import require_extra

QUANTITIES = ("cum_reward", "episodes", "updates")
#: The file format of a saved :class:`PlanningResult`, and its arrays.
FORMAT, FORMAT_VERSION = "jaxgrid-planning", 1
_ARRAYS = ("cum_reward", "episodes", "q", "updates", "solved_updates")


@dataclasses.dataclass
class PlanningResult:
    """Output of :func:`jaxgrid.planning.run` (see the module docstring for the fields)."""

    axes: tuple[str, ...]
    coords: dict[str, list[Any]]
    config: dict[str, Any]
    world: World
    cum_reward: np.ndarray
    episodes: np.ndarray
    q: np.ndarray
    wall_time: float = float("nan")
    updates: np.ndarray | None = None
    solved_updates: np.ndarray | None = None
    solved_step: np.ndarray | None = None
    q_snapshots: np.ndarray | None = None

    @property
    def n_runs(self) -> int:
        return int(self.config["n_runs"])

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(self.coords[a]) for a in self.axes)

    @property
    def steps(self) -> np.ndarray:
        """The time steps played at each record (1-based): ``record_every, 2 record_every,
        ..., n_steps``."""
        every = self.config["record_every"]
        return np.arange(every, self.config["n_steps"] + 1, every)

    def at(self, step: int, quantity: str = "cum_reward") -> np.ndarray:
        """``quantity`` per run after ``step`` time steps (a recorded step)."""
        _check_quantity(quantity, self)
        where = np.flatnonzero(self.steps == step)
        if not where.size:
            raise ValueError(f"step must be a recorded time step (a multiple of "
                             f"record_every = {self.config['record_every']} up to "
                             f"{self.config['n_steps']}), got {step}")
        return getattr(self, quantity)[..., where[0]]

    def curve(self, quantity: str = "cum_reward", level: float = 0.95) -> stats.LearningCurve:
        """Mean across runs per record with its pointwise t-interval, ``(*sweep, record)``
        arrays (``episodes`` holds the 1-based time steps)."""
        _check_quantity(quantity, self)
        c = stats.learning_curve(getattr(self, quantity).astype(np.float64), axis_seed=-2,
                                 level=level)
        return c._replace(episodes=self.steps)

    def summary(self, level: float = 0.95) -> str:
        """One row per setting: the mean cumulative reward and episodes at the last step,
        with t-intervals across runs."""
        head = [*self.axes, "runs", "cum. reward", f"{level:.0%} CI", "episodes"]
        ci = stats.mean_ci(self.cum_reward[..., -1].astype(np.float64), axis=-1, level=level)
        ep = self.episodes[..., -1].mean(axis=-1)
        rows = []
        for idx in np.ndindex(*self.shape):
            labels = [str(self.coords[a][i]) for a, i in zip(self.axes, idx, strict=True)]
            m, lo, hi = (float(np.asarray(v)[idx]) for v in (ci.estimate, ci.lo, ci.hi))
            rows.append([*labels, str(self.n_runs), f"{m:.2f}", f"[{lo:.2f}, {hi:.2f}]",
                         f"{float(ep[idx]):.2f}"])
        widths = [max(len(c) for c in col) for col in zip(head, *rows, strict=True)]
        lines = ["  ".join(c.rjust(w) for c, w in zip(line, widths, strict=True))
                 for line in [head, *rows]]
        title = (f"{self.config['learner']} on {self.world!r}, {self.config['n_steps']} "
                 f"time steps (CIs across runs)")
        return "\n".join([title, *lines])

    def plot(self, quantity: str = "cum_reward", ax: Any = None, label: str | None = None,
             level: float = 0.95) -> Any:
        """Mean curves with CI bands against time steps, one per setting (matplotlib)."""
        plt = require_extra("matplotlib.pyplot", "plot")
        if ax is None:
            ax = plt.subplots()[1]
        c = self.curve(quantity, level)
        for idx in np.ndindex(*self.shape):
            name = ", ".join(f"{a}={self.coords[a][i]}"
                             for a, i in zip(self.axes, idx, strict=True))
            ax.plot(c.episodes, c.mean[idx], label=", ".join(
                x for x in (label or self.config["learner"], name) if x))
            ax.fill_between(c.episodes, c.lo[idx], c.hi[idx], alpha=0.25)
        ax.set_xlabel("time steps")
        ax.set_ylabel({"cum_reward": "cumulative reward", "episodes": "episodes",
                       "updates": "updates"}[quantity])
        ax.legend()
        return ax

    def save(self, path: str | os.PathLike) -> Path:
        """Write the result to ``path`` (an ``.npz``, atomically); :func:`load` reads it
        back exactly (the world rebuilt from the config)."""
        arrays = {k: getattr(self, k) for k in _ARRAYS if getattr(self, k) is not None}
        header = {"axes": self.axes, "coords": self.coords, "config": self.config,
                  "wall_time": self.wall_time}
        return save_arrays(path, FORMAT, FORMAT_VERSION, header, arrays)

    def __repr__(self) -> str:
        sweep = ", ".join(f"{a}={len(self.coords[a])}" for a in self.axes) or "no sweep"
        return (f"PlanningResult({self.config['learner']}; {sweep}; runs={self.n_runs}, "
                f"steps={self.config['n_steps']})")


def load(path: str | os.PathLike) -> PlanningResult:
    """The :class:`PlanningResult` saved at ``path`` by :meth:`PlanningResult.save`."""
    header, arrays = load_arrays(path, FORMAT, FORMAT_VERSION, "a jaxgrid planning result")
    config = dict(header["config"])
    w = config["world"]
    world = World(w["maps"], w["switch_at"], goal_reward=w["goal_reward"],
                  step_reward=w["step_reward"], cliff_reward=w["cliff_reward"])
    return PlanningResult(axes=tuple(header["axes"]), coords=dict(header["coords"]),
                          config=config, world=world, wall_time=float(header["wall_time"]),
                          **arrays)


def _check_quantity(quantity: str, result: PlanningResult | None = None) -> None:
    if quantity not in QUANTITIES:
        raise ValueError(f"quantity must be one of {', '.join(map(repr, QUANTITIES))}, got "
                         f"{quantity!r}")
    if result is not None and getattr(result, quantity) is None:
        raise ValueError(f"quantity={quantity!r} is recorded by prioritized sweeping only, "
                         f"not by {result.config['learner']!r}")
