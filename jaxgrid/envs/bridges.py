"""Bridges to Gymnasium: ``from_gymnasium`` (a toy-text table as a ``TabularMDP``) and
``to_gymnasium`` (a jaxgrid environment as a ``gymnasium.Env``).

Gymnasium is optional: ``from_gymnasium`` only reads attributes of the object it is given,
and ``to_gymnasium`` imports Gymnasium when called.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping, Sequence
from numbers import Integral, Real
from typing import Any

import jax
import numpy as np

from jaxgrid.envs.base import Environment
from jaxgrid.envs.outcomes import SUM_ATOL
from jaxgrid.envs.registry import make
from jaxgrid.envs.tabular import TabularMDP
from jaxgrid.validation import check_int

# --------------------------------------------------------------------------------------
# Gymnasium -> jaxgrid
# --------------------------------------------------------------------------------------


def _gym_name(env: Any, unwrapped: Any) -> str:
    spec = getattr(env, "spec", None) or getattr(unwrapped, "spec", None)
    if spec is None or not getattr(spec, "id", None):
        return type(unwrapped).__name__
    kwargs = {k: v for k, v in (getattr(spec, "kwargs", None) or {}).items()
              if k != "render_mode"}
    args = "".join(f", {k}={v!r}" for k, v in kwargs.items())
    return f"{spec.id}{args}"


def _space_n(space: Any) -> int | None:
    n = getattr(space, "n", None)
    return int(n) if isinstance(n, Integral) else None


def _transitions(table: Any, S: int, A: int, name: str) -> list[list[list[tuple]]]:
    """``P[s][a]`` as lists of ``(prob, next_state, reward, terminated)``, validated."""
    if isinstance(table, Mapping):
        keys = sorted(table, key=repr)
        if set(table) != set(range(S)):
            raise ValueError(
                f"{name}.P must have the states 0..{S - 1} as keys, got {len(table)} keys "
                f"({keys[:5]}{'...' if len(keys) > 5 else ''})"
            )
    elif not isinstance(table, Sequence) or len(table) != S:
        raise TypeError(f"{name}.P must be a dict s -> a -> list of (prob, next_state, reward, "
                        f"terminated), got {type(table).__name__}")
    out = []
    for s in range(S):
        row = table[s]
        if isinstance(row, Mapping):
            if set(row) != set(range(A)):
                raise ValueError(f"{name}.P[{s}] must have the actions 0..{A - 1} as keys, got "
                                 f"{sorted(row, key=repr)}")
        elif not isinstance(row, Sequence) or len(row) != A:
            raise ValueError(f"{name}.P[{s}] must list the {A} actions, got {row!r:.80}")
        acts = []
        for a in range(A):
            entries = []
            for j, item in enumerate(row[a]):
                where = f"{name}.P[{s}][{a}][{j}]"
                if not isinstance(item, Sequence) or len(item) != 4:
                    raise ValueError(f"{where} must be (prob, next_state, reward, terminated), "
                                     f"got {item!r}")
                prob, s2, rew, term = item
                if isinstance(prob, bool) or not isinstance(prob, Real) \
                        or not np.isfinite(prob) or prob < 0:
                    raise ValueError(f"{where}: the probability must be a finite number >= 0, "
                                     f"got {prob!r}")
                if isinstance(s2, bool) or not isinstance(s2, Integral) or not 0 <= s2 < S:
                    raise ValueError(f"{where}: the next state must be an integer in "
                                     f"[0, {S - 1}], got {s2!r}")
                if isinstance(rew, bool) or not isinstance(rew, Real) or not np.isfinite(rew):
                    raise ValueError(f"{where}: the reward must be a finite number, got {rew!r}")
                if not isinstance(term, bool | np.bool_) and term not in (0, 1):
                    raise ValueError(f"{where}: terminated must be a bool, got {term!r}")
                entries.append((float(prob), int(s2), float(rew), bool(term)))
            total = sum(e[0] for e in entries)
            if abs(total - 1.0) > SUM_ATOL:
                raise ValueError(f"the probabilities of {name}.P[{s}][{a}] must sum to 1, got "
                                 f"sum {total:.6g}")
            acts.append(entries)
        out.append(acts)
    return out


def _gym_start(unwrapped: Any, S: int, name: str) -> np.ndarray:
    isd = getattr(unwrapped, "initial_state_distrib", None)
    if isd is not None:
        probs = np.asarray(isd, dtype=np.float64)
        if probs.shape != (S,):
            raise ValueError(f"{name}.initial_state_distrib must have shape ({S},), got shape "
                             f"{probs.shape}")
        if not np.all(np.isfinite(probs)) or np.any(probs < 0):
            raise ValueError(f"{name}.initial_state_distrib must be finite and non-negative, "
                             f"got {probs.tolist()!r:.80}")
        if abs(probs.sum() - 1.0) > SUM_ATOL:
            raise ValueError(f"{name}.initial_state_distrib must sum to 1, got sum "
                             f"{probs.sum():.6g}")
        return probs
    index = getattr(unwrapped, "start_state_index", None)
    if index is not None:
        if isinstance(index, bool) or not isinstance(index, Integral) or not 0 <= index < S:
            raise ValueError(f"{name}.start_state_index must be a state in [0, {S - 1}], got "
                             f"{index!r}")
        probs = np.zeros(S)
        probs[int(index)] = 1.0
        return probs
    raise ValueError(
        f"from_gymnasium needs the start state of {name}: an initial_state_distrib array "
        "(Taxi, FrozenLake, CliffWalking) or a start_state_index; it has neither"
    )


def _terminal_states(trans: list, start: np.ndarray, name: str) -> tuple[np.ndarray, set]:
    """Terminal flags from the transitions that episodes can take, and the reachable states.

    An episode can be in the start states and, from any state it can be in, in the next
    state of every transition of positive probability that does not terminate. A state
    is terminal when the transitions into it from those states terminate; it is an error
    when some of them terminate and others do not, or when a start state is entered by a
    terminating transition (jaxgrid marks termination on states, not transitions).
    """
    S = len(trans)
    reach = set(int(s) for s in np.flatnonzero(start > 0))
    queue = deque(sorted(reach))
    ends: dict[int, tuple[int, int]] = {}  # state -> a terminating (s, a) into it
    goes_on: dict[int, tuple[int, int]] = {}  # state -> a non-terminating (s, a) into it
    while queue:
        s = queue.popleft()
        for a, entries in enumerate(trans[s]):
            for prob, s2, _, term in entries:
                if prob <= 0:
                    continue
                (ends if term else goes_on).setdefault(s2, (s, a))
                if not term and s2 not in reach:
                    reach.add(s2)
                    queue.append(s2)
    for s2, (s, a) in sorted(ends.items()):
        if s2 in goes_on:
            s_, a_ = goes_on[s2]
            raise ValueError(
                f"{name}: state {s2} is entered with terminated=True (from s={s}, a={a}) and "
                f"with terminated=False (from s={s_}, a={a_}), both from states an episode "
                "can be in; jaxgrid marks termination on states, so this table has no "
                "faithful jaxgrid form"
            )
        if start[s2] > 0:
            raise ValueError(
                f"{name}: start state {s2} is entered with terminated=True (from s={s}, "
                f"a={a}); a jaxgrid start state cannot be terminal"
            )
    terminal = np.zeros(S, bool)
    terminal[list(ends)] = True
    return terminal, reach


def from_gymnasium(env: Any, *, action_glyphs: Sequence[str] | None = None) -> TabularMDP:
    """A :class:`~jaxgrid.envs.TabularMDP` with the dynamics of a Gymnasium toy-text table.

    ``env`` (or ``env.unwrapped``) must expose ``P``, a dict ``s -> a -> [(probability,
    next_state, reward, terminated), ...]`` (Taxi, FrozenLake, CliffWalking), and its
    start: ``initial_state_distrib`` (a probability vector; one-hot means a fixed start)
    or ``start_state_index``. States and actions keep Gymnasium's numbering, so policies
    and Q-tables carry over unchanged. Semantics:

    * Rewards are per outcome: each sampled step pays the reward Gymnasium lists for the
      drawn outcome. Identical outcomes are merged (probabilities added); the same next
      state with different rewards stays several outcomes (up to four), so slippery
      CliffWalking's "fell off the cliff" and "bumped into the wall", which both land on
      the start, keep their rewards -100 and -1.
    * Termination: Gymnasium flags transitions, jaxgrid states. An episode can be in the
      start states and in the next state of every non-terminating transition (of positive
      probability) from a state it can be in. A state entered by a terminating transition
      from such a state is terminal (absorbing, value 0, as in jaxgrid); a table where
      such a state is also entered without terminating, or where a start state is
      entered by a terminating transition, is refused with ``ValueError``. Transitions out
      of states no episode can be in (Taxi's passenger-at-destination states, off the
      drop-off cell) are kept as listed, but their termination flags are not consulted.
    * The start distribution is ``initial_state_distrib`` (Taxi's 300 states); there is no
      time limit here (``TimeLimit`` is a wrapper): pass ``max_steps`` to ``train``.

    Taxi's ``fickle_passenger`` changes the destination in ``step()``, outside its table,
    and is refused. The result's repr names the source, e.g. ``from_gymnasium(Taxi-v4)``;
    two results of equal tables compare equal and share compiled code.
    """
    unwrapped = getattr(env, "unwrapped", env)
    name = _gym_name(env, unwrapped)
    table = getattr(unwrapped, "P", None)
    if table is None:
        raise TypeError(
            f"from_gymnasium needs an environment with a transition table env.unwrapped.P "
            f"(a dict s -> a -> list of (prob, next_state, reward, terminated)), as "
            f"Gymnasium's Taxi, FrozenLake and CliffWalking have; {name} has none"
        )
    if not isinstance(table, Mapping | Sequence) or isinstance(table, str | bytes):
        raise TypeError(f"{name}.P must be a dict s -> a -> list of (prob, next_state, reward, "
                        f"terminated), got {type(table).__name__}")
    if getattr(unwrapped, "fickle_passenger", False):
        raise ValueError(
            f"{name}: fickle_passenger=True changes the destination inside step(), outside "
            "the P table, so the table alone does not describe it; use "
            "fickle_passenger=False"
        )
    S = _space_n(getattr(unwrapped, "observation_space", None))
    if S is None:
        S = len(table)
    if S < 1:
        raise ValueError(f"{name}.P must list at least one state, got none")
    A = _space_n(getattr(unwrapped, "action_space", None))
    if A is None:
        try:
            A = len(table[0])
        except (KeyError, IndexError, TypeError):
            raise ValueError(f"{name}.P must have an entry for state 0") from None
    trans = _transitions(table, S, A, name)
    start = _gym_start(unwrapped, S, name)
    terminal, _ = _terminal_states(trans, start, name)
    outcomes = [
        [[] if terminal[s] else [(p, s2, r) for p, s2, r, _ in trans[s][a]] for a in range(A)]
        for s in range(S)
    ]
    fixed = np.flatnonzero(start > 0)
    mdp = TabularMDP.from_outcomes(
        outcomes, terminal=terminal, start=int(fixed[0]) if len(fixed) == 1 else start,
        action_glyphs=action_glyphs, label=f"from_gymnasium({name})",
    )
    shape = _grid_shape(unwrapped, S)
    if shape is not None:
        mdp.grid_shape = shape
    return mdp


def _grid_shape(unwrapped: Any, S: int) -> tuple[int, int] | None:
    """``(rows, cols)`` of a grid whose cells are the states (FrozenLake, CliffWalking)."""
    for attr in ("desc", "shape"):
        value = getattr(unwrapped, attr, None)
        shape = np.shape(value) if attr == "desc" else value
        if (isinstance(shape, tuple) and len(shape) == 2
                and all(isinstance(n, Integral) for n in shape) and shape[0] * shape[1] == S):
            return int(shape[0]), int(shape[1])
    return None


# --------------------------------------------------------------------------------------
# jaxgrid -> Gymnasium
# --------------------------------------------------------------------------------------

_SAMPLERS: dict[Environment, tuple[Any, Any]] = {}


def _samplers(env: Environment) -> tuple[Any, Any]:
    """Jitted ``step(s, a, u, params) -> (s2, r, terminated)`` and ``start(u, params)``,
    one pair per environment structure."""
    if env not in _SAMPLERS:

        def step(s, a, u, params):
            s2, event = env.transition(s, a, tuple(u), params)
            return s2, env.reward(s, a, s2, event, params), env.is_terminal(s2, params)

        def start(u, params):
            return env.initial_state(tuple(u), params)

        _SAMPLERS[env] = (jax.jit(step), jax.jit(start))
    return _SAMPLERS[env]


def _cell_letters(env: Environment) -> list[str]:
    """One letter per cell of a grid environment: its map where it has one (FrozenLake's
    S/F/H/G), else ``C`` cliff, ``S`` start, ``T`` terminal, ``o`` anything else."""
    desc = getattr(env, "desc", None)
    rows, cols = env.grid_shape
    if desc is not None and len(desc) == rows and all(len(r) == cols for r in desc):
        return [str(c) for row in desc for c in row]
    starts = env.start_distribution() > 0
    terminal = env.terminal_mask()
    letters = []
    for s in range(env.n_states):
        r, c = divmod(s, cols)
        if getattr(env, "name", "") == "cliffwalking" and r == rows - 1 and 0 < c < cols - 1:
            letters.append("C")
        else:
            letters.append("T" if terminal[s] else "S" if starts[s] else "o")
    return letters


def ansi_frame(env: Environment, s: int, last_action: int | None = None) -> str:
    """Text picture of state ``s``: the grid with the agent as ``x`` (grid environments),
    else the state index; a first line names the last action when there is one."""
    head = ""
    if last_action is not None:
        glyphs = env.action_glyphs
        head = f"  ({glyphs[last_action] if glyphs else f'action {last_action}'})\n"
    if env.grid_shape is None:
        done = " (terminal)" if env.terminal_mask()[s] else ""
        return f"{head}state {s} of {env.n_states}{done}\n"
    rows, cols = env.grid_shape
    letters = _cell_letters(env)
    letters[s] = "x"
    return head + "".join("".join(letters[r * cols:(r + 1) * cols]) + "\n" for r in range(rows))


def to_gymnasium(
    env: Environment | str,
    params: Any | None = None,
    max_steps: int | None = None,
    render_mode: str | None = None,
) -> Any:
    """A jaxgrid environment as a ``gymnasium.Env``.

    Observations and actions are ``gymnasium.spaces.Discrete`` (flat state indices and
    the environment's action encoding). ``reset(seed=)`` seeds the environment's
    ``np_random`` and returns ``(state, {})``; each step draws its uniforms (and a random
    start its start uniforms) from ``np_random`` as 24-bit uniforms, like the training
    loop's, and runs the environment's own sampled step (compiled once per environment
    structure), so the dynamics are exactly jaxgrid's. ``step`` returns ``(state, reward,
    terminated, truncated, {})``; ``truncated`` works as ``gymnasium.wrappers.TimeLimit``:
    true from the ``max_steps``-th step of the episode on (also when that step terminates),
    never when ``max_steps`` is None. Terminal states are absorbing (reward 0) if stepped
    from. ``render_mode="ansi"`` makes ``render()`` return the grid with the agent as
    ``x`` (grid environments) or the state index.

    ``params``: the environment's params object, or a dict of values for
    ``env.make_params``; default the environment's defaults. Gymnasium is optional for
    jaxgrid; this function needs it (``pip install gymnasium``).
    """
    try:
        import gymnasium
    except ImportError as err:
        raise ImportError(
            "to_gymnasium needs Gymnasium, an optional dependency of jaxgrid: "
            "pip install gymnasium"
        ) from err
    if isinstance(env, str):
        env = make(env)
    if not isinstance(env, Environment):
        raise TypeError(f"env must be a jaxgrid Environment or a registered name, got {env!r}")
    if params is None:
        params = env.default_params()
    elif isinstance(params, Mapping):
        params = env.make_params(**params)
    elif not isinstance(params, env.params_type):
        raise TypeError(
            f"params must be a {env.params_type.__name__}, a dict of its fields or None, got "
            f"{params!r}"
        )
    if max_steps is not None:
        max_steps = check_int("max_steps", max_steps, minimum=1)
    if render_mode not in (None, "ansi"):
        raise ValueError(f"render_mode must be None or 'ansi', got {render_mode!r}")
    return _gym_class(gymnasium)(env, params, max_steps, render_mode)


_GYM_CLASS: list[type] = []


def _gym_class(gymnasium: Any) -> type:
    if _GYM_CLASS:
        return _GYM_CLASS[0]
    spaces = gymnasium.spaces

    class JaxgridEnv(gymnasium.Env):
        """A jaxgrid environment behind Gymnasium's API (see :func:`to_gymnasium`)."""

        metadata = {"render_modes": ["ansi"], "render_fps": 4}

        def __init__(self, env, params, max_steps, render_mode):
            self.env, self.params, self.max_steps = env, params, max_steps
            self._params = jax.device_put(params)  # converted once, not at every step
            self.render_mode = render_mode
            self.observation_space = spaces.Discrete(env.n_states)
            self.action_space = spaces.Discrete(env.n_actions)
            self._step, self._start = _samplers(env)
            self.s: int | None = None
            self.elapsed = 0
            self.last_action: int | None = None

        def _uniforms(self, n: int) -> np.ndarray:
            words = self.np_random.integers(0, 1 << 24, size=n, dtype=np.int64)
            return (words * 2.0**-24).astype(np.float32)

        def reset(self, *, seed: int | None = None, options: dict | None = None):
            super().reset(seed=seed)
            if self.env.n_start_uniforms:
                u = self._uniforms(self.env.n_start_uniforms)
                self.s = int(self._start(u, self._params))
            else:
                self.s = int(self.env.start_state)
            self.elapsed, self.last_action = 0, None
            return self.s, {}

        def step(self, action):
            if self.s is None:
                raise gymnasium.error.ResetNeeded("call reset() before step()")
            if not self.action_space.contains(action):
                raise ValueError(f"action must be in {self.action_space}, got {action!r}")
            a = int(action)
            u = self._uniforms(self.env.n_uniforms)
            s2, r, term = self._step(np.int32(self.s), np.int32(a), u, self._params)
            self.s, self.last_action = int(s2), a
            self.elapsed += 1
            truncated = self.max_steps is not None and self.elapsed >= self.max_steps
            return self.s, float(r), bool(term), bool(truncated), {}

        def render(self):
            if self.render_mode is None:
                gymnasium.logger.warn(
                    "render() without a render mode; pass render_mode='ansi' to to_gymnasium")
                return None
            if self.s is None:
                raise gymnasium.error.ResetNeeded("call reset() before render()")
            return ansi_frame(self.env, self.s, self.last_action)

        def __repr__(self) -> str:
            return f"to_gymnasium({self.env!r})"

    _GYM_CLASS.append(JaxgridEnv)
    return JaxgridEnv
