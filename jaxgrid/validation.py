"""Input checks shared by the public API.

Every public entry point validates its arguments on the host, before anything is
traced or compiled, and raises ``ValueError`` (bad value) or ``TypeError`` (bad type)
with a message that names the parameter, shows the offending value and says what is
allowed.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable, Sequence
from numbers import Integral, Real
from typing import Any

import numpy as np


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def suggest(name: str, known: Iterable[str]) -> str:
    """A ``" (did you mean 'x'?)"`` suffix for a near miss, else an empty string."""
    match = difflib.get_close_matches(name, list(known), n=1, cutoff=0.6)
    return f" (did you mean {match[0]!r}?)" if match else ""


def plural(n: int, noun: str) -> str:
    """``plural(1, "seed") == "1 seed"``, ``plural(3, "seed") == "3 seeds"``."""
    return f"{n} {noun}" + ("" if n == 1 else "s")


def check_int(name: str, value: Any, *, minimum: int | None = None) -> int:
    """``value`` as an ``int``, at least ``minimum`` where given: the one integer check of the
    package (counts, sizes, seeds, indices).

    Integral floats (``10.0``) are accepted as their ``int``; bools and non-integral numbers
    raise ``TypeError`` (``"n must be an integer, got 2.5"``), a value below ``minimum``
    ``ValueError`` (``"n must be a positive integer, got 0"`` for ``minimum=1``,
    ``"n must be an integer >= 2, got 1"`` otherwise).
    """
    if isinstance(value, bool) or not isinstance(value, Integral | np.integer):
        if isinstance(value, float | np.floating) and float(value).is_integer():
            value = int(value)
        else:
            raise TypeError(f"{name} must be an integer, got {_show(value)}")
    value = int(value)
    if minimum is not None and value < minimum:
        what = "a positive integer" if minimum == 1 else f"an integer >= {minimum}"
        raise ValueError(f"{name} must be {what}, got {value}")
    return value


def check_level(name: str, value: Any) -> float:
    """``value`` as a float in the open interval (0, 1): a confidence level, a test's
    ``alpha`` or a target power.

    Every bad value raises ``ValueError`` naming it as ``name=value`` (``"level must be in
    the open interval (0, 1), got level=1.5"``); bools are refused, NaN is outside.
    """
    if isinstance(value, bool | np.bool_):
        raise ValueError(f"{name} must be a float in (0, 1), got {name}={value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a float in (0, 1), got {name}={value!r}") from None
    if not (0.0 < v < 1.0):  # also rejects NaN
        raise ValueError(f"{name} must be in the open interval (0, 1), got {name}={value!r}")
    return v


def check_finite_scalar(name: str, value: Any) -> float:
    arr = np.asarray(value)
    if arr.shape != () or not np.issubdtype(arr.dtype, np.number):
        raise TypeError(f"{name} must be a real number, got {_show(value)}")
    if not np.isfinite(arr):
        raise ValueError(f"{name} must be finite, got {_show(value)}")
    return float(arr)


def check_in_range(
    name: str,
    value: Any,
    lo: float,
    hi: float,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
) -> float:
    """A real number in ``[lo, hi]`` (or open ends); NaN is always rejected."""
    if isinstance(value, bool) or not isinstance(value, Real | np.number):
        arr = np.asarray(value) if not isinstance(value, str) else None
        if arr is None or arr.shape != () or not np.issubdtype(arr.dtype, np.number):
            raise TypeError(f"{name} must be a real number, got {_show(value)}")
        value = arr.item()
    v = float(value)
    left = "(" if lo_open else "["
    right = ")" if hi_open else "]"
    bad = math.isnan(v) or (v <= lo if lo_open else v < lo) or (v >= hi if hi_open else v > hi)
    if bad:
        raise ValueError(f"{name} must be in {left}{lo:g}, {hi:g}{right}, got {_show(value)}")
    return v


def as_sweep_list(name: str, value: Any) -> tuple[list[Any], bool]:
    """``(values, is_sweep)``: a list/tuple/1-D array is a sweep axis, anything else one value."""
    if isinstance(value, list | tuple) or (isinstance(value, np.ndarray) and value.ndim >= 1):
        values = list(value)
        if not values:
            raise ValueError(f"{name} sweep list is empty; give at least one value")
        return values, True
    return [value], False


def check_choice(name: str, value: Any, allowed: Sequence[str]) -> str:
    if not isinstance(value, str) or value not in allowed:
        hint = suggest(value, allowed) if isinstance(value, str) else ""
        raise ValueError(
            f"unknown {name} {_show(value)}{hint}; known: {', '.join(map(repr, allowed))}"
        )
    return value


def check_env_params(env: Any, values: dict[str, Any]) -> Any:
    """Validated params object for ``env`` with ``values`` (one setting each) applied."""
    import dataclasses

    names = env.param_names()
    for key in values:
        if key not in names:
            known = ", ".join(map(repr, names)) if names else "none"
            raise ValueError(
                f"unknown env_params key {key!r} for {env!r}{suggest(key, names)}; "
                f"known keys: {known}"
            )
    base = env.default_params()
    updates = {}
    for key, raw in values.items():
        shape = env.param_shape(key)
        dtype = env.param_dtype(key)
        arr = np.asarray(raw)
        if arr.shape != shape:
            raise ValueError(
                f"env_params[{key!r}] must have shape {shape}, got shape {arr.shape} ({_show(raw)})"
            )
        if not np.issubdtype(arr.dtype, np.number) and arr.dtype != bool:
            raise TypeError(f"env_params[{key!r}] must be numeric, got {_show(raw)}")
        if np.issubdtype(dtype, np.integer) and not np.all(np.equal(np.mod(arr, 1), 0)):
            raise ValueError(f"env_params[{key!r}] must hold integers, got {_show(raw)}")
        env.validate_param(key, arr)
        updates[key] = arr.astype(dtype)
    return dataclasses.replace(base, **updates)


def check_run_range(n_runs: Any, first_run: Any, *, min_runs: int = 1) -> tuple[int, int]:
    """``(n_runs, first_run)`` checked: whole numbers, ``n_runs >= min_runs``,
    ``first_run >= 0``, and run indices that fit a uint32 (``first_run + n_runs <=
    2**32``), as every study's keys ``fold_in(PRNGKey(seed), run)`` need."""
    n_runs = check_int("n_runs", n_runs, minimum=min_runs)
    first_run = check_int("first_run", first_run, minimum=0)
    if first_run + n_runs > 2**32:
        raise ValueError(f"first_run + n_runs must be at most 2**32, got {first_run + n_runs}")
    return n_runs, first_run
