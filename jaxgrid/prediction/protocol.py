"""The value-learner protocol: a prediction algorithm as pure functions over whole episodes.

A fixed behaviour policy never looks at the values being learned, so every value learner
can be written as a pure update over a recorded episode, applied once the episode has
been played: replaying the episode's transitions in order gives exactly the numbers of
the online algorithm (each update sees the values the updates before it left). In the
spirit of optax's ``GradientTransformation(init, update)``, a :class:`ValueLearner` is

* ``init(ctx) -> state``: the learner's state for a block of ``B`` lanes (the value
  table, and counts or weights where the learner keeps them);
* ``update_episode(ctx, state, episode) -> state``: learn from one
  :class:`Episode` of every lane of the block (``[T, B]`` buffers);
* ``values(ctx, state) -> V``: the value table, a :class:`~jaxgrid.layout.tables.Table`
  of ``[S]`` entries (``ctx.table``), which the loop compares with the exact values.

Per-lane hyperparameters (``alpha``, ``gamma`` and the learner's own ``Hyperparam`` s,
e.g. ``lam``) are traced ``[B]`` arrays in ``ctx.hp``, so a sweep over them compiles
once. Tables are read and written only through ``ctx.table`` (lane-minor ``[S, B]`` with
selects for small tables, lane-first with gathers otherwise; the numbers do not depend
on it).

Conventions every learner follows: the value of a terminal state is 0 whatever the table
holds there (bootstraps into a terminal state use 0; ``v_init`` only seeds the
non-terminal entries that matter); an episode truncated at ``max_steps`` is not
terminated, so its last transition bootstraps from the state it stopped in, and
Monte Carlo returns of a truncated episode are the rewards seen (documented per learner).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from jaxgrid.layout.fusion import barrier
from jaxgrid.layout.tables import Table
from jaxgrid.learners.protocol import Hyperparam

Array = jax.Array


class Episode(NamedTuple):
    """One episode of every lane of a block; rows past a lane's ``length`` are padding."""

    states: Array  # int32 [T + 1, B]: S_0 .. S_n (S_n the state the episode ended in)
    actions: Array  # int32 [T, B]: A_0 .. A_{n-1}
    rewards: Array  # float32 [T, B]: R_1 .. R_n (row t holds R_{t+1})
    length: Array  # int32 [B]: n, the lane's steps in this episode
    terminated: Array  # bool [B]: S_n is terminal (False: truncated at max_steps)
    max_length: Array  # int32 []: the longest length in the block
    rho: Array | None  # float32 [T, B]: pi(A_t|S_t) / b(A_t|S_t); None on-policy


class Step(NamedTuple):
    """Transition ``t`` of every lane, read from an :class:`Episode`."""

    s: Array  # int32 [B]: S_t
    r: Array  # float32 [B]: R_{t+1}
    s2: Array  # int32 [B]: S_{t+1}
    live: Array  # bool [B]: t < length (the lane has this transition)
    boot: Array  # bool [B]: S_{t+1} is not terminal (its value bootstraps)
    rho: Array  # float32 [B] (or []): the importance-sampling ratio of A_t (1 on-policy)


def step_at(ep: Episode, t: Array) -> Step:
    """The transitions ``t`` (int32 ``[]``, the same for every lane) of an episode."""
    row = lambda x, i: lax.dynamic_index_in_dim(x, i, keepdims=False)  # noqa: E731
    live = t < ep.length
    ends = ep.terminated & (t + 1 == ep.length)
    return Step(s=row(ep.states, t), r=row(ep.rewards, t), s2=row(ep.states, t + 1),
                live=live, boot=~ends,
                rho=jnp.float32(1.0) if ep.rho is None else row(ep.rho, t))


