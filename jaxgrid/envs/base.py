"""The environment interface shared by every jaxgrid environment.

An environment is a small immutable object that holds *structure* (grid shape, map,
start and goal cells, the slip model) and a params dataclass that holds everything a
user may *sweep* (``p_success``, the wind, reward values). Params are pytrees of
arrays, so a sweep is a params object whose leaves have a leading lane axis.

States are flat integer indices (``row * cols + col`` on grids) and every dynamics
method is elementwise over arrays of states, so the same code runs for one agent,
under ``vmap``, or over thousands of lanes inside the compiled training loop.

Two views of the same dynamics are provided:

* ``transition`` / ``reward`` / ``is_terminal``: the sampled step, driven by uniforms
  in [0, 1) so the caller controls the random stream.
* ``model``: the exact tabular model ``P[s, a, s']``, ``R[s, a]`` and terminal flags,
  written independently from the sampler; tests check one against the other.

In both views terminal states are absorbing: stepping from one stays there with reward 0
(the training loop never does, it resets first).

Episodes start at the fixed ``start_state``, or, for environments with
``n_start_uniforms > 0``, at ``initial_state(u, params)`` drawn from uniforms like the
sampled step (``start_state`` is then ``None``); ``start_distribution`` states the same
distribution exactly, and the model carries it as ``start_probs``.

The gymnax-style ``reset(key, params)`` / ``step(key, state, action, params)`` API is
built on top of the sampled step, with ``action_space(params)`` /
``observation_space(params)`` returning :class:`jaxgrid.envs.spaces.Discrete` spaces.
"""

from __future__ import annotations

import dataclasses
import inspect
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import numpy as np

from jaxgrid.envs.spaces import Discrete
from jaxgrid.rng import uniform24
from jaxgrid.validation import check_env_params, check_int

Array = jax.Array


