"""The learner protocol: a tabular learner as a few pure functions over a block of lanes.

In the spirit of optax's ``GradientTransformation(init, update)``, a learner is a named
tuple of pure functions that jaxgrid's compiled loops call on a block of ``B`` lanes (one
lane: one seed of one setting). Per-lane values are ``[B]``, rows of a table ``[B, A]``
(actions last, as :mod:`jaxgrid.learners.td` takes them); tables are made and accessed
through :class:`~jaxgrid.layout.tables.Table` (``ctx.q_table``, ``ctx.state_table``),
whatever their storage. Per-lane hyperparameters are traced ``[B]`` arrays in ``ctx.hp``,
so a sweep over them compiles once. ``docs/guides/learners.md`` writes four learners
with it and is its reference.

A :class:`StepLearner` runs in the auto-resetting step loop: ``act(ctx, state, s, t,
eps) -> Action`` (the behaviour policy), the environment's step, ``evaluate(ctx, state,
tr) -> ev`` (TD errors of the :class:`Transition` ``tr``; the engine materialises
``ev``), ``apply(ctx, state, tr, ev) -> state`` (the updates). An
:class:`EpisodeLearner` defines ``act`` and ``end_episode(ctx, state, episode) ->
state``, which learns from a whole :class:`Episode`. ``init(ctx) -> state`` builds the
state of a block, ``values(ctx, state)`` the ``[B, S * A]`` table reported as
``Result.q``; :mod:`jaxgrid.learners.checks` checks what each returns while it is traced.

The barrier rule: the engine places a fusion barrier after ``act`` and the environment,
and one around what ``evaluate`` returns (without the first, XLA recomputes the step's
random numbers in the update of every table entry: ``tests/engine/test_fusion.py`` counts
them). Inside a phase, a value read from a table and used by more than one computation
(the next state's row: the TD target, and a SARSA learner's next action) goes through
``ctx.barrier``, else XLA may read it once per consumer; the numbers do not change.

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

# re-exported: a learner's file imports them from here with the rest of the protocol
from jaxgrid.learners.hyperparams import (  # noqa: F401
    Hyperparam,
    choice,
    document_fields,
    integer,
    real,
)

Array = jax.Array


# --------------------------------------------------------------------------- per-step data
class Action(NamedTuple):
    """What ``act`` returns for every lane of a block: the actions and whether they explore.

    ``Action(a, explore)``, or ``Action(*ctx.epsilon_greedy(rows, t, eps))``; ``extra``
    carries values from ``act`` to ``evaluate`` and ``apply`` of the same step.
    """

    a: Array
    explore: Array
    extra: Any = ()


document_fields(
    Action,
    a="int32 ``[B]``, the action each lane takes, in ``0 .. A - 1``.",
    explore="bool ``[B]``, whether it is an exploration action, counted in "
            "``Result.explore_counts`` (for epsilon-greedy, the coin came up, even where the "
            "random action is the greedy one).",
    extra="a pytree of arrays with a leading ``[B]`` axis (default ``()``), handed to "
          "``evaluate`` and ``apply`` as ``tr.extra``, through the step's barrier "
          "(Double Q-learning's coin).")


class Transition(NamedTuple):
    """One step of every lane of a block, as ``evaluate`` and ``apply`` see it.

    ``[B]`` arrays unless noted. Every lane steps, including lanes that have finished
    their episodes or are padding: those have ``learn`` False and must not change the
    tables (multiply the update by ``learn`` or use ``jnp.where(tr.learn, ...)``; the
    loop does not mask a learner's updates). An episode ends at the step with ``done``
    (``terminated``, or truncated at ``max_steps`` steps: then ``terminated`` is False and
    ``discount`` still bootstraps); the next step is the first of the next episode, in
    ``s_next``.
    """

    t: Array
    s: Array
    a: Array
    r: Array
    s2: Array
    terminated: Array
    discount: Array
    eps: Array
    learn: Array
    done: Array
    s_next: Array
    eps_next: Array
    extra: Any


document_fields(
    Transition,
    t="uint32 ``[]``, the step's index in the lanes' random streams, the same for every "
      "lane (steps since the start of training, across episodes); draw with "
      "``ctx.uniform(tr.t, stream)``, the next step's policy draw is at ``tr.t + 1``.",
    s="int32 ``[B]``, the state the action was taken in.",
    a="int32 ``[B]``, the action taken (``Action.a``).",
    r="float32 ``[B]``, the reward of the step.",
    s2="int32 ``[B]``, the state the environment moved to (terminal or not).",
    terminated="bool ``[B]``, ``s2`` is terminal; False at a truncation.",
    discount="float32 ``[B]``, ``gamma * (1 - terminated)``, the bootstrap factor of "
             "``s2``.",
    eps="float32 ``[B]``, epsilon of this step's episode (schedules change it per episode).",
    learn="bool ``[B]``, whether the lane learns at this step (False for padding lanes, "
          "lanes that have played their ``n_episodes``, every lane of "
          "``train(..., learn=False)``).",
    done="bool ``[B]``, the episode ends at this step (terminated, or truncated at "
         "``max_steps`` steps).",
    s_next="int32 ``[B]``, the state the lane's next step starts in, ``s2`` or the next "
           "episode's start state where ``done``.",
    eps_next="float32 ``[B]``, epsilon of the next step's episode (``eps``, or the next "
             "episode's where ``done``); SARSA chooses a new episode's first action with it.",
    extra="what ``act`` returned in ``Action.extra`` (``()`` by default).")


class Episode(NamedTuple):
    """One episode of every lane of a block, for ``end_episode``; ``[T, B]`` buffers with
    ``T = max_steps``.

    Lane ``l`` played ``length[l]`` steps: step ``k < length[l]`` took ``actions[k, l]``
    in ``states[k, l]`` and got ``rewards[k, l]``. Rows ``k >= length[l]`` hold leftovers
    and must be masked (``k < length``); loops over steps stop at ``max_length``.
    """

    states: Array
    actions: Array
    rewards: Array
    length: Array
    max_length: Array


document_fields(
    Episode,
    states="int32 ``[T, B]``, ``s_0 .. s_{n-1}``, the state of each step.",
    actions="int32 ``[T, B]``, the action of each step.",
    rewards="float32 ``[T, B]``, the reward of each step (``rewards[k]`` follows "
            "``actions[k]``).",
    length="int32 ``[B]``, ``n``, the lane's steps in this episode (0 for padding lanes).",
    max_length="int32 ``[]``, the largest ``length`` of the block.")


# --------------------------------------------------------------------------- context
@dataclasses.dataclass(frozen=True)
class Context:
    """What a learner sees of its block: sizes, hyperparameters, random numbers, tables.

    Built by the engine inside the compiled loop; its arrays are traced. Per-lane values
    are ``[B]`` and rows ``[B, A]`` (actions last, as :mod:`jaxgrid.learners.td`); tables
    are made and accessed through :attr:`q_table` and :attr:`state_table`
    (:class:`~jaxgrid.layout.tables.Table`), whose storage the learner never sees.

    Random numbers: a draw is a pure function of the lane's key, the step ``t`` and its
    stream (:mod:`jaxgrid.rng`): ``rng.AGENT`` and ``rng.ACTION`` are the policy's,
    ``rng.TIE`` random tie-breaking's, ``ctx.learner_stream + j`` the learner's own.

    Attributes:
        n_states: ``S``, the environment's states.
        n_actions: ``A``, its actions.
        n_lanes: ``B``, the lanes of the block (64, whatever ``n_seeds``: the last block
            is padded with lanes whose ``tr.learn`` is False).
        start_state: the environment's fixed start state, or None where starts are drawn.
        s0: int32 ``[B]``, the start state of each lane's first episode.
        hp: the per-lane ``[B]`` values by name: ``alpha``, ``gamma`` and the learner's
            declared hyperparameters (:class:`Hyperparam`; a choice as the int32 index of
            its option, compared with :meth:`is_choice`). Epsilon is not in it: ``act``
            gets it as ``eps``. Another name is a ``KeyError`` naming those it holds.
        q0: float32 ``[B, S * A]``, the initial tables (``q_init``) lane-first; a learner
            makes its Q-table with ``ctx.q_table.from_lane_first(ctx.q0)``.
        k0: uint32 ``[B]``, the first word of the lanes' keys (draws go through
            :meth:`uniform` or :meth:`word`).
        k1: uint32 ``[B]``, the second word.
        tie_break: ``"first"`` or ``"random"``, how :meth:`greedy` breaks ties.
        learner_stream: the first random stream the learner may draw from for its own
            purposes (``ctx.learner_stream + j``, ``j = 0, 1, ...``).
        one: int32 ``[]``, a 1 the compiler cannot see, for the fusion barrier.
        eps0: float32 ``[B]``, epsilon of each lane's first episode (SARSA's ``init``
            chooses the first action with it).
        masked_actions: whether the environment's states offer different actions
            (:meth:`~jaxgrid.envs.Environment.available_actions`): the unavailable ones
            hold ``-inf`` in the tables, and :meth:`epsilon_greedy` explores among the
            finite entries of ``rows`` only.
        select_max: the run's table strategy: tables of at most this many entries are
            stored lane-minor (for :class:`~jaxgrid.layout.tables.Table`; a learner does
            not need it).
        choices: the options of each choice hyperparameter, by name.
        policy_word: for the engine: in the context ``act`` receives, the policy's word of
            the step being acted on, drawn ahead by the step loop (see :meth:`word`).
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
    masked_actions: bool = False  # unavailable actions are -inf in the rows (see below)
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
            actions (with :attr:`masked_actions`: over the finite entries of ``rows``,
            from ``action_stream``) and counts as an exploration action even if it equals
            the greedy one.
        """
        A = self.n_actions
        w = self.word(t, stream) if word is None else word
        explore = rng.uniform24(w) < eps
        if self.masked_actions:
            offered = jnp.where(jnp.isfinite(rows), 0.0, -jnp.inf)
            rand_a = td.argmax_random(offered, self.uniform(t, action_stream))
        elif 256 % A == 0:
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

    Fields: ``name`` (an identifier), ``init(ctx) -> state``, ``act(ctx, state, s, t,
    eps) -> Action``, ``values(ctx, state) -> [B, S * A]``, ``evaluate``/``apply`` or
    ``end_episode``, ``hyperparams`` (:class:`Hyperparam` s), ``uses_epsilon`` (False for
    softmax policies: epsilon may not be swept), ``doc``; :func:`jaxgrid.learners.register`
    it and ``jaxgrid.train(..., algo=name)`` trains it.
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
    """Raise ``TypeError``/``ValueError`` for a malformed learner (before it is traced):
    not a learner, a name that is not an identifier, a hook that is not callable, both or
    neither of the loops' hooks, a hyperparameter declared twice; returns it."""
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
