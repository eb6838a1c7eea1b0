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
    and the queue's priorities ``priority``, all ``[S, A]``; ``updates`` made so far."""

    q: jax.Array
    model_r: jax.Array
    model_next: jax.Array
    model_goal: jax.Array
    tried: jax.Array
    priority: jax.Array
    updates: jax.Array


def init(n_states: int) -> Sweeper:
    S, A = n_states, dyna.N_ACTIONS
    return Sweeper(q=jnp.zeros((S, A), jnp.float32), model_r=jnp.zeros((S, A), jnp.float32),
                   model_next=jnp.zeros((S, A), jnp.int32), model_goal=jnp.zeros((S, A), bool),
                   tried=jnp.zeros((S, A), bool), priority=jnp.zeros((S, A), jnp.float32),
                   updates=jnp.int32(0))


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


def _gap(r: jax.Array, goal: jax.Array, v_next: jax.Array, q: jax.Array,
         gamma: jax.Array) -> jax.Array:
    """``|r + gamma (1 - goal) v_next - q|``, the update's size."""
    return jnp.abs(r + jnp.where(goal, np.float32(0.0), gamma * v_next) - q)


def observe(ag: Sweeper, s: jax.Array, a: jax.Array, r: jax.Array, s2: jax.Array,
            goal: jax.Array, hp: dyna.Hyper, theta: jax.Array, queue_size: int) -> Sweeper:
    """Steps 2-3: the model's record and the real pair's entry into the queue."""
    p = _gap(r, goal, jnp.max(ag.q[s2]), ag.q[s, a], hp.gamma)
    cand = jnp.zeros_like(ag.priority).at[s, a].set(jnp.where(p > theta, p, 0.0))
    return ag._replace(model_r=ag.model_r.at[s, a].set(r),
                       model_next=ag.model_next.at[s, a].set(s2),
                       model_goal=ag.model_goal.at[s, a].set(goal),
                       tried=ag.tried.at[s, a].set(True),
                       priority=insert(ag.priority, cand, queue_size))


def sweep(ag: Sweeper, hp: dyna.Hyper, theta: jax.Array, queue_size: int,
          n_max: int) -> Sweeper:
    """Step 4: up to ``hp.n`` pops, each an update and its predecessors' insertion (the loop
    runs ``n_max`` times for every run, pop ``j`` doing nothing where ``j >= n``, as
    :func:`.dyna.plan`)."""

    def one(j, ag):
        nonempty = jnp.any(ag.priority > 0) & (j < hp.n)
        flat = jnp.argmax(ag.priority.reshape(-1))  # the first maximum: lowest index
        s, a = flat // dyna.N_ACTIONS, flat % dyna.N_ACTIONS
        q = dyna.q_update(ag.q, s, a, ag.model_r[s, a], ag.model_next[s, a],
                          ag.model_goal[s, a], hp)
        priority = ag.priority.at[s, a].set(0.0)
        lead = ag.tried & (ag.model_next == s)
        p = _gap(ag.model_r, ag.model_goal, jnp.max(q[s]), q, hp.gamma)
        priority = insert(priority, jnp.where(lead & (p > theta), p, 0.0), queue_size)
        return ag._replace(q=jnp.where(nonempty, q, ag.q),
                           priority=jnp.where(nonempty, priority, ag.priority),
                           updates=ag.updates + nonempty.astype(jnp.int32))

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
