"""FrozenLake whose map is a parameter, with a new random map for every run."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import jax.numpy as jnp
import numpy as np

from jaxgrid.envs.base import Environment, params_dataclass
from jaxgrid.envs.frozenlake import lake_moves, lake_step
from jaxgrid.validation import check_finite_scalar, check_in_range, check_int

#: Tile codes of ``tiles``.
FROZEN, HOLE, GOAL = 0, 1, 2
#: Gymnasium's letter of each code (the start cell, frozen, is written ``S``).
LETTERS = "FHG"
#: Maps drawn for one run before :func:`random_tiles` gives up (only a tiny ``p`` on a
#: large lake gets near it: every draw has all cells frozen with probability ``p**S``).
MAX_DRAWS = 10_000


def _all_frozen(size: int) -> np.ndarray:
    tiles = np.full(size * size, FROZEN, np.int32)
    tiles[-1] = GOAL
    return tiles


@params_dataclass
class RandomLakeParams:
    """``tiles[s]``: the code of cell ``s`` (row-major), ``FROZEN`` (0), ``HOLE`` (1) or
    ``GOAL`` (2); ``success_rate`` and the rewards as in
    :class:`~jaxgrid.envs.frozenlake.FrozenLakeParams`."""

    tiles: Any = dataclasses.field(default_factory=lambda: _all_frozen(8))
    success_rate: Any = np.float32(1.0 / 3.0)
    goal_reward: Any = np.float32(1.0)
    hole_reward: Any = np.float32(0.0)
    frozen_reward: Any = np.float32(0.0)


def has_path(tiles: np.ndarray, size: int) -> bool:
    """Whether a goal can be reached from the start (cell 0) without entering a hole,
    moving between 4-neighbours: the validity test of Gymnasium's ``generate_random_map``."""
    tiles = np.asarray(tiles).reshape(size, size)
    seen = np.zeros((size, size), bool)
    frontier = [(0, 0)]
    seen[0, 0] = True
    while frontier:
        r, c = frontier.pop()
        for r2, c2 in ((r + 1, c), (r, c + 1), (r - 1, c), (r, c - 1)):
            if 0 <= r2 < size and 0 <= c2 < size and not seen[r2, c2]:
                if tiles[r2, c2] == GOAL:
                    return True
                seen[r2, c2] = True
                if tiles[r2, c2] != HOLE:
                    frontier.append((r2, c2))
    return False


def random_tiles(rng: np.random.Generator, size: int, p: float) -> np.ndarray:
    """A random ``size x size`` map, int32 ``[size * size]``: Gymnasium's
    ``generate_random_map(size, p)`` drawn from ``rng``.

    Every cell is frozen with probability ``p`` and a hole otherwise (one
    ``rng.choice`` of the whole board, as Gymnasium draws it); the top-left cell is then
    the (frozen) start and the bottom-right one the goal, and the board is drawn again
    until the goal can be reached (:func:`has_path`). With ``rng =
    np.random.default_rng(n)`` this is ``generate_random_map(size, p, seed=n)`` cell for
    cell (tested). ``ValueError`` after ``MAX_DRAWS`` boards without a path.
    """
    for _ in range(MAX_DRAWS):
        board = rng.choice(2, (size, size), p=[p, 1 - p]).astype(np.int32).reshape(-1)
        board[0], board[-1] = FROZEN, GOAL
        if has_path(board, size):
            return board
    raise ValueError(f"no {size}x{size} map with a path from the start to the goal in "
                     f"{MAX_DRAWS} draws; p={p} (the probability of a frozen cell) is too "
                     "small for this size")


def tiles_desc(tiles: Any, size: int) -> tuple[str, ...]:
    """Gymnasium's ``desc`` of a map: rows of ``S``, ``F``, ``H``, ``G`` (the start ``S``
    at the top left), e.g. for ``FrozenLake(desc=...)`` or ``gymnasium.make("FrozenLake-v1",
    desc=...)``."""
    letters = [LETTERS[int(c)] for c in np.asarray(tiles).reshape(-1)]
    letters[0] = "S"
    return tuple("".join(letters[r * size:(r + 1) * size]) for r in range(size))


