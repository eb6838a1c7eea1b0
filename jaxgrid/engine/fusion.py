"""The fusion barrier: an identity XLA cannot fuse across.

Why :func:`barrier`: XLA's CPU fusion happily duplicates cheap elementwise producers into
every consumer. Without a boundary, the random-number and environment chain of a step is
recomputed once per Q-table entry (64 times on the 4x4 grid, 10x slower). A conditional
with a runtime predicate is a boundary fusion cannot cross (``optimization_barrier`` is
no substitute: measured 0.07x).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from jax import lax


def barrier(x: Any, one: jax.Array) -> Any:
    """Identity that XLA cannot fuse across (see the module docstring); on backends other
    than the CPU a plain identity."""
    if jax.default_backend() != "cpu":
        return x
    return lax.cond(one > 0, lambda v: v, lambda v: jax.tree.map(jnp.zeros_like, v), x)
