"""Input conversion and checks shared by the stats modules.

Conventions of every public function: ``axis`` selects the sample (seed) axis; where
documented, ``axis=None`` pools all elements and a tuple of axes pools those axes.  Inputs
are converted to ``float64``.  NaN inputs are rejected (drop or impute failed runs
explicitly); infinities are not checked.  0-d results are returned as NumPy scalars.

The helpers here move the sample axis (or axes, merged) to the end, so the statistics
reduce over the last axis and broadcast over the others.
"""

from __future__ import annotations

from typing import Any

import numpy as np

Axis = int | tuple[int, ...] | None
RNGLike = int | np.random.Generator


def _scalar(a: np.ndarray) -> Any:
    a = np.asarray(a)
    return a[()] if a.ndim == 0 else a


def _check_choice(name: str, value: Any, choices: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in choices:
        raise ValueError(f"{name} must be one of {choices}, got {name}={value!r}")
    return value


def _as_generator(rng: RNGLike) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, (bool, np.bool_)):
        if rng < 0:
            raise ValueError(f"rng seed must be non-negative, got rng={rng!r}")
        return np.random.default_rng(int(rng))
    raise TypeError(f"rng must be an int seed or a numpy.random.Generator, got {type(rng)!r}")


def _as_float(x: Any, name: str) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name} must be a real numeric array: {e}") from None
    if a.size == 0:
        raise ValueError(f"{name} is empty (shape={a.shape}); need at least one value")
    nan = np.isnan(a)
    if nan.any():
        first = tuple(int(i) for i in np.argwhere(nan)[0])
        raise ValueError(
            f"{name} contains {int(nan.sum())} NaN value(s) out of {a.size} "
            f"(first at index {first if a.ndim else ()}); drop or impute failed runs "
            "before computing statistics"
        )
    return a


def _norm_axis(axis: int, ndim: int, name: str = "axis") -> int:
    if isinstance(axis, (bool, np.bool_)) or not isinstance(axis, (int, np.integer)):
        raise ValueError(f"{name} must be an int, got {name}={axis!r}")
    if not -ndim <= axis < ndim:
        raise ValueError(f"{name}={axis} is out of range for an array with ndim={ndim}")
    return int(axis) % ndim


def _to_last(a: np.ndarray, axis: Axis, name: str) -> np.ndarray:
    """Move the sample axis (or axes, merged) of ``a`` to the end."""
    if axis is None:
        return a.reshape(-1)
    axes = axis if isinstance(axis, tuple) else (axis,)
    if len(axes) == 0:
        raise ValueError(f"axis must not be an empty tuple (for {name})")
    if a.ndim == 0:
        raise ValueError(f"{name} is 0-d; cannot reduce over axis={axis!r} (use axis=None)")
    norm = [_norm_axis(ax, a.ndim) for ax in axes]
    if len(set(norm)) != len(norm):
        raise ValueError(f"axis={axis!r} contains repeated axes")
    k = len(norm)
    moved = np.moveaxis(a, norm, list(range(a.ndim - k, a.ndim)))
    return moved.reshape(moved.shape[: a.ndim - k] + (-1,))


def _prep(x: Any, axis: Axis, name: str, min_n: int = 1) -> np.ndarray:
    a = _to_last(_as_float(x, name), axis, name)
    n = a.shape[-1]
    if n < min_n:
        raise ValueError(f"{name} has {n} sample(s) along axis={axis!r}; at least {min_n} required")
    return a


def _prep_two(
    x: Any, y: Any, axis: Axis, min_n: int = 1, paired: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    xa = _as_float(x, "x")
    ya = _as_float(y, "y")
    if paired and xa.shape != ya.shape:
        raise ValueError(
            f"paired samples must have identical shapes, got x.shape={xa.shape} "
            f"and y.shape={ya.shape}"
        )
    xl = _to_last(xa, axis, "x")
    yl = _to_last(ya, axis, "y")
    try:
        batch = np.broadcast_shapes(xl.shape[:-1], yl.shape[:-1])
    except ValueError:
        raise ValueError(
            f"x and y have incompatible shapes x.shape={xa.shape}, y.shape={ya.shape}: "
            f"the non-sample axes {xl.shape[:-1]} and {yl.shape[:-1]} do not broadcast"
        ) from None
    for nm, arr in (("x", xl), ("y", yl)):
        if arr.shape[-1] < min_n:
            raise ValueError(
                f"{nm} has {arr.shape[-1]} sample(s) along axis={axis!r}; at least {min_n} required"
            )
    xl = np.broadcast_to(xl, batch + xl.shape[-1:])
    yl = np.broadcast_to(yl, batch + yl.shape[-1:])
    return xl, yl
