"""The compiled training loop over a block of lanes.

A *lane* is one seed of one setting. Lanes are processed in blocks of
``LANES_PER_BLOCK``; inside a block every array is lane-major (the lane axis is the
contiguous one) and each step is a handful of elementwise operations over the whole block,
so XLA emits vectorised loops and the block's tables stay in L1. Every lane runs its own
episodes back to back (an auto-resetting loop): a lane that finishes an episode starts the
next one on the following step, and the block ends when every lane has played
``n_episodes`` episodes. A lane therefore never waits for the slowest episode of the
block, only the block's total work for the slowest lane.

Why the loop is shaped as it is: under XLA:CPU's thunk runtime every operation of a
``while`` body is dispatched separately (about 1.5 us per step of a block), so blocks had
to be large and their tables streamed through L2 every step. XLA:CPU can instead compile a
whole loop into one kernel (``jaxgrid._platform.XLA_OPTIONS``), but only a loop with no
scatter in it. So the step loop has none: small tables (:class:`Table`) are read and
updated with selects over all entries, episode records go to a few per-lane slots and are
flushed to the record arrays between step loops, and the next episodes' epsilons are
preloaded at each flush. Large tables are stored lane-first and use gathers and scatters
(with the tuning options, XLA expands those scatters into loops, which hoist too).

Step semantics, as the tutorial's agent:

* The action is epsilon-greedy w.r.t. the current Q-table, epsilon taken from the
  lane's schedule for its current episode. The coin is ``u < epsilon`` with ``u`` a
  24-bit uniform; when it comes up the action is uniform over all actions (it may equal
  the greedy one). Such a step counts as an *exploration action*.
* Greedy ties go to the first maximum (``np.argmax``), or to a uniformly random
  maximiser with ``tie_break="random"``.
* The TD target bootstraps with ``discount = gamma * (1 - terminated)``. The tutorial
  bootstraps from ``max Q(goal)`` instead, which is identical because a terminal
  state's values are never updated and stay at their initial value 0.
* An episode ends when the environment terminates or after ``max_steps`` steps
  (truncation). Truncation does not change the update of the last step (the tutorial's
  agent does not know about the time limit); the next episode starts at the start
  state, or, for an environment with a random start (``env.n_start_uniforms > 0``), at
  ``env.initial_state(u)`` of fresh uniforms (see the streams below).
* ``returns`` are undiscounted sums of rewards (the tutorial's ``total_reward``), and
  ``lengths`` the number of steps; with ``discounted=True`` the discounted return
  ``sum_k gamma^k r_k`` of each episode is recorded too.
* ``states_visited`` counts distinct states seen (the start states and every ``s'``),
  which is what the tutorial's ``len(agent.q_values)`` measures.
* ``dyna_q`` (Sutton & Barto 2018, Sec. 8.2, tabular Dyna-Q) is Q-learning plus, after
  each real step: the model entry of ``(s, a)`` is overwritten with the last transition
  ``(r, s', terminated)`` (a deterministic model; on a stochastic environment it holds
  the most recent outcome), then ``planning_steps`` Q-learning updates are made, each on a
  previously observed state drawn uniformly and an action drawn uniformly from those
  already taken in it (the book's pseudocode), ``s'`` and ``r`` read from the model.
  Truncation is not stored as termination. With ``planning_steps=0`` it is bitwise
  Q-learning (tested).

Random numbers come from :mod:`jaxgrid.rng`: lane ``i`` consumes
``threefry2x32(key_i, (t, stream))`` at its global step ``t``. Streams: 0 agent (bits
31..8: the epsilon coin; bits 7..0: the random action when ``n_actions`` divides 256;
bit 0: Double Q-learning's table coin), 1 the random action otherwise, 2 tie-breaking,
3 and up the environment's uniforms, ``P + 2j`` and ``P + 2j + 1`` the state and action of
Dyna-Q's ``j``-th planning update in the step (``P = max(PLANNING_STREAM, 3 +
n_uniforms)``, so the streams never overlap the environment's), and ``START_STREAM + j``
(``2**31 + j``) the ``j``-th uniform of a random start: the start state of an episode
whose first step is global step ``t`` is drawn from ``(t, START_STREAM + j)`` (global step
0 for the first episode, ``t + 1`` after an episode ends at step ``t``), far above every
planning stream (at most ``PLANNING_STREAM + 2 * MAX_PLANNING_STEPS``). Environments with
a fixed start draw nothing there, and their loop is unchanged.

Why ``_materialize``: XLA's CPU fusion happily duplicates cheap elementwise producers
into every consumer. Without a boundary, the random-number and environment chain of a
step is recomputed once per Q-table row (64 times on the 4x4 grid). A conditional with
a runtime predicate is a boundary fusion cannot cross, so the step is split into three
phases: act (policy + environment), evaluate (TD error), apply (update + bookkeeping).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from jaxgrid import learners
from jaxgrid.envs.base import Environment
from jaxgrid.rng import lane_keys, random_word, uniform24

#: Lanes per block. Each block's step loop compiles to one hoisted XLA:CPU kernel (see
#: ``jaxgrid._platform.XLA_OPTIONS``), whose cost per step is about a fixed 50-100 ns plus
#: a few ns per lane; 64 lanes keep a 4x4 grid's Q-tables (16 KiB) in L1. Measured
#: against the Numba loop, 10^4 seeds: 32 lanes 0.4-0.8x, 64 lanes 1.0-1.3x, 128 lanes
#: 0.55-0.85x (Dyna-Q and the 4x4 grid).
LANES_PER_BLOCK = 64
#: Per-lane tables of at most this many entries are stored lane-minor ``[n, B]`` and read
#: and updated with selects over all entries (vectorised over lanes, no scatter); larger
#: ones are stored lane-first ``[B, n]`` (a lane's Q-row is contiguous) and use gathers
#: and scatters, whose cost does not grow with the table (windy grid, 280 entries:
#: 1.26x Numba lane-first vs 1.09x lane-minor).
SELECT_MAX_ENTRIES = 64
#: Single entries of lane-minor tables larger than this are gathered (one load per lane)
#: rather than selected (one select per entry): Dyna-Q's model look-ups, 1.0x vs 0.24x.
TAKE_SELECT_MAX_ENTRIES = 16
#: Episode records buffered per lane between flushes to the record arrays: writing the
#: record arrays needs a scatter, which would keep the step loop from being hoisted.
RECORD_SLOTS = 4


def block_layout(n_lanes: int, n_devices: int) -> tuple[int, int]:
    """``(lanes_per_block, padded_lanes)`` for a call over ``n_lanes`` lanes.

    Each device gets the same number of blocks of ``LANES_PER_BLOCK`` lanes. A lane's
    result does not depend on the layout (tested bitwise), only on its own key and
    setting.
    """
    per_device = -(-n_lanes // n_devices)
    n_blocks = -(-per_device // LANES_PER_BLOCK)
    return LANES_PER_BLOCK, LANES_PER_BLOCK * n_blocks * n_devices


_AGENT, _ACTION, _TIE, _ENV = 0, 1, 2, 3
#: Dyna-Q's j-th planning update of a step draws from stream PLANNING_STREAM + j.
PLANNING_STREAM = 16
#: The j-th uniform of a random start state draws from stream START_STREAM + j.
START_STREAM = 1 << 31


@dataclasses.dataclass(frozen=True)
class LoopSpec:
    """Static structure of a compiled training loop (its hash keys the compile cache)."""

    env: Environment
    algo: str
    n_episodes: int
    tie_break: str = "first"
    learn: bool = True
    discounted: bool = False
    lanes_per_block: int = LANES_PER_BLOCK


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class LaneInputs:
    """Per-lane inputs, each with the lane axis first."""

    k0: jax.Array  # uint32 [L]
    k1: jax.Array  # uint32 [L]
    alpha: jax.Array  # float32 [L]
    gamma: jax.Array  # float32 [L]
    eps_row: jax.Array  # int32 [L], row of the epsilon table
    live: jax.Array  # bool [L], False for padding lanes
    planning_steps: jax.Array  # int32 [L], Dyna-Q planning updates per real step
    q0: jax.Array  # float32 [L, S*A], initial Q-table
    env_params: Any  # pytree; scalar fields [L], vector fields [L, k]


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class LaneOutputs:
    returns: jax.Array  # float32 [L, E]
    lengths: jax.Array  # int32 [L, E]
    discounted: jax.Array  # float32 [L, E] or [L, 0]
    q: jax.Array  # float32 [L, S*A]
    explore: jax.Array  # int32 [L]
    visited: jax.Array  # int32 [L]
    steps: jax.Array  # int32 [L]
    finite_returns: jax.Array  # bool [L]: every return finite (checked here, not on the host)
    finite_q: jax.Array  # bool [L]: every entry of q finite


def pad_lanes(a: Any, n_lanes: int) -> np.ndarray:
    """``a`` along its first axis, padded to ``n_lanes`` by repeating its last entry."""
    a = np.asarray(a)
    pad = n_lanes - a.shape[0]
    if pad == 0:
        return a
    return np.concatenate([a, np.repeat(a[-1:], pad, axis=0)], axis=0)


def lane_env_params(env: Environment, settings: dict, setting_idx: np.ndarray, n_lanes: int):
    """Per-lane env params ``[n_lanes, ...]``: swept fields from ``settings``, others default."""
    params = env.default_params()
    leaves = {}
    for name in env.param_names():
        if name in settings:
            leaves[name] = pad_lanes(settings[name][setting_idx], n_lanes)
        else:
            base = np.asarray(getattr(params, name))
            leaves[name] = np.broadcast_to(base, (n_lanes, *base.shape)).copy()
    return type(params)(**leaves)


def lane_inputs(
    env: Environment,
    settings: dict[str, np.ndarray],
    setting_idx: np.ndarray,
    seed_idx: np.ndarray,
    seed: int,
    q0: np.ndarray,
    live: np.ndarray,
) -> LaneInputs:
    """Host-side inputs of one call: lane ``l`` trains seed ``seed_idx[l]`` of setting
    ``setting_idx[l]`` (both already padded to the call's lane count).

    ``settings`` holds per-setting values (``Sweep.setting_arrays``); ``q0`` is one table
    ``[1, S*A]`` for every lane or one per lane.
    """
    n = len(setting_idx)
    keys = lane_keys(seed, seed_idx)
    q0 = np.broadcast_to(q0, (n, q0.shape[-1])) if q0.shape[0] == 1 else q0
    planning = settings.get("planning_steps")
    return LaneInputs(
        k0=keys[:, 0],
        k1=keys[:, 1],
        alpha=settings["alpha"][setting_idx],
        gamma=settings["gamma"][setting_idx],
        eps_row=settings["epsilon"][setting_idx],
        live=np.asarray(live, bool),
        planning_steps=np.zeros(n, np.int32) if planning is None else planning[setting_idx],
        q0=np.ascontiguousarray(q0, np.float32),
        env_params=lane_env_params(env, settings, setting_idx, n),
    )


def _materialize(x: Any, one: jax.Array) -> Any:
    """Identity that XLA cannot fuse across (see the module docstring)."""
    if jax.default_backend() != "cpu":
        return x
    return lax.cond(one > 0, lambda v: v, lambda v: jax.tree.map(jnp.zeros_like, v), x)


@dataclasses.dataclass(frozen=True)
class Table:
    """Layout of a per-lane table of ``n`` entries in a block of ``B`` lanes.

    Small tables (``n <= SELECT_MAX_ENTRIES``) are lane-minor ``[n, B]`` and accessed with
    selects over all entries; large ones are lane-first ``[B, n]`` and accessed with
    gathers and scatters. Indices are converted to unsigned, so that indexing adds no
    negative-index wrap. Both layouts give identical numbers (tested bitwise).
    """

    n: int
    B: int

    @property
    def lane_first(self) -> bool:
        return self.n > SELECT_MAX_ENTRIES

    def _lanes(self) -> jax.Array:
        return jnp.arange(self.B, dtype=jnp.uint32)

    def from_lanes(self, x: jax.Array) -> jax.Array:
        """The table from a lane-first array ``[B, n]``."""
        return x if self.lane_first else x.T

    def to_lanes(self, T: jax.Array) -> jax.Array:
        """The lane-first array ``[B, n]`` of the table."""
        return T if self.lane_first else T.T

    def full(self, value: Any, dtype: Any) -> jax.Array:
        shape = (self.B, self.n) if self.lane_first else (self.n, self.B)
        return jnp.full(shape, value, dtype)

    def row(self, T: jax.Array, s: jax.Array, width: int) -> jax.Array:
        """Entries ``s * width + j`` for ``j < width`` of every lane, as ``[width, B]``."""
        if self.lane_first:
            base = (s * width).astype(jnp.uint32)
            rows = jax.vmap(lambda t, b: lax.dynamic_slice(t, (b,), (width,)))(T, base)
            return rows.T
        n_rows = self.n // width
        hit = [s == i for i in range(n_rows)]  # shared by the columns
        cols = []
        for j in range(width):
            v = T[j]
            for i in range(1, n_rows):
                v = jnp.where(hit[i], T[i * width + j], v)
            cols.append(v)
        return jnp.stack(cols)

    def fixed_row(self, T: jax.Array, s: int, width: int) -> jax.Array:
        """Row ``s`` (a Python int, the same for every lane) as ``[width, B]``."""
        if self.lane_first:
            return jnp.stack([T[:, s * width + j] for j in range(width)])
        return jnp.stack([T[s * width + j] for j in range(width)])

    def get(self, T: jax.Array, idx: jax.Array) -> jax.Array:
        """``T[idx[l]]`` of every lane ``l``."""
        if self.lane_first:
            return T[self._lanes(), idx.astype(jnp.uint32)]
        if self.n > TAKE_SELECT_MAX_ENTRIES:
            return T[idx.astype(jnp.uint32), self._lanes()]
        v = T[0]
        for i in range(1, self.n):
            v = jnp.where(idx == i, T[i], v)
        return v

    def add(self, T: jax.Array, idx: jax.Array, delta: jax.Array) -> jax.Array:
        """``T[idx[l]] += delta[l]`` for every lane ``l``."""
        if self.lane_first:
            return T.at[self._lanes(), idx.astype(jnp.uint32)].add(
                delta, mode="promise_in_bounds")
        rows = jnp.arange(self.n, dtype=jnp.int32)[:, None]
        return jnp.where(rows == idx[None], T + delta[None], T)

    def set(self, T: jax.Array, idx: jax.Array, value: jax.Array, mask: jax.Array) -> jax.Array:
        """``T[idx[l]] = value[l]`` for every lane ``l`` where ``mask[l]``."""
        value = value.astype(T.dtype)
        if self.lane_first:
            target = jnp.where(mask, idx, self.n).astype(jnp.uint32)  # n: dropped
            return T.at[self._lanes(), target].set(value, mode="drop")
        rows = jnp.arange(self.n, dtype=jnp.int32)[:, None]
        return jnp.where((rows == idx[None]) & mask[None], value[None], T)


def epsilon_greedy_action(
    spec: Any, q: jax.Array, k0, k1, t, eps: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """Epsilon-greedy action and whether the epsilon coin chose to explore.

    ``spec`` supplies ``env.n_actions`` and ``tie_break``; both training loops use this.
    """
    n_actions = spec.env.n_actions
    w = random_word(k0, k1, t, _AGENT)
    explore = uniform24(w) < eps
    if 256 % n_actions == 0:
        rand_a = ((w & np.uint32(0xFF)) * np.uint32(n_actions) >> np.uint32(8)).astype(jnp.int32)
    else:
        u = uniform24(random_word(k0, k1, t, _ACTION))
        rand_a = jnp.minimum(jnp.floor(u * n_actions).astype(jnp.int32), n_actions - 1)
    if spec.tie_break == "random":
        greedy = learners.argmax_random(q, uniform24(random_word(k0, k1, t, _TIE)))
    else:
        greedy = learners.argmax_first(q)
    return jnp.where(explore, rand_a, greedy), explore


def run_block(spec: LoopSpec, x: LaneInputs, eps_table: jax.Array, max_steps, one) -> LaneOutputs:
    """Train every lane of one block to completion; arrays have a lane axis of size B.

    Two nested loops: ``run_until_flush`` steps every lane until some lane has filled its
    ``RECORD_SLOTS`` episode records (or every lane is done). It contains no scatter, so
    XLA:CPU can compile it into one kernel (the hoisting the tuning options enable).
    The outer loop flushes the records into the ``[E, B]`` record arrays, the one
    scatter, and preloads the next episodes' epsilons.
    """
    env = spec.env
    S, A, E, K = env.n_states, env.n_actions, spec.n_episodes, RECORD_SLOTS
    B = x.k0.shape[0]
    double = spec.algo == "double_q_learning"
    sarsa = spec.algo == "sarsa"
    dyna = spec.algo == "dyna_q"
    start = env.start_state
    random_start = env.n_start_uniforms > 0
    n_words = (S + 31) // 32
    lane = jnp.arange(B, dtype=jnp.int32)
    slots = jnp.arange(K, dtype=jnp.int32)[:, None]
    qt = Table(S * A, B)  # Q (and Double Q's second table); Dyna-Q's model entries
    st = Table(S, B)  # Dyna-Q's per-state lists
    kt = Table(K, B)  # record slots
    # Vector-valued env params ([B, k], e.g. the wind) are kept component-major in the
    # loop, so that reading component j is a contiguous load, not a strided one (the
    # windy grid: 1.26x Numba instead of 0.93x).
    pT = jax.tree.map(lambda v: lax.optimization_barrier(v.T) if v.ndim == 2 else v,
                      x.env_params)
    k0, k1 = x.k0, x.k1

    def visit_bits(s):
        word = s >> 5
        bit = jnp.left_shift(jnp.uint32(1), (s & 31).astype(jnp.uint32))
        return jnp.stack([jnp.where(word == w, bit, jnp.uint32(0)) for w in range(n_words)])

    def start_states(t, params):
        """Random start states ``[B]`` of the episodes whose first step is global step ``t``."""
        u = tuple(uniform24(random_word(k0, k1, t, START_STREAM + j))
                  for j in range(env.n_start_uniforms))
        return jnp.asarray(env.initial_state(u, params), jnp.int32)

    def start_row(Q, s0):
        """``[A, B]``: the Q-row of the start state ``s0`` of every lane."""
        return qt.row(Q, s0, A) if random_start else qt.fixed_row(Q, start, A)

    # Planning streams start after the environment's, whatever its number of uniforms.
    plan_stream = max(PLANNING_STREAM, _ENV + env.n_uniforms)

    def plan(Q, model, learn, t):
        """Dyna-Q planning (Sutton & Barto, Sec. 8.2): ``x.planning_steps`` Q-learning
        updates per learning lane, each on a previously observed state drawn uniformly and
        an action drawn uniformly from those already taken in it."""
        obs_s, n_s, obs_a, n_a, m_r, m_next = model
        n_plan = jnp.where(learn, x.planning_steps, 0)

        def draw(stream, n):
            u = uniform24(random_word(k0, k1, t, stream))
            return jnp.minimum((u * n.astype(jnp.float32)).astype(jnp.int32),
                               jnp.maximum(n - 1, 0))

        def body(pc):
            j, Q = pc
            stream = plan_stream + 2 * j.astype(jnp.uint32)
            s_p = st.get(obs_s, draw(stream, n_s))
            a_p = qt.get(obs_a, s_p * A + draw(stream + 1, st.get(n_a, s_p)))
            idx = _materialize(s_p * A + a_p, one)
            nxt = qt.get(m_next, idx)
            q_next = qt.row(Q, nxt >> 1, A)
            discount = x.gamma * (1.0 - (nxt & 1).astype(jnp.float32))
            # The Q-learning TD error of learners.q_learning, read from the model.
            td = qt.get(m_r, idx) + discount * jnp.max(q_next, 0) - qt.get(Q, idx)
            delta = _materialize(jnp.where(j < n_plan, x.alpha * td, 0.0), one)
            return j + 1, qt.add(Q, idx, delta)

        n_max = jnp.max(n_plan)
        return lax.while_loop(lambda pc: pc[0] < n_max, body, (jnp.int32(0), Q))[1]

    def behaviour_q(c):  # [B, A] view of the lane-minor rows
        return (c["qs"] + c["qs2"]).T if double else c["qs"].T

    def step(c):
        p = jax.tree.map(lambda v: v.T if v.ndim == 2 else v, pT)
        t = c["t"]
        active = c["ep"] < E
        s = c["s"]
        # --- act: policy and environment -------------------------------------------
        if sarsa:
            a, explore = c["a"], c["explore_next"]
        else:
            a, explore = epsilon_greedy_action(spec, behaviour_q(c), k0, k1, t, c["eps"])
        u = tuple(uniform24(random_word(k0, k1, t, _ENV + j)) for j in range(env.n_uniforms))
        s2, event = env.transition(s, a, u, p)
        w = random_word(k0, k1, t, _AGENT)
        coin = (w & np.uint32(1)).astype(jnp.int32) if double else jnp.zeros_like(a)
        packed = a | (explore.astype(jnp.int32) << 8) | (event << 9) | (coin << 11) | (s2 << 12)
        packed = _materialize(packed, one)
        a = packed & 0xFF
        explore = ((packed >> 8) & 1).astype(bool)
        event = (packed >> 9) & 3
        coin = (packed >> 11) & 1
        s2 = packed >> 12
        # --- evaluate: TD error --------------------------------------------------------
        r = env.reward(s, a, s2, event, p)
        term = env.is_terminal(s2, p)
        discount = x.gamma * (1.0 - term.astype(jnp.float32))
        q_next = qt.row(c["Q"], s2, A)  # [A, B]
        q_next2 = qt.row(c["Q2"], s2, A) if double else None
        # Materialise the gathered rows once, or each consumer re-gathers them.
        q_next, q_next2 = _materialize((q_next, q_next2), one)
        extra = {}
        qs, qn = c["qs"].T, q_next.T  # the learners take actions on the last axis
        if spec.algo in ("q_learning", "dyna_q"):
            td = learners.q_learning(qs, a, r, discount, qn)
        elif sarsa:
            a_next, explore_next = epsilon_greedy_action(spec, qn, k0, k1, t + 1, c["eps"])
            td = learners.sarsa(qs, a, r, discount, qn, a_next)
            extra = {"a": a_next, "explore_next": explore_next}
        elif spec.algo == "expected_sarsa":
            probs = learners.epsilon_greedy_probs(qn, c["eps"])
            td = learners.expected_sarsa(qs, a, r, discount, qn, probs)
        elif double:
            qn2 = q_next2.T
            td1 = learners.double_q_learning(qs, a, r, discount, qn2, qn)
            td2 = learners.double_q_learning(c["qs2"].T, a, r, discount, qn, qn2)
            td = jnp.where(coin == 1, td1, td2)
            extra = {"q_next2": q_next2}
        else:  # pragma: no cover - validated upstream
            raise ValueError(spec.algo)
        learn = active & jnp.asarray(spec.learn)
        delta = jnp.where(learn, x.alpha * td, 0.0)
        delta, q_next, extra = _materialize((delta, q_next, extra), one)
        # --- apply: update and bookkeeping --------------------------------------------
        out = dict(c)
        same = ((s2 == s)[None]) & (a[None] == jnp.arange(A)[:, None])  # [A, B]
        if double:
            upd1 = coin == 1
            out["Q"] = qt.add(c["Q"], s * A + a, jnp.where(upd1, delta, 0.0))
            out["Q2"] = qt.add(c["Q2"], s * A + a, jnp.where(upd1, 0.0, delta))
            qn1 = q_next + jnp.where(same & upd1[None], delta[None], 0.0)
            qn2 = extra["q_next2"] + jnp.where(same & ~upd1[None], delta[None], 0.0)
        else:
            out["Q"] = qt.add(c["Q"], s * A + a, delta)
            qn1 = q_next + jnp.where(same, delta[None], 0.0)
        ret = c["ret"] + r
        tep = c["tep"] + 1
        done = term | (tep >= max_steps)
        end = done & active
        # Episode records go to a small per-lane buffer by a select; flush() moves them to
        # the record arrays.
        put = end[None] & (slots == c["nbuf"][None])
        out["rbuf"] = jnp.where(put, ret[None], c["rbuf"])
        out["lbuf"] = jnp.where(put, tep[None], c["lbuf"])
        if spec.discounted:
            dret = c["dret"] + c["dpow"] * r
            out["dbuf"] = jnp.where(put, dret[None], c["dbuf"])
            out["dret"] = jnp.where(done, 0.0, dret)
            out["dpow"] = jnp.where(done, 1.0, c["dpow"] * x.gamma)
        out["nbuf"] = c["nbuf"] + end.astype(jnp.int32)
        out["ep"] = c["ep"] + end.astype(jnp.int32)
        # The next episode's epsilon, preloaded per slot by the flush (no gather here).
        out["eps"] = jnp.where(end, kt.get(c["epsbuf"], c["nbuf"]), c["eps"])
        out["explore"] = c["explore"] + (explore & active).astype(jnp.int32)
        out["steps"] = c["steps"] + active.astype(jnp.int32)
        out["visited"] = c["visited"] | jnp.where(active[None], visit_bits(s2), jnp.uint32(0))
        # The next episode's start; its first step is global step t + 1.
        s0 = start_states(t + jnp.uint32(1), p) if random_start else start
        if random_start:  # a start state is seen when its episode is played
            played = done & (out["ep"] < E)
            out["visited"] = out["visited"] | jnp.where(played[None], visit_bits(s0),
                                                        jnp.uint32(0))
        out["s"] = jnp.where(done, s0, s2)
        out["ret"] = jnp.where(done, 0.0, ret)
        out["tep"] = jnp.where(done, 0, tep)
        out["qs"] = jnp.where(done[None], start_row(out["Q"], s0), qn1)
        if double:
            out["qs2"] = jnp.where(done[None], start_row(out["Q2"], s0), qn2)
        if dyna:
            # Model: the last transition seen from (s, a). A state seen for the first time
            # joins the lane's list of observed states, an action first taken in s the
            # list of s's tried actions; planning samples from both.
            idx = s * A + a
            nxt = s2 * 2 + term.astype(jnp.int32)
            old_next = qt.get(c["M_next"], idx)
            new = learn & (old_next < 0)
            n_a_s = st.get(c["n_a"], s)
            new_state = new & (n_a_s == 0)
            changed = learn & ((old_next != nxt) | (qt.get(c["M_r"], idx) != r))

            def discover(lists):
                obs_s, obs_a, n_a = lists
                return (st.set(obs_s, c["n_s"], s, new_state),
                        qt.set(obs_a, s * A + n_a_s, a, new), st.set(n_a, s, n_a_s + 1, new))

            def remember(tables):
                m_r, m_next = tables
                return qt.set(m_r, idx, r, learn), qt.set(m_next, idx, nxt, learn)

            # Block-wide conditionals skip the masked writes (a pass over the whole table)
            # when no lane discovers a state or pair, and when no lane's transition differs
            # from its model entry: most steps, once a deterministic grid is explored.
            # Dyna-Q, 10^4 seeds: 0.9-1.0x -> 1.2-1.3x the Numba loop.
            out["obs_s"], out["obs_a"], out["n_a"] = lax.cond(
                jnp.any(new), discover, lambda lists: lists, (c["obs_s"], c["obs_a"], c["n_a"]))
            out["M_r"], out["M_next"] = lax.cond(
                jnp.any(changed), remember, lambda tables: tables, (c["M_r"], c["M_next"]))
            out["n_s"] = c["n_s"] + new_state.astype(jnp.int32)
            model = tuple(out[k] for k in ("obs_s", "n_s", "obs_a", "n_a", "M_r", "M_next"))
            out["Q"] = plan(out["Q"], model, learn, t)
            out["qs"] = qt.row(out["Q"], out["s"], A)
        if sarsa:
            # A new episode's first action is chosen from the updated Q-table.
            a0, e0 = epsilon_greedy_action(spec, out["qs"].T, k0, k1, t + 1, out["eps"])
            out["a"] = jnp.where(done, a0, extra["a"])
            out["explore_next"] = jnp.where(done, e0, extra["explore_next"])
        out["t"] = t + jnp.uint32(1)
        return out

    ep0 = jnp.where(x.live, 0, E).astype(jnp.int32)
    q0 = qt.from_lanes(x.q0)
    if random_start:  # the first episode's first step is global step 0
        s_init = start_states(jnp.uint32(0), x.env_params)
    else:
        s_init = jnp.full((B,), start, jnp.int32)
    c = {
        "Q": q0,
        "s": s_init,
        "qs": start_row(q0, s_init),
        "ep": ep0,
        "tep": jnp.zeros((B,), jnp.int32),
        "ret": jnp.zeros((B,), jnp.float32),
        "eps": eps_table[x.eps_row, jnp.minimum(ep0, E - 1)],
        "t": jnp.uint32(0),
        "rbuf": jnp.zeros((K, B), jnp.float32),  # records of the episodes ended since the
        "lbuf": jnp.zeros((K, B), jnp.int32),  # last flush, slot j = j-th of them
        "dbuf": jnp.zeros((K if spec.discounted else 0, B), jnp.float32),
        "nbuf": jnp.zeros((B,), jnp.int32),  # slots in use
        "epsbuf": jnp.zeros((K, B), jnp.float32),  # epsilon after the j+1-th episode end
        "explore": jnp.zeros((B,), jnp.int32),
        "steps": jnp.zeros((B,), jnp.int32),
        "visited": visit_bits(s_init if random_start else jnp.full((B,), start, jnp.int32)),
    }
    if spec.discounted:
        c["dret"] = jnp.zeros((B,), jnp.float32)
        c["dpow"] = jnp.ones((B,), jnp.float32)
    if double:
        c["Q2"] = q0
        c["qs2"] = c["qs"]
    if dyna:
        c["obs_s"] = st.full(0, jnp.int32)  # observed states, in order of discovery
        c["n_s"] = jnp.zeros((B,), jnp.int32)
        c["obs_a"] = qt.full(0, jnp.int32)  # entry s*A + j: j-th action tried in s
        c["n_a"] = st.full(0, jnp.int32)
        c["M_r"] = qt.full(0, jnp.float32)
        c["M_next"] = qt.full(-1, jnp.int32)  # s' * 2 + terminal; -1 unseen
    if sarsa:
        a0, e0 = epsilon_greedy_action(spec, c["qs"].T, k0, k1, jnp.uint32(0), c["eps"])
        c["a"], c["explore_next"] = a0, e0

    def run_until_flush(c):
        return lax.while_loop(
            lambda c: jnp.any(c["ep"] < E) & jnp.all(c["nbuf"] < K), step, c)

    def flush(rec, c):
        first = c["ep"] - c["nbuf"]  # episode index of slot 0
        target = jnp.where(slots < c["nbuf"][None], first[None] + slots, E)  # E: dropped
        at = (lane.astype(jnp.uint32)[None], target.astype(jnp.uint32))
        returns, lengths, disc = rec  # lane-first [B, E], as the results are returned
        returns = returns.at[at].set(c["rbuf"], mode="drop")
        lengths = lengths.at[at].set(c["lbuf"], mode="drop")
        if spec.discounted:
            disc = disc.at[at].set(c["dbuf"], mode="drop")
        return returns, lengths, disc

    def outer(oc):
        c, rec = oc
        upcoming = jnp.minimum(c["ep"][None] + 1 + slots, E - 1)
        c = run_until_flush(dict(c, epsbuf=eps_table[x.eps_row[None], upcoming]))
        return dict(c, nbuf=jnp.zeros_like(c["nbuf"])), flush(rec, c)

    rec0 = (jnp.zeros((B, E), jnp.float32), jnp.zeros((B, E), jnp.int32),
            jnp.zeros((B, E if spec.discounted else 0), jnp.float32))
    c, rec = lax.while_loop(lambda oc: jnp.any(oc[0]["ep"] < E), outer, (c, rec0))
    q = qt.to_lanes((c["Q"] + c["Q2"]) * 0.5 if double else c["Q"])
    visited = sum(lax.population_count(c["visited"][w]) for w in range(n_words))
    return LaneOutputs(
        returns=rec[0],
        lengths=rec[1],
        discounted=rec[2],
        q=q,
        explore=c["explore"],
        visited=visited.astype(jnp.int32),
        steps=c["steps"],
        finite_returns=jnp.all(jnp.isfinite(rec[0]), axis=1),
        finite_q=jnp.all(jnp.isfinite(q), axis=1),
    )


def _blocks(tree: Any, n_blocks: int, B: int) -> Any:
    """Lane-first leaves [n_blocks*B, ...] -> [n_blocks, B, ...]."""
    return jax.tree.map(lambda v: v.reshape((n_blocks, B) + v.shape[1:]), tree)


def _unblocks(tree: Any) -> Any:
    return jax.tree.map(lambda v: v.reshape((v.shape[0] * v.shape[1],) + v.shape[2:]), tree)


_COMPILED: dict[tuple, Any] = {}


def compiled_runner(spec: LoopSpec, devices: tuple[jax.Device, ...]):
    """A jitted ``f(lane_inputs, eps_table, max_steps) -> LaneOutputs`` for ``spec``.

    The lane axis (a multiple of ``lanes_per_block * len(devices)``) is sharded across
    ``devices``; each device runs its blocks one after another with ``lax.map``.
    Hyperparameters, epsilon tables and ``max_steps`` are traced values, so new values
    of the same shapes reuse the compiled code.
    """
    key = (spec, devices)
    if key in _COMPILED:
        return _COMPILED[key]
    B = spec.lanes_per_block

    def local(x: LaneInputs, eps_table, max_steps, one):
        n_blocks = x.k0.shape[0] // B
        xb = _blocks(x, n_blocks, B)
        out = lax.map(lambda xi: run_block(spec, xi, eps_table, max_steps, one), xb)
        return _unblocks(out)

    runner = jax.jit(shard_lanes(local, devices))
    _COMPILED[key] = runner
    return runner


def shard_lanes(local: Any, devices: tuple[jax.Device, ...]) -> Any:
    """``local(x, *shared)`` with the lane axis of every leaf of ``x`` split over ``devices``.

    The other arguments are replicated. With one device, ``local`` itself. Both training
    loops shard this way; a lane's numbers do not depend on the device count (tested).
    """
    if len(devices) == 1:
        return local
    from jax.sharding import PartitionSpec as P

    mesh = jax.sharding.Mesh(np.asarray(devices), ("lanes",))
    lanes = P("lanes")

    def fn(x, *shared):
        in_specs = (jax.tree.map(lambda _: lanes, x), *(P() for _ in shared))
        sharded = jax.shard_map(local, mesh=mesh, in_specs=in_specs, out_specs=lanes,
                                check_vma=False)
        return sharded(x, *shared)

    return fn
