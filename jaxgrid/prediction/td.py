"""Temporal-difference value learners: TD(0), n-step TD, TD(lambda), true online TD(lambda)
and the offline lambda-return algorithm (Sutton & Barto 2018, chapters 6, 7 and 12).

Each is an :class:`~jaxgrid.prediction.protocol.ValueLearner` whose ``update_episode``
replays the episode's transitions in time order; since the behaviour policy does not
depend on the values, that is exactly the online algorithm (the offline lambda-return
algorithm is offline by definition). Tables are tabular (one-hot features), so the
semi-gradient updates of chapter 12 touch the visited entry, or the traces.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from jax import lax

from jaxgrid.learners.protocol import Hyperparam, choice, integer, real
from jaxgrid.prediction.protocol import (
    Context,
    Episode,
    Step,
    ValueLearner,
    first_of,
    over_steps,
    replay,
    step_at,
    value_table,
)

Array = jax.Array
TRACES = ("accumulating", "replacing", "dutch")
_NEG0 = -0.0  # the additive identity that keeps every bit (x + -0.0 is x, -0.0 included)


def init_values(ctx: Context) -> Array:
    """``init`` of learners whose state is the value table: ``v_init``."""
    return ctx.v0


def td_target(r: Array, gamma: Array, v_next: Array) -> Array:
    """The one-step target ``R + gamma V(S')`` (``v_next`` already 0 at terminal states)."""
    return r + gamma * v_next


# --------------------------------------------------------------------------- TD(0)
def td0_step(ctx: Context, V: Array, st: Step, first: Array) -> Array:
    r"""Tabular TD(0) (section 6.1, eq. 6.2), one transition:

    .. math:: V(S_t) \leftarrow V(S_t) + \alpha\,[R_{t+1} + \gamma V(S_{t+1}) - V(S_t)].
    """
    del first
    alpha, gamma = ctx.hp["alpha"], ctx.hp["gamma"]
    delta = td_target(st.r, gamma, ctx.value(V, st.s2, st.boot)) - ctx.value(V, st.s)
    return ctx.table.add(V, st.s, ctx.barrier(jnp.where(st.live, alpha * delta, _NEG0)))


TD0 = ValueLearner("td0", init_values, replay(td0_step), value_table,
                   doc="TD(0), section 6.1", step=td0_step, bounded=True)


# --------------------------------------------------------------------------- n-step TD
def nstep_update(ctx: Context, V: Array, ep: Episode) -> Array:
    r"""n-step TD (section 7.1, the algorithm "n-step TD for estimating V"):

    .. math:: G_{\tau:h} = \sum_{i=\tau+1}^{h} \gamma^{i-\tau-1} R_i
              + \gamma^{h-\tau} V(S_h), \quad h = \min(\tau + n, T),

    ``V(S_tau) += alpha (G - V(S_tau))`` for ``tau = 0 .. T-1`` in order, each with the
    values the updates before it left (as the book's algorithm, which makes update
    ``tau`` at time ``tau + n - 1``). ``V(S_T)`` is 0 at a terminal state; a truncated
    episode bootstraps from the state it stopped in. ``n >= T`` gives the Monte Carlo
    target. The return is folded from its far end, ``G = R_{k+1} + gamma G``, so ``n = 1``
    computes exactly TD(0)'s target (the same numbers bit for bit).
    """
    alpha, gamma, n = ctx.hp["alpha"], ctx.hp["gamma"], ctx.hp["n"]
    T1 = ep.states.shape[0]

    def body(tau: Array, V: Array) -> Array:
        live = tau < ep.length
        k = jnp.minimum(n, ep.length - tau)  # rewards in the return (>= 1 where live)
        h = jnp.clip(tau + k, 0, T1 - 1)
        s_h = jnp.take_along_axis(ep.states, h[None], axis=0)[0]
        boot = (tau + k < ep.length) | ~ep.terminated
        g = ctx.value(V, s_h, boot)

        def fold(j: Array, g: Array) -> Array:
            i = jnp.maximum(jnp.max(jnp.where(live, k, 1)) - 1 - j, 0)  # k-1 .. 0
            r = lax.dynamic_index_in_dim(ep.rewards, jnp.minimum(tau + i, T1 - 2), 0, False)
            return jnp.where(i < k, td_target(r, gamma, g), g)

        g = lax.fori_loop(0, jnp.max(jnp.where(live, k, 1)), fold, g)
        s = lax.dynamic_index_in_dim(ep.states, tau, 0, False)
        step = ctx.barrier(jnp.where(live, alpha * (g - ctx.value(V, s)), _NEG0))
        return ctx.table.add(V, s, step)

    return over_steps(ep, body, V)


NSTEP = ValueLearner(
    "nstep", init_values, nstep_update, value_table,
    (Hyperparam("n", 1, integer(1), "n-step TD: the number of rewards before bootstrapping "
                "(n >= the episode's length: Monte Carlo)", dtype=jnp.int32),),
    doc="n-step TD, section 7.1", bounded=True)

LAM = Hyperparam("lam", 0.9, real(0.0, 1.0), "trace-decay parameter lambda in [0, 1]")


# --------------------------------------------------------------------------- TD(lambda)
def trace_step(ctx: Context, z: Array, s: Array, decay: Array, alpha: Array,
               old: Array) -> Array:
    r"""The eligibility trace after a visit to ``s`` (sections 12.2 and 12.5):

    * accumulating (eq. 12.5): :math:`z \leftarrow \gamma\lambda z + x(S_t)`;
    * replacing (section 12.7, tabular): :math:`z \leftarrow \gamma\lambda z`, then
      :math:`z(S_t) = 1`;
    * dutch (eq. 12.11): :math:`z \leftarrow \gamma\lambda z + (1 - \alpha\gamma\lambda
      z^\top x(S_t))\,x(S_t)`;

    with ``decay`` = gamma lambda and ``old`` = z(S_t) per lane.
    """
    tab = ctx.table
    z = tab.scale(z, decay)
    acc = jnp.ones_like(old)
    dutch = 1.0 - alpha * decay * old
    bump = jnp.where(ctx.is_choice("trace", "dutch"), dutch, acc)
    added = tab.add(z, s, bump)
    replaced = tab.set(z, s, acc)
    return tab.select(ctx.is_choice("trace", "replacing"), replaced, added)


def td_lambda_step(ctx: Context, state: tuple[Array, Array], st: Step,
                   first: Array) -> tuple[Array, Array]:
    r"""Tabular TD(lambda) with eligibility traces (section 12.2, the semi-gradient
    TD(lambda) box), one transition; traces start at 0 each episode (``first``):

    .. math:: \delta = R_{t+1} + \gamma V(S_{t+1}) - V(S_t), \qquad
              V \leftarrow V + \alpha\,\delta\,z

    after the trace update of :func:`trace_step` (``trace`` one of :data:`TRACES`).
    ``lam = 0`` is TD(0).
    """
    alpha, gamma, lam = ctx.hp["alpha"], ctx.hp["gamma"], ctx.hp["lam"]
    tab = ctx.table
    V, z = state
    z = tab.select(first, 0.0, z)
    delta = td_target(st.r, gamma, ctx.value(V, st.s2, st.boot)) - ctx.value(V, st.s)
    step, old = ctx.barrier((jnp.where(st.live, alpha * delta, 0.0), ctx.get(z, st.s)))
    z = tab.select(st.live, trace_step(ctx, z, st.s, gamma * lam, alpha, old), z)
    return tab.axpy(V, step, z), z


def _with_trace(ctx: Context) -> tuple[Array, Array]:
    return ctx.v0, ctx.table.full(0.0, jnp.float32)


_TRACE = Hyperparam("trace", "accumulating", choice(TRACES),
                    "TD(lambda): the eligibility trace (accumulating, replacing, dutch)",
                    choices=TRACES)
TD_LAMBDA = ValueLearner("td_lambda", _with_trace, replay(td_lambda_step), first_of,
                         (LAM, _TRACE), doc="TD(lambda), section 12.2", step=td_lambda_step)


# --------------------------------------------------------------------------- true online
def true_online_step(ctx: Context, state: tuple[Array, Array, Array], st: Step,
                     first: Array) -> tuple[Array, Array, Array]:
    r"""True online TD(lambda) (section 12.5, the box, tabular features ``x = x(S)``),
    one transition:

    .. math::
        \delta &= R + \gamma V(S') - V(S), \quad
        z \leftarrow \gamma\lambda z + (1 - \alpha\gamma\lambda z(S))\,x(S), \\
        w &\leftarrow w + \alpha(\delta + V(S) - V_{old})\,z - \alpha(V(S) - V_{old})\,x(S),
        \quad V_{old} \leftarrow V(S'),

    with ``V(S)``, ``V(S')`` read before the step's update, and ``z = 0``, ``V_old = 0``
    at an episode's start (``first``). At the end of every episode its values equal
    those of the online lambda-return algorithm (tested).
    """
    alpha, gamma, lam = ctx.hp["alpha"], ctx.hp["gamma"], ctx.hp["lam"]
    tab = ctx.table
    V, z, v_old = state
    z, v_old = tab.select(first, 0.0, z), jnp.where(first, 0.0, v_old)
    v, v2 = ctx.value(V, st.s), ctx.value(V, st.s2, st.boot)
    delta = td_target(st.r, gamma, v2) - v
    decay = gamma * lam
    a1 = jnp.where(st.live, alpha * (delta + v - v_old), 0.0)
    a2 = jnp.where(st.live, alpha * (v - v_old), _NEG0)
    bump = 1.0 - alpha * decay * ctx.get(z, st.s)
    a1, a2, bump, v2 = ctx.barrier((a1, a2, bump, v2))
    z_new = tab.add(tab.scale(z, decay), st.s, bump)
    V = tab.add(tab.axpy(V, a1, z_new), st.s, -a2)
    return V, tab.select(st.live, z_new, z), jnp.where(st.live, v2, v_old)


def _true_online_init(ctx: Context) -> tuple[Array, Array, Array]:
    return ctx.v0, ctx.table.full(0.0, jnp.float32), jnp.zeros((ctx.n_lanes,), jnp.float32)


TRUE_ONLINE = ValueLearner("true_online_td_lambda", _true_online_init,
                           replay(true_online_step), first_of, (LAM,),
                           doc="true online TD(lambda), section 12.5", step=true_online_step)


# --------------------------------------------------------------------------- offline
def lambda_returns(ctx: Context, V: Array, ep: Episode, lam: Array) -> Array:
    r"""float32 ``[T, B]``: the lambda-returns of an episode under the values ``V``
    (section 12.1, eq. 12.3, computed backwards):

    .. math:: G^\lambda_t = R_{t+1} + \gamma\,[(1-\lambda)\,V(S_{t+1})
              + \lambda\,G^\lambda_{t+1}], \qquad G^\lambda_T = V(S_T),

    with ``V`` 0 at a terminal state (a truncated episode bootstraps from its last
    state). ``lam = 1`` gives the Monte Carlo returns bit for bit on terminated episodes.
    """
    gamma = ctx.hp["gamma"]

    def body(t: Array, c: tuple[Array, Array]) -> tuple[Array, Array]:
        g, out = c
        st = step_at(ep, t)
        v2 = ctx.value(V, st.s2, st.boot)
        nxt = jnp.where(t + 1 == ep.length, v2, g)
        g = jnp.where(st.live, td_target(st.r, gamma, (1.0 - lam) * v2 + lam * nxt), g)
        return g, lax.dynamic_update_index_in_dim(out, g, t, 0)

    zeros = jnp.zeros((ctx.n_lanes,), jnp.float32)
    return over_steps(ep, body, (zeros, jnp.zeros_like(ep.rewards)), reverse=True)[1]


def apply_targets(ctx: Context, V: Array, ep: Episode, targets: Array,
                  first_visit: Array | None = None) -> Array:
    r"""``V(S_t) += alpha (G_t - V(S_t))`` for ``t = 0 .. T-1`` in time order (each update
    sees the ones before it), at every visit, or, in the lanes where ``first_visit``
    (bool ``[B]``) is True, at the first visit of each state in the episode only
    (section 5.1)."""
    alpha, tab = ctx.hp["alpha"], ctx.table

    def body(t: Array, c: tuple[Array, Array]) -> tuple[Array, Array]:
        V, seen = c
        s = lax.dynamic_index_in_dim(ep.states, t, 0, False)
        g = lax.dynamic_index_in_dim(targets, t, 0, False)
        do = t < ep.length
        if first_visit is not None:
            do = do & (~first_visit | (ctx.get(seen, s) == 0))
            seen = tab.set(seen, s, jnp.ones_like(g))
        return tab.add(V, s, ctx.barrier(jnp.where(do, alpha * (g - ctx.value(V, s)), _NEG0))), seen

    seen = tab.full(0.0, jnp.float32) if first_visit is not None else jnp.zeros((), jnp.float32)
    return over_steps(ep, body, (V, seen))[0]


def offline_lambda_update(ctx: Context, V: Array, ep: Episode) -> Array:
    r"""The offline lambda-return algorithm (section 12.1): no change during the episode;
    at its end ``V(S_t) += alpha (G^lambda_t - V(S_t))`` for ``t = 0 .. T-1`` in order,
    the lambda-returns computed with the values held during the episode
    (:func:`lambda_returns`). ``lam = 1`` is constant-alpha every-visit Monte Carlo.
    """
    return apply_targets(ctx, V, ep, lambda_returns(ctx, V, ep, ctx.hp["lam"]))


OFFLINE_LAMBDA = ValueLearner("offline_lambda_return", init_values, offline_lambda_update,
                              value_table, (LAM,), doc="offline lambda-return, section 12.1",
                              bounded=True)

LEARNERS: dict[str, Any] = {v.name: v for v in
                            (TD0, NSTEP, TD_LAMBDA, TRUE_ONLINE, OFFLINE_LAMBDA)}