def check_tiles(value: Any, size: int) -> None:
    """Raise ``ValueError`` unless ``value`` is a valid map of a ``size x size`` lake."""
    arr = np.asarray(value)
    S = size * size
    if arr.shape != (S,):
        raise ValueError(f"tiles must be {S} cell codes (a {size}x{size} lake, row-major), "
                         f"got shape {arr.shape}")
    bad = ~np.isin(arr, (FROZEN, HOLE, GOAL))
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"tiles must hold the codes 0 (frozen), 1 (hole) and 2 (goal), got "
                         f"{arr[i]!r} at cell {i}")
    if arr[0] != FROZEN:
        raise ValueError(f"tiles[0] is the start and must be 0 (frozen), got {arr[0]!r}")
    if not has_path(arr, size):
        raise ValueError(f"tiles has no path from the start to a goal: "
                         f"{'/'.join(tiles_desc(arr, size))}")


class RandomFrozenLake(Environment):
    """A ``size x size`` FrozenLake whose map is the parameter ``tiles``, drawn anew for
    every run by Gymnasium's ``generate_random_map(size, p)``.

    With a given ``tiles`` (``env.make_params(tiles=...)``) it is FrozenLake on that map,
    Gymnasium's ``FrozenLake-v1`` dynamics exactly (:class:`~jaxgrid.envs.FrozenLake`:
    actions 0=left, 1=down, 2=right, 3=up; on slippery ice the intended move with
    probability ``success_rate``, each perpendicular one with ``(1 - success_rate) / 2``;
    entering a goal gives ``goal_reward``, a hole ``hole_reward``, a frozen cell
    ``frozen_reward``; goals and holes end the episode). The start is the top-left cell
    (frozen); a valid ``tiles`` has a path from it to a goal. The default ``tiles`` is an
    all-frozen lake with the goal in the bottom-right cell.

    In training, every run has its own map (:meth:`instance_params`, Gymnasium's
    algorithm with a generator seeded by ``(seed, run)``): run ``i`` of
    ``jaxgrid.train(env, seed=k, ...)`` trains on ``env.instance(k, i).tiles`` in every
    setting. ``size`` and ``p`` (the probability of a frozen cell) are constructor
    arguments, not params: the size fixes the state count, and ``p`` only shapes the
    maps, which a run draws before training. The other params can be swept as usual;
    ``tiles`` cannot be set in ``env_params`` (train one fixed map with
    ``FrozenLake(desc=tiles_desc(tiles, size))``). The step reads each lane's ``tiles`` at
    its cell with a gather (so the training loops put their fusion barrier before the
    environment's step, as for a :class:`~jaxgrid.envs.TabularMDP`).
    """

    name = "random_frozenlake"
    params_type = RandomLakeParams
    action_glyphs = ("<", "v", ">", "^")
    n_uniforms = 1
    instance_fields = ("tiles",)

    def __init__(self, size: int = 8, p: float = 0.8, is_slippery: bool = True) -> None:
        self.size = check_int("size", size, minimum=2)
        if isinstance(p, bool) or not isinstance(p, int | float | np.floating) \
                or not 0.0 < float(p) <= 1.0:
            raise ValueError(f"p (the probability of a frozen cell) must be a number in "
                             f"(0, 1], got {p!r}")
        self.p = float(p)
        self.is_slippery = bool(is_slippery)
        self.grid_shape = (self.size, self.size)
        self.n_states = self.size * self.size
        self.n_actions = 4
        self.start_state = 0

    def default_params(self) -> RandomLakeParams:
        return RandomLakeParams(tiles=_all_frozen(self.size))

    def validate_param(self, name: str, value: np.ndarray) -> None:
        if name == "tiles":
            check_tiles(value, self.size)
        elif name == "success_rate":
            check_in_range("success_rate", value, 0.0, 1.0)
        else:
            check_finite_scalar(name, value)

    # --- the per-run maps ---------------------------------------------------------------
    def instance_params(self, seed: int, runs: Sequence[int] | np.ndarray
                        ) -> dict[str, np.ndarray]:
        """``{"tiles": int32 [len(runs), S]}``: run ``r``'s map is :func:`random_tiles` of
        ``np.random.Generator(np.random.PCG64([seed, r]))`` (a pure function of
        ``(seed, r)``)."""
        seed = check_int("seed", seed, minimum=0)
        runs = np.asarray(runs)
        if runs.ndim != 1 or not np.issubdtype(runs.dtype, np.integer) or np.any(runs < 0):
            raise ValueError(f"runs must be a 1-D array of non-negative run indices, got "
                             f"{runs!r}")
        out = np.empty((len(runs), self.n_states), np.int32)
        for i, run in enumerate(runs.tolist()):
            rng = np.random.Generator(np.random.PCG64([seed, run]))
            try:
                out[i] = random_tiles(rng, self.size, self.p)
            except ValueError as err:
                raise ValueError(f"{self!r}, seed={seed}, run={run}: {err}") from None
        return {"tiles": out}

    def desc(self, params: Any = None) -> tuple[str, ...]:
        """The map of ``params`` (default: the defaults) as Gymnasium's ``desc`` rows, e.g.
        ``env.desc(env.instance(0, 3))``."""
        p = self.default_params() if params is None else params
        return tiles_desc(p.tiles, self.size)

    # --- dynamics -------------------------------------------------------------------------
    def _tile(self, s: Any, params: Any) -> Any:
        # One read per lane at its own cell: on an 8x8 lake a select chain over the 64
        # cells made Q-learning's step loop 3 times slower per step than this gather (the
        # environments guide, "A new problem for every run").
        tiles = jnp.asarray(params.tiles, jnp.int32)
        s = jnp.asarray(s, jnp.int32)
        if tiles.ndim == 1:  # one map for every state given
            return tiles[s]
        return jnp.take_along_axis(tiles, jnp.broadcast_to(s, tiles.shape[:-1])[..., None],
                                   axis=-1)[..., 0]

    def transition(self, s, a, u, params):
        n = self.size
        s2 = lake_step(s, a, u, params.success_rate, self.is_slippery, n, n)
        s2 = jnp.where(self.is_terminal(s, params), s, s2)  # terminal cells are absorbing
        return s2, jnp.zeros_like(s2)

    def reward(self, s, a, s2, event, params):
        tile = self._tile(s2, params)
        r = jnp.where(tile == GOAL, params.goal_reward,
                      jnp.where(tile == HOLE, params.hole_reward, params.frozen_reward))
        return jnp.where(self.is_terminal(s, params), 0.0, r).astype(jnp.float32)

    def is_terminal(self, s, params):
        return self._tile(s, params) != FROZEN

    def terminal_mask(self, params: Any = None) -> np.ndarray:
        """The goals and holes of ``params``' map (default: the defaults')."""
        p = self.default_params() if params is None else params
        return np.asarray(p.tiles) != FROZEN

    def outcomes(self, s, a, params):
        tiles = np.asarray(params.tiles)
        rewards = {GOAL: params.goal_reward, HOLE: params.hole_reward,
                   FROZEN: params.frozen_reward}
        return [(prob, s2, float(rewards[int(tiles[s2])]))
                for prob, s2 in lake_moves(s, a, params.success_rate, self.is_slippery,
                                           self.size, self.size)]

    def model(self, params: Any = None):
        p = self.default_params() if params is None else params
        return self._outcome_model(p, self.terminal_mask(p))

    def __repr__(self) -> str:
        return (f"RandomFrozenLake(size={self.size}, p={self.p}, "
                f"is_slippery={self.is_slippery})")
