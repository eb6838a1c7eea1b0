"""The learner protocol: a tabular learner as a few pure functions over a block of lanes.

In the spirit of optax's ``GradientTransformation(init, update)``, a learner is a named
tuple of pure functions that jaxgrid's compiled loops call, on a block of ``B`` lanes (one
lane: one seed of one setting). Per-lane values are ``[B]``; tables are opaque arrays
made and accessed through :class:`~jaxgrid.layout.tables.Table` (``ctx.q_table`` for
``[S * A]`` tables, ``ctx.state_table`` for ``[S]``), whose methods also combine them
with per-lane values (``scale``, ``axpy``, ``select``), whatever their storage. Rows of a
table (``ctx.row``, ``ctx.start_row``) and the policies' arguments are ``[B, A]``
(actions last), as :mod:`jaxgrid.learners.td` takes them; the engine stores the rows it
keeps between phases in the orientation it reads fastest, which a learner never sees.
Per-lane hyperparameters are traced arrays ``[B]`` in ``ctx.hp``, so a sweep over them
compiles once; a choice hyperparameter is compared by name with ``ctx.is_choice``.

A :class:`StepLearner` (the TD family, Dyna-Q, actor-critic, the lambda learners) runs in
the auto-resetting step loop and defines three phases per step, which the engine
separates by fusion barriers:

* ``act(ctx, state, s, t, eps) -> Action``: the behaviour policy in states ``s``;
* ``evaluate(ctx, state, tr) -> ev``: after the environment, the TD errors or targets
  (``tr`` is a :class:`Transition`); the engine materialises ``ev``;
* ``apply(ctx, state, tr, ev) -> state``: the table updates and the learner's own state
  (Dyna-Q's model, eligibility traces, the next SARSA action).

An :class:`EpisodeLearner` (Monte Carlo control, REINFORCE) defines ``act`` and
``end_episode(ctx, state, episode) -> state``, which learns from a whole
:class:`Episode`; lanes then play their episodes in lockstep.

The engine places a barrier after ``act`` and the environment, and one around what
``evaluate`` returns (without the first, XLA recomputes the step's random numbers in the
update of every table entry: ``tests/engine/test_fusion.py`` counts them in the compiled
program). The rule for a learner: a value read from a table and used by more than one
computation of a phase (the next state's row, read in ``evaluate`` for the TD target and
returned to ``apply``) goes through ``ctx.barrier`` (``tabular.next_row`` does it).

``init(ctx) -> state`` builds the learner's state for a block, ``values(ctx, state)`` the
table reported as ``Result.q`` (lane-first ``[B, S * A]``, ``ctx.q_table.to_lane_first``).
Hyperparameters beyond ``alpha``, ``gamma`` and ``epsilon`` are declared with
:class:`Hyperparam` next to the learner; they become keyword arguments of
:func:`jaxgrid.train`, flags of ``jaxgrid sweep``, TOML keys and sweep axes without any
other file naming them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from jaxgrid import rng
from jaxgrid.layout.fusion import RowStore
from jaxgrid.layout.tables import Table
from jaxgrid.learners import td
from jaxgrid.validation import check_choice, check_in_range, check_int

Array = jax.Array


# --------------------------------------------------------------------------- hyperparameters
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
        """The per-lane array type: ``dtype``, else int32 for a choice, float32 otherwise."""
        if self.dtype is not None:
            return self.dtype
        return np.int32 if self.choices else np.float32

    @property
    def flag(self) -> str:
        return "--" + self.name.replace("_", "-")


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


# --------------------------------------------------------------------------- per-step data
class Action(NamedTuple):
    """What ``act`` returns for every lane of a block."""

    a: Array  # int32 [B]: the action taken
    explore: Array  # bool [B]: an exploration action (counted in Result.explore_counts)
    extra: Any = ()  # pytree of [B] arrays carried to evaluate/apply through the barrier


class Transition(NamedTuple):
    """One step of every lane of a block; ``[B]`` arrays unless noted."""

    t: Array  # uint32 [] or [B]: the step's index in the lanes' random streams
    s: Array  # int32: the state the action was taken in
    a: Array  # int32: the action taken
    r: Array  # float32: the reward
    s2: Array  # int32: the next state the environment returned
    terminated: Array  # bool: s2 is terminal
    discount: Array  # float32: gamma * (1 - terminated), the bootstrap factor
    eps: Array  # float32: epsilon of this step's episode
    learn: Array  # bool: the lane is learning (not padding, not finished, not frozen)
    done: Array  # bool: the episode ends here (terminated or truncated at max_steps)
    s_next: Array  # int32: the state the next step starts in (a start state after done)
    eps_next: Array  # float32: epsilon of the next step's episode
    extra: Any  # what act returned in Action.extra


class Episode(NamedTuple):
    """One episode of every lane of a block, for ``end_episode``; ``[T, B]`` buffers."""

    states: Array  # int32 [T, B]: s_0 .. s_{n-1}
    actions: Array  # int32 [T, B]
    rewards: Array  # float32 [T, B]
    length: Array  # int32 [B]: n, the lane's steps in this episode (rows n.. are unused)
    max_length: Array  # int32 []: the longest length in the block


# --------------------------------------------------------------------------- context
@dataclasses.dataclass(frozen=True)
class Context:
    """What a learner sees of its block: sizes, hyperparameters, random numbers, tables.

    Built by the engine inside the compiled loop; its arrays are traced. Per-lane values
    are ``[B]`` and rows ``[B, A]`` (actions last, as :mod:`jaxgrid.learners.td`); tables
    are made and accessed through :attr:`q_table` and :attr:`state_table`
    (:class:`~jaxgrid.layout.tables.Table`), whose storage the learner never sees.

    Random numbers: every draw names its stream (:mod:`jaxgrid.rng`): ``rng.AGENT`` and
    ``rng.ACTION`` are the policy's (``epsilon_greedy`` and ``softmax`` use them by
    default), ``rng.TIE`` random tie-breaking's; a learner's own draws use
    ``ctx.learner_stream + j`` for ``j = 0, 1, ...``, which no other draw uses. A draw is
    a pure function of the lane's key, the step ``t`` and the stream, so drawing again
    with the same arguments gives the same number.
    """

    n_states: int
    n_actions: int
    n_lanes: int  # B
    start_state: int | None  # the fixed start state, or None when starts are drawn
    s0: Array  # int32 [B]: the start state of each lane's first episode
    hp: Mapping[str, Array]  # per-lane [B]: alpha, gamma and the learner's hyperparameters
    q0: Array  # float32 [B, S*A]: initial tables (q_init)
    k0: Array  # uint32 [B]: the lanes' keys
    k1: Array  # uint32 [B]
    tie_break: str  # "first" or "random"
    learner_stream: int  # first random stream the learner may draw from
    one: Array  # int32 []: a runtime 1 for the fusion barrier
    eps0: Array  # float32 [B]: epsilon of the lanes' first episode
    select_max: int = 64  # tables of at most this many entries are lane-minor (the Strategy)
    choices: Mapping[str, tuple[str, ...]] = dataclasses.field(default_factory=dict)
    # the options of each choice hyperparameter (Hyperparam.choices), by name
    policy_word: Array | None = None
    # uint32 [B], set by the step loop in the context that act receives: the behaviour
    # policy's word word(t, rng.AGENT) of the step t being acted on, drawn ahead by the loop
    # (docs/guides/performance.md, "The policy's word, drawn ahead"); None elsewhere

    # --- tables ---------------------------------------------------------------------------
    @property
    def q_table(self) -> Table:
        """Layout of the tables with an entry per state and action (Q-tables, traces,
        logits); entry ``s * A + a`` is action ``a`` in state ``s``."""
        return Table(self.n_states * self.n_actions, self.n_lanes, self.select_max)

    @property
    def state_table(self) -> Table:
        """The :class:`~jaxgrid.layout.tables.Table` of ``[S]`` tables (state values)."""
        return Table(self.n_states, self.n_lanes, self.select_max)

    def row(self, T: Array, s: Array) -> Array:
        """``[B, A]``: the rows ``T(s[l], .)`` of ``[S * A]`` table ``T`` at the states ``s``
        (int32 ``[B]``); ``ctx.q_table.row(T, s, ctx.n_actions)``."""
        return self.q_table.row(T, s, self.n_actions)

    def start_row(self, T: Array, s0: Array) -> Array:
        """``[B, A]``: the rows of ``[S * A]`` table ``T`` at the start states ``s0`` (int32
        ``[B]``; a read of one fixed row when the environment has a fixed start)."""
        if self.start_state is None:
            return self.q_table.row(T, s0, self.n_actions)
        return self.q_table.fixed_row(T, self.start_state, self.n_actions)

    # --- hyperparameters --------------------------------------------------------------
    def is_choice(self, name: str, option: str) -> Array:
        """bool ``[B]``: whether choice hyperparameter ``name`` is ``option`` in each lane
        (e.g. ``ctx.is_choice("trace", "replacing")``).

        Raises ``ValueError`` while tracing if ``name`` is not one of the learner's choice
        hyperparameters or ``option`` not one of its ``choices``.
        """
        options = self.choices.get(name)
        if options is None:
            raise ValueError(f"{name!r} is not a choice hyperparameter of this learner "
                             f"(those are: {sorted(self.choices)})")
        if option not in options:
            raise ValueError(f"{option!r} is not a choice of {name!r}: one of {options}")
        return self.hp[name] == options.index(option)

    # --- random numbers ---------------------------------------------------------------
    def word(self, t: Array, stream: int | Array) -> Array:
        """uint32 ``[B]``: the lanes' random word of ``stream`` at step ``t`` (uint32,
        ``[]`` or ``[B]``).

        In the context ``act`` receives from the step loop, :attr:`policy_word` is set:
        ``act`` acts at its own step ``t``, and ``word(t, rng.AGENT)`` (what
        ``epsilon_greedy`` and ``softmax`` draw by default) returns that word, the same
        number, without drawing it again. ``act`` therefore draws ``rng.AGENT`` only at
        its step ``t``; every other stream, and every draw outside ``act``, is drawn.
        """
        if self.policy_word is not None and isinstance(stream, int) and stream == rng.AGENT:
            return self.policy_word
        return rng.random_word(self.k0, self.k1, t, stream)

    def uniform(self, t: Array, stream: int | Array) -> Array:
        """float32 ``[B]``: the lanes' uniform in [0, 1) of ``stream`` at step ``t`` (24
        bits of :meth:`word`)."""
        return rng.uniform24(self.word(t, stream))

    # --- policies ---------------------------------------------------------------------
    def greedy(self, rows: Array, t: Array) -> Array:
        """int32 ``[B]``: the greedy action of ``rows`` ``[B, A]``: the first maximum
        (``np.argmax``), or a uniformly random maximiser with ``tie_break="random"``
        (stream ``rng.TIE`` at step ``t``)."""
        if self.tie_break == "random":
            return td.argmax_random(rows, self.uniform(t, rng.TIE))
        return td.argmax_first(rows)

    def epsilon_greedy(self, rows: Array, t: Array, eps: Array, word: Array | None = None,
                       *, stream: int | Array = rng.AGENT,
                       action_stream: int | Array = rng.ACTION) -> tuple[Array, Array]:
        """An epsilon-greedy action w.r.t. ``rows`` and whether the coin explored.

        Args:
            rows: ``[B, A]``, the action values of each lane's state.
            t: uint32 ``[]`` or ``[B]``, the step (the counter of the draws).
            eps: float32 ``[B]``, the probability of a uniform action.
            word: uint32 ``[B]``, the lanes' ``word(t, stream)`` where the caller has it
                already (a second policy at the same step then costs no second draw).
            stream: the coin's stream: ``rng.AGENT`` (the default, the behaviour policy)
                or a learner stream (``ctx.learner_stream + j``) for a draw of its own.
            action_stream: the random action's stream where ``A`` does not divide 256
                (else the action comes from the coin's word).
        Returns:
            ``(a, explore)``: int32 ``[B]`` and bool ``[B]``. The coin is ``u < eps``
            with ``u`` a 24-bit uniform; when it comes up the action is uniform over all
            actions and counts as an exploration action even if it equals the greedy one.
        """
        A = self.n_actions
        w = self.word(t, stream) if word is None else word
        explore = rng.uniform24(w) < eps
        if 256 % A == 0:
            rand_a = ((w & np.uint32(0xFF)) * np.uint32(A) >> np.uint32(8)).astype(jnp.int32)
        else:
            u = self.uniform(t, action_stream)
            rand_a = jnp.minimum(jnp.floor(u * A).astype(jnp.int32), A - 1)
        return jnp.where(explore, rand_a, self.greedy(rows, t)), explore

    def softmax(self, logits: Array, tau: Array, t: Array, *,
                stream: int | Array = rng.AGENT) -> tuple[Array, Array]:
        """An action sampled from ``softmax(logits / tau)`` and whether it explores.

        Args:
            logits: ``[B, A]``; ``tau``: float32 ``[B]``, the temperature; ``t``: the step.
            stream: the uniform's stream (default ``rng.AGENT``).
        Returns:
            ``(a, explore)``: int32 ``[B]``, drawn by inversion with one uniform, and bool
            ``[B]``, whether it differs from the most probable action (first maximum): a
            softmax policy's exploration actions.
        """
        pi = jax.nn.softmax(logits / tau[:, None], axis=-1)  # [B, A]
        u = self.uniform(t, stream)
        a = jnp.minimum(jnp.sum(jnp.cumsum(pi, axis=-1) <= u[:, None], axis=-1), self.n_actions - 1)
        a = a.astype(jnp.int32)
        return a, a != td.argmax_first(logits)

    # --- fusion -----------------------------------------------------------------------
    def barrier(self, x: Any) -> Any:
        """``x`` (any pytree), materialised: an identity XLA cannot fuse across.

        See :func:`jaxgrid.layout.fusion.barrier`, and the module docstring for when a
        learner needs one; rows ``[B, A]`` are stored actions-first across it
        (:class:`jaxgrid.layout.fusion.RowStore`)."""
        return RowStore(self.n_lanes, self.n_actions).barrier(x, self.one)


# --------------------------------------------------------------------------- the learners
class _LearnerFields(NamedTuple):
    name: str
    init: Callable[[Context], Any]
    act: Callable[[Context, Any, Array, Array, Array], Action]
    values: Callable[[Context, Any], Array]
    evaluate: Callable[[Context, Any, Transition], Any] | None = None
    apply: Callable[[Context, Any, Transition, Any], Any] | None = None
    end_episode: Callable[[Context, Any, Episode], Any] | None = None
    hyperparams: tuple[Hyperparam, ...] = ()
    uses_epsilon: bool = True  # False for softmax policies: epsilon may not be swept
    doc: str = ""


class Learner(_LearnerFields):
    """A tabular learner: pure functions the compiled loops call (see the module docstring).

    A learner is a :class:`StepLearner` or an :class:`EpisodeLearner`; both are
    ``Learner`` s. ``Learner(name, init, act, values, evaluate=..., apply=...)`` (or
    ``end_episode=...``) is the constructor of either: it returns a ``StepLearner`` when
    given ``evaluate`` and ``apply``, an ``EpisodeLearner`` when given ``end_episode``,
    and raises ``TypeError``/``ValueError`` for a malformed definition (both, neither, one
    of ``evaluate``/``apply``, a name that is not an identifier, a hyperparameter declared
    twice). ``_replace`` checks its result the same way.

    Fields: ``name`` (unique, an identifier), ``init(ctx) -> state``, ``act(ctx, state, s,
    t, eps) -> Action``, ``values(ctx, state) -> [B, S * A]``, ``evaluate``/``apply`` (step
    learners) or ``end_episode`` (episode learners), ``hyperparams`` (its
    :class:`Hyperparam` s), ``uses_epsilon`` (False for softmax policies: epsilon may not
    be swept), ``doc``. Give it a unique ``name`` and :func:`jaxgrid.learners.register`
    it; ``jaxgrid.train(..., algo=name)`` then trains it.
    """

    __slots__ = ()

    def __new__(cls, name: str, init: Callable, act: Callable, values: Callable,
                evaluate: Callable | None = None, apply: Callable | None = None,
                end_episode: Callable | None = None, hyperparams: Sequence[Hyperparam] = (),
                uses_epsilon: bool = True, doc: str = "") -> Learner:
        kind = cls
        if cls is Learner:
            step = evaluate is not None or apply is not None
            kind = EpisodeLearner if end_episode is not None and not step else StepLearner
        self = _LearnerFields.__new__(kind, name, init, act, values, evaluate, apply,
                                      end_episode, tuple(hyperparams), uses_epsilon, doc)
        return check_learner(self)

    def _replace(self, **fields: Any) -> Learner:
        """A copy with ``fields`` changed, checked like a new definition (same type)."""
        return type(self)(**{**self._asdict(), **fields})

    def __getnewargs_ex__(self) -> tuple[tuple, dict]:  # pickle/copy by keyword
        return (), self._asdict()

    @property
    def episodic(self) -> bool:
        """Learns from whole episodes (the episode loop) rather than step by step."""
        return self.end_episode is not None


class StepLearner(Learner):
    """A learner of the step loop: ``act``, then (after the environment) ``evaluate``,
    then ``apply``, each step (see the module docstring).

    ``StepLearner(name, init, act, evaluate, apply, values, hyperparams=(),
    uses_epsilon=True, doc="")``; checked when constructed.
    """

    __slots__ = ()

    def __new__(cls, name: str, init: Callable, act: Callable, evaluate: Callable,
                apply: Callable, values: Callable, hyperparams: Sequence[Hyperparam] = (),
                uses_epsilon: bool = True, doc: str = "", *,
                end_episode: Callable | None = None) -> StepLearner:
        return Learner.__new__(cls, name, init, act, values, evaluate, apply, end_episode,
                               hyperparams, uses_epsilon, doc)


class EpisodeLearner(Learner):
    """A learner of the episode loop: ``act`` each step, ``end_episode`` after each
    episode (see the module docstring).

    ``EpisodeLearner(name, init, act, end_episode, values, hyperparams=(),
    uses_epsilon=True, doc="")``; checked when constructed.
    """

    __slots__ = ()

    def __new__(cls, name: str, init: Callable, act: Callable, end_episode: Callable,
                values: Callable, hyperparams: Sequence[Hyperparam] = (),
                uses_epsilon: bool = True, doc: str = "", *, evaluate: Callable | None = None,
                apply: Callable | None = None) -> EpisodeLearner:
        return Learner.__new__(cls, name, init, act, values, evaluate, apply, end_episode,
                               hyperparams, uses_epsilon, doc)


def check_learner(learner: Learner) -> Learner:
    """Raise ``TypeError``/``ValueError`` for a malformed learner (before it is traced);
    returns it."""
    if not isinstance(learner, Learner):
        raise TypeError(f"a learner must be a jaxgrid.learners.Learner, got {learner!r}")
    if not isinstance(learner.name, str) or not learner.name.isidentifier():
        raise ValueError(f"learner name must be an identifier, got {learner.name!r}")
    for field in ("init", "act", "values"):
        if not callable(getattr(learner, field)):
            raise TypeError(f"learner {learner.name!r}: {field} must be callable")
    online = learner.evaluate is not None or learner.apply is not None
    if online and not (callable(learner.evaluate) and callable(learner.apply)):
        raise TypeError(f"learner {learner.name!r}: give both evaluate and apply")
    if learner.end_episode is not None and not callable(learner.end_episode):
        raise TypeError(f"learner {learner.name!r}: end_episode must be callable")
    if online == learner.episodic:
        raise TypeError(f"learner {learner.name!r} needs either evaluate and apply (a step "
                        "learner) or end_episode (an episode learner), not both or neither")
    if isinstance(learner, StepLearner) and learner.episodic:
        raise TypeError(f"learner {learner.name!r} has end_episode and no evaluate/apply: "
                        "an EpisodeLearner, not a StepLearner")
    if isinstance(learner, EpisodeLearner) and not learner.episodic:
        raise TypeError(f"learner {learner.name!r} has evaluate/apply and no end_episode: "
                        "a StepLearner, not an EpisodeLearner")
    if not isinstance(learner, StepLearner | EpisodeLearner):
        raise TypeError(f"learner {learner.name!r}: make it with Learner, StepLearner or "
                        "EpisodeLearner")
    names = [h.name for h in learner.hyperparams]
    if len(set(names)) != len(names):
        raise ValueError(f"learner {learner.name!r} declares a hyperparameter twice: {names}")
    return learner


def cond_update(pred: Array, update: Callable[[Any], Any], tables: Any) -> Any:
    """``update(tables)`` if ``pred`` else ``tables``: a block-wide conditional that skips
    a pass over whole tables when no lane needs it."""
    return lax.cond(pred, update, lambda t: t, tables)