def params_dataclass(cls: type) -> type:
    """Make ``cls`` a frozen dataclass registered as a pytree (all fields are leaves)."""
    cls = dataclasses.dataclass(frozen=True)(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    return jax.tree_util.register_dataclass(cls, data_fields=names, meta_fields=[])


@params_dataclass
class EnvState:
    """State of one episode: the flat state index and the steps taken so far."""

    s: Array
    time: Array


@params_dataclass
class NoParams:
    """Params of an environment with nothing to sweep."""


@dataclasses.dataclass(frozen=True, init=False)
class TabularModel:
    """Exact model of a finite MDP.

    ``P[s, a, s']`` transition probabilities, ``R[s, a]`` the expected immediate reward
    (over the outcomes ``s'`` and anything else the reward depends on), ``terminal[s]``
    absorbing states (value 0, never left), ``start_probs[s]`` the distribution of the
    start state (one-hot for a fixed start). Arrays are float64/bool NumPy arrays; this
    is the format the exact solvers take.

    Construct it with ``start=`` (a state index) or ``start_probs=`` (a distribution).
    ``start`` reads back the start state of a fixed start and raises ``ValueError`` for a
    proper distribution, whose start is not one state; :meth:`start_value` is the value
    "from the start" in both cases.
    """

    P: np.ndarray
    R: np.ndarray
    terminal: np.ndarray
    start_probs: np.ndarray

    def __init__(
        self,
        P: np.ndarray,
        R: np.ndarray,
        terminal: np.ndarray,
        start: int | None = None,
        start_probs: np.ndarray | None = None,
    ) -> None:
        if (start is None) == (start_probs is None):
            raise TypeError("TabularModel takes exactly one of start= and start_probs=")
        if start_probs is None:
            start_probs = np.zeros(np.shape(P)[0])
            start_probs[int(start)] = 1.0
        object.__setattr__(self, "P", P)
        object.__setattr__(self, "R", R)
        object.__setattr__(self, "terminal", terminal)
        object.__setattr__(self, "start_probs", np.asarray(start_probs, np.float64))

    @property
    def n_states(self) -> int:
        return int(self.P.shape[0])

    @property
    def n_actions(self) -> int:
        return int(self.P.shape[1])

    @property
    def fixed_start(self) -> bool:
        """Whether every episode starts in the same state."""
        return int(np.count_nonzero(self.start_probs)) == 1

    @property
    def start(self) -> int:
        """The start state of a fixed start; ``ValueError`` for a start distribution."""
        support = np.flatnonzero(self.start_probs)
        if len(support) != 1:
            raise ValueError(
                f"this model starts from a distribution over {len(support)} states, not "
                "from one start state; use model.start_probs, or model.start_value(V) for "
                "the value from the start"
            )
        return int(support[0])

    def start_value(self, V: Any) -> Any:
        """The value from the start: ``V[..., start]`` for a fixed start (exactly that
        entry), else the expectation ``sum_s start_probs[s] * V[..., s]`` (float64)."""
        if self.fixed_start:
            return V[..., self.start]
        return np.asarray(V, np.float64) @ self.start_probs


class Environment:
    """Base class; subclasses set the structure attributes and the four dynamics methods."""

    name: ClassVar[str] = "environment"
    #: Number of uniforms the sampled step consumes (0 for deterministic dynamics).
    n_uniforms: int = 0
    #: Number of event codes ``transition`` returns (0 to ``n_events - 1``).
    n_events: int = 1
    #: Number of uniforms :meth:`initial_state` consumes (0: a fixed ``start_state``).
    n_start_uniforms: int = 0
    n_states: int
    n_actions: int
    #: The start state of every episode, or ``None`` when the start is drawn
    #: (``n_start_uniforms > 0``; see :meth:`start_distribution`).
    start_state: int | None
    #: Printable action glyphs, used by policy plots.
    action_glyphs: tuple[str, ...] = ()
    #: Grid shape ``(rows, cols)`` or ``None`` for non-grid MDPs.
    grid_shape: tuple[int, int] | None = None

    params_type: ClassVar[type] = NoParams
    #: The params fields :meth:`instance_params` draws anew for every run (empty, the
    #: default: every run of a setting trains on one environment).
    instance_fields: ClassVar[tuple[str, ...]] = ()
    #: Whether the world changes during a run (:meth:`params_at` depends on the time).
    changes: ClassVar[bool] = False

    def __new__(cls, *args: Any, **kwargs: Any) -> Environment:
        # Remember the constructor's arguments, so a saved result can rebuild its env.
        obj = super().__new__(cls)
        try:
            bound = inspect.signature(cls.__init__).bind(obj, *args, **kwargs)
            bound.apply_defaults()
            obj._init_args = dict(list(bound.arguments.items())[1:])
        except TypeError:
            obj._init_args = None
        return obj

    def init_args(self) -> dict[str, Any] | None:
        """The constructor arguments as JSON-able values (so ``make(name, **args)``
        rebuilds the environment), or ``None`` when they are not (arrays, objects)."""
        args = getattr(self, "_init_args", None)
        if args is None or not all(_plain(v) for v in args.values()):
            return None
        return {k: list(v) if isinstance(v, tuple) else v for k, v in args.items()}

    # --- params -------------------------------------------------------------------
    def default_params(self) -> Any:
        """Params with the environment's documented defaults."""
        return self.params_type()

    def param_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(self.params_type))

    def param_shape(self, name: str) -> tuple[int, ...]:
        """Shape of one setting of the params field ``name`` (``()`` for scalars)."""
        return tuple(np.shape(getattr(self.default_params(), name)))

    def param_dtype(self, name: str) -> np.dtype:
        return np.asarray(getattr(self.default_params(), name)).dtype

    def validate_param(self, name: str, value: np.ndarray) -> None:
        """Raise ``ValueError`` if ``value`` (one setting of ``name``) is out of range."""

    def make_params(self, **values: Any) -> Any:
        """Default params with some fields replaced; values are validated first."""
        return check_env_params(self, values)

    # --- a new instance for every run ------------------------------------------------
    def instance_params(self, seed: int, runs: np.ndarray) -> dict[str, np.ndarray] | None:
        """The params fields ``instance_fields`` of runs ``runs`` of a training with root
        seed ``seed``: ``{name: array [len(runs), *shape]}``, or ``None`` (the default: no
        per-run instances).

        Drawn on the host, as a pure function of ``(seed, run)`` for each run (run ``i`` is
        seed index ``i`` of :func:`jaxgrid.train`, the same in every setting), so a run's
        instance does not depend on which other runs are drawn with it.
        :func:`jaxgrid.engine.lanes.lane_inputs` calls it for the lanes of each compiled
        call only; the other params fields come from the setting as usual. A subclass
        that overrides it names the fields it returns in ``instance_fields``.
        """
        del seed, runs
        return None

    def instance(self, seed: int, run: int, params: Any = None) -> Any:
        """The params run ``run`` of a training with root seed ``seed`` trained on:
        ``params`` (default: the defaults) with that run's :meth:`instance_params`, e.g.
        ``env.model(env.instance(0, 3))`` is the exact model of run 3 of
        ``jaxgrid.train(env, seed=0, ...)`` (in a setting with the default params)."""
        if not self.instance_fields:
            raise ValueError(f"{self!r} has no per-run instances (its instance_fields is "
                             "empty): every run trains on the setting's params")
        run = check_int("run", run, minimum=0)
        drawn = self.instance_params(check_int("seed", seed, minimum=0), np.array([run]))
        base = self.default_params() if params is None else params
        return dataclasses.replace(base, **{k: v[0] for k, v in drawn.items()})

    # --- time: a world that changes during a run ---------------------------------
    def params_at(self, params: Any, t: Array) -> Any:
        """The params in force at the run's step ``t`` (uint32, steps since the start of
        training, across episodes), which the training loops pass to :meth:`transition`,
        :meth:`reward` and :meth:`is_terminal`. The default is ``params``: the world does
        not change (:class:`~jaxgrid.envs.Changing` does)."""
        del t
        return params

    def check_run(self, n_episodes: int, max_steps: int) -> None:
        """Raise ``ValueError`` if the environment cannot be trained for ``n_episodes``
        episodes of at most ``max_steps`` steps (checked before compiling; the default
        accepts every run)."""

    # --- dynamics (elementwise over states) ----------------------------------------
    def transition(
        self, s: Array, a: Array, u: tuple[Array, ...], params: Any
    ) -> tuple[Array, Array]:
        """``(s2, event)`` for states ``s``, actions ``a`` and uniforms ``u``.

        ``event`` is a small non-negative int32 (below ``n_events``) that the reward may
        depend on beyond ``(s, a, s2)``, e.g. "fell off the cliff"; most environments
        return 0.
        """
        raise NotImplementedError

    def reward(self, s: Array, a: Array, s2: Array, event: Array, params: Any) -> Array:
        """Reward of the transition ``s --a--> s2`` with ``event`` (float32)."""
        raise NotImplementedError

    def is_terminal(self, s: Array, params: Any) -> Array:
        """Whether ``s`` ends the episode."""
        raise NotImplementedError

    def outcomes(self, s: int, a: int, params: Any) -> list[tuple[float, int, float]]:
        """``(probability, next state, reward)`` of action ``a`` in non-terminal ``s``.

        A plain-Python statement of the dynamics, written independently of the sampler;
        :meth:`model` is built from it.
        """
        raise NotImplementedError

    def terminal_mask(self) -> np.ndarray:
        """Boolean ``[S]`` array of terminal states."""
        raise NotImplementedError

    def available_actions(self) -> np.ndarray | None:
        """Boolean ``[S, A]``: the actions each state offers, or ``None`` (the default)
        when every state offers all ``n_actions`` (an MDP whose states have different
        action sets, e.g. Example 6.7's two actions in A and many in B, pads the smaller
        sets). :func:`jaxgrid.train` gives an unavailable action the value ``-inf``, so
        no greedy choice or ``max`` picks it, and epsilon-greedy explores among the
        available ones only; the sampler and the model still define every action (an
        unavailable one as a copy of an available one, so the solvers' ``max`` is
        unchanged)."""
        return None

    # --- start state ------------------------------------------------------------------
    def initial_state(self, u: tuple[Array, ...], params: Any) -> Array:
        """Start state drawn from ``n_start_uniforms`` uniforms ``u`` in [0, 1) (int32).

        Elementwise over the uniforms' shape, like :meth:`transition`. The default is the
        fixed ``start_state`` (no uniforms: a scalar). The training loops call it at
        every episode start, :meth:`reset` with uniforms from its key.
        """
        del params
        shape = jnp.shape(u[0]) if u else ()
        return jnp.full(shape, self.start_state, jnp.int32)

    def start_distribution(self, params: Any | None = None) -> np.ndarray:
        """Exact distribution ``[S]`` (float64) of the state :meth:`initial_state` draws."""
        del params
        probs = np.zeros(self.n_states)
        probs[self.start_state] = 1.0
        return probs

    def model(self, params: Any | None = None) -> TabularModel:
        """Exact tabular model for one setting of the params (terminal states absorbing)."""
        p = self.default_params() if params is None else params
        return self._outcome_model(p, self.terminal_mask())

    def _outcome_model(self, p: Any, terminal: np.ndarray) -> TabularModel:
        """The model of :meth:`outcomes` under ``p``, with the terminal flags ``terminal``."""
        n, n_actions = self.n_states, self.n_actions
        P = np.zeros((n, n_actions, n))
        R = np.zeros((n, n_actions))
        for s in range(n):
            for a in range(n_actions):
                if terminal[s]:
                    P[s, a, s] = 1.0
                    continue
                for prob, s2, reward in self.outcomes(s, a, p):
                    P[s, a, s2] += prob
                    R[s, a] += prob * reward
        if self.n_start_uniforms:
            return TabularModel(P=P, R=R, terminal=terminal,
                                start_probs=self.start_distribution(p))
        return TabularModel(P=P, R=R, terminal=terminal, start=self.start_state)

    # --- gymnax-style API ------------------------------------------------------------
    def reset(self, key: Array, params: Any | None = None) -> tuple[Array, EnvState]:
        """Start an episode: ``(obs, state)``, at ``start_state``, or at
        :meth:`initial_state` of uniforms drawn from ``key`` when the start is random."""
        if not self.n_start_uniforms:
            s = jnp.asarray(self.start_state, jnp.int32)
        else:
            params = self.default_params() if params is None else params
            s = self.initial_state(_uniforms(key, self.n_start_uniforms), params)
            s = jnp.asarray(s, jnp.int32)
        return s, EnvState(s=s, time=jnp.asarray(0, jnp.int32))

    def step(
        self, key: Array, state: EnvState, action: Array, params: Any | None = None
    ) -> tuple[Array, EnvState, Array, Array, Array, dict]:
        """One step: ``(obs, state, reward, terminated, truncated, info)``.

        There is no automatic reset and no time limit here (``truncated`` is always
        False); the training loop applies ``max_steps`` itself.
        """
        params = self.default_params() if params is None else params
        a = jnp.asarray(action, jnp.int32)
        u = _uniforms(key, self.n_uniforms)
        s2, event = self.transition(state.s, a, u, params)
        r = self.reward(state.s, a, s2, event, params)
        term = self.is_terminal(s2, params)
        new = EnvState(s=s2, time=state.time + 1)
        return s2, new, r, term, jnp.zeros_like(term), {}

    def action_space(self, params: Any | None = None) -> Discrete:
        """The actions 0 to ``n_actions - 1`` (gymnax-style; ``params`` is unused)."""
        del params
        return Discrete(self.n_actions)

    def observation_space(self, params: Any | None = None) -> Discrete:
        """The observations, flat state indices 0 to ``n_states - 1`` (gymnax-style)."""
        del params
        return Discrete(self.n_states)

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"

    # Environments compare by structure so that two equal environments share one
    # compiled training function (no retracing when a script rebuilds its env).
    def structure_key(self) -> tuple:
        return (type(self), repr(self))

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Environment) and self.structure_key() == other.structure_key()

    def __hash__(self) -> int:
        return hash(self.structure_key())


