"""Bitwise equality of results: the reproducibility contract's check."""

from __future__ import annotations

from typing import Any

#: The per-seed arrays every result has.
ARRAYS = ("returns", "lengths", "q", "explore_counts", "states_visited")
#: Arrays only some results record (``None`` otherwise).
OPTIONAL = ("discounted_returns",)


def assert_bitwise(a: Any, b: Any, *, config: bool = False) -> None:
    """Every array of ``a`` and ``b`` has the same dtype, shape and bytes; the same axes,
    coordinates and step count (and config, with ``config=True``)."""
    for name in ARRAYS + OPTIONAL:
        x, y = getattr(a, name), getattr(b, name)
        if x is None or y is None:
            assert x is None and y is None, name
            continue
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert x.tobytes() == y.tobytes(), name
    assert a.axes == b.axes and a.coords == b.coords
    assert a.total_steps == b.total_steps
    if config:
        assert a.config == b.config
