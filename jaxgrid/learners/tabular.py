"""Building blocks of the value learners: a Q-table and the Q-values of the current state.

Each lane carries the row ``Q(s, .)`` of the state it is in, so that acting and the TD
error read it without touching the table; after an update the next state's row is the
row read for the TD target, patched where the update changed it (``s' == s``), or the
start state's row after an episode ends.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxgrid.learners.protocol import Action, Context, Transition

Array = jax.Array


class QState(NamedTuple):
    q: Array  # float32: the Q-table, ctx.q_table layout (entry s * A + a)
    row: Array  # float32 [B, A]: Q(s, .) of each lane's current state


def init(ctx: Context) -> QState:
    """Q = q_init; the lanes start in their first start states."""
    q = ctx.q_table.from_lane_first(ctx.q0)
    return QState(q, ctx.start_row(q, ctx.s0))


def act(ctx: Context, st: QState, s: Array, t: Array, eps: Array) -> Action:
    """Epsilon-greedy w.r.t. the current state's Q-values."""
    return Action(*ctx.epsilon_greedy(st.row, t, eps))


def next_row(ctx: Context, q: Array, s2: Array) -> Array:
    """``Q(s', .)`` ``[B, A]``, materialised once (else each consumer re-reads it)."""
    return ctx.barrier(ctx.q_table.row(q, s2, ctx.n_actions))


def step_size(ctx: Context, tr: Transition, td_error: Array) -> Array:
    """``alpha * td`` for learning lanes, 0 for the others."""
    return jnp.where(tr.learn, ctx.hp["alpha"] * td_error, 0.0)


def updated(ctx: Context, q: Array, tr: Transition, delta: Array, q_next: Array) -> tuple:
    """``(Q', row')``: ``Q(s, a) += delta`` and the Q-values of the next step's state."""
    A = ctx.n_actions
    q = ctx.q_table.add(q, tr.s * A + tr.a, delta)
    same = (tr.s2 == tr.s)[:, None] & (tr.a[:, None] == jnp.arange(A))  # [B, A]
    row = q_next + jnp.where(same, delta[:, None], 0.0)
    return q, jnp.where(tr.done[:, None], ctx.start_row(q, tr.s_next), row)


def apply(ctx: Context, st: QState, tr: Transition, ev: tuple) -> QState:
    """Apply ``ev = (delta, q_next)`` from a one-step TD ``evaluate``."""
    delta, q_next = ev
    return QState(*updated(ctx, st.q, tr, delta, q_next))


def values(ctx: Context, st: QState) -> Array:
    return ctx.q_table.to_lane_first(st.q)