def require_one_model(env: Environment, what: str) -> None:
    """``ValueError`` unless every run of ``env`` has one model: ``what`` (e.g.
    ``"jaxgrid.predict"``) supports neither a new instance for every run nor a world that
    changes during a run."""
    if env.changes:
        raise ValueError(f"{what} does not support a world that changes during a run, but "
                         f"{env!r} does; train it with jaxgrid.train or "
                         "jaxgrid.sweep.run_sweep, or use one of its phases")
    if env.instance_fields:
        raise ValueError(
            f"{what} does not support per-run instances, but {env!r} draws its "
            f"{', '.join(env.instance_fields)} anew for every run (instance_params); train "
            "it with jaxgrid.train or jaxgrid.sweep.run_sweep, or fix one instance")


def _plain(v: Any) -> bool:
    if isinstance(v, list | tuple):
        return all(_plain(x) for x in v)
    if isinstance(v, dict):
        return all(isinstance(k, str) and _plain(x) for k, x in v.items())
    return v is None or isinstance(v, bool | int | float | str)


def _uniforms(key: Array, n: int) -> tuple[Array, ...]:
    """``n`` 24-bit uniforms from ``key`` (one split key each), as ``step`` and ``reset`` use."""
    if not n:
        return ()
    return tuple(uniform24(jax.random.bits(k, dtype=jnp.uint32))
                 for k in jax.random.split(key, n))


