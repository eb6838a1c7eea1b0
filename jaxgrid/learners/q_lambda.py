"""Watkins's Q(lambda) (Sutton & Barto 2018, Sec. 12.10), written on the public protocol.

Each step: if the action taken is not greedy (``Q(s, a) < max Q(s, .)``), the traces are
cut to 0; then ``E(s, a) += 1`` (``trace="accumulating"``) or ``E(s, a) = 1``
(``"replacing"``), ``Q += alpha * delta * E`` with Q-learning's ``delta``, and ``E *=
gamma * lam``; traces are 0 at the start of every episode. ``lam=0`` is Q-learning.
"""

from typing import NamedTuple

import jax.numpy as jnp

from jaxgrid.learners import td, traces
from jaxgrid.learners.protocol import Action, Hyperparam, StepLearner, choice, real
from jaxgrid.learners.registry import register

LAM = Hyperparam("lam", 0.9, real(0.0, 1.0), "trace decay lambda (default 0.9)")
TRACE = Hyperparam("trace", "accumulating", choice(("accumulating", "replacing")),
                   "eligibility traces: accumulating or replacing",
                   choices=("accumulating", "replacing"))


class State(NamedTuple):
    q: jnp.ndarray  # Q-table (ctx.q_table layout)
    e: jnp.ndarray  # eligibility traces (ctx.q_table layout)
    row: jnp.ndarray  # [B, A]: Q(s, .) of the current state


def init(ctx):
    q = ctx.q_table.from_lane_first(ctx.q0)
    return State(q, ctx.q_table.full(0.0, jnp.float32), ctx.start_row(q, ctx.s0))


def act(ctx, st, s, t, eps):
    return Action(*ctx.epsilon_greedy(st.row, t, eps))


def evaluate(ctx, st, tr):
    q_next = ctx.barrier(ctx.row(st.q, tr.s2))  # read once (the barrier rule)
    return jnp.where(tr.learn, td.q_learning(st.row, tr.a, tr.r, tr.discount, q_next), 0.0)


def apply(ctx, st, tr, delta):
    greedy = td.take(st.row, tr.a) == td.max_value(st.row)  # else the traces are cut
    q, e = traces.update(
        ctx.q_table, st.q, st.e, tr.s * ctx.n_actions + tr.a, ctx.hp["alpha"] * delta,
        replacing=ctx.is_choice("trace", "replacing"), learn=tr.learn, keep=greedy,
        factor=jnp.where(tr.done, 0.0, ctx.hp["gamma"] * ctx.hp["lam"]))
    return State(q, e, ctx.row(q, tr.s_next))


LEARNER = register(StepLearner(
    "q_lambda", init, act, evaluate, apply, values=lambda ctx, st: ctx.q_table.to_lane_first(st.q),
    hyperparams=(LAM, TRACE), doc=__doc__))
