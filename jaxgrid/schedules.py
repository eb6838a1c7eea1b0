"""Exploration schedules: epsilon per episode, as data.

A schedule is evaluated on the host into a float32 table of ``n_episodes`` values, so
every schedule of a sweep — constant, decaying or arbitrary — is just a row of one
table inside the same compiled call. Episode ``e`` (0-based) uses ``values(n)[e]`` for
all of its steps.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from jaxgrid.validation import check_in_range, check_int


@dataclasses.dataclass(frozen=True)
class Schedule:
    """A named per-episode schedule; ``values(n_episodes)`` gives the table."""

    label: str
    fn: Callable[[np.ndarray], np.ndarray] = dataclasses.field(repr=False, compare=False)

    def values(self, n_episodes: int) -> np.ndarray:
        e = np.arange(n_episodes, dtype=np.float64)
        return np.asarray(self.fn(e), dtype=np.float64).astype(np.float32)

    def __str__(self) -> str:
        return self.label


def constant(value: float) -> Schedule:
    """``eps_e = value``."""
    v = check_in_range("epsilon", value, 0.0, 1.0)
    return Schedule(f"{v:g}", lambda e: np.full_like(e, v))


def linear(start: float, end: float, episodes: int) -> Schedule:
    """``eps_e = start + (end - start) * min(e / episodes, 1)`` (optax's ``linear_schedule``).

    So episode 0 uses ``start`` and episodes ``>= episodes`` use ``end``.
    """
    s = check_in_range("linear schedule start", start, 0.0, 1.0)
    f = check_in_range("linear schedule end", end, 0.0, 1.0)
    n = check_int("linear schedule episodes", episodes, minimum=1)
    return Schedule(f"linear:{s:g}:{f:g}:{n}", lambda e: s + (f - s) * np.minimum(e / n, 1.0))


def exponential(start: float, rate: float, floor: float = 0.0) -> Schedule:
    """``eps_e = max(start * rate**e, floor)``.

    The tutorial's ``0.99**episode`` is ``exponential(1.0, 0.99)``.
    """
    s = check_in_range("exponential schedule start", start, 0.0, 1.0)
    r = check_in_range("exponential schedule rate", rate, 0.0, 1.0, lo_open=True)
    lo = check_in_range("exponential schedule floor", floor, 0.0, 1.0)
    return Schedule(f"exp:{s:g}:{r:g}:{lo:g}", lambda e: np.maximum(s * r**e, lo))


def from_array(values: np.ndarray | list[float], label: str = "array") -> Schedule:
    """A user-given per-episode array (its length must equal ``n_episodes`` when used)."""
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"epsilon array must be 1-D and non-empty, got shape {arr.shape}")
    bad = np.flatnonzero(~((arr >= 0) & (arr <= 1)))
    if bad.size:
        raise ValueError(
            f"epsilon array values must be in [0, 1], got {arr[bad[0]]!r} at episode {bad[0]}"
        )

    def fn(e: np.ndarray) -> np.ndarray:
        if e.size != arr.size:
            raise ValueError(
                f"epsilon array has length {arr.size} but n_episodes is {e.size}; "
                "give one value per episode"
            )
        return arr

    return Schedule(label, fn)


def parse(spec: str | float) -> Schedule:
    """Parse ``0.1``, ``"linear:1.0:0.01:1000"`` or ``"exp:1.0:0.99:0.01"`` (CLI syntax)."""
    if isinstance(spec, int | float):
        return constant(float(spec))
    text = str(spec).strip()
    parts = text.split(":")
    try:
        if len(parts) == 1:
            return constant(float(parts[0]))
        kind, args = parts[0], [float(x) for x in parts[1:]]
    except ValueError as err:
        raise ValueError(f"cannot parse epsilon schedule {text!r}: {err}") from None
    if kind == "linear" and len(args) == 3:
        return linear(args[0], args[1], int(args[2]))
    if kind in ("exp", "exponential") and len(args) in (2, 3):
        return exponential(*args)
    if kind == "const" and len(args) == 1:
        return constant(args[0])
    raise ValueError(
        f"cannot parse epsilon schedule {text!r}; use a number, 'linear:START:END:EPISODES' "
        "or 'exp:START:RATE[:FLOOR]'"
    )


def as_schedule(value: object) -> Schedule:
    """Coerce a float, a schedule spec string, a per-episode array or a Schedule."""
    if isinstance(value, Schedule):
        return value
    if isinstance(value, np.ndarray):
        return from_array(value)
    if isinstance(value, str):
        return parse(value)
    if isinstance(value, bool) or not isinstance(value, int | float | np.number):
        raise TypeError(
            f"epsilon must be a number, a Schedule, a schedule string or a 1-D array, got {value!r}"
        )
    return constant(float(value))
