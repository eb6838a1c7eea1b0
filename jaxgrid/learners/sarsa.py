"""SARSA (Rummery & Niranjan 1994; Sutton & Barto 2018, Sec. 6.4): on-policy TD control.

``Q(s, a) += alpha * (r + gamma * (1 - terminated) * Q(s', a') - Q(s, a))`` where ``a'`` is
the action the lane takes next: chosen epsilon-greedily from ``Q(s', .)`` before the
update (the book's order), with the random numbers of the next step. When the episode
ends, the next episode's first action is chosen instead from the updated Q-values of the
start state, with the next episode's epsilon.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxgrid import rng
from jaxgrid.learners import tabular, td
from jaxgrid.learners.protocol import Action, Context, Learner, Transition
from jaxgrid.learners.registry import register


class State(NamedTuple):
    q: tabular.QState
    a: jax.Array  # int32 [B]: the action the lane takes next
    explore: jax.Array  # bool [B]: whether that action was an exploration action


def init(ctx: Context) -> State:
    q = tabular.init(ctx)
    return State(q, *ctx.epsilon_greedy(q.row, jnp.uint32(0), ctx.eps0))


def act(ctx: Context, st: State, s, t, eps) -> Action:
    return Action(st.a, st.explore)


def evaluate(ctx: Context, st: State, tr: Transition) -> tuple:
    q_next = tabular.next_row(ctx, st.q.q, tr.s2)
    w = ctx.word(tr.t + 1, rng.AGENT)  # the next step's policy draw, shared with apply
    a2, explore2 = ctx.epsilon_greedy(q_next, tr.t + 1, tr.eps, w)
    error = td.sarsa(st.q.row, tr.a, tr.r, tr.discount, q_next, a2)
    return tabular.step_size(ctx, tr, error), q_next, a2, explore2, w


def apply(ctx: Context, st: State, tr: Transition, ev: tuple) -> State:
    delta, q_next, a2, explore2, w = ev
    q = tabular.QState(*tabular.updated(ctx, st.q.q, tr, delta, q_next))
    # a new episode's first action, from the same draw
    a0, explore0 = ctx.epsilon_greedy(q.row, tr.t + 1, tr.eps_next, w)
    return State(q, jnp.where(tr.done, a0, a2), jnp.where(tr.done, explore0, explore2))


LEARNER = register(Learner(
    name="sarsa", init=init, act=act, evaluate=evaluate, apply=apply,
    values=lambda ctx, st: tabular.values(ctx, st.q), doc=__doc__))
