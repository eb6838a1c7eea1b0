"""``Context.policy_word``: the word the step loop draws ahead for ``act``."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from jaxgrid import rng
from jaxgrid.learners.protocol import Context

B, A = 8, 4


def _context() -> Context:
    keys = rng.lane_keys(3, np.arange(B))
    z = jnp.zeros((B,), jnp.int32)
    return Context(n_states=1, n_actions=A, n_lanes=B, start_state=0, s0=z, hp={},
                   q0=jnp.zeros((B, A)), k0=jnp.asarray(keys[:, 0]),
                   k1=jnp.asarray(keys[:, 1]), tie_break="first", learner_stream=16,
                   one=jnp.int32(1), eps0=jnp.zeros((B,)))


def test_the_policy_word_stands_for_the_agent_stream_only():
    """With ``policy_word`` set, ``word(t, rng.AGENT)`` and the policies drawing from it
    return that word; every other stream is drawn from the lane's key as without it."""
    ctx = _context()
    t = jnp.uint32(5)
    marker = jnp.arange(B, dtype=jnp.uint32) * jnp.uint32(0x01000193)  # not a Threefry word
    acting = dataclasses.replace(ctx, policy_word=marker)
    np.testing.assert_array_equal(acting.word(t, rng.AGENT), marker)
    for stream in (rng.ACTION, rng.TIE, ctx.learner_stream):
        np.testing.assert_array_equal(acting.word(t, stream), ctx.word(t, stream))
    np.testing.assert_array_equal(ctx.word(t, rng.AGENT),  # unset: drawn from the key
                                  rng.random_word(ctx.k0, ctx.k1, t, rng.AGENT))
    assert not np.array_equal(ctx.word(t, rng.AGENT), marker)
    rows = jnp.zeros((B, A)).at[:, 2].set(1.0)
    eps = jnp.full((B,), 0.5)
    a, explore = acting.epsilon_greedy(rows, t, eps)
    want_a, want_explore = ctx.epsilon_greedy(rows, t, eps, marker)
    np.testing.assert_array_equal(a, want_a)
    np.testing.assert_array_equal(explore, want_explore)

