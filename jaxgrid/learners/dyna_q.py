"""Tabular Dyna-Q (Sutton & Barto 2018, Sec. 8.2): Q-learning plus planning from a model.

After each real step (the Q-learning update of :mod:`jaxgrid.learners.q_learning`): the
model entry of ``(s, a)`` is overwritten with the last transition ``(r, s', terminated)``
(a deterministic model; on a stochastic environment it holds the most recent outcome;
truncation is not stored as termination), then ``planning_steps`` Q-learning updates are
made, each on a previously observed state drawn uniformly and an action drawn uniformly
from those already taken in it (the book's pseudocode), ``s'`` and ``r`` read from the
model. The j-th planning update of a step draws its state and action from the learner's
random streams ``2j`` and ``2j + 1``. With ``planning_steps=0`` it is bitwise Q-learning.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from jaxgrid.learners import q_learning, tabular, td
from jaxgrid.learners.protocol import (
    Context,
    Hyperparam,
    Learner,
    Transition,
    cond_update,
    integer,
)
from jaxgrid.learners.registry import register

Array = jax.Array
PLANNING_STEPS = Hyperparam(
    "planning_steps", 0, integer(0, 100_000), "planning updates per real step (default 0)",
    dtype=jnp.int32)


class State(NamedTuple):
    q: tabular.QState
    obs_s: Array  # int32, ctx.state_table: the states observed, in order of discovery
    n_s: Array  # int32 [B]: how many
    obs_a: Array  # int32, ctx.q_table: entry s * A + j is the j-th action tried in s
    n_a: Array  # int32, ctx.state_table: actions tried per state
    m_r: Array  # float32, ctx.q_table: the model's reward of (s, a)
    m_next: Array  # int32, ctx.q_table: s' * 2 + terminated of (s, a); -1 never seen


def init(ctx: Context) -> State:
    qt, st = ctx.q_table, ctx.state_table
    return State(tabular.init(ctx), st.full(0, jnp.int32), jnp.zeros((ctx.n_lanes,), jnp.int32),
                 qt.full(0, jnp.int32), st.full(0, jnp.int32), qt.full(0, jnp.float32),
                 qt.full(-1, jnp.int32))


def remember(ctx: Context, m: State, tr: Transition) -> State:
    """The model update: the transition of (s, a), and newly discovered states and pairs.

    Block-wide conditionals skip the masked writes (a pass over each whole table) when no
    lane discovers a state or pair, and when no lane's transition differs from its model
    entry: most steps, once a deterministic grid is explored (performance guide,
    "Appendix: measurements").
    """
    qt, st, A = ctx.q_table, ctx.state_table, ctx.n_actions
    idx, nxt = tr.s * A + tr.a, tr.s2 * 2 + tr.terminated.astype(jnp.int32)
    old_next = qt.get(m.m_next, idx)
    new = tr.learn & (old_next < 0)
    n_a_s = st.get(m.n_a, tr.s)
    new_state = new & (n_a_s == 0)
    changed = tr.learn & ((old_next != nxt) | (qt.get(m.m_r, idx) != tr.r))
    obs_s, obs_a, n_a = cond_update(jnp.any(new), lambda t: (
        st.set(t[0], m.n_s, tr.s, new_state), qt.set(t[1], tr.s * A + n_a_s, tr.a, new),
        st.set(t[2], tr.s, n_a_s + 1, new)), (m.obs_s, m.obs_a, m.n_a))
    m_r, m_next = cond_update(jnp.any(changed), lambda t: (
        qt.set(t[0], idx, tr.r, tr.learn), qt.set(t[1], idx, nxt, tr.learn)), (m.m_r, m.m_next))
    return m._replace(obs_s=obs_s, n_s=m.n_s + new_state.astype(jnp.int32), obs_a=obs_a,
                      n_a=n_a, m_r=m_r, m_next=m_next)


def draw(u: Array, n: Array) -> Array:
    """int32 ``[B]``: ``floor(u * n)``, a uniform index below the count ``n`` (0 where
    ``n`` is 0), clamped to ``n - 1`` against rounding up."""
    return jnp.minimum((u * n.astype(jnp.float32)).astype(jnp.int32), jnp.maximum(n - 1, 0))


def modelled_pair(ctx: Context, m: State, t: Array, j: Array) -> Array:
    """int32 ``[B]``: the entry ``s * A + a`` of the j-th planning update of step ``t``: a
    state ``s`` drawn uniformly from those observed (stream ``2j``), an action ``a`` drawn
    uniformly from those taken in ``s`` (stream ``2j + 1``)."""
    qt, st, A = ctx.q_table, ctx.state_table, ctx.n_actions
    stream = ctx.learner_stream + 2 * j.astype(jnp.uint32)
    # drawn and scaled before the look-ups, which they would otherwise be fused into
    # (performance guide: "Gathers and computed indices")
    k_s, u_a = ctx.barrier((draw(ctx.uniform(t, stream), m.n_s), ctx.uniform(t, stream + 1)))
    s = st.get(m.obs_s, k_s)
    s, n_a = st.fence((s, st.get(m.n_a, s)), ctx.one)
    k_a = st.fence(draw(u_a, n_a), ctx.one)
    return ctx.barrier(s * A + qt.get(m.obs_a, s * A + k_a))


def plan(ctx: Context, m: State, tr: Transition) -> Array:
    """``planning_steps`` Q-learning updates of every learning lane, from the model."""
    qt, A = ctx.q_table, ctx.n_actions
    n_plan = jnp.where(tr.learn, ctx.hp["planning_steps"], 0)

    def body(pc):
        j, q = pc
        idx = modelled_pair(ctx, m, tr.t, j)
        nxt = qt.get(m.m_next, idx)
        discount = ctx.hp["gamma"] * (1.0 - (nxt & 1).astype(jnp.float32))
        target = td.q_learning_target(qt.get(m.m_r, idx), discount, qt.row(q, nxt >> 1, A))
        error = target - qt.get(q, idx)  # Q-learning's TD error at a modelled (s, a)
        delta = ctx.barrier(jnp.where(j < n_plan, ctx.hp["alpha"] * error, 0.0))
        return j + 1, qt.add(q, idx, delta)

    return lax.while_loop(lambda pc: pc[0] < jnp.max(n_plan), body, (jnp.int32(0), m.q.q))[1]


def apply(ctx: Context, m: State, tr: Transition, ev: tuple) -> State:
    m = remember(ctx, m._replace(q=tabular.apply(ctx, m.q, tr, ev)), tr)
    q = plan(ctx, m, tr)
    return m._replace(q=tabular.QState(q, ctx.q_table.row(q, tr.s_next, ctx.n_actions)))


LEARNER = register(Learner(
    name="dyna_q", init=init, act=lambda ctx, m, s, t, eps: tabular.act(ctx, m.q, s, t, eps),
    evaluate=lambda ctx, m, tr: q_learning.evaluate(ctx, m.q, tr), apply=apply,
    values=lambda ctx, m: tabular.values(ctx, m.q), hyperparams=(PLANNING_STEPS,), doc=__doc__))
