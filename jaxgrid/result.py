"""The result of a sweep: per-seed, per-episode arrays with labelled sweep axes."""

from __future__ import annotations

import dataclasses
import itertools
from typing import Any

import numpy as np


@dataclasses.dataclass
class Result:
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

    def settings(self) -> list[dict[str, Any]]:
        """One dict of axis values per setting, in C order of the sweep axes."""
        values = [self.coords[a] for a in self.axes]
        return [dict(zip(self.axes, combo, strict=True)) for combo in itertools.product(*values)]

    def sel(self, **labels: Any) -> Result:
        """The sub-result at the given axis values, e.g. ``result.sel(p_success=0.8)``."""
        index: list[Any] = [slice(None)] * len(self.axes)
        axes = list(self.axes)
        coords = dict(self.coords)
        for name, value in labels.items():
            if name not in self.axes:
                raise ValueError(f"no sweep axis {name!r}; axes are {list(self.axes)}")
            options = self.coords[name]
            matches = [i for i, v in enumerate(options) if _same(v, value)]
            if not matches:
                raise ValueError(f"{name}={value!r} is not in the sweep; values are {options}")
            index[self.axes.index(name)] = matches[0]
            axes.remove(name)
            coords.pop(name)
        idx = tuple(index)

        def take(arr):
            return None if arr is None else arr[idx]

        return dataclasses.replace(
            self,
            returns=self.returns[idx],
            lengths=self.lengths[idx],
            q=self.q[idx],
            explore_counts=self.explore_counts[idx],
            states_visited=self.states_visited[idx],
            discounted_returns=take(self.discounted_returns),
            axes=tuple(axes),
            coords=coords,
        )

    # --- common summaries -------------------------------------------------------------
    def final_return(self, last: int = 100) -> np.ndarray:
        """Mean return over the last ``last`` episodes, per setting and seed."""
        return self.returns[..., -last:].mean(axis=-1)

    def greedy_policy(self) -> np.ndarray:
        """Greedy action per state (first maximum), ``(*sweep, seed, state)``."""
        return np.argmax(self.q, axis=-1)

    def summary(self, last: int = 100) -> str:
        """A plain-text table: mean final return with a 95% t-interval per setting."""
        from jaxgrid.report.tables import summary_table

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
