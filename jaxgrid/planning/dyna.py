r"""Tabular Dyna-Q and Dyna-Q+ for one run, as pure functions (Sutton & Barto, section 8.3).

One real time step ``t`` (0-based; the book's time is ``t + 1``) of a run in state ``S``:

1. act: epsilon-greedy on ``Q(S, .)``; the words ``x0, x1`` of the block ``(t, AGENT)``
   give the coin (top 24 bits of ``x0`` below ``epsilon``: explore), then a uniform action
   ``floor(u * 4)`` from the top 24 bits of ``x1``, or the greedy action with ties broken
   uniformly at random by the same ``x1`` (exploring and exploiting are exclusive);
2. the world answers ``R, S'`` from the map in force at step ``t`` (:mod:`.world`);
3. direct RL, one-step Q-learning (eq. 6.8):
   ``Q(S, A) += alpha [R + gamma (1 - goal) max_a Q(S', a) - Q(S, A)]``;
4. model learning: ``Model(S, A) = (R, S', goal)``, the last observed transition, and
   ``last(S, A) = t + 1``, the time it was last tried;
5. planning, ``n`` times (update ``j`` draws the block ``(t, PLAN + j)``):
   a previously observed state ``s`` (``floor(u0 * count)``-th in order of first visit,
   ``u0`` the top 24 bits of ``x0``) and an action from ``u1`` (the top 24 bits of ``x1``):

   * Dyna-Q: one of the actions previously taken in ``s`` (the ``floor(u1 * k)``-th of
     the ``k`` tried, in action order);
   * Dyna-Q+ (``untried=True``, the book's footnote): any action, ``floor(u1 * 4)``;
     actions never tried are modelled as leading back to ``s`` with reward 0 and as last
     tried at time 1 (the run's first step);

   then ``Q(s, a) += alpha [r + kappa sqrt(tau) + gamma (1 - goal) max_a' Q(s', a') -
   Q(s, a)]`` with ``(r, s', goal)`` the model's and ``tau = t + 1 - last(s, a)`` the time
   steps since the pair was last tried in the real world. The bonus ``kappa sqrt(tau)``
   enters planning only, never the real update of step 3;
6. if ``S'`` is a goal the episode ends: it is counted and the next starts at the start.

Rounding: float32 throughout; XLA:CPU computes the planning reward ``r + kappa sqrt(tau)``
and the update ``Q + alpha (target - Q)`` as fused multiply-adds on CPUs that have them
(one rounding each), which the NumPy reference of the tests reproduces.

Dyna-Q is Dyna-Q+ with ``kappa = 0`` and ``untried=False`` (the same code: bitwise
equal, tested); ``n = 0`` is one-step Q-learning.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from jaxgrid import rng

#: Planning update ``j`` of step ``t`` draws the block ``(t, PLAN + j)``.
PLAN = rng.LEARNER_STREAM
N_ACTIONS = 4


class Hyper(NamedTuple):
    """One run's hyperparameters (float32 scalars; ``n`` int32); ``kappa`` is Dyna-Q+'s,
    ``theta`` prioritized sweeping's (:mod:`.sweeping`)."""

    n: jax.Array
    alpha: jax.Array
    gamma: jax.Array
    epsilon: jax.Array
    kappa: jax.Array
    theta: jax.Array


class Agent(NamedTuple):
    """One run's learner: ``q`` ``[S, A]``, the model ``(model_r, model_next,
    model_goal)`` ``[S, A]``, ``last`` ``[S, A]`` (time last tried), ``tried`` ``[S, A]``,
    ``order`` ``[S]`` (observed states in order of first visit) and ``count``."""

    q: jax.Array
    model_r: jax.Array
    model_next: jax.Array
    model_goal: jax.Array
    last: jax.Array
    tried: jax.Array
    order: jax.Array
    count: jax.Array


def init(n_states: int) -> Agent:
    """``Q = 0``; every pair modelled as a self-loop of reward 0, last tried at time 1."""
    S, A = n_states, N_ACTIONS
    return Agent(q=jnp.zeros((S, A), jnp.float32), model_r=jnp.zeros((S, A), jnp.float32),
                 model_next=jnp.broadcast_to(jnp.arange(S, dtype=jnp.int32)[:, None], (S, A)),
                 model_goal=jnp.zeros((S, A), bool), last=jnp.ones((S, A), jnp.int32),
                 tried=jnp.zeros((S, A), bool), order=jnp.zeros((S,), jnp.int32),
                 count=jnp.int32(0))


