"""Finite MDPs given as arrays, and the tutorial's 3-state safe/risky MDP."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from jaxgrid.envs.base import Environment, TabularModel
from jaxgrid.validation import check_int


def check_model_arrays(P: np.ndarray, R: np.ndarray, terminal: np.ndarray) -> None:
    """Validate ``P[s, a, s']``, ``R[s, a]`` and ``terminal[s]`` (host-side, before compiling)."""
    if P.ndim != 3 or P.shape[0] != P.shape[2]:
        raise ValueError(f"P must have shape [S, A, S], got shape {P.shape}")
    S, A = P.shape[:2]
    if R.shape != (S, A):
        raise ValueError(f"R must have shape [S, A] = {(S, A)} to match P, got shape {R.shape}")
    if terminal.shape != (S,):
        raise ValueError(f"terminal must have shape [S] = {(S,)}, got shape {terminal.shape}")
    if not np.all(np.isfinite(P)):
        raise ValueError("P must be finite; it contains NaN or inf")
    if np.any(P < 0):
        s, a, t = np.argwhere(P < 0)[0]
        raise ValueError(f"P must be non-negative, got P[{s}, {a}, {t}] = {P[s, a, t]}")
    sums = P.sum(axis=-1)
    bad = np.argwhere(np.abs(sums - 1.0) > 1e-6)
    if len(bad):
        s, a = bad[0]
        raise ValueError(
            f"each row P[s, a, :] must sum to 1, got sum {sums[s, a]:.6g} at s={s}, a={a}"
        )
    if not np.all(np.isfinite(R)):
        s, a = np.argwhere(~np.isfinite(R))[0]
        raise ValueError(f"R must be finite, got R[{s}, {a}] = {R[s, a]}")


class TabularMDP(Environment):
    """A user-supplied finite MDP: ``P[s, a, s']``, ``R[s, a]``, ``terminal[s]``, ``start``.

    Rewards are deterministic, ``R[s, a]`` on every transition out of ``s`` under ``a``
    (the form of the tutorial's ExplicitMDP). Terminal states end the episode and are
    absorbing. Sampling uses one uniform per step and the cumulative row of ``P``
    (inverse-CDF), with probabilities rounded to float32; outcomes of probability 0 are
    never drawn. The arrays are structure (baked into the compiled step); sweep
    different MDPs by constructing several environments.
    """

    name = "tabular"
    n_uniforms = 1

    def __init__(self, P, R, terminal=None, start: int = 0, action_glyphs=None) -> None:
        P = np.asarray(P, dtype=np.float64)
        R = np.asarray(R, dtype=np.float64)
        terminal = (
            np.zeros(P.shape[0] if P.ndim else 0, bool)
            if terminal is None
            else np.asarray(terminal, dtype=bool)
        )
        check_model_arrays(P, R, terminal)
        S, A = P.shape[:2]
        self.start_state = check_int("start", start, minimum=0)
        if self.start_state >= S:
            raise ValueError(f"start must be a state index in [0, {S - 1}], got {start}")
        if terminal[self.start_state]:
            raise ValueError(f"start state {start} is terminal; episodes would be empty")
        self.P, self.R, self.terminal = P, R, terminal
        self.n_states, self.n_actions = S, A
        self.action_glyphs = (
            tuple(action_glyphs) if action_glyphs else tuple(str(a) for a in range(A))
        )
        cdf = np.cumsum(P, axis=-1)
        # Outcomes past the last non-zero probability can never be drawn.
        for s in range(S):
            for a in range(A):
                last = np.flatnonzero(P[s, a] > 0)[-1]
                cdf[s, a, last:] = 1.0
        self._cdf = cdf.astype(np.float32)

    def transition(self, s, a, u, params):
        S, A = self.n_states, self.n_actions
        s2 = jnp.zeros(jnp.shape(s), jnp.int32)
        for si in range(S):
            for ai in range(A):
                if self.terminal[si]:
                    draw = jnp.int32(si)
                else:
                    draw = jnp.zeros(jnp.shape(u[0]), jnp.int32)
                    for k in range(S - 1):
                        draw = draw + (u[0] >= self._cdf[si, ai, k]).astype(jnp.int32)
                s2 = jnp.where((s == si) & (a == ai), draw, s2)
        return s2, jnp.zeros_like(s2)

    def reward(self, s, a, s2, event, params):
        r = jnp.zeros(jnp.shape(s), jnp.float32)
        for si in range(self.n_states):
            for ai in range(self.n_actions):
                if self.R[si, ai] != 0.0 and not self.terminal[si]:
                    r = jnp.where((s == si) & (a == ai), jnp.float32(self.R[si, ai]), r)
        return r

    def is_terminal(self, s, params):
        hit = jnp.zeros(jnp.shape(s), bool)
        for i in np.flatnonzero(self.terminal):
            hit = hit | (s == int(i))
        return hit

    def model(self, params=None) -> TabularModel:
        P = self.P.copy()
        R = self.R.copy()
        for s in np.flatnonzero(self.terminal):
            P[s] = 0.0
            P[s, :, s] = 1.0
            R[s] = 0.0
        return TabularModel(P=P, R=R, terminal=self.terminal.copy(), start=self.start_state)

    def structure_key(self) -> tuple:
        arrays = (self.P.tobytes(), self.R.tobytes(), self.terminal.tobytes())
        return (type(self), self.P.shape, arrays, self.start_state)

    def __repr__(self) -> str:
        return f"TabularMDP(n_states={self.n_states}, n_actions={self.n_actions})"


class ExplicitMDP(TabularMDP):
    """The tutorial's 3-state MDP: 0 start, 1 intermediate, 2 goal (terminal).

    Action 0 "safe": 0 -> 1 (reward 1), 1 -> 2 (reward 2). Action 1 "risky": from 0,
    reward 5 and the goal with probability 0.7, else back to 0; from 1, reward 10 and the
    goal with probability 0.5, else back to 0. The tutorial discounts with gamma = 0.9
    and simulates at most 20 steps; pass those to the trainer or the solvers.
    """

    name = "explicit"
    SAFE, RISKY = 0, 1

    def __init__(self) -> None:
        P = np.zeros((3, 2, 3))
        P[0, 0, 1] = 1.0
        P[0, 1, 2], P[0, 1, 0] = 0.7, 0.3
        P[1, 0, 2] = 1.0
        P[1, 1, 2], P[1, 1, 0] = 0.5, 0.5
        P[2, :, 2] = 1.0
        R = np.array([[1.0, 5.0], [2.0, 10.0], [0.0, 0.0]])
        super().__init__(P, R, terminal=[False, False, True], start=0, action_glyphs=("S", "R"))

    def __repr__(self) -> str:
        return "ExplicitMDP()"
