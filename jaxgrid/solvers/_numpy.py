"""The NumPy backend: the solvers in float64 NumPy on the host, batched by broadcasting.
Used for concrete inputs (the usual eager call). Each batch element follows exactly the
iteration it would alone: models that have converged are frozen while the others go on."""

from __future__ import annotations

from typing import Any

import numpy as np

from jaxgrid.solvers._checks import check_terminal_values
from jaxgrid.solvers._common import (
    CANDIDATE_RTOL,
    FINISH_ROUNDS,
    TIE_ULPS,
    candidates,
    chain_values,
    greedy,
    is_greedy,
    proper_layer,
    tolerance,
)

EPS64 = float(np.finfo(np.float64).eps)


def f64(x: Any) -> np.ndarray:
    return np.asarray(x, dtype=np.float64)


def host_model(P, R, terminal, gamma):
    return f64(P), f64(R), check_terminal_values(terminal), f64(gamma)


def matvec(M: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``M[..., i, j] v[..., j]`` summed over ``j``, batch axes broadcast."""
    return np.matmul(M, v[..., None])[..., 0]


def expect(P: np.ndarray, V: np.ndarray) -> np.ndarray:
    """``sum_s' P[..., s, a, s'] V[..., s']`` as ``[..., S, A]`` (one matrix product)."""
    S, A = P.shape[-3:-1]
    flat = P.reshape(P.shape[:-3] + (S * A, S))
    out = matvec(flat, V)
    return out.reshape(out.shape[:-1] + (S, A))


def backup(P, R, t, V, gamma):
    Vz = np.where(t, 0.0, V)
    Q = R + gamma[..., None, None] * expect(P, Vz)
    return np.where(t[..., None], 0.0, Q)


def backup_safe(P, R, t, V, gamma):
    """As ``backup`` but V may hold -inf: entries with P == 0 contribute exactly 0."""
    Vz = np.where(t, 0.0, V)
    neg = np.isneginf(Vz)
    contrib = expect(P, np.where(neg, 0.0, Vz))
    hits = np.any((P > 0) & neg[..., None, None, :], axis=-1)
    Q = R + gamma[..., None, None] * np.where(hits, -np.inf, contrib)
    return np.where(t[..., None], 0.0, Q)


def greedy_actions(Q: np.ndarray, eps: float = EPS64) -> np.ndarray:
    return greedy(np, Q, eps)


def policy_model(P, R, t, pi):
    """``P_pi[..., s, s']`` and ``R_pi[..., s]``, zero on terminal rows."""
    live = ~t
    P_pi = np.matmul(pi[..., :, None, :], P)[..., 0, :]
    P_pi = np.where(live[..., None], P_pi, 0.0)
    R_pi = np.where(live, np.sum(np.where(live[..., None], pi * R, 0.0), axis=-1), 0.0)
    return P_pi, R_pi


def reach(edges: np.ndarray, seed: np.ndarray) -> np.ndarray:
    """States with a path (along ``edges[..., s, s']``) into ``seed`` (seed included)."""
    r = seed
    while True:
        new = r | np.any(edges & r[..., None, :], axis=-1)
        if np.array_equal(new, r):
            return new
        r = new


def solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.linalg.solve(A, b[..., None])[..., 0]


def evaluate(P, R, t, pi, gamma):
    """Exact V^pi by a batched linear solve; NaN where undefined."""
    P_pi, R_pi = policy_model(P, R, t, pi)
    return chain_values(np, reach, solve, P_pi, R_pi, t, gamma)


def finite_evaluate(P, R, t, pi, gamma, horizon):
    P_pi, R_pi = policy_model(P, R, t, pi)
    H = np.asarray(horizon, np.int64)
    batch = np.broadcast_shapes(P_pi.shape[:-2], R_pi.shape[:-1], gamma.shape, H.shape)
    V = np.zeros(batch + R_pi.shape[-1:])
    live = ~t
    for k in range(int(H.max(initial=0))):
        Vn = np.where(live, R_pi + gamma[..., None] * matvec(P_pi, V), 0.0)
        V = np.where((k < H)[..., None], Vn, V)
    return V


def value_iteration(P, R, t, gamma, tol, max_iter):
    S, A = P.shape[-3:-1]
    batch = np.broadcast_shapes(P.shape[:-3], R.shape[:-2], t.shape[:-1], gamma.shape,
                                np.shape(max_iter))
    limit = np.broadcast_to(np.asarray(max_iter, np.int64), batch)
    # The sweep as few NumPy calls as possible (they dominate for small models): V is 0
    # on terminal states throughout, so the backup needs no masking of V, and rows of
    # terminal states (which may hold anything) are overwritten after the max.
    flat = P.reshape(P.shape[:-3] + (S * A, S))
    Rf = R.reshape(R.shape[:-2] + (S * A,))
    g = gamma[..., None]
    dead = np.broadcast_to(t, batch + (S,))
    V = np.zeros(batch + (S,))
    delta = np.full(batch, np.inf)
    tol_eff = np.full(batch, float(tol))
    active = limit > 0
    k = 0
    while active.any():
        Q = matvec(flat, V)
        Q *= g
        Q += Rf
        Vn = Q.reshape(batch + (S, A)).max(-1)
        Vn[dead] = 0.0
        d = np.abs(Vn - V).max(-1)
        te = tolerance(np, tol, EPS64, Vn)
        if active.all():
            V, delta, tol_eff = Vn, d, te
        else:  # converged models keep their values
            V = np.where(active[..., None], Vn, V)
            delta = np.where(active, d, delta)
            tol_eff = np.where(active, te, tol_eff)
        k += 1
        active = active & (delta >= tol_eff) & (k < limit)
    Q = backup(P, R, t, V, gamma)
    converged = delta < tol_eff
    V, Q, pol = exact_finish(P, R, t, gamma, V, Q, converged)
    return V, Q, pol, converged


def proper_policy(P, t, Q, rtol):
    """The first candidate action (``candidates``) at each state that keeps the policy
    proper, layer by layer from the terminal states (``proper_layer``); the greedy action
    where no candidate reaches a terminal state."""
    cand = candidates(np, Q, rtol)
    pol = greedy_actions(Q)
    done = np.broadcast_to(t, pol.shape)
    while True:
        new_done, pol = proper_layer(np, cand, P, done, pol)
        if np.array_equal(new_done, done):
            return pol
        done = new_done


def exact_finish(P, R, t, gamma, V, Q, converged):
    """Value iteration's answer replaced, where it has converged, by the exact values of
    an optimal policy (a linear solve), v_* to the solve's rounding instead of within
    ``gamma tol / (1 - gamma)`` of it.

    First the greedy policy of value iteration's ``Q``, kept where it is greedy for its
    own values (it then satisfies the Bellman optimality equation). Where it is not (a
    round-off tie of optimal actions broken the other way than the exact values break
    it, or at ``gamma = 1`` a tied action that never terminates, as in FrozenLake's
    corners), proper policy iteration: the proper policy among value iteration's
    near-optimal actions (``proper_policy``), evaluated exactly, then among the ties of
    its exact ``Q`` (a policy improvement step that keeps the policy proper), until it is
    greedy for its own values to round-off (``is_greedy``) and they are finite, at most
    ``FINISH_ROUNDS`` rounds. Its ``policy`` is then that one, an action tied with the
    maximum of ``Q`` that need not be the first. Elsewhere value iteration's own values
    and greedy policy stay."""
    pol = greedy_actions(Q)
    if not converged.any():
        return V, Q, pol
    eye = np.eye(P.shape[-2])
    Ve = evaluate(P, R, t, eye[pol], gamma)
    Qe = backup(P, R, t, np.nan_to_num(Ve), gamma)
    ok = converged & np.all(np.isfinite(Ve), -1) & np.all(greedy_actions(Qe) == pol, -1)
    V = np.where(ok[..., None], Ve, V)
    Qout = np.where(ok[..., None, None], Qe, Q)
    rest, Qc, rtol = converged & ~ok, Q, CANDIDATE_RTOL
    for _ in range(FINISH_ROUNDS):
        if not rest.any():
            break
        pp = proper_policy(P, t, Qc, rtol)
        Vp = evaluate(P, R, t, eye[pp], gamma)
        Qp = backup(P, R, t, np.nan_to_num(Vp), gamma)
        ok = rest & np.all(np.isfinite(Vp), -1) & is_greedy(np, Qp, pp, EPS64)
        V = np.where(ok[..., None], Vp, V)
        Qout = np.where(ok[..., None, None], Qp, Qout)
        pol = np.where(ok[..., None], pp, pol)
        rest, Qc, rtol = rest & ~ok, np.where(np.isfinite(Qp), Qp, Qc), TIE_ULPS * EPS64
    return V, Qout, pol


def policy_iteration(P, R, t, gamma, max_iter):
    S, A = P.shape[-3:-1]
    batch = np.broadcast_shapes(P.shape[:-3], R.shape[:-2], t.shape[:-1], gamma.shape,
                                np.shape(max_iter))
    limit = np.broadcast_to(np.asarray(max_iter, np.int64), batch)
    pol = np.broadcast_to(greedy_actions(np.where(t[..., None], 0.0, R)), batch + (S,))  # myopic
    V = np.zeros(batch + (S,))
    Q = np.zeros(batch + (S, A))
    stable = np.zeros(batch, bool)
    active = limit > 0
    eye = np.eye(A)
    k = 0
    while active.any():
        Vn = evaluate(P, R, t, eye[pol], gamma)
        # Undefined values (gamma = 1, the policy may never terminate) count as -inf
        # (stochastic-shortest-path convention), so that improvement moves away from them.
        Vn = np.where(np.isnan(Vn), -np.inf, Vn)
        Qn = backup_safe(P, R, t, Vn, gamma)
        new = greedy_actions(Qn)
        V = np.where(active[..., None], Vn, V)
        Q = np.where(active[..., None, None], Qn, Q)
        stable = np.where(active, np.all(new == pol, axis=-1), stable)
        pol = np.where(active[..., None], new, pol)
        k += 1
        active = active & ~stable & (k < limit)
    return V, Q, pol, stable


def finite_horizon(P, R, t, gamma, horizon):
    S, A = P.shape[-3:-1]
    H = np.asarray(horizon, np.int64)
    batch = np.broadcast_shapes(P.shape[:-3], R.shape[:-2], t.shape[:-1], gamma.shape, H.shape)
    V = np.zeros(batch + (S,))
    Q = np.zeros(batch + (S, A))
    for k in range(int(H.max(initial=0))):
        Qn = backup(P, R, t, V, gamma)
        step = (k < H)[..., None]
        V = np.where(step, np.where(t, 0.0, Qn.max(-1)), V)
        Q = np.where(step[..., None], Qn, Q)
    return V, Q, greedy_actions(Q)

