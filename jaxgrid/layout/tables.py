"""Per-lane tables inside a block of lanes, and how they are read and updated.

A learner's tables (Q-values, a second Q-table, eligibility traces, a model, logits) hold
``n`` entries per lane. Inside a block they are stored so that every read and update is
vectorised over the block's lanes without a scatter in the step loop (see
:mod:`jaxgrid.engine.step_loop` for why): :class:`Table` picks the layout from the table's
size and gives every access one name, so a learner never indexes a table by hand.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
from jax import lax
from jax.experimental.layout import Layout, with_layout_constraint

from jaxgrid.layout.fusion import barrier

#: The largest table stored lane-minor ``[n, B]`` and accessed with selects over all
#: entries (vectorised over lanes, no scatter), where the CPU is fast at that; larger
#: ones are stored lane-first ``[B, n]`` (a lane's Q-row is contiguous) and use gathers
#: and per-lane updates, whose cost does not grow with the table. Which of the two a run
#: uses for its small tables is its :class:`jaxgrid.engine.strategy.Strategy`
#: (performance guide: "Table layouts").
SELECT_MAX_ENTRIES = 64
#: Lane-first updates are loops over the block's lanes of ``dynamic_update_slice`` s,
#: unrolled by this much, rather than XLA's scatter (which XLA:CPU expands into a loop that
#: keeps its counter and indices in memory); unrolled further they ran a little faster
#: but compiled much longer (performance guide: "Table layouts").
UPDATE_UNROLL = 8
#: Single entries of lane-minor tables larger than this are gathered (one load per lane)
#: rather than selected (one select per entry, which grows with the table).
TAKE_SELECT_MAX_ENTRIES = 16

#: A lane-first table whose lanes are a multiple of this many entries apart (8 cache lines
#: of float32) gets :data:`PAD_ENTRIES` more per lane. Otherwise the same entry of every
#: lane falls in at most 8 of the L1 cache's 64 sets, 8 or more lanes per 8-way set, and
#: reading it for the whole block (as the start state's row is read at every step) misses
#: the cache; tables of other sizes gain nothing from padding, so they are left as they
#: are (performance guide: "Cache sets").
PAD_EVERY_ENTRIES = 128
PAD_ENTRIES = 16

#: ``[B, width]`` rows laid out entry-major, lanes contiguous (the lane-minor table's order)
_ENTRIES_MAJOR = Layout(major_to_minor=(1, 0))


def additive_identity(T: jax.Array) -> jax.Array:
    """The additive identity of ``T``'s dtype that keeps every bit: -0.0 for floats (+0.0
    would turn -0.0 into +0.0), 0 for integers."""
    return jnp.array(-0.0 if jnp.issubdtype(T.dtype, jnp.floating) else 0, T.dtype)


def _what(x: Any) -> str:
    """``x`` for an error message: its type and value, or its array shape and dtype."""
    if hasattr(x, "shape") and hasattr(x, "dtype"):
        return f"an array of shape {tuple(x.shape)} ({x.dtype})"
    return f"the {type(x).__name__} {x!r:.40}"


@dataclasses.dataclass(frozen=True)
class Table:
    """Layout of a per-lane table of ``n`` entries in a block of ``B`` lanes.

    A learner need not know the storage: it makes tables with :meth:`full` or
    :meth:`from_lane_first` and reads and writes them only through these methods, with
    per-lane values ``[B]``. Rows come as ``[B, width]`` (a lane's row last, as
    :mod:`jaxgrid.learners.td` takes them), whatever the storage; where the engine keeps
    them between phases it stores them actions-first
    (:class:`jaxgrid.layout.fusion.RowStore`).

    Storage: tables of at most ``select_max`` entries are lane-minor ``[n, B]`` and
    accessed with selects over all entries; larger ones are lane-first ``[B, stride]``
    (:attr:`stride`: ``n``, padded where cache sets require it) and accessed with gathers
    and per-lane updates. ``select_max`` comes from the run's
    :class:`~jaxgrid.engine.strategy.Strategy` (0: every table lane-first). Indices are
    converted to unsigned, so that indexing adds no negative-index wrap. Both layouts
    give identical numbers (tested bitwise). Whole-table arithmetic of tables of the same
    layout (``T1 + T2``, ``T * 0.5``) is plain array arithmetic; per-lane values combine
    with a table through :meth:`scale`, :meth:`axpy` and :meth:`select`.

    Shapes below: ``[B]`` a per-lane array, ``T`` a table of this layout (its storage's
    shape is never needed: ``[B, n]`` arrays go in through :meth:`from_lane_first` and
    come out through :meth:`to_lane_first`). Every method checks its arguments' shapes
    while it is traced and names the method and argument in its error.

    Attributes:
        n: the entries of each lane's table (``S * A`` for ``ctx.q_table``, entry
            ``s * A + a``; ``S`` for ``ctx.state_table``).
        B: the lanes of the block (``ctx.n_lanes``).
        select_max: the largest table stored lane-minor (the run's strategy).
    """

    n: int
    B: int
    select_max: int = SELECT_MAX_ENTRIES

    @property
    def lane_first(self) -> bool:
        """Whether the table is stored ``[B, n]`` (else ``[n, B]``); for the engine and
        tests, a learner does not need it."""
        return self.n > self.select_max

    @property
    def gathers(self) -> bool:
        """Whether :meth:`get` reads with a gather, else with selects over the entries.

        The CPU compiler turns a fusion that contains a gather into a loop over the lanes,
        one at a time, and pulls the arithmetic of its index into that loop; so a learner
        that computes an index (a draw scaled to a count) materialises it first
        (``ctx.barrier``) where this is true.
        """
        return self.lane_first or self.n > TAKE_SELECT_MAX_ENTRIES

    @property
    def stride(self) -> int:
        """The entries stored per lane, ``n`` or more.

        ``n``, plus ``PAD_ENTRIES`` (16, never read) for a lane-first table of a multiple
        of ``PAD_EVERY_ENTRIES`` (128) entries, against cache-set conflicts.
        """
        pad = self.lane_first and self.n % PAD_EVERY_ENTRIES == 0
        return self.n + PAD_ENTRIES if pad else self.n

    # --- argument checks (while tracing: static shapes only, nothing is computed) -------
    @property
    def _shape(self) -> tuple[int, int]:
        return (self.B, self.stride) if self.lane_first else (self.n, self.B)

    def _table(self, method: str, name: str, T: Any) -> None:
        if not hasattr(T, "shape") or T.shape != self._shape:
            raise ValueError(
                f"Table.{method}: {name} must be a table of this layout ({self.n} entries "
                f"x {self.B} lanes, stored as {self._shape}; made by full or "
                f"from_lane_first), got {_what(T)}")

    def _lanes_arg(self, method: str, name: str, x: Any, width: int | None = None) -> None:
        want = (self.B,) if width is None else (self.B, width)
        if hasattr(x, "shape") and x.shape == want:
            return
        shape = "[B]" if width is None else "[B, width]"
        if not hasattr(x, "shape") or x.shape == ():
            hint = (f"; for one value in every lane pass jnp.full({self.B}, value)"
                    if width is None else "")
            raise TypeError(f"Table.{method}: {name} must be an array {shape} = {want}, one "
                            f"per lane (B = {self.B}), got {_what(x)}{hint}")
        raise ValueError(f"Table.{method}: {name} must be an array {shape} = {want}, one "
                         f"per lane (B = {self.B}), got {_what(x)}")

    def _width(self, method: str, width: Any) -> None:
        if not isinstance(width, int) or width < 1 or self.n % width:
            raise ValueError(f"Table.{method}: width must be a Python int that divides the "
                             f"table's {self.n} entries (the row length, e.g. ctx.n_actions), "
                             f"got {width!r}")

    def _entry(self, idx: jax.Array) -> jax.Array:
        """``idx`` as the unsigned index of a single entry, masked to the bits of ``n - 1``:
        a no-op for the entries of a table, but it tells the compiler the index is not
        negative, so a gather's clamp of every lane's index loses its lower half. Row and
        update starts are left alone: masked the same way they ran slower (performance
        guide, "Appendix: measurements")."""
        return idx.astype(jnp.uint32) & jnp.uint32((1 << (self.n - 1).bit_length()) - 1)

    def _lanes(self) -> jax.Array:
        return jnp.arange(self.B, dtype=jnp.uint32)

    def _update_lanes(self, T: jax.Array, start: jax.Array, width: int, new: Any) -> jax.Array:
        """Lane-first ``T`` with ``T[l, start[l]:start[l] + width] = new(l, old)`` for every
        lane ``l`` (``old``: those entries, ``[1, width]``), lane after lane."""
        start = start.astype(jnp.uint32)

        def lane(l: jax.Array, T: jax.Array) -> jax.Array:
            at = (l.astype(jnp.uint32), start[l])
            return lax.dynamic_update_slice(T, new(l, lax.dynamic_slice(T, at, (1, width))), at)

        return lax.fori_loop(0, self.B, lane, T, unroll=UPDATE_UNROLL)

    def per_lane(self, x: jax.Array) -> jax.Array:
        """A per-lane value ``x`` ``[B]`` shaped to broadcast against a table
        (``[B, 1]`` or ``[1, B]``)."""
        self._lanes_arg("per_lane", "x", x)
        return x[:, None] if self.lane_first else x[None]

    # --- whole tables -------------------------------------------------------------------
    def from_lane_first(self, x: jax.Array) -> jax.Array:
        """A table from a lane-first array.

        Args:
            x: ``[B, n]``, entry ``i`` of lane ``l`` at ``x[l, i]`` (``ctx.q0`` is one).
        Returns:
            The table ``T`` holding those entries.
        """
        self._lanes_arg("from_lane_first", "x", x, self.n)
        if not self.lane_first:
            return x.T
        return jnp.pad(x, ((0, 0), (0, self.stride - self.n))) if self.stride > self.n else x

    def to_lane_first(self, T: jax.Array) -> jax.Array:
        """The lane-first array ``[B, n]`` of table ``T`` (what ``values`` returns)."""
        self._table("to_lane_first", "T", T)
        return T[:, :self.n] if self.lane_first else T.T

    def full(self, value: Any, dtype: Any) -> jax.Array:
        """A table with every entry of every lane ``value`` (of ``dtype``)."""
        shape = (self.B, self.stride) if self.lane_first else (self.n, self.B)
        return jnp.full(shape, value, dtype)

    def scale(self, T: jax.Array, x: jax.Array) -> jax.Array:
        """Every entry of lane ``l`` times ``x[l]``: ``T * x`` (``x`` ``[B]``)."""
        self._table("scale", "T", T)
        return T * self.per_lane(x)

    def axpy(self, T: jax.Array, a: jax.Array, X: jax.Array) -> jax.Array:
        """``T + a * X`` per lane: ``T[i] + a[l] * X[i]`` for every entry ``i`` of lane
        ``l`` (``a`` ``[B]``; ``X`` a table of this layout)."""
        self._table("axpy", "T", T)
        self._table("axpy", "X", X)
        return T + self.per_lane(a) * X

    def select(self, cond: jax.Array, T: Any, other: Any) -> jax.Array:
        """Per lane, the entries of ``T`` where ``cond[l]``, else those of ``other``.

        Args:
            cond: bool ``[B]``.
            T, other: tables of this layout, or scalars (``select(keep, E, 0.0)``).
        """
        self._lanes_arg("select", "cond", cond)
        for name, v in (("T", T), ("other", other)):
            if jnp.ndim(v):
                self._table("select", name, v)
        return jnp.where(self.per_lane(cond), T, other)

    # --- rows -------------------------------------------------------------------------
    def row(self, T: jax.Array, s: jax.Array, width: int) -> jax.Array:
        """Entries ``s[l] * width + j`` for ``j < width`` of every lane ``l``.

        Args:
            T: the table; ``s``: int32 ``[B]``, the row of each lane (a state, for a
                Q-table with ``width`` the number of actions); ``width``: the row length.
        Returns:
            ``[B, width]``: lane ``l``'s row in ``out[l]``.
        """
        self._table("row", "T", T)
        self._lanes_arg("row", "s", s)
        self._width("row", width)
        if self.lane_first:
            # one gather of B rows: one gather per entry ([B] each, so that the rows need no
            # transpose where the engine keeps them) was slower (guide: "Table layouts")
            base = (s * width).astype(jnp.uint32)
            return jax.vmap(lambda t, b: lax.dynamic_slice(t, (b,), (width,)))(T, base)
        n_rows = self.n // width
        hit = [s == i for i in range(n_rows)]  # shared by the columns
        cols = []
        for j in range(width):
            v = T[j]
            for i in range(1, n_rows):
                v = jnp.where(hit[i], T[i * width + j], v)
            cols.append(v)
        return jnp.stack(cols).T  # built per entry across lanes, the storage's orientation

    def fixed_row(self, T: jax.Array, s: int, width: int) -> jax.Array:
        """Row ``s`` (a Python int, the same for every lane) as ``[B, width]``."""
        self._table("fixed_row", "T", T)
        self._width("fixed_row", width)
        if not isinstance(s, int) or not 0 <= s < self.n // width:
            raise ValueError(f"Table.fixed_row: s must be a Python int in [0, "
                             f"{self.n // width}), the row of every lane, got {s!r}")
        if self.lane_first:
            return jnp.stack([T[:, s * width + j] for j in range(width)]).T
        return jnp.stack([T[s * width + j] for j in range(width)]).T

    def row_add(self, T: jax.Array, s: jax.Array, delta: jax.Array, width: int) -> jax.Array:
        """``T[s[l] * width + j] += delta[l, j]`` for ``j < width`` and every lane ``l``.

        Args:
            T: the table; ``s``: int32 ``[B]``; ``delta``: ``[B, width]`` (a row as
                :meth:`row` returns it); ``width``: the row length.
        Returns:
            The updated table: one pass over a small table, a loop over the lanes of a large one.
        """
        self._table("row_add", "T", T)
        self._lanes_arg("row_add", "s", s)
        self._width("row_add", width)
        self._lanes_arg("row_add", "delta", delta, width)
        if self.lane_first:
            return self._update_lanes(T, s * width, width, lambda l, old: old + delta[l][None])
        rows = jnp.arange(self.n, dtype=jnp.int32)[:, None]
        # laid out as the table is: left to XLA, the softmax learners' gradient rows were
        # computed lane-strided (performance guide: "Rows actions-first")
        delta = with_layout_constraint(delta, _ENTRIES_MAJOR)
        tiled = jnp.tile(delta.T, (self.n // width, 1))  # entry i gets delta[i % width]
        return T + jnp.where(rows // width == s[None], tiled, additive_identity(T))  # see add()

    def fence(self, x: Any, one: jax.Array) -> Any:
        """``x`` (a pytree of per-lane arrays), materialised where :meth:`get` reads this
        table with a gather, else ``x`` itself; the same values either way.

        For indices computed from this table's entries (a draw scaled to a count read from
        it, the entry that count picks): XLA:CPU compiles a fusion that contains a gather
        into a loop over the lanes, one at a time, and pulls the index arithmetic into that
        loop; a :func:`~jaxgrid.layout.fusion.barrier` keeps it vectorised. With selects
        there is no such loop and the barrier would only cost (performance guide:
        "Gathers and computed indices"). ``one`` is the runtime 1 of the barrier
        (``ctx.one``).
        """
        return barrier(x, one) if self.gathers else x

    # --- single entries ---------------------------------------------------------------
    def get(self, T: jax.Array, idx: jax.Array) -> jax.Array:
        """``T[idx[l]]`` of every lane ``l``.

        Args:
            T: the table; ``idx``: int32 ``[B]``, an entry of each lane (``s * A + a``).
        Returns:
            ``[B]``, of ``T``'s dtype.
        """
        self._table("get", "T", T)
        self._lanes_arg("get", "idx", idx)
        if self.lane_first:
            return T[self._lanes(), self._entry(idx)]
        if self.n > TAKE_SELECT_MAX_ENTRIES:
            return T[self._entry(idx), self._lanes()]
        v = T[0]
        for i in range(1, self.n):
            v = jnp.where(idx == i, T[i], v)
        return v

    def add(self, T: jax.Array, idx: jax.Array, delta: jax.Array) -> jax.Array:
        """``T[idx[l]] += delta[l]`` for every lane ``l`` (``idx``, ``delta`` ``[B]``);
        returns the updated table."""
        self._table("add", "T", T)
        self._lanes_arg("add", "idx", idx)
        self._lanes_arg("add", "delta", delta)
        if self.lane_first:
            return self._update_lanes(T, idx, 1, lambda l, old: old + delta[l])
        # T + (delta or -0.0), not where(hit, T + delta, T): the same bits (x + -0.0 is x
        # for every x, -0.0 included), but a select between a new value and the table
        # itself compiles to masked stores, which AMD Zen CPUs execute slowly (performance
        # guide: "Table layouts").
        rows = jnp.arange(self.n, dtype=jnp.int32)[:, None]
        return T + jnp.where(rows == idx[None], delta[None], additive_identity(T))

    def set(self, T: jax.Array, idx: jax.Array, value: jax.Array,
            mask: jax.Array | None = None) -> jax.Array:
        """``T[idx[l]] = value[l]`` for every lane ``l`` where ``mask[l]``.

        Args:
            T: the table; ``idx``: int32 ``[B]``; ``value``: ``[B]`` (cast to ``T``'s
                dtype); ``mask``: bool ``[B]``, the lanes that write (default: all).
        Returns:
            The updated table.
        """
        self._table("set", "T", T)
        self._lanes_arg("set", "idx", idx)
        self._lanes_arg("set", "value", value)
        if mask is not None:
            self._lanes_arg("set", "mask", mask)
        value = value.astype(T.dtype)
        if self.lane_first:
            if mask is None:
                return self._update_lanes(T, idx, 1, lambda l, old: value[l][None, None])
            return self._update_lanes(T, idx, 1,
                                      lambda l, old: jnp.where(mask[l], value[l], old))
        rows = jnp.arange(self.n, dtype=jnp.int32)[:, None]
        hit = rows == idx[None] if mask is None else (rows == idx[None]) & mask[None]
        return jnp.where(hit, value[None], T)
