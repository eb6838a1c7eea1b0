r"""Trajectory sampling: expected updates under two distributions (Sutton & Barto, 8.6).

Figure 8.8's random tasks, one per run: ``n_states`` states, 2 actions, and from every
``(s, a)`` ``branches`` equally likely next states drawn uniformly (with replacement) from
all states, each branch with its own reward ``~ N(0, 1)``; every transition ends the
episode with probability ``termination`` (0.1) instead. The start state is 0; no
discounting. One *expected update* of ``(s, a)`` (the book's; ShangtongZhang's code):

.. math:: Q(s, a) \leftarrow (1 - p_{term}) \frac{1}{b} \sum_{i=1}^{b}
          \left[r_i + \max_{a'} Q(s_i, a')\right]

Update ``k`` (0-based) of a run goes to

* ``"uniform"``: the pairs in turn, ``(s, a) = divmod(k mod (S * 2), 2)``;
* ``"on_policy"``: the pair of the current state of a simulated episode under the
  epsilon-greedy policy on the current ``Q`` (block ``(k, AGENT)`` as
  :func:`.dyna.act`, epsilon 0.1, ties at random); after the update the episode ends with
  probability ``termination`` (top 24 bits of ``x0`` of block ``(k, ENV)``; it restarts
  at state 0), or moves to branch ``floor(u * b)`` (``u`` from ``x1``).

Every ``eval_every`` updates the greedy policy (ties: the lowest action) is recorded, and
:func:`run` evaluates it exactly on the host: ``v_pi(0)`` by
:func:`jaxgrid.solvers.policy_evaluation` on the run's model (an absorbing terminal state
added). Run ``i``'s task draws its next states from the blocks ``(j, NEXT)`` and its
rewards from ``(j, REWARD)`` (two normals per block, :func:`jaxgrid.bandits.testbed.
normal_pair`), ``j`` counting the ``(s, a, branch)`` triples in C order, under the key
``fold_in(PRNGKey(seed), first_run + i)``.
"""

from __future__ import annotations

import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from jaxgrid import rng, solvers
from jaxgrid.bandits.testbed import normal_pair
from jaxgrid.planning import dyna
from jaxgrid.validation import check_choice, check_in_range, check_int

#: Streams of a run's task (far above the per-update streams).
NEXT, REWARD = (1 << 31) + (1 << 29), (1 << 31) + (1 << 29) + 1
DISTRIBUTIONS = ("uniform", "on_policy")
N_ACTIONS = 2