# --- grid helpers -------------------------------------------------------------------
# Seed encoding used by the tutorial's grids: 0=up, 1=right, 2=down, 3=left.
UP, RIGHT, DOWN, LEFT = 0, 1, 2, 3
#: The (row, column) step of each action in that encoding.
STEPS = ((-1, 0), (0, 1), (1, 0), (0, -1))
ARROWS = ("^", ">", "v", "<")


def move(row: Array, col: Array, a: Array, rows: int, cols: int) -> tuple[Array, Array]:
    """Move on a grid with the tutorial's action encoding, clipping at the edges."""
    r2 = jnp.where(
        a == UP, jnp.maximum(row - 1, 0), jnp.where(a == DOWN, jnp.minimum(row + 1, rows - 1), row)
    )
    c2 = jnp.where(
        a == RIGHT,
        jnp.minimum(col + 1, cols - 1),
        jnp.where(a == LEFT, jnp.maximum(col - 1, 0), col),
    )
    return r2, c2


def move_np(row: int, col: int, a: int, rows: int, cols: int,
            steps: tuple[tuple[int, int], ...] = STEPS) -> tuple[int, int]:
    """Python twin of :func:`move`, used to build exact models: one step ``steps[a]``
    (``(row, column)`` offsets, the tutorial's encoding by default), clipped at the edges."""
    dr, dc = steps[a]
    return min(max(row + dr, 0), rows - 1), min(max(col + dc, 0), cols - 1)


