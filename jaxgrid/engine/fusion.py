"""The fusion barrier: an identity XLA cannot fuse across.

Why :func:`barrier`: XLA's CPU fusion happily duplicates cheap elementwise producers into
every consumer. Without a boundary, the random-number and environment chain of a step is
recomputed once per Q-table entry (64 times on the 4x4 grid, 10x slower). A conditional
with a runtime predicate is a boundary fusion cannot cross (``optimization_barrier`` is
no substitute: measured 0.07x).

Why :func:`reads_tables`: XLA:CPU compiles a fusion that contains a gather into a scalar
loop over its elements. An environment that reads its dynamics from tables
(:class:`~jaxgrid.envs.TabularMDP`, everything from ``from_gymnasium``) would then pull
the policy and its Threefry rounds, fused with its look-ups, into one lane at a time; the
loops put a barrier between the policy and such an environment's step. Measured on an
AMD EPYC (Zen 3, AVX2), Q-learning, 10^4 seeds, same run: Taxi 1.47x, FrozenLake 8x8
1.78x, CliffWalking 1.53x faster with it; the built-in grids, computed arithmetically,
0.87-1.10x, so they go without.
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


def reads_tables(fn: Any, *args: Any) -> bool:
    """Whether ``fn(*args)`` reads arrays at computed indices: a ``gather`` or
    ``dynamic_slice`` anywhere in its jaxpr (traced abstractly, nothing is computed)."""
    abstract = jax.tree.map(lambda v: jax.ShapeDtypeStruct(jnp.shape(v), jnp.result_type(v)),
                            args)
    return any(eqn.primitive.name in ("gather", "dynamic_slice")
               for eqn in _equations(jax.make_jaxpr(fn)(*abstract).jaxpr))


def _equations(jaxpr: Any) -> Any:
    """Every equation of ``jaxpr``, and of the jaxprs in its equations' parameters."""
    for eqn in jaxpr.eqns:
        yield eqn
        for value in eqn.params.values():
            for sub in value if isinstance(value, tuple | list) else (value,):
                inner = getattr(sub, "jaxpr", sub)
                if hasattr(inner, "eqns"):
                    yield from _equations(inner)