def task(k0: Any, k1: Any, n_states: int, branches: int) -> tuple[jax.Array, jax.Array]:
    """One run's next states int32 and rewards float32, ``[S, 2, b]``."""
    n = n_states * N_ACTIONS * branches
    j = jnp.arange(n, dtype=jnp.uint32)
    k0, k1 = jnp.broadcast_to(k0, j.shape), jnp.broadcast_to(k1, j.shape)
    u = rng.uniform24(rng.random_word(k0, k1, j, NEXT))
    nxt = jnp.minimum((u * np.float32(n_states)).astype(jnp.int32), n_states - 1)
    half = jnp.arange(-(-n // 2), dtype=jnp.uint32)
    z0, z1 = normal_pair(*rng.random_words(k0[:half.size], k1[:half.size], half, REWARD))
    r = jnp.stack([z0, z1], axis=1).reshape(-1)[:n]
    shape = (n_states, N_ACTIONS, branches)
    return nxt.reshape(shape), r.reshape(shape)


def _run_one(k0, k1, n_states, branches, distribution, n_updates, eval_every, epsilon,
             termination):
    nxt, rew = task(k0, k1, n_states, branches)
    keep = np.float32(1.0 - termination)

    def update(carry, k):
        q, s = carry
        if distribution == "uniform":
            pair = (k % np.uint32(n_states * N_ACTIONS)).astype(jnp.int32)
            s, a = pair // N_ACTIONS, pair % N_ACTIONS
        else:
            x0, x1 = rng.random_words(k0, k1, k, rng.AGENT)
            a = _act(q[s], epsilon, x0, x1)
        target = jnp.mean(rew[s, a] + jnp.max(q[nxt[s, a]], axis=-1))
        q = q.at[s, a].set(keep * target)
        if distribution == "on_policy":
            y0, y1 = rng.random_words(k0, k1, k, rng.ENV)
            branch = jnp.minimum((rng.uniform24(y1) * np.float32(branches)).astype(jnp.int32),
                                 branches - 1)
            ends = rng.uniform24(y0) < np.float32(termination)
            s = jnp.where(ends, 0, nxt[s, a, branch])
        return (q, s), None

    def block(carry, k0_):
        carry, _ = lax.scan(update, carry, k0_ + jnp.arange(eval_every, dtype=jnp.uint32))
        return carry, jnp.argmax(carry[0], axis=1).astype(jnp.int8)

    init = (jnp.zeros((n_states, N_ACTIONS), jnp.float32), jnp.int32(0))
    starts = jnp.arange(0, n_updates, eval_every, dtype=jnp.uint32)
    _, policies = lax.scan(block, init, starts)
    return policies


def _act(q_s, epsilon, x0, x1):
    """Epsilon-greedy with random ties over the 2 actions (as :func:`.dyna.act`)."""
    u1 = rng.uniform24(x1)
    uniform = jnp.minimum((u1 * np.float32(N_ACTIONS)).astype(jnp.int32), N_ACTIONS - 1)
    greedy = dyna.nth_true(q_s == jnp.max(q_s), u1)
    return jnp.where(rng.uniform24(x0) < epsilon, uniform, greedy)


@functools.lru_cache(maxsize=16)
def _compiled(n_states, branches, distribution, n_updates, eval_every, epsilon, termination):
    one = functools.partial(_run_one, n_states=n_states, branches=branches,
                            distribution=distribution, n_updates=n_updates,
                            eval_every=eval_every, epsilon=epsilon, termination=termination)
    return jax.jit(jax.vmap(one))


def start_values(nxt: np.ndarray, rew: np.ndarray, policies: np.ndarray,
                 termination: float) -> np.ndarray:
    """``v_pi(0)`` float64 of each greedy policy ``[C, S]`` on one run's task, exactly."""
    S, A, b = nxt.shape
    P = np.zeros((S + 1, A, S + 1))
    for i in range(b):  # duplicate branches add up
        np.add.at(P, (np.arange(S)[:, None], np.arange(A)[None, :], nxt[:, :, i]),
                  (1.0 - termination) / b)
    P[:S, :, S] = termination
    P[S, :, S] = 1.0
    R = np.zeros((S + 1, A))
    R[:S] = (1.0 - termination) * rew.astype(np.float64).mean(axis=-1)
    terminal = np.zeros(S + 1, bool)
    terminal[S] = True
    pi = np.zeros((len(policies), S + 1, A))
    c, s = np.meshgrid(np.arange(len(policies)), np.arange(S), indexing="ij")
    pi[c, s, policies.astype(np.int64)] = 1.0
    pi[:, S, 0] = 1.0
    return np.asarray(solvers.policy_evaluation(P, R, terminal, pi, 1.0))[:, 0]


def run(distribution: str, *, n_states: int = 1000, branches: int = 1,
        n_updates: int = 20_000, eval_every: int = 1000, n_runs: int = 20, seed: int = 0,
        first_run: int = 0, epsilon: float = 0.1, termination: float = 0.1
        ) -> dict[str, np.ndarray]:
    """Figure 8.8 for one distribution (``"uniform"`` or ``"on_policy"``): ``{"updates":
    [C], "start_value": [run, C]}``, the value of state 0 under the greedy policy after
    each ``eval_every`` expected updates (``eval_every`` must divide ``n_updates``)."""
    check_choice("distribution", distribution, DISTRIBUTIONS)
    n_states = check_int("n_states", n_states, minimum=1)
    branches = check_int("branches", branches, minimum=1)
    n_updates = check_int("n_updates", n_updates, minimum=1)
    eval_every = check_int("eval_every", eval_every, minimum=1)
    if n_updates % eval_every:
        raise ValueError(f"eval_every must divide n_updates = {n_updates}, got {eval_every}")
    n_runs = check_int("n_runs", n_runs, minimum=1)
    seed = check_int("seed", seed, minimum=0)
    first_run = check_int("first_run", first_run, minimum=0)
    epsilon = check_in_range("epsilon", epsilon, 0.0, 1.0)
    termination = check_in_range("termination", termination, 0.0, 1.0, lo_open=True)
    keys = rng.lane_keys(seed, np.arange(first_run, first_run + n_runs))
    fn = _compiled(n_states, branches, distribution, n_updates, eval_every, float(epsilon),
                   float(termination))
    policies = np.asarray(fn(keys[:, 0], keys[:, 1]))
    values = np.empty((n_runs, policies.shape[1]))
    for i in range(n_runs):
        nxt, rew = (np.asarray(a) for a in task(keys[i, 0], keys[i, 1], n_states, branches))
        values[i] = start_values(nxt, rew, policies[i], termination)
    return {"updates": np.arange(eval_every, n_updates + 1, eval_every),
            "start_value": values}
