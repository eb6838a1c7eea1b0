"""On-policy first-visit Monte Carlo control (Sutton & Barto 2018, Sec. 5.4).

An epsilon-greedy policy plays a whole episode; at its end, for every pair ``(s, a)``
visited, ``Q(s, a) += alpha * (G - Q(s, a))`` with ``G`` the discounted return from its
first visit (a constant step size instead of sample averages, so that old, worse returns
are forgotten). Returns of a truncated episode are the rewards seen.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import lax

from jaxgrid.learners.protocol import Action, Context, Episode, Learner
from jaxgrid.learners.registry import register


def init(ctx: Context) -> jax.Array:
    return ctx.q_table.from_lane_first(ctx.q0)


def act(ctx: Context, q: jax.Array, s, t, eps) -> Action:
    return Action(*ctx.epsilon_greedy(ctx.row(q, s), t, eps))


def end_episode(ctx: Context, q: jax.Array, ep: Episode) -> jax.Array:
    """A backward pass over the episode: the last write to a pair is its first visit."""
    qt, gamma = ctx.q_table, ctx.hp["gamma"]

    def back(c):
        k, G, target, hit = c
        k = k - 1
        live = k < ep.length
        G = jnp.where(live, gamma * G + ep.rewards[k], G)
        idx = ep.states[k] * ctx.n_actions + ep.actions[k]
        return k, G, qt.set(target, idx, G, live), qt.set(hit, idx, jnp.ones_like(live), live)

    start = (ep.max_length, jnp.zeros((ctx.n_lanes,), jnp.float32), qt.full(0.0, jnp.float32),
             qt.full(False, bool))
    _, _, target, hit = lax.while_loop(lambda c: c[0] > 0, back, start)
    return jnp.where(hit, qt.axpy(q, ctx.hp["alpha"], target - q), q)


LEARNER = register(Learner(
    name="mc_control", init=init, act=act, end_episode=end_episode,
    values=lambda ctx, q: ctx.q_table.to_lane_first(q), doc=__doc__))
