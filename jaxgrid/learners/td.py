"""Tabular TD learning rules and the epsilon-greedy policy, as small pure functions.

Naming and shapes follow rlax: ``q_tm1`` are the action values at the state where the
action ``a_tm1`` was taken, ``r_t`` and ``discount_t`` the reward and discount of the
transition (``discount_t = gamma * (1 - terminated)``), ``q_t`` the action values at the
next state. Actions are on the last axis; every other axis is a batch axis. Each
function returns the TD error; the update is ``Q(s, a) += alpha * td``.

The last axis is processed by explicit slices rather than gathers/reductions, which
keeps every operation elementwise over the batch (cheap to fuse on CPU).

Tie-breaking: ``argmax_first`` returns the first maximising action, like ``np.argmax``
in the tutorial. The greedy part of ``epsilon_greedy_probs`` follows the same rule.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

Array = jax.Array


def _check(q: Array, *others: Array) -> int:
    if q.ndim < 1:
        raise ValueError(f"action values need an action axis, got shape {q.shape}")
    batch = q.shape[:-1]
    for x in others:
        if jnp.shape(x) not in (batch, ()):
            raise ValueError(f"expected batch shape {batch} or scalar, got {jnp.shape(x)}")
    return q.shape[-1]


def take(q: Array, a: Array) -> Array:
    """``q[..., a]`` for an integer array ``a`` of the batch shape."""
    n = q.shape[-1]
    out = q[..., 0]
    for b in range(1, n):
        out = jnp.where(a == b, q[..., b], out)
    return out


def max_value(q: Array) -> Array:
    out = q[..., 0]
    for b in range(1, q.shape[-1]):
        out = jnp.maximum(out, q[..., b])
    return out


def argmax_first(q: Array) -> Array:
    """Index of the first maximum on the last axis (``np.argmax`` tie-breaking); int32."""
    best = q[..., 0]
    idx = jnp.zeros(best.shape, jnp.int32)
    for b in range(1, q.shape[-1]):
        better = q[..., b] > best
        idx = jnp.where(better, b, idx)
        best = jnp.where(better, q[..., b], best)
    return idx


def argmax_random(q: Array, u: Array) -> Array:
    """A uniformly random maximiser, chosen by the uniform ``u`` in [0, 1)."""
    n = q.shape[-1]
    best = max_value(q)
    ties = [q[..., b] == best for b in range(n)]
    count = sum(t.astype(jnp.int32) for t in ties)
    k = jnp.minimum(jnp.floor(u * count.astype(jnp.float32)).astype(jnp.int32), count - 1)
    idx = jnp.zeros(best.shape, jnp.int32)
    seen = jnp.zeros(best.shape, jnp.int32)
    for b in range(n):
        hit = ties[b] & (seen == k)
        idx = jnp.where(hit, b, idx)
        seen = seen + ties[b].astype(jnp.int32)
    return idx


def epsilon_greedy_probs(q: Array, epsilon: Array) -> Array:
    """Action probabilities of epsilon-greedy w.r.t. ``q`` (greedy = first maximum).

    ``pi(a) = epsilon / |A| + (1 - epsilon) * [a == argmax_first(q)]``.
    """
    n = q.shape[-1]
    greedy = argmax_first(q)
    eps = jnp.asarray(epsilon, q.dtype)[..., None]
    onehot = (greedy[..., None] == jnp.arange(n)).astype(q.dtype)
    return eps / n + (1.0 - eps) * onehot


def q_learning_target(r_t: Array, discount_t: Array, q_t: Array) -> Array:
    """Q-learning's TD target ``r_t + discount_t * max_a q_t[a]``."""
    return r_t + discount_t * max_value(q_t)


def q_learning(q_tm1: Array, a_tm1: Array, r_t: Array, discount_t: Array, q_t: Array) -> Array:
    """Q-learning TD error (Watkins 1989; Sutton & Barto 2018, eq. 6.8).

    ``td = r_t + discount_t * max_a q_t[a] - q_tm1[a_tm1]``.
    """
    _check(q_tm1, a_tm1, r_t, discount_t)
    return q_learning_target(r_t, discount_t, q_t) - take(q_tm1, a_tm1)


def sarsa(
    q_tm1: Array, a_tm1: Array, r_t: Array, discount_t: Array, q_t: Array, a_t: Array
) -> Array:
    """SARSA TD error (Rummery & Niranjan 1994; Sutton & Barto 2018, eq. 6.7).

    ``td = r_t + discount_t * q_t[a_t] - q_tm1[a_tm1]``.
    """
    _check(q_tm1, a_tm1, r_t, discount_t, a_t)
    return r_t + discount_t * take(q_t, a_t) - take(q_tm1, a_tm1)


def expected_sarsa(
    q_tm1: Array, a_tm1: Array, r_t: Array, discount_t: Array, q_t: Array, probs_a_t: Array
) -> Array:
    """Expected SARSA TD error (Sutton & Barto 2018, eq. 6.9).

    ``td = r_t + discount_t * sum_a pi(a|s_t) q_t[a] - q_tm1[a_tm1]``.
    """
    _check(q_tm1, a_tm1, r_t, discount_t)
    expected = sum(probs_a_t[..., b] * q_t[..., b] for b in range(q_t.shape[-1]))
    return r_t + discount_t * expected - take(q_tm1, a_tm1)


def double_q_learning(
    q_tm1: Array,
    a_tm1: Array,
    r_t: Array,
    discount_t: Array,
    q_t_value: Array,
    q_t_selector: Array,
) -> Array:
    """Double Q-learning TD error (van Hasselt 2010; Sutton & Barto 2018, Sec. 6.7).

    ``td = r_t + discount_t * q_t_value[argmax_a q_t_selector[a]] - q_tm1[a_tm1]``: the
    table being updated selects the action, the other one evaluates it.
    """
    _check(q_tm1, a_tm1, r_t, discount_t)
    return r_t + discount_t * take(q_t_value, argmax_first(q_t_selector)) - take(q_tm1, a_tm1)