def divmod_state(s: Array, cols: int) -> tuple[Array, Array]:
    """``(row, col)`` of flat non-negative states (truncating division is exact here)."""
    s = jnp.asarray(s, jnp.int32)
    return jax.lax.div(s, jnp.int32(cols)), jax.lax.rem(s, jnp.int32(cols))


def select_by_index(index: Array, table: Array, n: int) -> Array:
    """``table[..., index]`` as a chain of selects (elementwise; fuses on CPU)."""
    out = table[..., 0]
    for j in range(1, n):
        out = jnp.where(index == j, table[..., j], out)
    return out


class GoalEnvironment(Environment):
    """An environment with one absorbing goal state ``self.goal_state`` that ends episodes.

    Entering the goal gives ``params.goal_reward``, every other step
    ``params.step_reward``; once in the goal nothing more is earned (reward 0), which
    only matters for the exact model, since episodes end there. Subclasses set
    ``goal_state`` and may override :meth:`reward` (the cliff walk does).
    """

    goal_state: int

    def _square_grid(self, size: int) -> None:
        """Lay out a ``size`` x ``size`` grid of the four moves, from the top-left corner
        (the start) to the goal in the bottom-right one."""
        self.size = check_int("size", size, minimum=2)
        self.grid_shape = (self.size, self.size)
        self.n_states = self.size * self.size
        self.n_actions = 4
        self.start_state = 0
        self.goal_state = self.n_states - 1

    def reward(self, s: Array, a: Array, s2: Array, event: Array, params: Any) -> Array:
        r = jnp.where(s2 == self.goal_state, params.goal_reward, params.step_reward)
        return jnp.where(self.is_terminal(s, params), 0.0, r).astype(jnp.float32)

    def is_terminal(self, s: Array, params: Any) -> Array:
        return s == self.goal_state

    def terminal_mask(self) -> np.ndarray:
        return np.arange(self.n_states) == self.goal_state
