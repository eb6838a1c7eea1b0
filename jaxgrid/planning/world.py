"""A maze whose map changes at given time steps (Sutton & Barto, section 8.3).

A :class:`World` is a schedule of maze maps over the continuing time of a run: map 0 from
time step 0, map ``j`` from time step ``switch_at[j - 1]`` on. Time steps are 0-based:
``World.blocking()`` plays the blocking maze's first map at steps ``0..999`` and its second
from step 1000 on, i.e. the wall moves *exactly after* the 1000th step, whatever episode is
running then (the book's Figure 8.4), not at the end of that episode.

Every map is turned into deterministic tables ``next_state[phase, s, a]``, ``reward[phase,
s, a]`` and ``goal[phase, s]`` by the rules of :class:`jaxgrid.envs.Maze` (a move into a
wall or off the border stays put; entering a goal pays ``goal_reward``, any other step
``step_reward``; a cliff cell pays ``cliff_reward`` and sends the agent to the start). One
choice the fixed maze never meets: when the map changes under the agent, a cell it stands
on may become a wall; it then moves out of it by the same rules (a wall is never entered,
but may be left), rather than being stuck.

The exact optimal values of each phase's map, by :func:`jaxgrid.solvers.value_iteration`
on the maze's own model (:meth:`World.optimal_values`), let a user compare learning with
what each map allows.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from jaxgrid import solvers
from jaxgrid.envs.base import STEPS
from jaxgrid.envs.maze import BLOCKING_MAZE, SHORTCUT_MAZE, Maze, MazeParams
from jaxgrid.validation import check_finite_scalar, check_int


@dataclasses.dataclass(frozen=True, eq=False)
class World:
    """Maze maps (:class:`jaxgrid.envs.Maze` or map text) and the 0-based time steps at
    which each map after the first takes over: ``World([before, after], switch_at=[1000])``.

    All maps must have the same shape and the same start cell (the start of a continuing
    run is where every episode restarts). Rewards as :class:`jaxgrid.envs.maze.MazeParams`
    (the book's: +1 entering the goal, 0 otherwise). Switch times are checked against the
    run's ``n_steps`` by :meth:`check_steps` (each in ``1..n_steps - 1``).
    """

    mazes: tuple[Maze, ...]
    switch_at: tuple[int, ...]
    goal_reward: float = 1.0
    step_reward: float = 0.0
    cliff_reward: float = -100.0

    def __init__(self, maps: Sequence[Maze | Sequence[str] | str],
                 switch_at: Sequence[int] = (), *, goal_reward: float = 1.0,
                 step_reward: float = 0.0, cliff_reward: float = -100.0) -> None:
        if isinstance(maps, str | Maze) or not isinstance(maps, Sequence) or not maps:
            raise ValueError(f"maps must be a non-empty list of mazes or map texts, got "
                             f"{maps!r}")
        mazes = tuple(m if isinstance(m, Maze) else Maze(m) for m in maps)
        switch = tuple(check_int(f"switch_at[{i}]", s, minimum=1)
                       for i, s in enumerate(switch_at))
        if len(switch) != len(mazes) - 1:
            raise ValueError(f"switch_at must hold one time step per map after the first: "
                             f"{len(mazes)} maps need {len(mazes) - 1}, got {list(switch)}")
        if any(b <= a for a, b in zip(switch, switch[1:], strict=False)):
            raise ValueError(f"switch_at must be strictly increasing, got {list(switch)}")
        for i, m in enumerate(mazes):
            if m.grid_shape != mazes[0].grid_shape:
                raise ValueError(f"maps[{i}] has shape {m.grid_shape}, maps[0] has "
                                 f"{mazes[0].grid_shape}; all maps of a world must have "
                                 "the same shape")
            if m.start_state != mazes[0].start_state:
                raise ValueError(f"maps[{i}] starts at cell {divmod(m.start_state, m.cols)}, "
                                 f"maps[0] at {divmod(mazes[0].start_state, m.cols)}; all "
                                 "maps of a world must have the same start")
        rewards = {n: check_finite_scalar(n, v) for n, v in (
            ("goal_reward", goal_reward), ("step_reward", step_reward),
            ("cliff_reward", cliff_reward))}
        object.__setattr__(self, "mazes", mazes)
        object.__setattr__(self, "switch_at", switch)
        for name, value in rewards.items():
            object.__setattr__(self, name, value)

    # --- the book's worlds ------------------------------------------------------------
    @classmethod
    def blocking(cls, switch_at: int = 1000) -> World:
        """Figure 8.4: the blocking maze, the short path on the right blocked from time
        step ``switch_at`` (the book: 1000 of 3000)."""
        return cls([BLOCKING_MAZE["before"], BLOCKING_MAZE["after"]], [switch_at])

    @classmethod
    def shortcut(cls, switch_at: int = 3000) -> World:
        """Figure 8.5: the shortcut maze, a shortcut on the right opened from time step
        ``switch_at`` (the book: 3000 of 6000)."""
        return cls([SHORTCUT_MAZE["before"], SHORTCUT_MAZE["after"]], [switch_at])

    @classmethod
    def scaled(cls, maze: Maze | Sequence[str] | str, factor: int) -> World:
        """One map, ``maze`` with every cell blown up into ``factor x factor`` cells (walls
        into blocks of wall, free cells into free blocks), the start and the goals kept
        single cells at the top-left corner of their blocks: Example 8.4's Dyna mazes of
        growing size (``factor = 1`` is ``maze`` itself)."""
        factor = check_int("factor", factor, minimum=1)
        rows = (maze if isinstance(maze, Maze) else Maze(maze)).map
        out = []
        for row in rows:
            for i in range(factor):
                out.append("".join(
                    (ch if i == 0 and j == 0 or ch in "#C" else ".")
                    for ch in row for j in range(factor)))
        return cls([tuple(out)])

    # --- shape ------------------------------------------------------------------------
    @property
    def n_states(self) -> int:
        return self.mazes[0].n_states

    @property
    def n_actions(self) -> int:
        return 4

    @property
    def n_phases(self) -> int:
        return len(self.mazes)

    @property
    def start_state(self) -> int:
        return self.mazes[0].start_state

    def check_steps(self, n_steps: int) -> None:
        """Raise ``ValueError`` unless every switch time is in ``1..n_steps - 1``."""
        for i, s in enumerate(self.switch_at):
            if not 1 <= s <= n_steps - 1:
                raise ValueError(f"switch_at[{i}] must be in 1..n_steps - 1 = "
                                 f"{n_steps - 1} (a time step of the run), got {s}")

    def phase(self, t: np.ndarray | int) -> np.ndarray:
        """The map index in force at 0-based time step ``t``: the number of switch times
        ``<= t``."""
        return np.searchsorted(np.asarray(self.switch_at, np.int64), t, side="right")

    # --- tables -----------------------------------------------------------------------
    def tables(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``next_state`` int32 ``[phase, S, A]``, ``reward`` float32 ``[phase, S, A]`` and
        ``goal`` bool ``[phase, S, A]`` (the move enters a goal: the episode ends)."""
        P, S, A = self.n_phases, self.n_states, self.n_actions
        nxt = np.zeros((P, S, A), np.int32)
        rew = np.zeros((P, S, A), np.float32)
        goal = np.zeros((P, S, A), bool)
        for p, m in enumerate(self.mazes):
            for s in range(S):
                r, c = divmod(s, m.cols)
                for a, (dr, dc) in enumerate(STEPS):
                    r2, c2 = r + dr, c + dc
                    if not (0 <= r2 < m.rows and 0 <= c2 < m.cols) or m.map[r2][c2] == "#":
                        r2, c2 = r, c
                    cell = m.map[r2][c2]
                    nxt[p, s, a] = m.start_state if cell == "C" else r2 * m.cols + c2
                    rew[p, s, a] = {"G": self.goal_reward, "C": self.cliff_reward}.get(
                        cell, self.step_reward)
                    goal[p, s, a] = cell == "G"
        return nxt, rew, goal

    def shortest_paths(self) -> np.ndarray:
        """Steps of the shortest path from the start to a goal on each map, int64
        ``[phase]`` (breadth-first search over the tables)."""
        nxt, _, goal = self.tables()
        out = []
        for p in range(self.n_phases):
            frontier, seen, length = {self.start_state}, {self.start_state}, 0
            while not any(goal[p, s].any() for s in frontier):
                frontier = {int(s2) for s in frontier for s2 in nxt[p, s]} - seen
                seen |= frontier
                length += 1
            out.append(length + 1)
        return np.asarray(out, np.int64)

    def optimal_values(self, gamma: float = 0.95) -> np.ndarray:
        """``V*`` float64 ``[phase, S]`` of each map, by value iteration on the maze's
        exact model (wall and goal cells are terminal there, value 0)."""
        params = MazeParams(goal_reward=np.float32(self.goal_reward),
                            step_reward=np.float32(self.step_reward),
                            cliff_reward=np.float32(self.cliff_reward))
        out = []
        for m in self.mazes:
            model = m.model(params)
            out.append(np.asarray(solvers.value_iteration(model.P, model.R, model.terminal,
                                                          gamma)[0]))
        return np.stack(out)

    def record(self) -> dict[str, Any]:
        return {"maps": [list(m.map) for m in self.mazes], "switch_at": list(self.switch_at),
                "goal_reward": self.goal_reward, "step_reward": self.step_reward,
                "cliff_reward": self.cliff_reward}

    def __repr__(self) -> str:
        return f"World({self.n_phases} maps {self.mazes[0].grid_shape}, " \
               f"switch_at={list(self.switch_at)})"
