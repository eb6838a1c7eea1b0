"""The JAX backend: the solvers for one model as JAX code, lifted over batch axes with
``jnp.vectorize`` and jitted. Used for traced inputs (inside ``jit`` / ``vmap``), in the
dtype of the trace (float32 unless x64 is on)."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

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

Array = jax.Array
#: What the solvers return: NumPy arrays on concrete inputs, JAX arrays when traced.
Out = np.ndarray | Array


def _float_dtype() -> Any:
    """float64 if jax x64 is enabled, else float32."""
    return jnp.float64 if jax.config.jax_enable_x64 else jnp.float32


def _eps(dtype: Any) -> float:
    return float(jnp.finfo(dtype).eps)



def as_float(x: Any) -> Array:
    return jnp.asarray(x, dtype=_float_dtype())


def as_bool(x: Any) -> Array:
    return jnp.asarray(x).astype(bool)


def _backup(P: Array, R: Array, terminal: Array, V: Array, gamma: Array) -> Array:
    """Q(s, a) = R(s, a) + gamma * sum_s' P(s, a, s') V(s'), 0 on terminal s."""
    V = jnp.where(terminal, 0.0, V)
    Q = R + gamma * jnp.einsum("sat,t->sa", P, V)
    return jnp.where(terminal[:, None], 0.0, Q)


def _backup_safe(P: Array, R: Array, terminal: Array, V: Array, gamma: Array) -> Array:
    """As ``_backup`` but V may hold -inf: entries with P == 0 contribute exactly 0."""
    V = jnp.where(terminal, 0.0, V)
    contrib = jnp.where(P > 0, P * V[None, None, :], 0.0).sum(-1)
    Q = R + gamma * contrib
    return jnp.where(terminal[:, None], 0.0, Q)


def _greedy_core(Q: Array) -> Array:
    """First action within a round-off tolerance of max_a Q(s, a)."""
    return greedy(jnp, Q, _eps(Q.dtype))


def _fixed_point_reach(edges: Array, seed: Array) -> Array:
    """States with a path (along ``edges[s, s']``) into ``seed`` (seed included)."""

    def body(c):
        r, _ = c
        new = r | jnp.any(edges & r[None, :], axis=1)
        return new, jnp.any(new != r)

    r, _ = lax.while_loop(lambda c: c[1], body, (seed, jnp.array(True)))
    return r


def _policy_model(P: Array, R: Array, terminal: Array, pi: Array) -> tuple[Array, Array]:
    """``P_pi[s, s']`` and ``R_pi[s]``, zero on terminal rows."""
    nonterm = ~terminal
    P_pi = jnp.where(nonterm[:, None], jnp.einsum("sa,sat->st", pi, P), 0.0)
    R_pi = jnp.where(nonterm, jnp.sum(pi * R, axis=-1), 0.0)
    return P_pi, R_pi


def _evaluate_core(P: Array, R: Array, terminal: Array, pi: Array, gamma: Array) -> Array:
    """Exact V^pi by a linear solve; NaN where undefined (gamma = 1, may loop forever)."""
    P_pi, R_pi = _policy_model(P, R, terminal, pi)
    return chain_values(jnp, _fixed_point_reach, jnp.linalg.solve, P_pi, R_pi, terminal,
                        gamma)


def _finite_eval_core(
    P: Array, R: Array, terminal: Array, pi: Array, gamma: Array, horizon: Array
) -> Array:
    nonterm = ~terminal
    P_pi, R_pi = _policy_model(P, R, terminal, pi)

    def body(_, V):
        return jnp.where(nonterm, R_pi + gamma * (P_pi @ V), 0.0)

    return lax.fori_loop(0, horizon, body, jnp.zeros_like(R_pi))


def _value_iteration_core(P, R, terminal, gamma, tol, max_iter):
    eps = _eps(P.dtype)

    def cond(c):
        k, _, delta, tol_eff = c
        return (k < max_iter) & (delta >= tol_eff)

    def body(c):
        k, V, _, _ = c
        Vn = _backup(P, R, terminal, V, gamma).max(-1)
        Vn = jnp.where(terminal, 0.0, Vn)
        delta = jnp.max(jnp.abs(Vn - V))
        tol_eff = tolerance(jnp, tol, eps, Vn)
        return k + 1, Vn, delta, tol_eff

    V0 = jnp.zeros(P.shape[0], P.dtype)
    inf = jnp.array(jnp.inf, P.dtype)
    k, V, delta, tol_eff = lax.while_loop(cond, body, (jnp.int32(0), V0, inf, tol))
    Q = _backup(P, R, terminal, V, gamma)
    V, Q, pol = _exact_finish(P, R, terminal, gamma, V, Q, delta < tol_eff)
    return V, Q, pol, delta < tol_eff


def _proper_policy(P, terminal, Q, rtol):
    """As ``_numpy.proper_policy``, for one model."""
    cand = candidates(jnp, Q, rtol)

    def body(c):
        done, pol, _ = c
        new_done, pol = proper_layer(jnp, cand, P, done, pol)
        return new_done, pol, jnp.any(new_done != done)

    init = (terminal, _greedy_core(Q), jnp.array(True))
    return lax.while_loop(lambda c: c[2], body, init)[1]


def _exact_finish(P, R, terminal, gamma, V, Q, converged):
    """As ``_numpy.exact_finish`` (which documents it), for one model."""
    A, eps = P.shape[1], _eps(P.dtype)

    def exact(pol):
        Ve = _evaluate_core(P, R, terminal, jax.nn.one_hot(pol, A, dtype=P.dtype), gamma)
        return Ve, _backup(P, R, terminal, jnp.nan_to_num(Ve), gamma)

    pol = _greedy_core(Q)
    Ve, Qe = exact(pol)
    ok = converged & jnp.all(jnp.isfinite(Ve)) & jnp.all(_greedy_core(Qe) == pol)

    def cond(c):
        k, done = c[0], c[1]
        return (k < FINISH_ROUNDS) & ~done

    def body(c):
        k, _, V, Qout, pol, Qc, rtol = c
        pp = _proper_policy(P, terminal, Qc, rtol)
        Vp, Qp = exact(pp)
        ok = jnp.all(jnp.isfinite(Vp)) & is_greedy(jnp, Qp, pp, eps)
        Qc = jnp.where(jnp.isfinite(Qp), Qp, Qc)
        return (k + 1, ok, jnp.where(ok, Vp, V), jnp.where(ok, Qp, Qout),
                jnp.where(ok, pp, pol), Qc, jnp.asarray(TIE_ULPS * eps, P.dtype))

    init = (jnp.int32(0), ok | ~converged, jnp.where(ok, Ve, V), jnp.where(ok, Qe, Q), pol, Q,
            jnp.asarray(CANDIDATE_RTOL, P.dtype))
    _, _, V, Q, pol, _, _ = lax.while_loop(cond, body, init)
    return V, Q, pol


def _policy_iteration_core(P, R, terminal, gamma, max_iter):
    A = P.shape[1]

    def evaluate(pol):
        V = _evaluate_core(P, R, terminal, jax.nn.one_hot(pol, A, dtype=P.dtype), gamma)
        # Undefined values (gamma = 1, policy may never terminate) are treated as -inf
        # (stochastic-shortest-path convention) so that improvement moves away from them.
        V = jnp.where(jnp.isnan(V), -jnp.inf, V)
        return V, _backup_safe(P, R, terminal, V, gamma)

    def cond(c):
        k, _, _, _, stable = c
        return (k < max_iter) & ~stable

    def body(c):
        k, pol, _, _, _ = c
        V, Q = evaluate(pol)
        new = _greedy_core(Q)
        return k + 1, new, V, Q, jnp.all(new == pol)

    pol0 = _greedy_core(jnp.where(terminal[:, None], 0.0, R))  # myopic start
    V0 = jnp.zeros(P.shape[0], P.dtype)
    init = (jnp.int32(0), pol0, V0, jnp.zeros_like(R), jnp.array(False))
    _, pol, V, Q, stable = lax.while_loop(cond, body, init)
    return V, Q, pol, stable


def _finite_horizon_core(P, R, terminal, gamma, horizon):
    def body(_, c):
        V, _ = c
        Q = _backup(P, R, terminal, V, gamma)
        return jnp.where(terminal, 0.0, Q.max(-1)), Q

    V0 = jnp.zeros(P.shape[0], P.dtype)
    V, Q = lax.fori_loop(0, horizon, body, (V0, jnp.zeros_like(R)))
    return V, Q, _greedy_core(Q)


_MODEL = "(s,a,t),(s,a),(s)"

evaluate = jax.jit(jnp.vectorize(_evaluate_core, signature=_MODEL + ",(s,a),()->(s)"))
finite_evaluate = jax.jit(jnp.vectorize(_finite_eval_core, signature=_MODEL + ",(s,a),(),()->(s)"))
backup = jax.jit(jnp.vectorize(_backup, signature=_MODEL + ",(s),()->(s,a)"))
greedy_actions = jax.jit(jnp.vectorize(_greedy_core, signature="(s,a)->(s)"))
value_iteration = jax.jit(
    jnp.vectorize(
        _value_iteration_core,
        signature=_MODEL + ",(),(),()->(s),(s,a),(s),()",
    )
)
policy_iteration = jax.jit(
    jnp.vectorize(_policy_iteration_core, signature=_MODEL + ",(),()->(s),(s,a),(s),()")
)
finite_horizon = jax.jit(
    jnp.vectorize(_finite_horizon_core, signature=_MODEL + ",(),()->(s),(s,a),(s)")
)


def model_arrays(P, R, terminal, gamma):
    return as_float(P), as_float(R), as_bool(terminal), as_float(gamma)
