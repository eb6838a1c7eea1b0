"""Table: every access gives the same numbers whatever the storage (lane-minor, lane-first,
lane-first padded), against NumPy on the lane-first view."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from jaxgrid.layout import tables
from jaxgrid.layout.tables import Table

B, A = 8, 4
#: (entries, select_max): lane-minor; lane-first; lane-first padded (a multiple of 128)
LAYOUTS = [(64, 64), (192, 0), (256, 0), (1024, 64)]


@pytest.mark.parametrize(("n", "select_max"), LAYOUTS)
def test_every_access_matches_numpy(n, select_max):
    t = Table(n, B, select_max)
    padded = t.lane_first and n % tables.PAD_EVERY_ENTRIES == 0
    assert t.stride == n + (tables.PAD_ENTRIES if padded else 0)
    rng = np.random.default_rng(n)
    x = rng.normal(size=(B, n)).astype(np.float32)
    T = t.from_lane_first(jnp.asarray(x))
    assert T.shape == ((B, t.stride) if t.lane_first else (n, B))
    np.testing.assert_array_equal(t.to_lane_first(T), x)
    assert t.to_lane_first(t.full(2.5, jnp.float32)).shape == (B, n)

    lanes = np.arange(B)
    idx = rng.integers(0, n, B).astype(np.int32)
    s = rng.integers(0, n // A, B).astype(np.int32)
    d = rng.normal(size=B).astype(np.float32)
    rows = rng.normal(size=(B, A)).astype(np.float32)
    mask = rng.random(B) < 0.5
    j, dj = jnp.asarray(idx), jnp.asarray(d)

    np.testing.assert_array_equal(t.get(T, j), x[lanes, idx])
    want = x.copy()
    want[lanes, idx] += d
    np.testing.assert_array_equal(t.to_lane_first(t.add(T, j, dj)), want)
    want = x.copy()
    want[lanes[mask], idx[mask]] = d[mask]
    np.testing.assert_array_equal(t.to_lane_first(t.set(T, j, dj, jnp.asarray(mask))), want)
    got_rows = x.reshape(B, n // A, A)[lanes, s]
    np.testing.assert_array_equal(t.row(T, jnp.asarray(s), A), got_rows)
    np.testing.assert_array_equal(t.fixed_row(T, 3, A), x[:, 3 * A:4 * A])
    want = x.reshape(B, n // A, A).copy()
    want[lanes, s] += rows
    np.testing.assert_array_equal(
        t.to_lane_first(t.row_add(T, jnp.asarray(s), jnp.asarray(rows), A)), want.reshape(B, n))
    np.testing.assert_array_equal(t.to_lane_first(t.axpy(T, dj, T)), x + d[:, None] * x)
    np.testing.assert_array_equal(t.to_lane_first(t.scale(T, dj)), x * d[:, None])
    np.testing.assert_array_equal(
        t.to_lane_first(t.select(jnp.asarray(mask), T, 0.0)), np.where(mask[:, None], x, 0.0))


@pytest.mark.parametrize(("n", "select_max"), [(8, 64), (64, 64), (64, 0)])
def test_fence_is_a_barrier_exactly_where_get_gathers(n, select_max):
    """``fence`` is an identity on the values, and a barrier (a ``cond`` in the program)
    only for a table that :meth:`Table.get` reads with a gather: lane-first, or lane-minor
    beyond ``TAKE_SELECT_MAX_ENTRIES`` entries."""
    import jax

    t = Table(n, B, select_max)
    assert t.gathers == (t.lane_first or n > tables.TAKE_SELECT_MAX_ENTRIES)
    k = jnp.arange(B, dtype=jnp.int32) % n
    u = jnp.linspace(0.0, 1.0, B, dtype=jnp.float32)
    one = jnp.int32(1)
    fenced = t.fence((k, u), one)
    np.testing.assert_array_equal(fenced[0], k)
    np.testing.assert_array_equal(fenced[1], u)
    prims = {e.primitive.name for e in jax.make_jaxpr(lambda x: t.fence(x, one))((k, u)).eqns}
    assert ("cond" in prims) == t.gathers, prims
