r"""Prioritized sweeping for a deterministic world, one run (Sutton & Barto, section 8.4).

One real time step ``t`` of a run in state ``S`` (the book's box, steps (a)-(g)):

1. act epsilon-greedily on ``Q(S, .)`` with random ties, as :func:`.dyna.act` (block
   ``(t, AGENT)``);
2. the world answers ``R, S'``; the model records ``Model(S, A) = (R, S', goal)``;
3. ``P = |R + gamma (1 - goal) max_a Q(S', a) - Q(S, A)|``; if ``P > theta``, ``(S, A)``
   enters the queue with priority ``P`` (the real step itself updates nothing);
4. up to ``n`` times while the queue is not empty: pop the pair of highest priority
   (ties: the lowest flat index ``s * 4 + a``), update it from the model,
   ``Q(s, a) += alpha [r + gamma (1 - goal) max Q(s') - Q(s, a)]`` (one *update*, counted),
   then every pair the model predicts to lead to ``s`` (tried, ``Model`` next state ``s``)
   with ``P = |r' + gamma (1 - goal') max Q(s) - Q(s', a')| > theta`` enters the queue.

The queue is a fixed-size structure inside the compiled loop: a priority per pair (0 = not
queued; every queued priority exceeds ``theta >= 0``) holding at most ``queue_size``
pairs. A pair already queued keeps the larger of its old and new priorities. When an
insertion (step 3, or all the predecessors of one pop at once) leaves more than
``queue_size`` pairs queued, only the ``queue_size`` highest priorities stay (ties: the
lower flat index stays). With ``queue_size >= S * 4`` nothing is ever dropped, the book's
unbounded queue.

Step 4's predecessors come from :func:`predecessors`, every pair that any map of the world
sends to ``s`` (at most 8 in a maze: the neighbours' moves and ``s``'s own blocked ones),
filtered by the model: the same pairs as a scan of the whole model, without one. The pops'
cost hardly grows with the maze's size: the queue's maximum is found through its kept
group and row maxima (:data:`GROUP`), where a scan of the whole model made each pop
several passes over the pairs.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from jaxgrid.planning import dyna


class Sweeper(NamedTuple):
    """One run's learner: ``q``, the model ``(model_r, model_next, model_goal)``, ``tried``
    and the queue's priorities ``priority``, all ``[S, A]``; the queue's maxima, kept
    exact, ``row_max`` of each state's row (``[G * ceil(S / G)]``, zero beyond ``S``) and
    ``group_max`` of each group of :data:`GROUP` states; ``updates`` made so far."""

    q: jax.Array
    model_r: jax.Array
    model_next: jax.Array
    model_goal: jax.Array
    tried: jax.Array
    priority: jax.Array
    row_max: jax.Array
    group_max: jax.Array
    updates: jax.Array


#: States per group of the queue's maxima: a pop reads ``S / GROUP`` group maxima, then
#: ``GROUP`` row maxima, then a row, not ``S * A`` priorities (a pass over the whole table
#: per pop was most of a step on the 752-cell maze, where XLA:CPU emits the reductions of
#: a run's table as scalar loops).
GROUP = 16


def init(n_states: int) -> Sweeper:
    S, A = n_states, dyna.N_ACTIONS
    groups = -(-S // GROUP)
    return Sweeper(q=jnp.zeros((S, A), jnp.float32), model_r=jnp.zeros((S, A), jnp.float32),
                   model_next=jnp.zeros((S, A), jnp.int32), model_goal=jnp.zeros((S, A), bool),
                   tried=jnp.zeros((S, A), bool), priority=jnp.zeros((S, A), jnp.float32),
                   row_max=jnp.zeros((groups * GROUP,), jnp.float32),
                   group_max=jnp.zeros((groups,), jnp.float32), updates=jnp.int32(0))


def insert(priority: jax.Array, candidate: jax.Array, queue_size: int) -> jax.Array:
    """Queue every pair whose ``candidate`` priority is positive (the caller zeroes those
    not above ``theta``), keeping the larger priority of a queued pair, then keep the
    ``queue_size`` highest (ties: lower flat index) if more are queued."""
    merged = jnp.maximum(priority, candidate)
    if queue_size >= merged.size:
        return merged
    flat = merged.reshape(-1)
    _, keep = lax.top_k(flat, queue_size)  # equal values: the lower index first
    kept = jnp.zeros(flat.shape, bool).at[keep].set(True)
    bounded = jnp.where(kept, flat, np.float32(0.0)).reshape(merged.shape)
    return jnp.where(jnp.sum(merged > 0) > queue_size, bounded, merged)


def predecessors(next_state: np.ndarray) -> np.ndarray:
    """``[S, P]`` flat indices ``s' * 4 + a'`` of the pairs that some map in
    ``next_state`` ``[phase, S, A]`` sends to each state, padded with -1 (``P``: the most
    of any state, at least 1)."""
    lead: list[set[int]] = [set() for _ in range(next_state.shape[1])]
    for phase in np.asarray(next_state):
        for flat, s2 in enumerate(phase.reshape(-1)):
            lead[int(s2)].add(flat)
    out = np.full((len(lead), max(1, *map(len, lead))), -1, np.int32)
    for s, pairs in enumerate(lead):
        out[s, :len(pairs)] = sorted(pairs)
    return out


def first_argmax(x: jax.Array) -> jax.Array:
    """``jnp.argmax(x)`` of a 1-D ``x`` without NaN (the first maximum), as a max and a min:
    XLA:CPU emits ``argmax``'s (value, index) reduction as a scalar loop, two plain
    reductions as faster code (five pops on the 752-cell maze, 64 runs: 46 -> 6.5 us a
    run's step, AMD EPYC Zen 5)."""
    return jnp.min(jnp.where(x == jnp.max(x), jnp.arange(x.size, dtype=jnp.int32),
                             jnp.int32(x.size)))


def _pop_index(ag: Sweeper) -> tuple[jax.Array, jax.Array]:
    """The queue's first maximum ``(s, a)``: the first group, then the first state of it,
    then the first action of that state's row holding the largest priority (the lowest
    flat index, as a search of the whole table)."""
    g = first_argmax(ag.group_max)
    s = g * GROUP + first_argmax(lax.dynamic_slice(ag.row_max, (g * GROUP,), (GROUP,)))
    return s, first_argmax(ag.priority[s])


def _rows_changed(ag: Sweeper, s: jax.Array) -> Sweeper:
    """The maxima after state ``s``'s row of ``ag.priority`` fell (a pop)."""
    row_max = ag.row_max.at[s].set(jnp.max(ag.priority[s]))
    g = s // GROUP
    group = jnp.max(lax.dynamic_slice(row_max, (g * GROUP,), (GROUP,)))
    return ag._replace(row_max=row_max, group_max=ag.group_max.at[g].set(group))


def _queue_max(ag: Sweeper, at: jax.Array, p: jax.Array, queue_size: int) -> Sweeper:
    """:func:`insert` of the priorities ``p`` (0: none) at the flat indices ``at`` into
    ``ag.priority``, and the queue's maxima kept with it."""
    priority = ag.priority
    if queue_size >= priority.size:  # no top-k: a scatter of the few pairs
        s = at // dyna.N_ACTIONS
        return ag._replace(priority=priority.reshape(-1).at[at].max(p).reshape(priority.shape),
                           row_max=ag.row_max.at[s].max(p),
                           group_max=ag.group_max.at[s // GROUP].max(p))
    cand = jnp.zeros(priority.size, jnp.float32).at[at].max(p).reshape(priority.shape)
    bounded = insert(priority, cand, queue_size)  # dense: every maximum again
    rows = jnp.zeros_like(ag.row_max).at[:priority.shape[0]].set(jnp.max(bounded, axis=1))
    return ag._replace(priority=bounded, row_max=rows,
                       group_max=jnp.max(rows.reshape(-1, GROUP), axis=1))


def _gap(r: jax.Array, goal: jax.Array, v_next: jax.Array, q: jax.Array,
         gamma: jax.Array) -> jax.Array:
    """``|r + gamma (1 - goal) v_next - q|``, the update's size."""
    return jnp.abs(r + jnp.where(goal, np.float32(0.0), gamma * v_next) - q)


def observe(ag: Sweeper, s: jax.Array, a: jax.Array, r: jax.Array, s2: jax.Array,
            goal: jax.Array, hp: dyna.Hyper, theta: jax.Array, queue_size: int) -> Sweeper:
    """Steps 2-3: the model's record and the real pair's entry into the queue."""
    p = _gap(r, goal, jnp.max(ag.q[s2]), ag.q[s, a], hp.gamma)
    at = (s * dyna.N_ACTIONS + a)[None]
    ag = ag._replace(model_r=ag.model_r.at[s, a].set(r),
                     model_next=ag.model_next.at[s, a].set(s2),
                     model_goal=ag.model_goal.at[s, a].set(goal),
                     tried=ag.tried.at[s, a].set(True))
    return _queue_max(ag, at, jnp.where(p > theta, p, 0.0)[None], queue_size)


def sweep(ag: Sweeper, hp: dyna.Hyper, theta: jax.Array, queue_size: int, n_max: int,
          pred: jax.Array) -> Sweeper:
    """Step 4: up to ``hp.n`` pops, each an update and its predecessors' insertion (the loop
    runs ``n_max`` times for every run, pop ``j`` doing nothing where ``j >= n``, as
    :func:`.dyna.plan`); ``pred`` is :func:`predecessors` of the world's maps."""

    def one(j, ag):
        s, a = _pop_index(ag)
        # priorities are >= 0: the queue is empty iff its maximum is 0
        nonempty = (ag.priority[s, a] > 0) & (j < hp.n)
        q = dyna.q_update(ag.q, s, a, ag.model_r[s, a], ag.model_next[s, a],
                          ag.model_goal[s, a], hp, nonempty)
        priority = ag.priority.at[s, a].set(jnp.where(nonempty, 0.0, ag.priority[s, a]))
        ag = _rows_changed(ag._replace(priority=priority), s)
        at = jnp.maximum(pred[s], 0)  # the padding reads pair 0 and inserts nothing
        ps, pa = at // dyna.N_ACTIONS, at % dyna.N_ACTIONS
        lead = (pred[s] >= 0) & ag.tried[ps, pa] & (ag.model_next[ps, pa] == s)
        p = _gap(ag.model_r[ps, pa], ag.model_goal[ps, pa], jnp.max(q[s]), q[ps, pa], hp.gamma)
        p = jnp.where(nonempty & lead & (p > theta), p, 0.0)
        ag = _queue_max(ag, at, p, queue_size)
        return ag._replace(q=q, updates=ag.updates + nonempty.astype(jnp.int32))

    return lax.fori_loop(0, n_max, one, ag)


def greedy_path_length(q: jax.Array, next_state: jax.Array, goal: jax.Array,
                       start: jax.Array, limit: int) -> jax.Array:
    """Steps the greedy policy (ties: the lowest action) takes from ``start`` to a goal on
    the given map, or ``limit + 1`` if it takes more than ``limit``."""

    def step(_, carry):
        s, length, done = carry
        a = jnp.argmax(q[s]).astype(jnp.int32)
        reached = goal[s, a]
        return (jnp.where(done, s, next_state[s, a]), length + (~done).astype(jnp.int32),
                done | reached)

    s, length, done = lax.fori_loop(0, limit, step, (start, jnp.int32(0), jnp.bool_(False)))
    return jnp.where(done, length, limit + 1)
