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
:func:`run` evaluates it on the host in float64 to within ``tol`` (:func:`start_values`:
``v_pi(0)`` of the task's exact model, by iterating the policy's Bellman equation with
guaranteed error bounds; a dense linear solve per policy would cost minutes at the book's
200 tasks). Run ``i``'s task draws its next states from the blocks ``(j, NEXT)`` and its
rewards from ``(j, REWARD)`` (two normals per block, :func:`jaxgrid.rng.
normal_pair`), ``j`` counting the ``(s, a, branch)`` triples in C order, under the key
``fold_in(PRNGKey(seed), first_run + i)``.
"""

from __future__ import annotations

import functools
import os
from concurrent.futures import ThreadPoolExecutor

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from jaxgrid import rng
from jaxgrid.envs.random_mdp import drawer, task
from jaxgrid.planning import dyna
from jaxgrid.validation import check_choice, check_in_range, check_int

DISTRIBUTIONS = ("uniform", "on_policy")
N_ACTIONS = 2
#: Tasks drawn again on the host per compiled call, the last call padded to it (one call
#: per task, op by op, took a sixth of Figure 8.8's time).
TASKS_PER_CALL = 64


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
                 termination: float, tol: float = 1e-10) -> np.ndarray:
    r"""``v_pi(0)`` float64 of each greedy policy ``[C, S]`` on one run's task, within
    ``tol``.

    With ``g = 1 - termination`` the policy's values solve ``v = r_pi + g P_pi v``,
    ``r_pi(s) = g mean_i rew[s, pi(s), i]``, ``P_pi`` the uniform mix of the ``b``
    branches (Sutton & Barto, eq. 4.4; the terminal state's value is 0).

    * ``b = 1``: the policy's path from state 0 is deterministic, so ``v_pi(0) = sum_k
      g^k r_pi(s_k)``, summed until the tail bound ``g^K max|r_pi| / (1 - g)`` is below
      ``tol``.
    * ``b > 1``: ``v <- T v = r_pi + g P_pi v`` from ``v = 0``. With the residual ``d = T v
      - v``, ``v_pi`` lies between ``T v + g min(d) / (1 - g)`` and ``T v + g max(d) / (1 -
      g)`` (MacQueen's bounds: ``(I - g P_pi)^{-1}`` is positive with row sums ``1 / (1 -
      g)``); iterate until half that width is at most ``tol`` and return the midpoint. The
      width shrinks with the second eigenvalue of ``P_pi``, small for random branches:
      a few dozen sweeps where plain iteration needs about 250 (``tol = 1e-10``, ``g =
      0.9``).
    """
    S, _, b = nxt.shape
    g = 1.0 - float(termination)
    pol = policies.astype(np.int64)
    C, rows = len(pol), np.arange(S)
    r_pi = g * rew.astype(np.float64)[rows, pol].mean(axis=-1)  # [C, S]
    n_pi = nxt[rows, pol]  # [C, S, b]
    big = float(np.abs(r_pi).max(initial=0.0))
    if g == 0.0 or big == 0.0:
        return r_pi[:, 0].copy()
    # sweeps after which g^K max|r_pi| / (1 - g) <= tol: plain iteration's guarantee
    sweeps = max(1, int(np.ceil(np.log(tol * (1 - g) / big) / np.log(g))) + 1)
    c = np.arange(C)
    if b == 1:
        s, value, weight = np.zeros(C, np.int64), np.zeros(C), 1.0
        for _ in range(sweeps):
            value += weight * r_pi[c, s]
            s, weight = n_pi[c, s, 0], weight * g
        return value
    scale, v = g / (1.0 - g), np.zeros((C, S))
    # one take per sweep (the fast gather), branch-major so that the branches' sum adds
    # whole [C, S] planes (a sum over a last axis of b entries took two thirds of the time)
    flat = (c[None, :, None] * S + n_pi.transpose(2, 0, 1)).reshape(-1)
    for _ in range(sweeps):  # the bounds' width is at most the plain guarantee's
        tv = r_pi + (g / b) * v.reshape(-1).take(flat).reshape(b, C, S).sum(axis=0)
        d = tv - v
        lo, hi = d.min(axis=1), d.max(axis=1)
        if scale * (hi - lo).max() / 2 <= tol:
            break
        v = tv
    return tv[:, 0] + scale * (lo + hi) / 2


def run(distribution: str, *, n_states: int = 1000, branches: int = 1,
        n_updates: int = 20_000, eval_every: int = 1000, n_runs: int = 20, seed: int = 0,
        first_run: int = 0, epsilon: float = 0.1, termination: float = 0.1,
        tol: float = 1e-10) -> dict[str, np.ndarray]:
    """Figure 8.8 for one distribution (``"uniform"`` or ``"on_policy"``): ``{"updates":
    [C], "start_value": [run, C]}``, the value of state 0 under the greedy policy after
    each ``eval_every`` expected updates (``eval_every`` must divide ``n_updates``),
    within ``tol > 0`` of its exact value (:func:`start_values`)."""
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
    tol = check_in_range("tol", tol, 0.0, np.inf, lo_open=True, hi_open=True)
    keys = rng.lane_keys(seed, np.arange(first_run, first_run + n_runs))
    fn = _compiled(n_states, branches, distribution, n_updates, eval_every, float(epsilon),
                   float(termination))
    policies = np.asarray(fn(keys[:, 0], keys[:, 1]))
    values = np.empty((n_runs, policies.shape[1]))
    draw, shape = drawer(n_states, N_ACTIONS, branches), (n_states, N_ACTIONS, branches)
    # the runs evaluated on every core: NumPy's loops free the GIL (Figure 8.8 on 2 cores:
    # 48 -> 33 s); each run's value is its own, whichever thread computes it
    with ThreadPoolExecutor(os.cpu_count() or 1) as pool:
        for first in range(0, n_runs, TASKS_PER_CALL):  # the tasks, a call at a time
            chunk = keys[first:first + TASKS_PER_CALL]
            padded = np.concatenate([chunk, np.repeat(chunk[-1:], TASKS_PER_CALL - len(chunk),
                                                      axis=0)])  # one compiled shape
            nxt, rew = (np.asarray(a)[:len(chunk)] for a in draw(padded))

            def one(i, nxt=nxt, rew=rew, first=first):
                return start_values(nxt[i].reshape(shape), rew[i].reshape(shape),
                                    policies[first + i], termination, tol)

            values[first:first + len(nxt)] = list(pool.map(one, range(len(nxt))))
    return {"updates": np.arange(eval_every, n_updates + 1, eval_every),
            "start_value": values}
