"""The result of a REINFORCE study: per-run, per-episode records with labelled axes.

Every array's leading axes are the sweep axes (the hyperparameters given as lists, in the
order ``alpha, alpha_w, gamma``), then ``run``:

* ``total_reward`` float32 ``(*sweep, run, episode)``: the episode's undiscounted sum of
  rewards;
* ``lengths`` int32 ``(*sweep, run, episode)``: its steps;
* ``probs`` float32 ``(*sweep, run, episode, A)``: ``pi(. | record_state)`` (clipped)
  after the episode's update;
* ``theta`` float32 ``(*sweep, run, d)``, ``w`` ``(*sweep, run, d_v)`` (with a baseline;
  else None): the final weights;
* ``truncated`` int32 ``(*sweep, run)``: episodes cut at ``max_steps``;
* ``steps`` uint32 ``(*sweep, run)``: steps played.

Confidence intervals are Student t across runs (:func:`jaxgrid.stats.learning_curve`).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from jaxgrid import stats
from jaxgrid.envs.base import Environment
from jaxgrid.policy_gradient.policy import LinearSoftmax

QUANTITIES = ("total_reward", "lengths")


@dataclasses.dataclass
class PolicyGradientResult:
    """Output of :func:`jaxgrid.policy_gradient.run` (the module docstring gives the
    fields)."""

    axes: tuple[str, ...]
    coords: dict[str, list[Any]]
    config: dict[str, Any]
    env: Environment
    policy: LinearSoftmax
    total_reward: np.ndarray
    lengths: np.ndarray
    probs: np.ndarray
    theta: np.ndarray
    w: np.ndarray | None
    truncated: np.ndarray
    steps: np.ndarray
    wall_time: float = float("nan")

    @property
    def n_runs(self) -> int:
        return int(self.config["n_runs"])

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(self.coords[a]) for a in self.axes)

    def curve(self, quantity: str = "total_reward", level: float = 0.95
              ) -> stats.LearningCurve:
        """Mean across runs per episode with its pointwise t-interval, ``(*sweep,
        episode)`` arrays; ``episodes`` are 1-based."""
        if quantity not in QUANTITIES:
            raise ValueError(f"quantity must be one of {', '.join(map(repr, QUANTITIES))}, "
                             f"got {quantity!r}")
        c = stats.learning_curve(getattr(self, quantity).astype(np.float64), axis_seed=-2,
                                 level=level)
        return c._replace(episodes=np.arange(1, self.config["n_episodes"] + 1))

    def summary(self, level: float = 0.95) -> str:
        """One row per setting: the mean total reward over all episodes and over the last
        tenth, with t-intervals across runs, and the truncated episodes."""
        E = self.config["n_episodes"]
        tail = max(1, E // 10)
        head = [*self.axes, "runs", "mean reward", f"{level:.0%} CI",
                f"last {tail} episodes", "truncated"]
        whole = stats.mean_ci(self.total_reward.mean(-1).astype(np.float64), axis=-1,
                              level=level)
        last = self.total_reward[..., -tail:].mean(axis=(-1, -2))
        rows = []
        for idx in np.ndindex(*self.shape):
            labels = [str(self.coords[a][i]) for a, i in zip(self.axes, idx, strict=True)]
            m, lo, hi = (float(np.asarray(v)[idx]) for v in (whole.estimate, whole.lo,
                                                               whole.hi))
            rows.append([*labels, str(self.n_runs), f"{m:.2f}", f"[{lo:.2f}, {hi:.2f}]",
                         f"{float(np.asarray(last)[idx]):.2f}",
                         str(int(np.asarray(self.truncated)[idx].sum()))])
        widths = [max(len(c) for c in col) for col in zip(head, *rows, strict=True)]
        lines = ["  ".join(c.rjust(w) for c, w in zip(line, widths, strict=True))
                 for line in [head, *rows]]
        title = (f"{self.config['learner']} on {self.env!r} with {self.policy!r}, {E} "
                 f"episodes (CIs across runs)")
        return "\n".join([title, *lines])

    def __repr__(self) -> str:
        sweep = ", ".join(f"{a}={len(self.coords[a])}" for a in self.axes) or "no sweep"
        return (f"PolicyGradientResult({self.config['learner']}; {sweep}; runs={self.n_runs}"
                f", episodes={self.config['n_episodes']})")
