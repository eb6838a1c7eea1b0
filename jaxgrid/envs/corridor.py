"""The short corridor with switched actions of Sutton & Barto (2018), Example 13.1, with
its exact model and the closed-form value of every policy that cannot tell its states
apart."""

from __future__ import annotations

import math
from typing import Any

import jax.numpy as jnp
import numpy as np

from jaxgrid.envs.base import Environment, params_dataclass
from jaxgrid.validation import check_finite_scalar, check_in_range

LEFT, RIGHT = 0, 1
#: The state whose actions are switched (the second from the left) and the goal.
SWITCHED, GOAL = 1, 3


@params_dataclass
class CorridorParams:
    """``step_reward``: the reward of every step, the one into the goal included (the
    book: -1)."""

    step_reward: Any = np.float32(-1.0)


class ShortCorridor(Environment):
    """Three non-terminal states in a row (0, 1, 2, from the left) and the goal (3) on the
    right; every episode starts in state 0. Actions 0 = left, 1 = right.

    In states 0 and 2 the actions do what they say (left in state 0 bumps into the wall
    and stays); in state 1 they are *switched*: right moves to state 0, left to state 2.
    Right in state 2 enters the goal. Every step, the one into the goal included, gives
    ``step_reward`` (-1), so an episode's total reward is minus its number of steps; the
    book takes no discount (``gamma = 1``).

    The example's point: under function approximation the agent sees the same features in
    every state, so its policy is one probability ``p`` of *right* everywhere. An
    epsilon-greedy policy (``p = epsilon / 2`` or ``1 - epsilon / 2``) is poor, while the
    best stochastic policy is much better. With ``gamma = 1`` and ``step_reward = r``
    the value of the start state is

        v(p) = r (4 - 2p) / (p (1 - p)),    0 < p < 1,

    (:meth:`start_value`; ``jaxgrid.solvers.policy_evaluation`` on :meth:`model` gives
    the same), which for ``r = -1`` is largest at ``p* = 2 - sqrt(2) ~ 0.586`` with
    ``v* = -(6 + 4 sqrt(2)) ~ -11.66`` (:data:`P_OPTIMAL`, :data:`V_OPTIMAL`; the book's
    dashed line at -11.6, "p ~ 0.59"). The dynamics are deterministic.
    """

    name = "short_corridor"
    params_type = CorridorParams
    action_glyphs = ("<", ">")

    def __init__(self) -> None:
        self.n_states = 4
        self.n_actions = 2
        self.start_state = 0

    def validate_param(self, name: str, value: np.ndarray) -> None:
        check_finite_scalar(name, value)

    def transition(self, s, a, u, params):
        forward = (a == RIGHT) != (s == SWITCHED)  # state 1 switches the actions
        s2 = jnp.where(forward, s + 1, jnp.maximum(s - 1, 0))
        s2 = jnp.where(self.is_terminal(s, params), s, s2)  # the goal absorbs
        return s2.astype(jnp.int32), jnp.zeros(jnp.shape(s2), jnp.int32)

    def reward(self, s, a, s2, event, params):
        r = jnp.broadcast_to(params.step_reward, jnp.shape(s2))
        return jnp.where(self.is_terminal(s, params), 0.0, r).astype(jnp.float32)

    def is_terminal(self, s, params):
        return jnp.asarray(s) == GOAL

    def terminal_mask(self) -> np.ndarray:
        return np.arange(self.n_states) == GOAL

    def outcomes(self, s, a, params):
        goes_right = (a == RIGHT) != (s == SWITCHED)
        s2 = s + 1 if goes_right else max(s - 1, 0)
        return [(1.0, s2, float(params.step_reward))]

    @staticmethod
    def start_value(p: float, step_reward: float = -1.0) -> float:
        """``v(p)`` of the start state under the policy that goes right with probability
        ``p`` in every state (``gamma = 1``; the class docstring's closed form)."""
        p = check_in_range("p", p, 0.0, 1.0, lo_open=True, hi_open=True)
        return float(step_reward) * (4.0 - 2.0 * p) / (p * (1.0 - p))

    def __repr__(self) -> str:
        return "ShortCorridor()"


#: The best probability of *right* for a policy blind to the state, ``2 - sqrt(2)``.
P_OPTIMAL = 2.0 - math.sqrt(2.0)
#: Its value of the start state with the book's reward -1, ``-(6 + 4 sqrt(2))``.
V_OPTIMAL = -(6.0 + 4.0 * math.sqrt(2.0))