@dataclasses.dataclass(frozen=True)
class Context:
    """What a value learner sees of its block: sizes, hyperparameters, initial values."""

    n_states: int
    n_lanes: int  # B
    hp: Mapping[str, Array]  # per-lane [B]: alpha, gamma and the learner's hyperparameters
    v0: Array  # the initial values, a table of ``table``'s layout (v_init)
    terminal: Array  # bool [S]: terminal states (value 0)
    select_max: int = 64
    choices: Mapping[str, tuple[str, ...]] = dataclasses.field(default_factory=dict)
    # the options of each choice hyperparameter (Hyperparam.choices), by name
    one: Array | None = None  # int32 []: a runtime 1 for the fusion barrier

    @property
    def table(self) -> Table:
        """The layout of ``[S]`` tables (values, traces, counts) of the block."""
        return Table(self.n_states, self.n_lanes, self.select_max)

    def barrier(self, x: Any) -> Any:
        """``x`` materialised: XLA cannot fuse across it
        (:func:`jaxgrid.layout.fusion.barrier`). A per-lane value that updates a whole
        table (a TD error, a step) goes through it, else XLA recomputes it, and the reads
        of the table it came from, once per table entry."""
        return x if self.one is None else barrier(x, self.one)

    def is_choice(self, name: str, option: str) -> Array:
        """bool ``[B]``: whether choice hyperparameter ``name`` is ``option`` per lane."""
        options = self.choices[name]
        if option not in options:
            raise ValueError(f"{option!r} is not a choice of {name!r}: one of {options}")
        return self.hp[name] == options.index(option)

    def value(self, V: Array, s: Array, boot: Array | None = None) -> Array:
        """float32 ``[B]``: ``V(s)`` per lane, 0 where ``boot`` is False (terminal)."""
        v = self.get(V, s)
        return v if boot is None else jnp.where(boot, v, jnp.zeros_like(v))

    def get(self, T: Array, s: Array) -> Array:
        """float32 ``[B]``: ``T(s)`` per lane. A lane-minor table is read with a select
        per entry: for tables of up to 64 entries that is faster than the gather
        ``Table.get`` uses above 16 (19-state walk, TD(0), 1.8x faster)."""
        tab = self.table
        if tab.lane_first or tab.n <= 16:
            return tab.get(T, s)
        v = T[0]
        for i in range(1, tab.n):
            v = jnp.where(s == i, T[i], v)
        return v

    def onehot(self, s: Array) -> Array:
        """The table ``x(s)`` with 1 at each lane's state ``s`` and 0 elsewhere (the
        tabular feature vector of Sutton & Barto, section 9.3)."""
        return self.table.set(self.table.full(0.0, jnp.float32), s, jnp.ones_like(s, jnp.float32))


class ValueLearner(NamedTuple):
    """A prediction algorithm: ``name``, ``init``, ``update_episode``, ``values``.

    ``hyperparams`` are its own per-lane settings beyond ``alpha`` and ``gamma``
    (:class:`jaxgrid.learners.Hyperparam`, e.g. ``n`` or ``lam``); ``off_policy``
    learners learn ``v_pi`` of a target policy from a behaviour policy's episodes and
    read ``Episode.rho``; ``uses_alpha`` is False for sample-average learners.
    ``bounded`` says that every estimate is a convex combination of targets made of
    rewards along a path and ``v_init`` or 0 where it stops (TD(0), n-step TD, Monte
    Carlo, the offline lambda-return, for ``alpha <= 1``), so a run's error has a known
    range (:func:`jaxgrid.sweep.prediction_adaptive.error_bounds`).
    """

    name: str
    init: Callable[[Context], Any]
    update_episode: Callable[[Context, Any, Episode], Any]
    values: Callable[[Context, Any], Array]
    hyperparams: tuple[Hyperparam, ...] = ()
    off_policy: bool = False
    uses_alpha: bool = True
    doc: str = ""
    bounded: bool = False
    step: Callable[[Context, Any, Step, Array], Any] | None = None
    # an online learner's update of one transition, step(ctx, state, step, first) with
    # first (bool [B]) the lanes whose transition starts an episode; update_episode is then
    # replay(step), and the loop runs such a learner step by step (no episode lockstep)


def over_steps(ep: Episode, body: Callable[[Array, Any], Any], carry: Any, *,
               reverse: bool = False) -> Any:
    """``body(t, carry)`` for ``t = 0 .. max_length - 1`` (or backwards), the same ``t``
    for every lane of the block (lanes past their own length mask themselves out)."""
    n = ep.max_length
    if reverse:
        return lax.fori_loop(0, n, lambda i, c: body(n - 1 - i, c), carry)
    return lax.fori_loop(0, n, body, carry)


def replay(step: Callable[[Context, Any, Step, Array], Any]) -> Callable[..., Any]:
    """``update_episode`` of an online learner: its ``step`` over the episode's
    transitions in order (the first flagged ``first``), the same numbers as online."""
    def update_episode(ctx: Context, state: Any, ep: Episode) -> Any:
        def body(t: Array, carry: Any) -> Any:
            st = step_at(ep, t)
            # per lane, as the step loop's flag is (a learner's Table calls take [B] flags)
            return step(ctx, carry, st, jnp.broadcast_to(t == 0, st.s.shape))
        return over_steps(ep, body, state)
    return update_episode


def first_of(ctx: Context, state: tuple) -> Array:
    """``values`` of learners whose state is ``(V, ...)``."""
    del ctx
    return state[0]


def value_table(ctx: Context, state: Any) -> Array:
    """``values`` of learners whose state is the value table itself."""
    del ctx
    return state
