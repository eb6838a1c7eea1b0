"""The compiled training loop over a block of lanes.

A *lane* is one seed of one setting. Lanes are processed in blocks of
at most ``MAX_LANES_PER_BLOCK``; inside a block every array is lane-major (the lane axis
is the last, contiguous one) and each step is a handful of elementwise operations over the
whole block, so XLA emits vectorised loops and the block's Q-tables stay in cache. The
Q-values at the next state are read with one gather per action and the update is one
scatter-add per lane; tables of at most ``ONE_HOT_MAX_ENTRIES`` entries use selects over
all rows instead. Every lane runs its own episodes back to back (an auto-resetting loop):
a lane that finishes an episode starts the next one on the following step, and the
block ends when every lane has played ``n_episodes`` episodes. A lane therefore never
waits for the slowest episode of the block, only the block's total work for the
slowest lane.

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
  state.
* ``returns`` are undiscounted sums of rewards (the tutorial's ``total_reward``), and
  ``lengths`` the number of steps; with ``discounted=True`` the discounted return
  ``sum_k gamma^k r_k`` of each episode is recorded too.
* ``states_visited`` counts distinct states seen (the start state and every ``s'``),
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
n_uniforms)``, so the streams never overlap the environment's).

Why ``_materialize``: XLA's CPU fusion happily duplicates cheap elementwise producers
into every consumer. Without a boundary, the random-number and environment chain of a
step is recomputed once per Q-table row (64 times on the 4x4 grid). A conditional with
a runtime predicate is a boundary fusion cannot cross, so the step is split into three
phases: act (policy + environment), evaluate (TD error), apply (update + bookkeeping).
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from jaxgrid import learners
from jaxgrid.envs.base import Environment
from jaxgrid.rng import lane_keys, random_word, uniform24

#: Largest block; its Q-tables (S*A*B floats) should stay in the core's L2 cache.
MAX_LANES_PER_BLOCK = 2048
#: Blocks hold a multiple of this many lanes, so vector loops have no remainder.
LANE_QUANTUM = 128
LANES_PER_BLOCK = 256
#: Tables with more entries than this are read with gathers and updated with scatters,
#: smaller ones with selects over all rows. Gathers won already at 64 entries (the 4x4
#: grid: 21 vs 18 million steps per CPU-second); both paths give identical numbers.
ONE_HOT_MAX_ENTRIES = int(os.environ.get("JAXGRID_ONE_HOT_MAX_ENTRIES", "16"))


def block_layout(n_lanes: int, n_devices: int) -> tuple[int, int]:
    """``(lanes_per_block, padded_lanes)`` for a call over ``n_lanes`` lanes.

    Each device gets the same number of equal blocks of at most
    ``MAX_LANES_PER_BLOCK`` lanes (a multiple of ``LANE_QUANTUM``), with as little
    padding as possible. A lane's result does not depend on the layout (tested
    bitwise), only on its own key and setting.
    """
    per_device = -(-n_lanes // n_devices)
    n_blocks = -(-per_device // MAX_LANES_PER_BLOCK)
    block = -(-per_device // n_blocks)
    block = -(-block // LANE_QUANTUM) * LANE_QUANTUM
    return block, block * n_blocks * n_devices


_AGENT, _ACTION, _TIE, _ENV = 0, 1, 2, 3
#: Dyna-Q's j-th planning update of a step draws from stream PLANNING_STREAM + j.
PLANNING_STREAM = 16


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


def _gather_rows(Q: jax.Array, s: jax.Array, n_states: int, n_actions: int) -> jax.Array:
    """``Q[s, :]`` for every lane as [L, A], from the lane-major table [S*A, L]."""
    if n_states * n_actions > ONE_HOT_MAX_ENTRIES:
        lane = jnp.arange(Q.shape[1], dtype=jnp.int32)
        return jnp.stack([Q[s * n_actions + b, lane] for b in range(n_actions)], axis=-1)
    cols = []
    for b in range(n_actions):
        v = Q[b]
        for si in range(1, n_states):
            v = jnp.where(s == si, Q[si * n_actions + b], v)
        cols.append(v)
    return jnp.stack(cols, axis=-1)


def _add_at(Q: jax.Array, idx: jax.Array, delta: jax.Array, rows, lane) -> jax.Array:
    """``Q[idx[l], l] += delta[l]`` for every lane ``l``.

    Small tables use a masked add over all rows (elementwise, vectorised); large ones a
    scatter, whose cost does not grow with the table.
    """
    if Q.shape[0] > ONE_HOT_MAX_ENTRIES:
        return Q.at[idx, lane].add(delta, mode="promise_in_bounds")
    return jnp.where(rows == idx[None], Q + delta[None], Q)


def _take(M: jax.Array, idx: jax.Array, lane: jax.Array) -> jax.Array:
    """``M[idx[l], l]`` for every lane ``l`` of a lane-major table ``[K, L]``."""
    if M.shape[0] > ONE_HOT_MAX_ENTRIES:
        return M[idx, lane]
    v = M[0]
    for i in range(1, M.shape[0]):
        v = jnp.where(idx == i, M[i], v)
    return v


def _set_at(M: jax.Array, idx: jax.Array, value: jax.Array, mask: jax.Array, lane):
    """``M[idx[l], l] = value[l]`` for every lane ``l`` where ``mask[l]``."""
    if M.shape[0] > ONE_HOT_MAX_ENTRIES:
        target = jnp.where(mask, idx, M.shape[0])
        return M.at[target, lane].set(value.astype(M.dtype), mode="drop")
    rows = jnp.arange(M.shape[0], dtype=jnp.int32)[:, None]
    return jnp.where((rows == idx[None]) & mask[None], value[None].astype(M.dtype), M)


def _row_values(Q: jax.Array, s: int, n_actions: int) -> jax.Array:
    return jnp.stack([Q[s * n_actions + b] for b in range(n_actions)], axis=-1)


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
    """Train every lane of one block to completion; arrays have a lane axis of size B."""
    env = spec.env
    S, A, E = env.n_states, env.n_actions, spec.n_episodes
    B = x.k0.shape[0]
    double = spec.algo == "double_q_learning"
    sarsa = spec.algo == "sarsa"
    dyna = spec.algo == "dyna_q"
    start = env.start_state
    n_words = (S + 31) // 32
    lane = jnp.arange(B, dtype=jnp.int32)
    rows = jnp.arange(S * A, dtype=jnp.int32)[:, None]
    p = x.env_params
    k0, k1 = x.k0, x.k1

    def eps_of(ep):
        return eps_table[x.eps_row, jnp.minimum(ep, E - 1)]

    def visit_bits(s):
        word = s >> 5
        bit = jnp.left_shift(jnp.uint32(1), (s & 31).astype(jnp.uint32))
        return jnp.stack([jnp.where(word == w, bit, jnp.uint32(0)) for w in range(n_words)])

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
            s_p = _take(obs_s, draw(stream, n_s), lane)
            a_p = _take(obs_a, s_p * A + draw(stream + 1, _take(n_a, s_p, lane)), lane)
            idx = _materialize(s_p * A + a_p, one)
            nxt = _take(m_next, idx, lane)
            q_next = _gather_rows(Q, nxt >> 1, S, A)
            discount = x.gamma * (1.0 - (nxt & 1).astype(jnp.float32))
            # The Q-learning TD error of learners.q_learning, read from the model.
            td = _take(m_r, idx, lane) + discount * jnp.max(q_next, -1) - _take(Q, idx, lane)
            delta = _materialize(jnp.where(j < n_plan, x.alpha * td, 0.0), one)
            return j + 1, _add_at(Q, idx, delta, rows, lane)

        n_max = jnp.max(n_plan)
        return lax.while_loop(lambda pc: pc[0] < n_max, body, (jnp.int32(0), Q))[1]

    def behaviour_q(c):
        return c["qs"] + c["qs2"] if double else c["qs"]

    def step(c):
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
        q_next = _gather_rows(c["Q"], s2, S, A)
        q_next2 = _gather_rows(c["Q2"], s2, S, A) if double else None
        # Materialise the gathered rows once, or each consumer re-gathers them.
        q_next, q_next2 = _materialize((q_next, q_next2), one)
        extra = {}
        if spec.algo in ("q_learning", "dyna_q"):
            td = learners.q_learning(c["qs"], a, r, discount, q_next)
        elif sarsa:
            a_next, explore_next = epsilon_greedy_action(spec, q_next, k0, k1, t + 1, c["eps"])
            td = learners.sarsa(c["qs"], a, r, discount, q_next, a_next)
            extra = {"a": a_next, "explore_next": explore_next}
        elif spec.algo == "expected_sarsa":
            probs = learners.epsilon_greedy_probs(q_next, c["eps"])
            td = learners.expected_sarsa(c["qs"], a, r, discount, q_next, probs)
        elif double:
            td1 = learners.double_q_learning(c["qs"], a, r, discount, q_next2, q_next)
            td2 = learners.double_q_learning(c["qs2"], a, r, discount, q_next, q_next2)
            td = jnp.where(coin == 1, td1, td2)
            extra = {"q_next2": q_next2}
        else:  # pragma: no cover - validated upstream
            raise ValueError(spec.algo)
        learn = active & jnp.asarray(spec.learn)
        delta = jnp.where(learn, x.alpha * td, 0.0)
        delta, q_next, extra = _materialize((delta, q_next, extra), one)
        # --- apply: update and bookkeeping --------------------------------------------
        out = dict(c)
        same = ((s2 == s)[:, None]) & (a[:, None] == jnp.arange(A))
        if double:
            upd1 = coin == 1
            out["Q"] = _add_at(c["Q"], s * A + a, jnp.where(upd1, delta, 0.0), rows, lane)
            out["Q2"] = _add_at(c["Q2"], s * A + a, jnp.where(upd1, 0.0, delta), rows, lane)
            qn1 = q_next + jnp.where(same & upd1[:, None], delta[:, None], 0.0)
            qn2 = extra["q_next2"] + jnp.where(same & ~upd1[:, None], delta[:, None], 0.0)
        else:
            out["Q"] = _add_at(c["Q"], s * A + a, delta, rows, lane)
            qn1 = q_next + jnp.where(same, delta[:, None], 0.0)
        ret = c["ret"] + r
        tep = c["tep"] + 1
        done = term | (tep >= max_steps)
        end = done & active
        slot = jnp.where(end, c["ep"], E)
        out["returns"] = c["returns"].at[slot, lane].set(ret, mode="drop")
        out["lengths"] = c["lengths"].at[slot, lane].set(tep, mode="drop")
        if spec.discounted:
            dret = c["dret"] + c["dpow"] * r
            out["discounted"] = c["discounted"].at[slot, lane].set(dret, mode="drop")
            out["dret"] = jnp.where(done, 0.0, dret)
            out["dpow"] = jnp.where(done, 1.0, c["dpow"] * x.gamma)
        ep = c["ep"] + end.astype(jnp.int32)
        out["ep"] = ep
        out["eps"] = jnp.where(end, eps_of(ep), c["eps"])
        out["explore"] = c["explore"] + (explore & active).astype(jnp.int32)
        out["steps"] = c["steps"] + active.astype(jnp.int32)
        out["visited"] = c["visited"] | jnp.where(active[None], visit_bits(s2), jnp.uint32(0))
        out["s"] = jnp.where(done, start, s2)
        out["ret"] = jnp.where(done, 0.0, ret)
        out["tep"] = jnp.where(done, 0, tep)
        out["qs"] = jnp.where(done[:, None], _row_values(out["Q"], start, A), qn1)
        if double:
            out["qs2"] = jnp.where(done[:, None], _row_values(out["Q2"], start, A), qn2)
        if dyna:
            # Model: the last transition seen from (s, a). A state seen for the first time
            # joins the lane's list of observed states, an action first taken in s the
            # list of s's tried actions; planning samples from both.
            idx = s * A + a
            new = learn & (_take(c["M_next"], idx, lane) < 0)
            n_a_s = _take(c["n_a"], s, lane)
            new_state = new & (n_a_s == 0)
            model = (
                _set_at(c["obs_s"], c["n_s"], s, new_state, lane),
                c["n_s"] + new_state.astype(jnp.int32),
                _set_at(c["obs_a"], s * A + n_a_s, a, new, lane),
                _set_at(c["n_a"], s, n_a_s + 1, new, lane),
                _set_at(c["M_r"], idx, r, learn, lane),
                _set_at(c["M_next"], idx, s2 * 2 + term.astype(jnp.int32), learn, lane),
            )
            for name, v in zip(("obs_s", "n_s", "obs_a", "n_a", "M_r", "M_next"), model,
                               strict=True):
                out[name] = v
            out["Q"] = plan(out["Q"], model, learn, t)
            out["qs"] = _gather_rows(out["Q"], out["s"], S, A)
        if sarsa:
            # A new episode's first action is chosen from the updated Q-table.
            a0, e0 = epsilon_greedy_action(spec, out["qs"], k0, k1, t + 1, out["eps"])
            out["a"] = jnp.where(done, a0, extra["a"])
            out["explore_next"] = jnp.where(done, e0, extra["explore_next"])
        out["t"] = t + jnp.uint32(1)
        return out

    E_disc = E if spec.discounted else 0
    ep0 = jnp.where(x.live, 0, E).astype(jnp.int32)
    q0 = x.q0.T  # lane-major [S*A, B]
    c = {
        "Q": q0,
        "s": jnp.full((B,), start, jnp.int32),
        "qs": _row_values(q0, start, A),
        "ep": ep0,
        "tep": jnp.zeros((B,), jnp.int32),
        "ret": jnp.zeros((B,), jnp.float32),
        "eps": eps_of(ep0),
        "t": jnp.uint32(0),
        "returns": jnp.zeros((E, B), jnp.float32),
        "lengths": jnp.zeros((E, B), jnp.int32),
        "discounted": jnp.zeros((E_disc, B), jnp.float32),
        "explore": jnp.zeros((B,), jnp.int32),
        "steps": jnp.zeros((B,), jnp.int32),
        "visited": visit_bits(jnp.full((B,), start, jnp.int32)),
    }
    if spec.discounted:
        c["dret"] = jnp.zeros((B,), jnp.float32)
        c["dpow"] = jnp.ones((B,), jnp.float32)
    if double:
        c["Q2"] = q0
        c["qs2"] = c["qs"]
    if dyna:
        c["obs_s"] = jnp.zeros((S, B), jnp.int32)  # observed states, in order of discovery
        c["n_s"] = jnp.zeros((B,), jnp.int32)
        c["obs_a"] = jnp.zeros((S * A, B), jnp.int32)  # row s*A + j: j-th action tried in s
        c["n_a"] = jnp.zeros((S, B), jnp.int32)
        c["M_r"] = jnp.zeros((S * A, B), jnp.float32)
        c["M_next"] = jnp.full((S * A, B), -1, jnp.int32)  # s' * 2 + terminal; -1 unseen
    if sarsa:
        a0, e0 = epsilon_greedy_action(spec, c["qs"], k0, k1, jnp.uint32(0), c["eps"])
        c["a"], c["explore_next"] = a0, e0

    c = lax.while_loop(lambda c: jnp.any(c["ep"] < E), step, c)
    q = (c["Q"] + c["Q2"]) * 0.5 if double else c["Q"]
    visited = sum(lax.population_count(c["visited"][w]) for w in range(n_words))
    return LaneOutputs(
        returns=c["returns"].T,
        lengths=c["lengths"].T,
        discounted=c["discounted"].T,
        q=q.T,
        explore=c["explore"],
        visited=visited.astype(jnp.int32),
        steps=c["steps"],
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
