"""REINFORCE with a learned state-value baseline (Sutton & Barto 2018, Sec. 13.4).

A softmax policy (:mod:`jaxgrid.learners.policy_gradient`) plays a whole episode; at its
end, for ``t = 0 .. T-1`` in order: ``delta = G_t - V(s_t)``, ``V(s_t) += alpha_baseline *
delta``, ``theta[s_t] += alpha * delta * grad log pi(a_t|s_t)``. The book's ``I =
gamma^t`` factor is dropped (the usual practice); returns of a truncated episode are the
rewards seen.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from jaxgrid.learners.policy_gradient import TEMPERATURE, grad_log_pi
from jaxgrid.learners.protocol import Action, Context, Episode, Hyperparam, Learner, real
from jaxgrid.learners.registry import register

ALPHA_BASELINE = Hyperparam("alpha_baseline", 0.1, real(0.0, 1.0),
                            "the baseline's step size (default 0.1)")


class State(NamedTuple):
    theta: jax.Array  # float32, ctx.q_table: the policy's logits
    v: jax.Array  # float32, ctx.state_table: the baseline


def init(ctx: Context) -> State:
    return State(ctx.q_table.from_lane_first(ctx.q0), ctx.state_table.full(0.0, jnp.float32))


def act(ctx: Context, st: State, s, t, eps) -> Action:
    # materialised once, as in actor_critic.act (4x4 grid lane-first, AMD EPYC: 1.12x)
    logits = ctx.barrier(ctx.q_table.row(st.theta, s, ctx.n_actions))
    return Action(*ctx.softmax(logits, ctx.hp["temperature"], t))


def end_episode(ctx: Context, st: State, ep: Episode) -> State:
    qt, vt, A, gamma = ctx.q_table, ctx.state_table, ctx.n_actions, ctx.hp["gamma"]

    def back(c):  # the returns G_t, from the end
        k, G, out = c
        k = k - 1
        G = jnp.where(k < ep.length, gamma * G + ep.rewards[k], G)
        return k, G, out.at[k].set(G)

    start = (ep.max_length, jnp.zeros((ctx.n_lanes,), jnp.float32), jnp.zeros_like(ep.rewards))
    returns = lax.while_loop(lambda c: c[0] > 0, back, start)[2]

    def forward(c):
        k, v, theta = c
        s = ep.states[k]
        delta = jnp.where(k < ep.length, returns[k] - vt.get(v, s), 0.0)
        v = vt.add(v, s, ctx.hp["alpha_baseline"] * delta)
        g = grad_log_pi(ctx, qt.row(theta, s, A), ep.actions[k])
        return k + 1, v, qt.row_add(theta, s, (ctx.hp["alpha"] * delta)[:, None] * g, A)

    _, v, theta = lax.while_loop(lambda c: c[0] < ep.max_length, forward,
                                 (jnp.int32(0), st.v, st.theta))
    return State(theta, v)


LEARNER = register(Learner(
    name="reinforce", init=init, act=act, end_episode=end_episode,
    values=lambda ctx, st: ctx.q_table.to_lane_first(st.theta),
    uses_epsilon=False, hyperparams=(TEMPERATURE, ALPHA_BASELINE), doc=__doc__))
