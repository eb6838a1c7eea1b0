"""The random walk of Sutton & Barto (2018), Example 6.2 (5 states) and Figure 7.2 (19)."""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp
import numpy as np

from jaxgrid.envs.base import Environment, params_dataclass
from jaxgrid.validation import check_finite_scalar, check_int

LEFT, RIGHT = 0, 1


@params_dataclass
class WalkParams:
    """Rewards of the random walk: ``left_reward`` on stepping off the left end,
    ``right_reward`` off the right end, ``step_reward`` on every other step."""

    left_reward: Any = np.float32(0.0)
    right_reward: Any = np.float32(1.0)
    step_reward: Any = np.float32(0.0)


class RandomWalk(Environment):
    """A chain of ``n`` non-terminal states between two terminal ones.

    States ``0`` and ``n + 1`` are the terminal ends, ``1 .. n`` the chain (A .. E of
    Example 6.2 for ``n = 5``). Every episode starts in the middle, state
    ``(n + 1) // 2`` (C for ``n = 5``, the tenth of 19; the left of the two middle states
    when ``n`` is even). Action 0 moves left, 1 right, deterministically; the book's walk
    is the uniform policy over them (``jaxgrid.predict(..., policy="uniform")``).
    Stepping off the left end gives ``left_reward`` (0; -1 in Figure 7.2), off the right
    end ``right_reward`` (+1), every other step ``step_reward`` (0).

    Under the uniform policy with gamma = 1 and the default rewards, ``v(i) = i / (n + 1)``
    (Example 6.2: 1/6 .. 5/6); the exact model (:meth:`model`) gives that to the solvers.
    """

    name = "random_walk"
    params_type = WalkParams
    action_glyphs = ("<", ">")

    def __init__(self, n: int = 5) -> None:
        self.n = check_int("n", n, minimum=1)
        self.n_states = self.n + 2
        self.n_actions = 2
        self.start_state = (self.n + 1) // 2

    def validate_param(self, name: str, value: np.ndarray) -> None:
        check_finite_scalar(name, value)

    def transition(self, s, a, u, params):
        step = jnp.where(a == RIGHT, 1, -1).astype(jnp.int32)
        s2 = jnp.where(self.is_terminal(s, params), s, s + step)
        return s2, jnp.zeros_like(s2)

    def reward(self, s, a, s2, event, params):
        r = jnp.where(s2 == 0, params.left_reward,
                      jnp.where(s2 == self.n + 1, params.right_reward, params.step_reward))
        return jnp.where(self.is_terminal(s, params), 0.0, r).astype(jnp.float32)

    def is_terminal(self, s, params):
        return (s == 0) | (s == self.n + 1)

    def terminal_mask(self) -> np.ndarray:
        mask = np.zeros(self.n_states, bool)
        mask[[0, self.n + 1]] = True
        return mask

    def outcomes(self, s, a, params):
        s2 = s + (1 if a == RIGHT else -1)
        if s2 == 0:
            r = params.left_reward
        elif s2 == self.n + 1:
            r = params.right_reward
        else:
            r = params.step_reward
        return [(1.0, s2, float(r))]

    def __repr__(self) -> str:
        return f"RandomWalk(n={self.n})"
