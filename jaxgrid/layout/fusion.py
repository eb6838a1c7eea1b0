"""The fusion barrier: an identity XLA cannot fuse across.

Why :func:`barrier`: XLA's CPU fusion happily duplicates cheap elementwise producers into
every consumer. Without a boundary, the random-number and environment chain of a step is
recomputed once per Q-table entry (64 times on the 4x4 grid). A conditional with a
runtime predicate is a boundary fusion cannot cross (``optimization_barrier`` is no
substitute). Performance guide: "Fusion barriers".

Why :func:`reads_tables`: XLA:CPU compiles a fusion that contains a gather into a scalar
loop over its elements. An environment that reads its dynamics from tables
(:class:`~jaxgrid.envs.TabularMDP`, everything from ``from_gymnasium``) would then pull
the policy and its Threefry rounds, fused with its look-ups, into one lane at a time; the
loops put a barrier between the policy and such an environment's step. The built-in
grids, computed arithmetically, go without (performance guide: "Fusion barriers").

Why :class:`RowStore`: a learner works on rows ``[B, A]`` (actions last, as
:mod:`jaxgrid.learners.td` takes them), but an array the engine materialises (the
learner's state between steps, what ``act`` and ``evaluate`` hand on, ``ctx.barrier``)
is best stored actions-first ``[A, B]``, where each action's values of a block's lanes
are contiguous and the next phase reads them vectorised over lanes; carried as ``[B, A]``
they are read at a stride of ``A``. Only the storage is turned: the transposes become
index arithmetic inside the fusions next to them (performance guide: "Rows
actions-first").
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
from jax import lax
from jax.experimental.layout import Layout, with_layout_constraint

_ROW_MAJOR = Layout(major_to_minor=(0, 1))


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


@dataclasses.dataclass(frozen=True)
class RowStore:
    """How the engine stores the rows a learner hands it: every array of shape ``[B, A]``
    in a pytree is kept as ``[A, B]`` (see the module docstring), and given back ``[B, A]``.

    ``mask(x)`` marks those arrays (a pytree of bools, static while tracing); ``store(x,
    mask)`` and ``load(x, mask)`` turn the marked ones and are inverses, so storing and
    loading with the mask of the learner-side value is exact, whichever other arrays have
    that shape. ``store`` (the loop's carry) also fixes the stored array's layout
    (row-major, a block's lanes contiguous per action): left free, XLA makes the two
    transposes free by giving the carry the lane-strided layout instead
    (``tests/engine/test_fusion.py`` checks the carry). Across a :meth:`barrier` the
    layout stays XLA's choice: a row gathered from a lane-first table crosses it as
    gathered (forcing the row-major layout there was slower; performance guide, "Rows
    actions-first").
    """

    B: int  # lanes of a block
    A: int  # actions

    def mask(self, x: Any) -> Any:
        return jax.tree.map(lambda v: jnp.shape(v) == (self.B, self.A), x)

    def store(self, x: Any, mask: Any) -> Any:
        return jax.tree.map(lambda v, m: with_layout_constraint(v.T, _ROW_MAJOR) if m else v,
                            x, mask)

    def load(self, x: Any, mask: Any) -> Any:
        return jax.tree.map(lambda v, m: v.T if m else v, x, mask)

    def barrier(self, x: Any, one: jax.Array) -> Any:
        """:func:`barrier` with rows turned actions-first across it."""
        m = self.mask(x)
        return self.load(barrier(self.load(x, m), one), m)
