"""The maximization-bias MDP of Sutton & Barto (2018), Example 6.7 (Figure 6.5), with its
exact model."""

from __future__ import annotations

import math
from typing import Any

import jax.numpy as jnp
import numpy as np
from jax.scipy.special import ndtri

from jaxgrid.envs.base import Environment, params_dataclass
from jaxgrid.validation import check_finite_scalar, check_int

#: The states: A (the start), B and the terminal state.
A, B, END = 0, 1, 2
#: A's actions; B's are 0 .. n_b_actions - 1.
LEFT, RIGHT = 0, 1
#: Most bits of a reward's quantile index (``(e + 1/2) / 2**23`` is exact in float32).
MAX_REWARD_BITS = 23
#: Fewest bits left for the quantile index (a 31-bit packed step, see the class docstring).
MIN_REWARD_BITS = 16


@params_dataclass
class MaximizationBiasParams:
    """``reward_mean`` and ``reward_sd``: the normal distribution of the reward of every
    action in B (the book: N(-0.1, 1))."""

    reward_mean: Any = np.float32(-0.1)
    reward_sd: Any = np.float32(1.0)


class MaximizationBias(Environment):
    """Example 6.7: A (0, the start) offers left (0) and right (1); right ends the episode
    with reward 0, left moves to B (1) with reward 0. B offers ``n_b_actions`` actions
    (the book: "many"; its reference code: 10), each ending the episode with a reward
    drawn from ``N(reward_mean, reward_sd)``. State 2 is terminal. An episode is one step
    (right) or two (left, then any action in B): its length tells which way A went.

    With ``gamma = 1`` every policy that goes left has value ``reward_mean`` (-0.1) in A,
    so right is optimal (``V*(A) = 0``, ``V*(B) = reward_mean``); an epsilon-greedy policy
    around the optimum goes left with probability ``epsilon / 2``.

    Action sets: ``n_actions = max(2, n_b_actions)`` and
    :meth:`available_actions` offers A's two actions in A and B's in B (every action in
    the terminal state), so :func:`jaxgrid.train` explores A as a two-action state. The
    sampler and the model define the padding actions as copies: in A every action but
    left acts as right, in B (``n_b_actions = 1``) action 1 acts as action 0.

    The reward is drawn by inversion from the step's one uniform ``u`` (24 bits): its
    top ``b`` bits give ``e = floor(u * 2**b)`` (the step's event code) and the reward is
    ``reward_mean + reward_sd * Phi^-1((e + 1/2) / 2**b)`` (float32,
    ``jax.scipy.special.ndtri``): the ``2**b`` midpoint quantiles of the normal, equally
    likely. ``b = min(23, 30 - ceil(log2 n_actions) - 2)`` bits (the event shares a 31-bit
    word with the action, an exploration flag and the next state in the step loop), 23
    for ``n_b_actions <= 16``: the distribution's mean is ``reward_mean`` (the quantiles
    are symmetric) and its sd is ``reward_sd`` within 1e-5 relative, truncated at 5.3 sd
    (``b = 23``). The model carries the expected reward, ``R(B, .) = reward_mean``.
    """

    name = "maximization_bias"
    params_type = MaximizationBiasParams
    n_uniforms = 1
    action_glyphs = ("<", ">")

    def __init__(self, n_b_actions: int = 10) -> None:
        self.n_b_actions = check_int("n_b_actions", n_b_actions, minimum=1)
        self.n_states = 3
        self.n_actions = max(2, self.n_b_actions)
        self.start_state = A
        bits = 30 - math.ceil(math.log2(self.n_actions)) - 2
        if bits < MIN_REWARD_BITS:
            raise ValueError(f"n_b_actions must be at most {2 ** (28 - MIN_REWARD_BITS)} (the "
                             f"reward needs {MIN_REWARD_BITS} bits of the step), got "
                             f"{n_b_actions}")
        self.reward_bits = min(MAX_REWARD_BITS, bits)
        self.n_events = 2**self.reward_bits

    def validate_param(self, name: str, value: np.ndarray) -> None:
        v = check_finite_scalar(name, value)
        if name == "reward_sd" and v < 0:
            raise ValueError(f"reward_sd must be >= 0, got {v}")

    def available_actions(self) -> np.ndarray:
        offered = np.ones((self.n_states, self.n_actions), bool)
        offered[A, 2:] = False
        offered[B, self.n_b_actions:] = False
        return offered

    def transition(self, s, a, u, params):
        s = jnp.asarray(s, jnp.int32)
        s2 = jnp.where(s == A, jnp.where(a == LEFT, B, END), END)
        s2 = jnp.where(s == END, END, s2)
        quantile = jnp.floor(u[0] * np.float32(self.n_events)).astype(jnp.int32)
        event = jnp.where(s == B, quantile, 0)
        return s2.astype(jnp.int32), event.astype(jnp.int32)

    def reward(self, s, a, s2, event, params):
        p = (event.astype(jnp.float32) + np.float32(0.5)) * np.float32(2.0**-self.reward_bits)
        r = params.reward_mean + params.reward_sd * ndtri(p)
        return jnp.where(jnp.asarray(s) == B, r, 0.0).astype(jnp.float32)

    def is_terminal(self, s, params):
        return jnp.asarray(s) == END

    def terminal_mask(self) -> np.ndarray:
        return np.array([False, False, True])

    def outcomes(self, s, a, params):
        if s == A:
            return [(1.0, B, 0.0)] if a == LEFT else [(1.0, END, 0.0)]
        return [(1.0, END, float(params.reward_mean))]

    def __repr__(self) -> str:
        return f"MaximizationBias(n_b_actions={self.n_b_actions})"
