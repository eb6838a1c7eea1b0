"""Shared parts of the softmax-policy learners (actor-critic, REINFORCE).

The policy is ``pi(.|s) = softmax(theta[s] / temperature)``; ``q_init`` sets the initial
logits ``theta`` and ``Result.q`` reports the final ones (so ``Result.greedy_policy()`` is
the most probable action). ``epsilon`` is not used. An exploration action is a sampled
action that differs from ``argmax theta[s]`` (first maximum).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxgrid.learners.protocol import Context, Hyperparam, real

TEMPERATURE = Hyperparam("temperature", 1.0, real(0.0, float("inf"), lo_open=True,
                                                   hi_open=True),
                         "softmax temperature of the policy (default 1)")


def grad_log_pi(ctx: Context, logits: jax.Array, a: jax.Array) -> jax.Array:
    """``d log pi(a|s) / d theta[s]`` ``[B, A]`` = ``(onehot(a) - pi(s)) / temperature``."""
    temperature = ctx.hp["temperature"][:, None]
    pi = jax.nn.softmax(logits / temperature, axis=-1)
    onehot = (a[:, None] == jnp.arange(ctx.n_actions)).astype(pi.dtype)
    return (onehot - pi) / temperature
