"""Eligibility traces of the lambda learners (Sutton & Barto 2018, Ch. 12), shared.

A trace table ``E`` has the layout of the Q-table (``ctx.q_table``). Each step of
Q(lambda) and SARSA(lambda): :func:`visit` marks the pair taken, ``Q += alpha * delta *
E``, then :func:`decay` multiplies every trace by ``gamma * lambda`` (0 after the last
step of an episode, so that traces start at 0 in every episode). :func:`update` is the
whole step, optionally after cutting the traces (Watkins's Q(lambda) after a
non-greedy action).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxgrid.layout.tables import Table

Array = jax.Array


def visit(table: Table, e: Array, idx: Array, replacing: Array, mask: Array) -> Array:
    """The traces after visiting entry ``idx``: ``E(idx) += 1`` (accumulating traces), or
    ``E(idx) = 1`` in the lanes where ``replacing`` (replacing traces, written only where
    ``mask``).

    Args:
        table: the layout of ``e``; ``e``: the trace table; ``idx``: int32 ``[B]``, the
            entry visited (``s * A + a``); ``replacing``, ``mask``: bool ``[B]``.
    Returns:
        The updated trace table.
    """
    one = jnp.ones(idx.shape, e.dtype)
    return table.select(replacing, table.set(e, idx, one, mask), table.add(e, idx, one))


def decay(table: Table, e: Array, factor: Array) -> Array:
    """Every trace of lane ``l`` times ``factor[l]`` (``[B]``, e.g. ``gamma * lambda``)."""
    return table.scale(e, factor)


def update(table: Table, q: Array, e: Array, idx: Array, step: Array, *, replacing: Array,
           learn: Array, factor: Array, keep: Array | None = None) -> tuple[Array, Array]:
    """One step of a lambda learner: ``(Q', E')``.

    Args:
        table: the layout of ``q`` and ``e`` (``ctx.q_table``).
        q, e: the Q-table and its traces.
        idx: int32 ``[B]``, the pair taken (``s * A + a``).
        step: float32 ``[B]``, ``alpha * delta`` (0 where a lane does not learn).
        replacing: bool ``[B]``, replacing (else accumulating) traces.
        learn: bool ``[B]``, the lanes that learn (replacing traces are set only there).
        factor: float32 ``[B]``, the decay after the update (``gamma * lambda``, 0 at the
            end of an episode).
        keep: bool ``[B]`` or None: where not ``keep``, the traces are cut to 0 before the
            visit (Watkins's Q(lambda): the action taken was not greedy).
    Returns:
        ``(q + step * E, decay(E, factor))`` with ``E`` the traces after the cut and visit.
    """
    if keep is not None:
        e = table.select(keep, e, 0.0)
    e = visit(table, e, idx, replacing, learn)
    return table.axpy(q, step, e), decay(table, e, factor)
