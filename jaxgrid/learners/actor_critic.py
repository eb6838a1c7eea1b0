"""One-step actor-critic (Sutton & Barto 2018, Sec. 13.5), a softmax policy and a critic.

``delta = r + gamma * (1 - terminated) * V(s') - V(s)``; ``V(s) += alpha_critic * delta``;
``theta[s] += alpha * delta * (onehot(a) - pi(s)) / temperature``, with the policy of
:mod:`jaxgrid.learners.policy_gradient`. The book's ``I = gamma^t`` factor is dropped (the
usual practice; with gamma near 1 and short episodes it changes little); truncation at
``max_steps`` is not a terminal state.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxgrid.learners.policy_gradient import TEMPERATURE, grad_log_pi
from jaxgrid.learners.protocol import Action, Context, Hyperparam, Learner, Transition, real
from jaxgrid.learners.registry import register

ALPHA_CRITIC = Hyperparam("alpha_critic", 0.1, real(0.0, 1.0, lo_open=True),
                          "the critic's step size (default 0.1)")


class State(NamedTuple):
    theta: jax.Array  # float32, ctx.q_table: the policy's logits
    v: jax.Array  # float32, ctx.state_table: the critic's state values


def init(ctx: Context) -> State:
    return State(ctx.q_table.from_lane_first(ctx.q0), ctx.state_table.full(0.0, jnp.float32))


def act(ctx: Context, st: State, s, t, eps) -> Action:
    # materialised once: the softmax reads each logit several times, and XLA would redo
    # a small table's row selects for each (4x4 grid, 10^4 seeds, AMD EPYC, Zen 3: 1.7x
    # with the table lane-minor and read by selects, 0.9x with it lane-first)
    logits = ctx.barrier(ctx.q_table.row(st.theta, s, ctx.n_actions))
    return Action(*ctx.softmax(logits, ctx.hp["temperature"], t))


def evaluate(ctx: Context, st: State, tr: Transition) -> jax.Array:
    v = ctx.state_table
    return jnp.where(tr.learn, tr.r + tr.discount * v.get(st.v, tr.s2) - v.get(st.v, tr.s), 0.0)


def apply(ctx: Context, st: State, tr: Transition, delta: jax.Array) -> State:
    v = ctx.state_table.add(st.v, tr.s, ctx.hp["alpha_critic"] * delta)
    step = ctx.hp["alpha"] * delta
    g = grad_log_pi(ctx, ctx.q_table.row(st.theta, tr.s, ctx.n_actions), tr.a)
    return State(ctx.q_table.row_add(st.theta, tr.s, step[:, None] * g, ctx.n_actions), v)


LEARNER = register(Learner(
    name="actor_critic", init=init, act=act, evaluate=evaluate, apply=apply,
    values=lambda ctx, st: ctx.q_table.to_lane_first(st.theta),
    uses_epsilon=False, hyperparams=(TEMPERATURE, ALPHA_CRITIC), doc=__doc__))
