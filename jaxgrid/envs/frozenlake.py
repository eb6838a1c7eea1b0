"""FrozenLake, with the dynamics of Gymnasium's ``FrozenLake-v1``."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import jax.numpy as jnp
import numpy as np

from jaxgrid.envs.base import Environment, divmod_state, move_np, params_dataclass
from jaxgrid.validation import check_finite_scalar, check_in_range

MAPS = {
    "4x4": ("SFFF", "FHFH", "FFFH", "HFFG"),
    "8x8": (
        "SFFFFFFF",
        "FFFFFFFF",
        "FFFHFFFF",
        "FFFFFHFF",
        "FFFHFFFF",
        "FHHFFFHF",
        "FHFFHFHF",
        "FFFHFFFG",
    ),
}
# Gymnasium's action encoding for FrozenLake (differs from the tutorial's grids).
LEFT, DOWN, RIGHT, UP = 0, 1, 2, 3


@params_dataclass
class FrozenLakeParams:
    """``success_rate``: probability of the intended move on slippery ice (Gymnasium: 1/3)."""

    success_rate: Any = np.float32(1.0 / 3.0)
    goal_reward: Any = np.float32(1.0)
    hole_reward: Any = np.float32(0.0)
    frozen_reward: Any = np.float32(0.0)


def _inc(row: Any, col: Any, a: Any, nrow: int, ncol: int) -> tuple[Any, Any]:
    r2 = jnp.where(
        a == DOWN, jnp.minimum(row + 1, nrow - 1), jnp.where(a == UP, jnp.maximum(row - 1, 0), row)
    )
    c2 = jnp.where(
        a == LEFT,
        jnp.maximum(col - 1, 0),
        jnp.where(a == RIGHT, jnp.minimum(col + 1, ncol - 1), col),
    )
    return r2, c2


#: The (row, column) step of each action: LEFT, DOWN, RIGHT, UP.
_STEPS = ((0, -1), (1, 0), (0, 1), (-1, 0))


def lake_step(s: Any, a: Any, u: tuple[Any, ...], success_rate: Any, is_slippery: bool,
              nrow: int, ncol: int) -> Any:
    """The cell a FrozenLake move from ``s`` with action ``a`` ends in (before the
    absorbing terminal cells): on slippery ice the action slips to a perpendicular one
    with probability ``(1 - success_rate) / 2`` each way, by ``u[0]``."""
    if is_slippery:
        fail = (1.0 - success_rate) / 2.0
        b = jnp.where(
            u[0] < fail,
            (a + 3) % 4,
            jnp.where(u[0] < fail + success_rate, a, (a + 1) % 4),
        )
    else:
        b = a
    row, col = divmod_state(s, ncol)
    r2, c2 = _inc(row, col, b, nrow, ncol)
    return r2 * ncol + c2


def lake_moves(s: int, a: int, success_rate: Any, is_slippery: bool, nrow: int,
               ncol: int) -> list[tuple[float, int]]:
    """``(probability, next cell)`` of a FrozenLake move, the exact twin of :func:`lake_step`
    (written from the rule, not from the sampler)."""
    sr = float(success_rate)
    if is_slippery:
        moves = [((a - 1) % 4, (1 - sr) / 2), (a, sr), ((a + 1) % 4, (1 - sr) / 2)]
    else:
        moves = [(a, 1.0)]
    out = []
    for b, prob in moves:
        r2, c2 = move_np(s // ncol, s % ncol, b, nrow, ncol, _STEPS)
        out.append((prob, r2 * ncol + c2))
    return out


class FrozenLake(Environment):
    """Cross a frozen lake from S to G without falling into a hole H.

    Identical dynamics to Gymnasium's ``FrozenLake-v1`` (tested against its transition
    table; ``success_rate`` is a float32 parameter, so the default 1/3 is 0.33333334): actions
    0=left, 1=down, 2=right, 3=up (Gymnasium's encoding); on slippery ice the agent
    moves in the intended direction with probability ``success_rate`` and in each
    perpendicular direction, ``(a - 1) % 4`` and ``(a + 1) % 4``, with
    ``(1 - success_rate) / 2``; moves are clipped at the edges. Entering G gives
    ``goal_reward`` (1), entering H ``hole_reward`` (0), anything else
    ``frozen_reward`` (0); G and H end the episode. One uniform per step.
    """

    name = "frozenlake"
    params_type = FrozenLakeParams
    action_glyphs = ("<", "v", ">", "^")
    n_uniforms = 1

    def __init__(
        self, map_name: str = "4x4", is_slippery: bool = True, desc: Sequence[str] | None = None
    ) -> None:
        if desc is None:
            if map_name not in MAPS:
                raise ValueError(f"unknown map_name {map_name!r}; known: {', '.join(MAPS)}")
            desc = MAPS[map_name]
        rows = [str(r) for r in desc]
        if not rows or any(len(r) != len(rows[0]) for r in rows):
            raise ValueError(f"desc must be equal-length strings, got {desc!r}")
        letters = "".join(rows)
        if set(letters) - set("SFHG"):
            raise ValueError(f"desc may only contain S, F, H, G, got {desc!r}")
        if letters.count("S") != 1 or "G" not in letters:
            raise ValueError(f"desc needs exactly one S and at least one G, got {desc!r}")
        self.desc = tuple(rows)
        self.is_slippery = bool(is_slippery)
        self.n_actions = 4
        self.grid_shape = (len(rows), len(rows[0]))
        self.n_states = len(letters)
        self.start_state = letters.index("S")
        self._letters = letters
        self._goal = np.array([c == "G" for c in letters])
        self._hole = np.array([c == "H" for c in letters])

    def validate_param(self, name: str, value: np.ndarray) -> None:
        if name == "success_rate":
            check_in_range("success_rate", value, 0.0, 1.0)
        else:
            check_finite_scalar(name, value)

    def transition(self, s, a, u, params):
        nrow, ncol = self.grid_shape
        s2 = lake_step(s, a, u, params.success_rate, self.is_slippery, nrow, ncol)
        # Terminal cells are absorbing.
        s2 = jnp.where(self.is_terminal(s, params), s, s2)
        return s2, jnp.zeros_like(s2)

    def _mask(self, s, mask: np.ndarray):
        hit = jnp.zeros(jnp.shape(s), bool)
        for i in np.flatnonzero(mask):
            hit = hit | (s == int(i))
        return hit

    def reward(self, s, a, s2, event, params):
        goal = self._mask(s2, self._goal)
        hole = self._mask(s2, self._hole)
        r = jnp.where(
            goal, params.goal_reward, jnp.where(hole, params.hole_reward, params.frozen_reward)
        )
        return jnp.where(self.is_terminal(s, params), 0.0, r).astype(jnp.float32)

    def is_terminal(self, s, params):
        return self._mask(s, self._goal | self._hole)

    def terminal_mask(self) -> np.ndarray:
        return self._goal | self._hole

    def outcomes(self, s, a, params):
        nrow, ncol = self.grid_shape
        rewards = {"G": params.goal_reward, "H": params.hole_reward}
        return [(prob, s2, float(rewards.get(self._letters[s2], params.frozen_reward)))
                for prob, s2 in lake_moves(s, a, params.success_rate, self.is_slippery,
                                           nrow, ncol)]

    def __repr__(self) -> str:
        return f"FrozenLake(desc={self.desc!r}, is_slippery={self.is_slippery})"
