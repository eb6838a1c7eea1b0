"""The one-state MDP of Sutton & Barto (2018), Example 5.5 (infinite variance of ordinary
importance sampling), with its exact model."""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp
import numpy as np

from jaxgrid.envs.base import Environment, params_dataclass
from jaxgrid.validation import check_finite_scalar, check_in_range

LEFT, RIGHT = 0, 1
#: The one non-terminal state and the terminal state.
STATE, END = 0, 1


@params_dataclass
class OneStateParams:
    """``p_stay``: probability that *left* returns to the state (the book: 0.9);
    ``left_reward``: the reward of *left* ending the episode (the book: +1)."""

    p_stay: Any = np.float32(0.9)
    left_reward: Any = np.float32(1.0)


class OneStateMDP(Environment):
    """One non-terminal state (0) and a terminal state (1); actions 0 = left, 1 = right.

    *Right* ends the episode with reward 0. *Left* returns to the state with probability
    ``p_stay`` (0.9) and reward 0, else it ends the episode with reward ``left_reward``
    (+1). The book takes no discount (``gamma = 1``). A policy that goes left with
    probability ``p`` has, with ``gamma = 1``,

        v(s) = p (1 - p_stay) r_left / (1 - p p_stay),

    finite unless ``p = 1`` and ``p_stay = 1``; the target policy of Example 5.5 (always
    left) has ``v = 1``. Under the book's behaviour policy (each action with probability
    1/2) the ordinary importance-sampling estimate of that value has infinite variance.
    The sampled step draws one uniform: left stays where it is below ``p_stay`` (float32).
    """

    name = "one_state"
    params_type = OneStateParams
    n_uniforms = 1
    action_glyphs = ("<", ">")

    def __init__(self) -> None:
        self.n_states = 2
        self.n_actions = 2
        self.start_state = STATE

    def validate_param(self, name: str, value: np.ndarray) -> None:
        if name == "p_stay":
            check_in_range("p_stay", value, 0.0, 1.0)
        else:
            check_finite_scalar(name, value)

    def transition(self, s, a, u, params):
        stay = (a == LEFT) & (u[0] < params.p_stay)
        s2 = jnp.where(stay, STATE, END)
        s2 = jnp.where(self.is_terminal(s, params), s, s2)  # the terminal state absorbs
        return s2.astype(jnp.int32), jnp.zeros(jnp.shape(s2), jnp.int32)

    def reward(self, s, a, s2, event, params):
        r = jnp.where((a == LEFT) & (s2 == END), params.left_reward, 0.0)
        return jnp.where(self.is_terminal(s, params), 0.0, r).astype(jnp.float32)

    def is_terminal(self, s, params):
        return jnp.asarray(s) == END

    def terminal_mask(self) -> np.ndarray:
        return np.array([False, True])

    def outcomes(self, s, a, params):
        if a == RIGHT:
            return [(1.0, END, 0.0)]
        p = float(params.p_stay)
        return [(p, STATE, 0.0), (1.0 - p, END, float(params.left_reward))]

    def __repr__(self) -> str:
        return "OneStateMDP()"
