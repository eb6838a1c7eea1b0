"""Windy grid world (the tutorial's Exercise 1; Sutton & Barto 2018, Example 6.5)."""

from __future__ import annotations

import dataclasses
from typing import Any

import jax.numpy as jnp
import numpy as np

from jaxgrid.envs.base import (
    ARROWS,
    GoalEnvironment,
    divmod_state,
    move,
    move_np,
    params_dataclass,
    select_by_index,
)
from jaxgrid.validation import check_finite_scalar, check_int

DEFAULT_WIND = (0, 0, 0, 1, 1, 1, 2, 2, 1, 0)


@params_dataclass
class WindyParams:
    """``wind[col]``: upward push in column ``col``; rewards per step and on reaching the goal."""

    wind: Any = dataclasses.field(default_factory=lambda: np.asarray(DEFAULT_WIND, np.int32))
    step_reward: Any = np.float32(-1.0)
    goal_reward: Any = np.float32(0.0)


class WindyGridWorld(GoalEnvironment):
    """7x10 grid, start (3, 0), goal (3, 7), upward wind per column.

    Wind timing: the push is the wind of the column the agent is in *before* the move
    (Sutton & Barto, Example 6.5). The action moves the agent first (clipped at the
    edges, like every jaxgrid grid), then the wind pushes it up by ``wind[col]`` cells,
    clipped at the top row; so moving down from the bottom row in a windy column ends
    one or two rows up. Rewards follow the tutorial: ``step_reward`` (-1) per step and
    ``goal_reward`` (0) on the step that enters the goal, which ends the episode.
    The optimal path with the default wind takes 15 steps.
    """

    name = "windy"
    params_type = WindyParams
    action_glyphs = ARROWS

    def __init__(
        self,
        rows: int = 7,
        cols: int = 10,
        start: tuple[int, int] = (3, 0),
        goal: tuple[int, int] = (3, 7),
    ) -> None:
        self.rows = check_int("rows", rows, minimum=2)
        self.cols = check_int("cols", cols, minimum=2)
        for label, cell in (("start", start), ("goal", goal)):
            if (
                len(cell) != 2
                or not 0 <= int(cell[0]) < self.rows
                or not 0 <= int(cell[1]) < self.cols
            ):
                raise ValueError(
                    f"{label} must be a (row, col) cell inside the {self.rows}x{self.cols} "
                    f"grid, got {cell!r}"
                )
        if tuple(start) == tuple(goal):
            raise ValueError(f"start and goal must differ, both are {tuple(start)!r}")
        self.grid_shape = (self.rows, self.cols)
        self.n_states = self.rows * self.cols
        self.n_actions = 4
        self.start_state = int(start[0]) * self.cols + int(start[1])
        self.goal_state = int(goal[0]) * self.cols + int(goal[1])

    def default_params(self) -> WindyParams:
        wind = np.zeros(self.cols, np.int32)
        wind[: min(self.cols, len(DEFAULT_WIND))] = DEFAULT_WIND[: self.cols]
        return WindyParams(wind=wind)

    def validate_param(self, name: str, value: np.ndarray) -> None:
        if name == "wind":
            if np.any(value < 0):
                raise ValueError(f"wind must be non-negative in every column, got {value.tolist()}")
        else:
            check_finite_scalar(name, value)

    def transition(self, s, a, u, params):
        row, col = divmod_state(s, self.cols)
        push = select_by_index(col, jnp.asarray(params.wind, jnp.int32), self.cols)
        r2, c2 = move(row, col, a, self.rows, self.cols)
        r2 = jnp.maximum(r2 - push, 0)
        s2 = jnp.where(self.is_terminal(s, params), s, r2 * self.cols + c2)
        return s2, jnp.zeros_like(r2)

    def outcomes(self, s, a, params):
        row, col = divmod(s, self.cols)
        r2, c2 = move_np(row, col, a, self.rows, self.cols)
        r2 = max(r2 - int(np.asarray(params.wind)[col]), 0)
        s2 = r2 * self.cols + c2
        goal = s2 == self.goal_state
        return [(1.0, s2, float(params.goal_reward if goal else params.step_reward))]

    def __repr__(self) -> str:
        start = divmod(self.start_state, self.cols)
        goal = divmod(self.goal_state, self.cols)
        return f"WindyGridWorld(rows={self.rows}, cols={self.cols}, start={start}, goal={goal})"
