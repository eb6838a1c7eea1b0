"""Double Q-learning (van Hasselt 2010; Sutton & Barto 2018, Sec. 6.7).

Two tables; each step a fair coin (bit 0 of the step's agent random word) picks the one
to update, ``Q1(s, a) += alpha * (r + gamma * (1 - terminated) * Q2(s', argmax Q1(s', .))
- Q1(s, a))`` or the same with the tables swapped. The behaviour policy is epsilon-greedy
w.r.t. ``Q1 + Q2``; ``Result.q`` reports ``(Q1 + Q2) / 2``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxgrid import rng
from jaxgrid.learners import tabular, td
from jaxgrid.learners.protocol import Action, Context, Learner, Transition
from jaxgrid.learners.registry import register


class State(NamedTuple):
    q1: tabular.QState
    q2: tabular.QState


def init(ctx: Context) -> State:
    return State(tabular.init(ctx), tabular.init(ctx))


def act(ctx: Context, st: State, s, t, eps) -> Action:
    a, explore = ctx.epsilon_greedy(st.q1.row + st.q2.row, t, eps)
    coin = (ctx.word(t, rng.AGENT) & np.uint32(1)).astype(jnp.int32)
    return Action(a, explore, coin)


def evaluate(ctx: Context, st: State, tr: Transition) -> tuple:
    n1, n2 = tabular.next_row(ctx, st.q1.q, tr.s2), tabular.next_row(ctx, st.q2.q, tr.s2)
    td1 = td.double_q_learning(st.q1.row, tr.a, tr.r, tr.discount, n2, n1)
    td2 = td.double_q_learning(st.q2.row, tr.a, tr.r, tr.discount, n1, n2)
    return tabular.step_size(ctx, tr, jnp.where(tr.extra == 1, td1, td2)), n1, n2


def apply(ctx: Context, st: State, tr: Transition, ev: tuple) -> State:
    delta, n1, n2 = ev
    first = tr.extra == 1
    return State(
        tabular.QState(*tabular.updated(ctx, st.q1.q, tr, jnp.where(first, delta, 0.0), n1)),
        tabular.QState(*tabular.updated(ctx, st.q2.q, tr, jnp.where(first, 0.0, delta), n2)))


def values(ctx: Context, st: State) -> jax.Array:
    return ctx.q_table.to_lane_first((st.q1.q + st.q2.q) * 0.5)


LEARNER = register(Learner(
    name="double_q_learning", init=init, act=act, evaluate=evaluate, apply=apply,
    values=values, doc=__doc__))
