"""CliffWalking with the dynamics of Gymnasium's ``CliffWalking-v1`` (S&B 2018, Example 6.6)."""

from __future__ import annotations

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
)
from jaxgrid.validation import check_finite_scalar

FELL = 1  # transition event: the agent stepped into the cliff


@params_dataclass
class CliffParams:
    step_reward: Any = np.float32(-1.0)
    cliff_reward: Any = np.float32(-100.0)


class CliffWalking(GoalEnvironment):
    """4x12 grid, start (3, 0), goal (3, 11), cliff along row 3, columns 1..10.

    Identical dynamics to Gymnasium's ``CliffWalking-v1`` (tested against it): actions
    0=up, 1=right, 2=down, 3=left; moves clipped at the edges; stepping into the cliff
    gives ``cliff_reward`` (-100) and returns the agent to the start *without* ending the
    episode; every other step gives ``step_reward`` (-1), including the one that enters
    the goal, which ends the episode. With ``is_slippery=True`` the agent moves in the
    intended or either perpendicular direction with probability 1/3 each (Gymnasium's
    slippery variant); one uniform per step.
    """

    name = "cliffwalking"
    params_type = CliffParams
    action_glyphs = ARROWS
    n_events = 2  # 0, or FELL

    def __init__(self, is_slippery: bool = False) -> None:
        self.is_slippery = bool(is_slippery)
        self.n_uniforms = 1 if self.is_slippery else 0
        self.rows, self.cols = 4, 12
        self.grid_shape = (4, 12)
        self.n_states = 48
        self.n_actions = 4
        self.start_state = 3 * 12
        self.goal_state = 3 * 12 + 11

    def validate_param(self, name: str, value: np.ndarray) -> None:
        check_finite_scalar(name, value)

    def _is_cliff(self, row, col):
        return (row == 3) & (col >= 1) & (col <= 10)

    def transition(self, s, a, u, params):
        if self.is_slippery:
            k = jnp.minimum(jnp.floor(u[0] * 3.0).astype(jnp.int32), 2)
            a = (a + 3 + k) % 4  # (a - 1), a, (a + 1) with probability 1/3 each
        row, col = divmod_state(s, self.cols)
        r2, c2 = move(row, col, a, self.rows, self.cols)
        fell = self._is_cliff(r2, c2)
        s2 = jnp.where(fell, self.start_state, r2 * self.cols + c2)
        done = self.is_terminal(s, params)  # terminal states are absorbing
        return jnp.where(done, s, s2), jnp.where(done, 0, fell.astype(jnp.int32) * FELL)

    def reward(self, s, a, s2, event, params):
        r = jnp.where(event == FELL, params.cliff_reward, params.step_reward)
        return jnp.where(self.is_terminal(s, params), 0.0, r).astype(jnp.float32)

    def outcomes(self, s, a, params):
        moves = [(a - 1) % 4, a, (a + 1) % 4] if self.is_slippery else [a]
        out = []
        for b in moves:
            r2, c2 = move_np(s // 12, s % 12, b, 4, 12)
            if r2 == 3 and 1 <= c2 <= 10:
                out.append((1.0 / len(moves), self.start_state, float(params.cliff_reward)))
            else:
                out.append((1.0 / len(moves), r2 * 12 + c2, float(params.step_reward)))
        return out

    def __repr__(self) -> str:
        return f"CliffWalking(is_slippery={self.is_slippery})"
