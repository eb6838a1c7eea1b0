"""Grid mazes drawn as text, and the mazes of Sutton & Barto (2018), chapter 8.

A map is a list of equal-length rows of ``.`` (free), ``#`` (wall), ``S`` (the start,
exactly one), ``G`` (goal, one or more) and ``C`` (cliff). Cell ``(row, col)`` is state
``row * cols + col``; row 0 is the top row. The book's three maps use the coordinates of
ShangtongZhang's ``reinforcement-learning-an-introduction`` code (chapter 8), which match
the figures.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from typing import Any

import jax.numpy as jnp
import numpy as np

from jaxgrid.envs.base import (
    ARROWS,
    STEPS,
    Environment,
    divmod_state,
    move,
    params_dataclass,
)
from jaxgrid.envs.tabular import _take
from jaxgrid.validation import check_choice, check_finite_scalar

FELL = 1  # transition event: the agent stepped into a cliff cell
CELLS = ".#SGC"

#: Figure 8.2's Dyna maze (6x9): start (2, 0), goal (0, 8), walls (1, 2), (2, 2), (3, 2),
#: (4, 5), (0, 7), (1, 7), (2, 7) as (row, column) from the top left.
DYNA_MAZE = (
    ".......#G",
    "..#....#.",
    "S.#....#.",
    "..#......",
    ".....#...",
    ".........",
)
#: Figure 8.4's blocking maze (6x9), start (5, 3), goal (0, 8): ``"before"`` the change a
#: wall along row 3 over columns 0-7 (the short path passes it on the right, 10 steps);
#: ``"after"`` over columns 1-8 (the long path on the left, 16 steps).
BLOCKING_MAZE = {
    "before": ("........G", ".........", ".........", "########.", ".........", "...S....."),
    "after": ("........G", ".........", ".........", ".########", ".........", "...S....."),
}
#: Figure 8.5's shortcut maze (6x9), start (5, 3), goal (0, 8): ``"before"`` the change a
#: wall along row 3 over columns 1-8 (the path on the left, 16 steps); ``"after"`` over
#: columns 1-7, opening a shortcut on the right (10 steps).
SHORTCUT_MAZE = {
    "before": ("........G", ".........", ".........", ".########", ".........", "...S....."),
    "after": ("........G", ".........", ".........", ".#######.", ".........", "...S....."),
}
PHASES = ("before", "after")


@params_dataclass
class MazeParams:
    """Rewards: entering a goal (the book: +1), any other step (0), entering a cliff cell
    (-100, as in cliff walking)."""

    goal_reward: Any = np.float32(1.0)
    step_reward: Any = np.float32(0.0)
    cliff_reward: Any = np.float32(-100.0)


def parse_map(map: Sequence[str] | str) -> tuple[str, ...]:
    """The rows of a maze map, validated: a multi-line string (blank lines and the
    whitespace around each row dropped) or a sequence of row strings. Raises
    ``ValueError`` naming what is wrong: an empty or ragged map, an unknown character, no
    start or two, no goal, or no goal reachable from the start."""
    if isinstance(map, str):
        rows = tuple(line.strip() for line in map.splitlines() if line.strip())
    elif isinstance(map, Sequence) and all(isinstance(r, str) for r in map):
        rows = tuple(map)
    else:
        raise TypeError(f"map must be a string or a sequence of row strings, got {map!r}")
    if not rows or not rows[0]:
        raise ValueError(f"map must have at least one row and one column, got {map!r}")
    for i, row in enumerate(rows):
        if len(row) != len(rows[0]):
            raise ValueError(f"map rows must have equal lengths: row 0 has {len(rows[0])} "
                             f"characters, row {i} has {len(row)} ({row!r})")
        for j, ch in enumerate(row):
            if ch not in CELLS:
                raise ValueError(f"map has an unknown character {ch!r} at (row {i}, column "
                                 f"{j}); allowed: {', '.join(map_legend())}")
    text = "".join(rows)
    if text.count("S") != 1:
        raise ValueError(f"map must have exactly one start 'S', got {text.count('S')}")
    if "G" not in text:
        raise ValueError("map must have at least one goal 'G', got none")
    if not _reachable_goal(rows):
        start = divmod(text.index("S"), len(rows[0]))
        raise ValueError(f"map has no goal 'G' reachable from the start 'S' at {start} "
                         "without crossing walls '#' or cliff cells 'C'")
    return rows


def map_legend() -> tuple[str, ...]:
    return ("'.' free", "'#' wall", "'S' start", "'G' goal", "'C' cliff")


def _reachable_goal(rows: tuple[str, ...]) -> bool:
    """Breadth-first search from the start over free cells (walls and cliffs excluded)."""
    n_rows, n_cols = len(rows), len(rows[0])
    start = divmod("".join(rows).index("S"), n_cols)
    seen, queue = {start}, deque([start])
    while queue:
        r, c = queue.popleft()
        if rows[r][c] == "G":
            return True
        for dr, dc in STEPS:
            nr, nc = r + dr, c + dc
            if 0 <= nr < n_rows and 0 <= nc < n_cols and (nr, nc) not in seen \
                    and rows[nr][nc] not in "#C":
                seen.add((nr, nc))
                queue.append((nr, nc))
    return False


class Maze(Environment):
    """A deterministic grid maze from a text map (see :func:`parse_map`).

    Actions 0 = up, 1 = right, 2 = down, 3 = left (the tutorial's encoding). A move into
    a wall or off the border leaves the agent where it is. Entering a goal gives
    ``goal_reward`` and ends the episode; entering a cliff cell gives ``cliff_reward``
    and sends the agent back to the start without ending the episode (as in cliff
    walking); every other step, bumps included, gives ``step_reward``. The defaults are
    the book's Dyna maze rewards (+1 at the goal, 0 elsewhere); the book discounts with
    ``gamma = 0.95``, the learner's setting.

    Every cell is a state (``grid_shape = (rows, cols)``), so maps draw as grids. Goal
    cells are terminal; wall cells, which the agent never occupies, are marked terminal
    too (absorbing, value 0), so that the solvers' values stay defined with ``gamma =
    1``. ``goal_state`` is the first goal in reading order (the plots' ``G``),
    ``goal_states`` all of them. ``Maze.from_text`` is the same constructor.
    """

    name = "maze"
    params_type = MazeParams
    action_glyphs = ARROWS

    def __init__(self, map: Sequence[str] | str) -> None:
        self.map = parse_map(map)
        rows, cols = len(self.map), len(self.map[0])
        text = "".join(self.map)
        self.rows, self.cols = rows, cols
        self.grid_shape = (rows, cols)
        self.n_states = rows * cols
        self.n_actions = 4
        self.start_state = text.index("S")
        self.goal_states = tuple(i for i, ch in enumerate(text) if ch == "G")
        self.goal_state = self.goal_states[0]
        self._wall = np.array([ch == "#" for ch in text])
        self._cliff = np.array([ch == "C" for ch in text])
        self._goal = np.array([ch == "G" for ch in text])
        self._terminal = self._wall | self._goal
        self.n_events = 2 if self._cliff.any() else 1

    @staticmethod
    def from_text(text: Sequence[str] | str) -> Maze:
        """``Maze(map=text)``: a multi-line string or a sequence of rows."""
        return Maze(text)

    def validate_param(self, name: str, value: np.ndarray) -> None:
        check_finite_scalar(name, value)

    def transition(self, s, a, u, params):
        s = jnp.asarray(s, jnp.int32)
        row, col = divmod_state(s, self.cols)
        r2, c2 = move(row, col, a, self.rows, self.cols)
        target = r2 * self.cols + c2
        target = jnp.where(_take(self._wall, target), s, target)  # bumped into a wall
        if self.n_events > 1:
            fell = _take(self._cliff, target)
            target = jnp.where(fell, self.start_state, target)
            event = fell.astype(jnp.int32) * FELL
        else:
            event = jnp.zeros(jnp.shape(target), jnp.int32)
        done = self.is_terminal(s, params)  # terminal states are absorbing
        return jnp.where(done, s, target), jnp.where(done, 0, event)

    def reward(self, s, a, s2, event, params):
        r = jnp.where(_take(self._goal, s2), params.goal_reward, params.step_reward)
        if self.n_events > 1:
            r = jnp.where(event == FELL, params.cliff_reward, r)
        return jnp.where(self.is_terminal(s, params), 0.0, r).astype(jnp.float32)

    def is_terminal(self, s, params):
        return _take(self._terminal, jnp.asarray(s, jnp.int32))

    def terminal_mask(self) -> np.ndarray:
        return self._terminal.copy()

    def outcomes(self, s, a, params):
        r, c = divmod(s, self.cols)
        dr, dc = STEPS[a]
        r2, c2 = r + dr, c + dc
        if not (0 <= r2 < self.rows and 0 <= c2 < self.cols) or self.map[r2][c2] == "#":
            r2, c2 = r, c
        cell = self.map[r2][c2]
        if cell == "C":
            return [(1.0, self.start_state, float(params.cliff_reward))]
        reward = params.goal_reward if cell == "G" else params.step_reward
        return [(1.0, r2 * self.cols + c2, float(reward))]

    def __repr__(self) -> str:
        return f"Maze(map={self.map!r})"


class DynaMaze(Maze):
    """The Dyna maze of Sutton & Barto (2018), Figure 8.2 (:data:`DYNA_MAZE`): 6x9, start
    (2, 0), goal (0, 8), walls (1, 2), (2, 2), (3, 2), (4, 5), (0, 7), (1, 7), (2, 7) as
    (row, column) from the top left; the shortest path takes 14 steps."""

    name = "dyna_maze"

    def __init__(self) -> None:
        super().__init__(DYNA_MAZE)

    def __repr__(self) -> str:
        return "DynaMaze()"


class BlockingMaze(Maze):
    """The blocking maze of Sutton & Barto (2018), Figure 8.4 (:data:`BLOCKING_MAZE`):
    6x9, start (5, 3), goal (0, 8), a wall along row 3 over columns 0-7 ``phase="before"``
    the change (shortest path 10 steps, right of the wall) and over columns 1-8
    ``"after"`` (16 steps, on the left). The book moves the wall after 1000 steps; here
    each phase is its own environment."""

    name = "blocking_maze"

    def __init__(self, phase: str = "before") -> None:
        self.phase = check_choice("phase", phase, PHASES)
        super().__init__(BLOCKING_MAZE[phase])

    def __repr__(self) -> str:
        return f"BlockingMaze(phase={self.phase!r})"


class ShortcutMaze(Maze):
    """The shortcut maze of Sutton & Barto (2018), Figure 8.5 (:data:`SHORTCUT_MAZE`):
    6x9, start (5, 3), goal (0, 8), a wall along row 3 over columns 1-8 ``phase="before"``
    the change (shortest path 16 steps, on the left) and over columns 1-7 ``"after"``
    (a shortcut on the right, 10 steps). The book opens it after 3000 steps; here each
    phase is its own environment."""

    name = "shortcut_maze"

    def __init__(self, phase: str = "before") -> None:
        self.phase = check_choice("phase", phase, PHASES)
        super().__init__(SHORTCUT_MAZE[phase])

    def __repr__(self) -> str:
        return f"ShortcutMaze(phase={self.phase!r})"