def nth_true(mask: jax.Array, u: jax.Array) -> jax.Array:
    """The ``floor(u * k)``-th (0-based) True entry of ``mask`` (``k`` of them, ``k >= 1``),
    for ``u`` in [0, 1): a uniformly random one, in index order."""
    k = jnp.sum(mask.astype(jnp.int32))
    pick = jnp.minimum((u * k.astype(jnp.float32)).astype(jnp.int32), k - 1)
    rank = jnp.cumsum(mask.astype(jnp.int32)) - 1
    return jnp.argmax(mask & (rank == pick)).astype(jnp.int32)


def act(q_s: jax.Array, epsilon: jax.Array, x0: jax.Array, x1: jax.Array) -> jax.Array:
    """Epsilon-greedy with random ties (step 1 of the module docstring)."""
    u1 = rng.uniform24(x1)
    explore = rng.uniform24(x0) < epsilon
    uniform = jnp.minimum((u1 * np.float32(N_ACTIONS)).astype(jnp.int32), N_ACTIONS - 1)
    return jnp.where(explore, uniform, nth_true(q_s == jnp.max(q_s), u1))


def q_update(q: jax.Array, s: jax.Array, a: jax.Array, r: jax.Array, s2: jax.Array,
             goal: jax.Array, hp: Hyper, active: jax.Array | bool = True) -> jax.Array:
    """One Q-learning update of ``Q(s, a)`` towards ``r + gamma (1 - goal) max Q(s2)``
    (where ``active``; otherwise ``Q`` unchanged)."""
    target = r + jnp.where(goal, np.float32(0.0), hp.gamma * jnp.max(q[s2]))
    new = q[s, a] + hp.alpha * (target - q[s, a])
    return q.at[s, a].set(jnp.where(active, new, q[s, a]))


def observe(agent: Agent, t: jax.Array, s: jax.Array, a: jax.Array, r: jax.Array,
            s2: jax.Array, goal: jax.Array, hp: Hyper) -> Agent:
    """Steps 3-4: the real update and the model's record of ``(s, a)``."""
    new_state = ~jnp.any(agent.tried[s])
    order = jnp.where(new_state, agent.order.at[agent.count].set(s), agent.order)
    return agent._replace(
        q=q_update(agent.q, s, a, r, s2, goal, hp),
        model_r=agent.model_r.at[s, a].set(r), model_next=agent.model_next.at[s, a].set(s2),
        model_goal=agent.model_goal.at[s, a].set(goal),
        last=agent.last.at[s, a].set(t.astype(jnp.int32) + 1),
        tried=agent.tried.at[s, a].set(True), order=order,
        count=agent.count + new_state.astype(jnp.int32))


def plan(agent: Agent, t: jax.Array, k0: jax.Array, k1: jax.Array, hp: Hyper,
         untried: bool, n_max: int) -> Agent:
    """Step 5: ``hp.n`` planning updates from the model (``untried``: Dyna-Q+'s footnote).

    The loop runs ``n_max`` (the largest ``n`` of the call) times for every run, update
    ``j`` leaving ``Q`` as it is where ``j >= n``: a trip count shared by the runs of a
    ``vmap`` keeps each iteration one element's update, where a per-run count would make
    every iteration select whole tables."""
    now = t.astype(jnp.int32) + 1

    def one(j, q):
        x0, x1 = rng.random_words(k0, k1, t, PLAN + j.astype(jnp.uint32))
        u0, u1 = rng.uniform24(x0), rng.uniform24(x1)
        pos = jnp.minimum((u0 * agent.count.astype(jnp.float32)).astype(jnp.int32),
                          agent.count - 1)
        s = agent.order[pos]
        if untried:
            a = jnp.minimum((u1 * np.float32(N_ACTIONS)).astype(jnp.int32), N_ACTIONS - 1)
        else:
            a = nth_true(agent.tried[s], u1)
        tau = (now - agent.last[s, a]).astype(jnp.float32)
        r = agent.model_r[s, a] + hp.kappa * jnp.sqrt(tau)
        return q_update(q, s, a, r, agent.model_next[s, a], agent.model_goal[s, a], hp,
                        j < hp.n)

    return agent._replace(q=lax.fori_loop(0, n_max, one, agent.q))
