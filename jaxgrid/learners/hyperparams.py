"""A learner's hyperparameters, declared next to its code (:class:`Hyperparam`), and the
checks that validate their values on the host (:func:`real`, :func:`integer`,
:func:`choice`). :mod:`jaxgrid.learners.protocol` re-exports them."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np

from jaxgrid.validation import check_choice, check_in_range, check_int


def document_fields(cls: type, **fields: str) -> None:
    """Give each field of the named tuple ``cls`` its documentation (``help()``, the API
    pages). No colon in them: the API pages would read the text before one as a type."""
    assert set(fields) == set(cls._fields), cls  # every field, and only fields
    for name, doc in fields.items():
        getattr(cls, name).__doc__ = doc


class Hyperparam(NamedTuple):
    """A learner's hyperparameter, declared next to its code.

    ``check(label, value)`` validates one value on the host and returns it normalised (it
    raises ``ValueError``/``TypeError`` naming ``label``). ``dtype`` is the per-lane
    array type in ``ctx.hp`` (:attr:`lane_dtype`: float32 unless given). A hyperparameter
    with ``choices`` takes one of those strings; the learner compares it by name with
    ``ctx.is_choice(name, option)`` (it travels as the index of the choice, int32).
    """

    name: str
    default: Any
    check: Callable[[str, Any], Any]
    help: str
    dtype: Any = None
    choices: tuple[str, ...] = ()

    @property
    def lane_dtype(self) -> Any:
        """The type of the per-lane array in ``ctx.hp``, ``dtype`` if given, else int32 for
        a choice and float32 otherwise."""
        if self.dtype is not None:
            return self.dtype
        return np.int32 if self.choices else np.float32

    @property
    def flag(self) -> str:
        """The flag of ``jaxgrid sweep``, ``--name`` with dashes for underscores."""
        return "--" + self.name.replace("_", "-")


document_fields(
    Hyperparam,
    name="its name, an identifier (a keyword of ``train``, a key of ``ctx.hp``).",
    default="the value where a run does not give one.",
    check="``check(label, value)``, validates one value on the host and returns it.",
    help="one line for ``jaxgrid sweep --help``.",
    dtype="the per-lane array type in ``ctx.hp`` (None, float32 or int32 for a choice).",
    choices="the options of a choice hyperparameter (empty otherwise).")


def real(lo: float, hi: float, *, lo_open: bool = False, hi_open: bool = False):
    """A ``check`` for a real number in ``[lo, hi]`` (open ends as given)."""
    return lambda label, v: check_in_range(label, v, lo, hi, lo_open=lo_open, hi_open=hi_open)


def integer(minimum: int, maximum: int | None = None):
    """A ``check`` for an integer in ``[minimum, maximum]``."""
    def check(label: str, v: Any) -> int:
        n = check_int(label, v, minimum=minimum)
        if maximum is not None and n > maximum:
            raise ValueError(f"{label} must be at most {maximum}, got {n}")
        return n
    return check


def choice(options: Sequence[str]):
    """A ``check`` for one of ``options`` (pair it with ``Hyperparam(choices=options)``)."""
    return lambda label, v: check_choice(label, v, tuple(options))
