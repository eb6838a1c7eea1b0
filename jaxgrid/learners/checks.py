"""A learner's hooks checked while they are traced: errors that name the learner and the hook.

A hook that returns the wrong thing (``apply`` a tuple where ``init`` built a named tuple,
``evaluate`` a value of the wrong length, ``values`` a table of the wrong shape) would
otherwise fail deep inside the compiled loop, with JAX's message about a pytree, a
``while_loop`` carry or "mul got incompatible shapes", and shapes the author never chose
(``B``: the lanes of a block, padded). :func:`checked` wraps each hook so that what it
returns is compared, when the loop is traced, with what the protocol asks for, and a
mismatch is a ``TypeError`` or ``ValueError`` that names the learner, the hook, what was
expected and what came. The checks read only static shapes and dtypes: the compiled
program, and so every number, is the same as without them.

What is checked (``B`` lanes, ``S`` states, ``A`` actions):

* ``init(ctx)``: a pytree of arrays;
* ``act(ctx, state, s, t, eps)``: an :class:`~jaxgrid.learners.Action` with ``a`` an
  integer ``[B]`` array, ``explore`` a bool ``[B]`` array and ``extra`` a pytree of arrays
  with a leading ``[B]`` axis;
* ``evaluate(ctx, state, tr)``: a pytree of arrays, each with a leading ``[B]`` axis;
* ``apply(ctx, state, tr, ev)`` and ``end_episode(ctx, state, episode)``: the state they
  were given, with the same structure, shapes and dtypes (the loop carries it);
* ``values(ctx, state)``: a float ``[B, S * A]`` array.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxgrid.learners.protocol import Action, Context, Learner

#: learner id -> (learner, its checked copy): one copy per learner, so that the engine's
#: cache of compiled loops, keyed by the learner, finds it again (nothing retraces)
_CHECKED: dict[int, tuple[Learner, Learner]] = {}


class _Spec:
    """A leaf shown as ``float32[64,4]`` in an error message."""

    def __init__(self, text: str) -> None:
        self.text = text

    def __repr__(self) -> str:
        return self.text


def _spec(v: Any) -> _Spec:
    if not _is_array(v):
        return _Spec(f"{type(v).__name__} {v!r}"[:60])
    return _Spec(f"{jnp.result_type(v).name}[{','.join(map(str, jnp.shape(v)))}]")


def describe(tree: Any) -> str:
    """``tree`` with each array leaf written as ``dtype[shape]`` (for error messages)."""
    return repr(jax.tree.map(_spec, tree))


def _is_array(v: Any) -> bool:
    return isinstance(v, jax.Array | np.ndarray | np.generic | bool | int | float)


def _sizes(ctx: Context) -> str:
    return (f"B = {ctx.n_lanes}: the lanes of one block, padded to {ctx.n_lanes} whatever "
            f"n_seeds; S = {ctx.n_states}, A = {ctx.n_actions}")


def _fail(kind: type[Exception], name: str, hook: str, what: str, ctx: Context) -> None:
    raise kind(f"learner {name!r}: {hook} {what} ({_sizes(ctx)})")


def _check_arrays(name: str, hook: str, tree: Any, ctx: Context, *, lanes: bool) -> None:
    """Every leaf of ``tree`` is an array (with a leading ``[B]`` axis if ``lanes``)."""
    for path, leaf in jax.tree_util.tree_leaves_with_path(tree):
        where = jax.tree_util.keystr(path) or "its value"
        if not _is_array(leaf):
            _fail(TypeError, name, hook, f"must return a pytree of arrays; {where} is "
                  f"{type(leaf).__name__} {leaf!r:.60}", ctx)
        if lanes and jnp.shape(leaf)[:1] != (ctx.n_lanes,):
            _fail(ValueError, name, hook, "must return arrays with a leading [B] axis, one "
                  f"value per lane; {where} is {_spec(leaf)!r}, got {describe(tree)}", ctx)


def _check_state(name: str, hook: str, given: Any, new: Any, ctx: Context) -> None:
    """``new`` has the structure, shapes and dtypes of ``given`` (the carried state)."""
    same = jax.tree.structure(given) == jax.tree.structure(new)
    if same:
        for a, b in zip(jax.tree.leaves(given), jax.tree.leaves(new), strict=True):
            if not _is_array(b) or (jnp.shape(a), jnp.result_type(a)) != (
                    jnp.shape(b), jnp.result_type(b)):
                same = False
                break
    if not same:
        _fail(TypeError, name, hook, "must return the learner's state as init built it (the "
              f"same structure, shapes and dtypes): expected {describe(given)}, got "
              f"{describe(new)}", ctx)


def _check_action(name: str, act: Any, ctx: Context) -> None:
    B = ctx.n_lanes
    if not isinstance(act, Action):
        _fail(TypeError, name, "act", "must return jaxgrid.learners.Action(a, explore, "
              f"extra=()) of [B] arrays, got {describe(act)}", ctx)
    for field, kind, dtype in (("a", "an integer", jnp.integer),
                               ("explore", "a bool", jnp.bool_)):
        v = getattr(act, field)
        if not (_is_array(v) and jnp.shape(v) == (B,)
                and jnp.issubdtype(jnp.result_type(v), dtype)):
            _fail(ValueError, name, "act", f"must return Action.{field} as {kind} [B] "
                  f"array, got {_spec(v)!r}", ctx)
    _check_arrays(name, "act (Action.extra)", act.extra, ctx, lanes=True)


def _check_values(name: str, q: Any, ctx: Context) -> None:
    want = (ctx.n_lanes, ctx.n_states * ctx.n_actions)
    if not (_is_array(q) and jnp.shape(q) == want
            and jnp.issubdtype(jnp.result_type(q), jnp.floating)):
        _fail(ValueError, name, "values", "must return the lane-first float [B, S * A] "
              f"table {want} (ctx.q_table.to_lane_first(T)), got {describe(q)}", ctx)


def _hook(name: str, hook: str, fn: Callable, check: Callable) -> Callable:
    @functools.wraps(fn)
    def wrapped(ctx: Context, *args: Any) -> Any:
        try:
            out = fn(ctx, *args)
        except Exception as err:
            if not str(err).strip("\"'").startswith(f"learner {name!r}"):
                # Table's and JAX's errors do not know the learner: the traceback says it
                err.add_note(f"(raised in {hook} of learner {name!r}; {_sizes(ctx)})")
            raise
        check(ctx, args, out)
        return out

    wrapped.__jaxgrid_checked__ = True  # type: ignore[attr-defined]
    return wrapped


#: The positional arguments the loops pass each hook.
HOOK_ARGUMENTS = {"init": ("ctx",), "act": ("ctx", "state", "s", "t", "eps"),
                  "values": ("ctx", "state"), "evaluate": ("ctx", "state", "tr"),
                  "apply": ("ctx", "state", "tr", "ev"),
                  "end_episode": ("ctx", "state", "episode")}


def check_arguments(learner: Learner) -> None:
    """Raise ``TypeError`` naming the learner and the hook if a hook cannot take the
    arguments the loops pass it (checked by its signature, before anything is traced)."""
    for hook, params in HOOK_ARGUMENTS.items():
        fn = getattr(learner, hook)
        if fn is None:
            continue
        try:
            signature = inspect.signature(fn)
        except (TypeError, ValueError):  # a callable without a signature: called as it is
            continue
        try:
            signature.bind(*params)
        except TypeError:
            raise TypeError(f"learner {learner.name!r}: {hook} must take "
                            f"({', '.join(params)}), got {hook}{signature}") from None


def checked(learner: Learner) -> Learner:
    """``learner`` with every hook checked when traced (see the module docstring).

    Raises ``TypeError`` first if a hook cannot take its arguments
    (:func:`check_arguments`). The same learner (the same object) always gets the same
    checked copy, so a second
    :func:`jaxgrid.train` call finds its compiled loop again; a checked copy is returned
    as it is. Its name, fields and numbers are the learner's.
    """
    if getattr(learner.act, "__jaxgrid_checked__", False):
        return learner
    hit = _CHECKED.get(id(learner))
    if hit is not None and hit[0] is learner:
        return hit[1]
    check_arguments(learner)
    n = learner.name
    hooks: dict[str, Callable] = {
        "init": lambda ctx, args, out: _check_arrays(n, "init", out, ctx, lanes=False),
        "act": lambda ctx, args, out: _check_action(n, out, ctx),
        "values": lambda ctx, args, out: _check_values(n, out, ctx),
    }
    if learner.episodic:
        hooks["end_episode"] = lambda ctx, args, out: _check_state(n, "end_episode", args[0],
                                                                   out, ctx)
    else:
        hooks["evaluate"] = lambda ctx, args, out: _check_arrays(n, "evaluate", out, ctx,
                                                                 lanes=True)
        hooks["apply"] = lambda ctx, args, out: _check_state(n, "apply", args[0], out, ctx)
    copy = learner._replace(**{hook: _hook(n, hook, getattr(learner, hook), check)
                               for hook, check in hooks.items()})
    _CHECKED[id(learner)] = (learner, copy)
    return copy


class HyperparamValues(dict):
    """``ctx.hp``: the per-lane ``[B]`` values of ``alpha``, ``gamma`` and the learner's
    declared hyperparameters, by name; a name it does not hold is a ``KeyError`` that says
    which names it holds and how to declare another."""

    def __init__(self, values: dict[str, Any], learner: str) -> None:
        super().__init__(values)
        self.learner = learner

    def __missing__(self, key: Any) -> Any:
        held = ", ".join(map(repr, self))
        hint = ("epsilon is not a hyperparameter here: act receives it as eps, evaluate and "
                "apply as tr.eps and tr.eps_next" if key in ("epsilon", "eps") else
                f"declare it with jaxgrid.learners.Hyperparam({key!r}, default, check, help) "
                "in the learner's hyperparams=(...)")
        raise KeyError(f"learner {self.learner!r} has no hyperparameter {key!r} in ctx.hp "
                       f"(it holds {held}); {hint}")
