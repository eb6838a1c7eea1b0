"""What the two backends share, written once over an array namespace ``xp`` (``numpy`` or
``jax.numpy``): the greedy policy with its round-off ties, the floor of value iteration's
tolerance and the exact values of a policy's Markov chain (a linear solve).

These are elementwise operations and reductions that NumPy and XLA compute to the same
bits for the same dtype; what differs between the backends (loops, reachability, the
shape of the solve) is passed in.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

#: Actions within this many ulps (of ``max(1, |max_a Q|)``) of the maximum count as tied.
TIE_ULPS = 256
#: Value iteration's tolerance is at least this many ulps of ``max(1, |V|_inf)``.
TOL_ULPS = 4


def greedy(xp: Any, Q: Any, eps: float) -> Any:
    """First action within a round-off tolerance of ``max_a Q[..., s, a]`` (int32)."""
    qmax = Q.max(-1, keepdims=True)
    finite = xp.isfinite(qmax)
    scale = xp.where(finite, xp.maximum(1.0, xp.abs(xp.where(finite, qmax, 0.0))), 1.0)
    tied = Q + TIE_ULPS * eps * scale >= qmax
    return xp.argmax(tied, axis=-1).astype(xp.int32)


def tolerance(xp: Any, tol: Any, eps: float, V: Any) -> Any:
    """``tol`` floored at ``TOL_ULPS * eps * max(1, |V|_inf)`` (per model)."""
    return xp.maximum(tol, TOL_ULPS * eps * xp.maximum(1.0, xp.abs(V).max(-1)))


def chain_values(xp: Any, reach: Callable[[Any, Any], Any], solve: Callable[[Any, Any], Any],
                 P_pi: Any, R_pi: Any, terminal: Any, gamma: Any) -> Any:
    """Exact ``v`` of ``v = R_pi + gamma P_pi v`` on the non-terminal states (0 on terminal
    ones), NaN where undefined: with ``gamma = 1``, at states with a path into states
    from which termination is impossible (``I - P_pi`` is singular there).

    ``reach(edges, seed)`` gives the states with a path along ``edges`` into ``seed``;
    ``solve(A, b)`` solves ``A x = b`` for vectors ``b`` (batch axes leading).
    """
    S = P_pi.shape[-1]
    edges = (P_pi > 0) & ~terminal[..., None]
    batch = np.broadcast_shapes(edges.shape[:-2], terminal.shape[:-1])
    edges = xp.broadcast_to(edges, batch + (S, S))
    term = xp.broadcast_to(terminal, batch + (S,))
    stuck = ~term & ~reach(edges, term)
    undefined = reach(edges, stuck) & (gamma >= 1.0)[..., None]
    active = ~term & ~undefined
    M = xp.where(active[..., :, None] & active[..., None, :], P_pi, 0.0)
    system = xp.eye(S, dtype=P_pi.dtype) - gamma[..., None, None] * M
    V = solve(system, xp.where(active, R_pi, 0.0))
    V = xp.where(active, V, 0.0)
    return xp.where(undefined, xp.nan, V)


#: Actions within this fraction (of ``max(1, |max_a Q|)``) of value iteration's maximum
#: are the first candidates for the proper optimal policy (later rounds take the ties of
#: the exact values instead).
CANDIDATE_RTOL = 1e-6
#: Rounds of proper policy iteration that may finish value iteration (two or three in
#: practice: its first candidates are nearly optimal).
FINISH_ROUNDS = 8


def is_greedy(xp: Any, Q: Any, pol: Any, eps: float) -> Any:
    """Whether ``pol[..., s]`` is tied with ``max_a Q[..., s, a]`` (as in ``greedy``) on
    every state: the Bellman optimality equation, to round-off, for ``Q = q_pi``."""
    qmax = Q.max(-1)
    chosen = xp.take_along_axis(Q, pol[..., None].astype(xp.int32), axis=-1)[..., 0]
    scale = xp.maximum(1.0, xp.abs(qmax))
    return xp.all(chosen + TIE_ULPS * eps * scale >= qmax, axis=-1)


def proper_layer(xp: Any, candidate: Any, P: Any, done: Any, pol: Any) -> tuple[Any, Any]:
    """One layer of the proper optimal policy: states not yet ``done`` with a candidate
    action that may move into a ``done`` state take the candidate most likely to (the
    first of equals) and are done.

    From ``done = terminal``, layer after layer, every state that can reach a terminal
    state through candidate actions gets one that moves closer with positive
    probability, so the policy terminates with probability 1 from there (a proper policy,
    Bertsekas & Tsitsiklis 1996, section 2.1); the most likely move keeps its expected
    time to termination, and the condition of its linear solve at ``gamma = 1``, small."""
    into = xp.where(candidate, xp.sum(xp.where(done[..., None, None, :], P, 0.0), -1), 0.0)
    new = ~done & xp.any(into > 0, axis=-1)
    pol = xp.where(new, xp.argmax(into, axis=-1).astype(xp.int32), pol)
    return done | new, pol


def candidates(xp: Any, Q: Any, rtol: Any) -> Any:
    """Actions within ``rtol * max(1, |max_a Q|)`` of ``max_a Q``."""
    qmax = Q.max(-1, keepdims=True)
    return qmax - rtol * xp.maximum(1.0, xp.abs(qmax)) <= Q
