"""SARSA(lambda) (Sutton & Barto 2018, Sec. 12.7), written on the public protocol.

Each step: ``E(s, a) += 1`` (``trace="accumulating"``) or ``E(s, a) = 1``
(``"replacing"``), ``Q += alpha * delta * E`` with SARSA's ``delta`` (the next action
chosen epsilon-greedily from ``Q(s', .)`` before the update), then ``E *= gamma * lam``;
traces are 0 at the start of every episode, whose first action is chosen from the
updated table. ``lam=0`` is SARSA.
"""

from typing import NamedTuple

import jax.numpy as jnp

from jaxgrid import rng
from jaxgrid.learners import td, traces
from jaxgrid.learners.protocol import Action, StepLearner
from jaxgrid.learners.q_lambda import LAM, TRACE
from jaxgrid.learners.registry import register


class State(NamedTuple):
    q: jnp.ndarray  # Q-table (ctx.q_table layout)
    e: jnp.ndarray  # eligibility traces (ctx.q_table layout)
    row: jnp.ndarray  # [B, A]: Q(s, .) of the current state
    a: jnp.ndarray  # [B]: the action taken next, and whether it explores
    explore: jnp.ndarray


def init(ctx):
    q = ctx.q_table.from_lane_first(ctx.q0)
    row = ctx.start_row(q, ctx.s0)
    return State(q, ctx.q_table.full(0.0, jnp.float32), row,
                 *ctx.epsilon_greedy(row, jnp.uint32(0), ctx.eps0))


def evaluate(ctx, st, tr):
    q_next = ctx.barrier(ctx.row(st.q, tr.s2))
    w = ctx.word(tr.t + 1, rng.AGENT)  # the next step's policy draw, shared with apply
    a2, explore2 = ctx.epsilon_greedy(q_next, tr.t + 1, tr.eps, w)
    delta = td.sarsa(st.row, tr.a, tr.r, tr.discount, q_next, a2)
    return jnp.where(tr.learn, delta, 0.0), a2, explore2, w


def apply(ctx, st, tr, ev):
    delta, a2, explore2, w = ev
    q, e = traces.update(
        ctx.q_table, st.q, st.e, tr.s * ctx.n_actions + tr.a, ctx.hp["alpha"] * delta,
        replacing=ctx.is_choice("trace", "replacing"), learn=tr.learn,
        factor=jnp.where(tr.done, 0.0, ctx.hp["gamma"] * ctx.hp["lam"]))
    row = ctx.row(q, tr.s_next)
    a0, explore0 = ctx.epsilon_greedy(row, tr.t + 1, tr.eps_next, w)
    return State(q, e, row, jnp.where(tr.done, a0, a2), jnp.where(tr.done, explore0, explore2))


LEARNER = register(StepLearner(
    "sarsa_lambda", init, act=lambda ctx, st, s, t, eps: Action(st.a, st.explore),
    evaluate=evaluate, apply=apply, values=lambda ctx, st: ctx.q_table.to_lane_first(st.q),
    hyperparams=(LAM, TRACE), doc=__doc__))
