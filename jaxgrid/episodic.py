"""Episode-structured tabular learners: Dyna-Q, REINFORCE, actor-critic, Monte Carlo control.

Each learner is a small pure function over ONE lane (one seed of one setting); lanes are
batched with ``jax.vmap`` and sharded over devices outside. A lane plays ``n_episodes``
episodes one after another (``lax.scan`` over episodes); inside an episode the steps run in
a ``lax.while_loop`` that stops at termination or after ``max_steps`` steps. Under
``vmap`` a batch of lanes steps until its slowest lane has finished the episode, and the
lanes that are done keep their state unchanged (the batched loop selects per lane), so
the padded steps after termination change nothing.

Random numbers come from :mod:`jaxgrid.rng` as in :mod:`jaxgrid.loop`: at its global step
``t`` (real environment steps taken so far, over all episodes) a lane draws
``threefry2x32(key, (t, stream))``. Streams: 0 the agent (epsilon coin and random action,
or the softmax sample), 1 the random action when ``n_actions`` does not divide 256, 2
tie-breaking, 3 and up the environment's uniforms, ``PLANNING_STREAM + j`` the ``j``-th
Dyna-Q planning sample. A lane's result depends only on its key and its setting, never
on the other lanes (tested bitwise).

Learners (Sutton & Barto 2018):

* ``dyna_q`` (Sec. 8.2): epsilon-greedy Q-learning; after each real step the deterministic
  model entry ``(s, a) -> (r, s', terminal)`` is overwritten with the last transition and
  ``planning_steps`` Q-learning updates are made on pairs drawn uniformly from the pairs
  observed so far. ``planning_steps=0`` is Q-learning.
* ``mc_control`` (Sec. 5.4): on-policy first-visit Monte Carlo control with an
  epsilon-greedy policy; at episode end ``Q(s, a) += alpha * (G - Q(s, a))`` for every
  pair visited, with ``G`` the discounted return from its first visit (a constant step
  size instead of sample averages, so old, worse returns are forgotten).
* ``reinforce`` (Sec. 13.4): REINFORCE with a learned state-value baseline. Policy
  ``pi(.|s) = softmax(theta[s] / temperature)``. At episode end, for ``t = 0 .. T-1``
  in order: ``delta = G_t - V(s_t)``, ``V(s_t) += alpha_baseline * delta``,
  ``theta[s_t] += alpha * delta * grad log pi(a_t|s_t)`` with
  ``grad log pi = (onehot(a_t) - pi(s_t)) / temperature``.
* ``actor_critic`` (Sec. 13.5): one-step actor-critic, ``delta = r + gamma * V(s') *
  (1 - terminal) - V(s)``, ``V(s) += alpha_critic * delta``, ``theta[s] += alpha * delta
  * (onehot(a) - pi(s)) / temperature``.

Both policy-gradient learners drop the ``I = gamma^t`` factor of the book's pseudocode (the
usual practice; with ``gamma`` near 1 and short episodes it changes little), and neither
uses ``epsilon``. Truncation at ``max_steps`` is not a terminal state: Monte Carlo returns
of a truncated episode are the rewards seen, and the one-step updates are unchanged.

Outputs follow :class:`jaxgrid.loop.LaneOutputs`. ``q`` is the final Q-table for
``dyna_q`` and ``mc_control`` and the final logits ``theta`` for ``reinforce`` and
``actor_critic`` (so ``Result.greedy_policy()`` is the most probable action).
``explore`` counts epsilon-coin explorations, or for softmax policies the steps whose
sampled action differs from ``argmax theta[s]`` (first maximum).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from jaxgrid import learners
from jaxgrid.envs.base import Environment
from jaxgrid.loop import (
    LANE_QUANTUM,
    LaneOutputs,
    epsilon_greedy_action,
    lane_env_params,
    pad_lanes,
)
from jaxgrid.result import Result
from jaxgrid.rng import lane_keys, random_word, uniform24
from jaxgrid.validation import as_sweep_list, check_in_range, check_int

ALGORITHMS = ("dyna_q", "reinforce", "actor_critic", "mc_control")

#: Hyperparameters of each learner beyond alpha and gamma (in sweep-axis order).
EXTRA_PARAMS: dict[str, tuple[str, ...]] = {
    "dyna_q": ("planning_steps",),
    "reinforce": ("temperature", "alpha_baseline"),
    "actor_critic": ("temperature", "alpha_critic"),
    "mc_control": (),
}
DEFAULTS: dict[str, Any] = {
    "planning_steps": 0,
    "temperature": 1.0,
    "alpha_baseline": 0.1,
    "alpha_critic": 0.1,
}
#: Learners that act epsilon-greedily (the others sample a softmax policy).
EPSILON_GREEDY = ("dyna_q", "mc_control")
MAX_PLANNING_STEPS = 100_000
PLANNING_STREAM = 16
_AGENT, _ACTION, _TIE, _ENV = 0, 1, 2, 3
#: Lanes per compiled call (bounds the memory of per-episode records).
CHUNK_LANES = 16384


@dataclasses.dataclass(frozen=True)
class EpisodicSpec:
    """Static structure of a compiled episodic learner (its hash keys the compile cache)."""

    env: Environment
    algo: str
    n_episodes: int
    max_steps: int
    tie_break: str = "first"
    discounted: bool = False


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class EpisodicInputs:
    """Per-lane inputs; batched with the lane axis first."""

    k0: jax.Array  # uint32
    k1: jax.Array  # uint32
    alpha: jax.Array  # float32
    gamma: jax.Array  # float32
    eps_row: jax.Array  # int32, row of the epsilon table
    planning_steps: jax.Array  # int32
    temperature: jax.Array  # float32
    alpha_baseline: jax.Array  # float32
    alpha_critic: jax.Array  # float32
    q0: jax.Array  # float32 [S*A], initial Q-table or logits
    env_params: Any


# --------------------------------------------------------------------------- validation


def check_extra(algo: str, given: dict[str, Any]) -> dict[str, tuple[list[Any], bool]]:
    """Validate the learner-specific arguments (``None`` = not given).

    Returns ``{name: (values, swept)}`` for the parameters ``algo`` uses, defaults filled
    in. Raises ``ValueError`` for an argument ``algo`` does not use or a bad value.
    """
    uses = EXTRA_PARAMS.get(algo, ())
    for name, value in given.items():
        if value is not None and name not in uses:
            users = [a for a, names in EXTRA_PARAMS.items() if name in names]
            raise ValueError(
                f"{name} is not used by algorithm {algo!r}; it applies to "
                f"{', '.join(map(repr, users))}"
            )
    out: dict[str, tuple[list[Any], bool]] = {}
    for name in uses:
        raw = given.get(name)
        values, swept = as_sweep_list(name, DEFAULTS[name] if raw is None else raw)
        checked: list[Any] = []
        for i, v in enumerate(values):
            item = f"{name}[{i}]" if swept else name
            if name == "planning_steps":
                n = check_int(item, v, minimum=0)
                if n > MAX_PLANNING_STEPS:
                    raise ValueError(f"{item} must be at most {MAX_PLANNING_STEPS}, got {n}")
                checked.append(n)
            elif name == "temperature":
                t = check_in_range(item, v, 0.0, math.inf, lo_open=True, hi_open=True)
                checked.append(t)
            elif name == "alpha_baseline":
                checked.append(check_in_range(item, v, 0.0, 1.0))
            else:  # alpha_critic
                checked.append(check_in_range(item, v, 0.0, 1.0, lo_open=True))
        out[name] = (checked, swept)
    return out


def n_extra_settings(extra: dict[str, tuple[list[Any], bool]]) -> int:
    """Number of settings the swept learner-specific arguments add (1 if none is swept)."""
    return math.prod(len(v) for v, swept in extra.values() if swept)


# --------------------------------------------------------------------------- one lane


def _oh(i, n: int):
    return jnp.arange(n, dtype=jnp.int32) == i


def _get(M, i):
    """``M[i]`` as a masked sum over the first axis (no gather under ``vmap``)."""
    mask = _oh(i, M.shape[0]).reshape((-1,) + (1,) * (M.ndim - 1))
    return jnp.sum(jnp.where(mask, M, jnp.zeros((), M.dtype)), axis=0)


def _get2(M, i, j):
    return _get(_get(M, i), j)


def _set(M, i, value):
    """``M.at[i].set(value)`` as a select (no scatter under ``vmap``)."""
    mask = _oh(i, M.shape[0]).reshape((-1,) + (1,) * (M.ndim - 1))
    return jnp.where(mask, value, M)


def _mask2(M, i, j):
    return _oh(i, M.shape[0])[:, None] & _oh(j, M.shape[1])[None, :]


def _add(M, i, delta):
    mask = _oh(i, M.shape[0]).reshape((-1,) + (1,) * (M.ndim - 1))
    return jnp.where(mask, M + delta, M)


def _add2(M, i, j, delta):
    return jnp.where(_mask2(M, i, j), M + delta, M)


def _set2(M, i, j, value):
    return jnp.where(_mask2(M, i, j), value, M)


def _softmax(theta_row, temperature):
    return jax.nn.softmax(theta_row / temperature)


def _sample_softmax(spec: EpisodicSpec, theta_row, temperature, k0, k1, t):
    A = spec.env.n_actions
    pi = _softmax(theta_row, temperature)
    u = uniform24(random_word(k0, k1, t, _AGENT))
    a = jnp.minimum(jnp.sum(jnp.cumsum(pi) <= u).astype(jnp.int32), A - 1)
    return a, a != learners.argmax_first(theta_row)


def _grad_log_pi(theta_row, a, temperature):
    onehot = jnp.arange(theta_row.shape[-1]) == a
    return (onehot - _softmax(theta_row, temperature)) / temperature


def _plan(spec: EpisodicSpec, x: EpisodicInputs, Q, model, t):
    """``x.planning_steps`` Q-learning updates on uniformly drawn observed pairs."""
    A = spec.env.n_actions
    seen, m_r, m_s2, m_term = model
    flat_seen = seen.reshape(-1)
    cum = jnp.cumsum(flat_seen.astype(jnp.int32))
    n_seen = cum[-1]

    def body(c):
        j, Q = c
        stream = (PLANNING_STREAM + j).astype(jnp.uint32)
        u = uniform24(random_word(x.k0, x.k1, t, stream))
        k = jnp.minimum(jnp.floor(u * n_seen).astype(jnp.int32), n_seen - 1)
        idx = jnp.sum(cum <= k).astype(jnp.int32)
        s, a = idx // A, idx % A
        disc = x.gamma * (1.0 - m_term[s, a].astype(jnp.float32))
        td = m_r[s, a] + disc * jnp.max(Q[m_s2[s, a]]) - Q[s, a]
        return j + 1, Q.at[s, a].add(x.alpha * td)

    _, Q = lax.while_loop(lambda c: c[0] < x.planning_steps, body, (jnp.int32(0), Q))
    return Q


def run_lane(spec: EpisodicSpec, x: EpisodicInputs, eps_table: jax.Array) -> LaneOutputs:
    """Train one lane for ``spec.n_episodes`` episodes; unbatched scalars and tables."""
    env, algo = spec.env, spec.algo
    S, A, T = env.n_states, env.n_actions, spec.max_steps
    p = x.env_params
    k0, k1 = x.k0, x.k1
    greedy_policy = algo in EPSILON_GREEDY
    buffered = algo in ("reinforce", "mc_control")
    start = jnp.int32(env.start_state)

    def step(c):
        s, t, L = c["s"], c["t"], c["L"]
        if greedy_policy:
            a, explore = epsilon_greedy_action(spec, _get(L["Q"], s), k0, k1, t, c["eps"])
        else:
            a, explore = _sample_softmax(spec, _get(L["theta"], s), x.temperature, k0, k1, t)
        u = tuple(uniform24(random_word(k0, k1, t, _ENV + j)) for j in range(env.n_uniforms))
        s2, event = env.transition(s, a, u, p)
        r = env.reward(s, a, s2, event, p).astype(jnp.float32)
        term = env.is_terminal(s2, p)
        disc = x.gamma * (1.0 - term.astype(jnp.float32))
        L = dict(L)
        if algo == "dyna_q":
            Q = L["Q"]
            Q = _add2(Q, s, a, x.alpha * (r + disc * jnp.max(_get(Q, s2)) - _get2(Q, s, a)))
            seen, m_r, m_s2, m_term = L["model"]
            model = (
                _set2(seen, s, a, True),
                _set2(m_r, s, a, r),
                _set2(m_s2, s, a, s2),
                _set2(m_term, s, a, term),
            )
            L["model"] = model
            L["Q"] = _plan(spec, x, Q, model, t)
        elif algo == "actor_critic":
            V, theta = L["V"], L["theta"]
            delta = r + disc * _get(V, s2) - _get(V, s)
            L["V"] = _add(V, s, x.alpha_critic * delta)
            g = _grad_log_pi(_get(theta, s), a, x.temperature)
            L["theta"] = _add(theta, s, x.alpha * delta * g)
        out = dict(c)
        i = c["i"]
        if buffered:
            out["buf_s"] = _set(c["buf_s"], i, s)
            out["buf_a"] = _set(c["buf_a"], i, a)
            out["buf_r"] = _set(c["buf_r"], i, r)
        out["L"] = L
        out["s"] = s2
        out["i"] = i + 1
        out["done"] = term | (i + 1 >= T)
        out["t"] = t + jnp.uint32(1)
        out["ret"] = c["ret"] + r
        if spec.discounted:
            out["dret"] = c["dret"] + c["dpow"] * r
            out["dpow"] = c["dpow"] * x.gamma
        out["explore"] = c["explore"] + explore.astype(jnp.int32)
        out["visited"] = c["visited"] | _oh(s2, S)
        return out

    def end_of_episode(L, c):
        n = c["i"]
        buf_s, buf_a, buf_r = c["buf_s"], c["buf_a"], c["buf_r"]
        L = dict(L)
        if algo == "mc_control":
            # Backward pass; the last write to a pair is the return from its first visit.
            def back(bc):
                k, G, target, hit = bc
                k = k - 1
                G = x.gamma * G + _get(buf_r, k)
                s, a = _get(buf_s, k), _get(buf_a, k)
                return k, G, _set2(target, s, a, G), _set2(hit, s, a, True)

            init = (n, jnp.float32(0.0), jnp.zeros((S, A), jnp.float32), jnp.zeros((S, A), bool))
            _, _, target, hit = lax.while_loop(lambda bc: bc[0] > 0, back, init)
            Q = L["Q"]
            L["Q"] = jnp.where(hit, Q + x.alpha * (target - Q), Q)
        else:  # reinforce
            def returns(bc):
                k, G, out = bc
                k = k - 1
                G = x.gamma * G + _get(buf_r, k)
                return k, G, _set(out, k, G)

            init = (n, jnp.float32(0.0), jnp.zeros((T,), jnp.float32))
            _, _, G_buf = lax.while_loop(lambda bc: bc[0] > 0, returns, init)

            def forward(fc):
                k, V, theta = fc
                s, a = _get(buf_s, k), _get(buf_a, k)
                delta = _get(G_buf, k) - _get(V, s)
                V = _add(V, s, x.alpha_baseline * delta)
                g = _grad_log_pi(_get(theta, s), a, x.temperature)
                return k + 1, V, _add(theta, s, x.alpha * delta * g)

            _, L["V"], L["theta"] = lax.while_loop(
                lambda fc: fc[0] < n, forward, (jnp.int32(0), L["V"], L["theta"])
            )
        return L

    def episode(g, ep):
        c = {
            "L": g["L"],
            "s": start,
            "i": jnp.int32(0),
            "done": jnp.bool_(False),
            "t": g["t"],
            "eps": eps_table[x.eps_row, ep],
            "ret": jnp.float32(0.0),
            "explore": g["explore"],
            "visited": g["visited"],
        }
        if spec.discounted:
            c["dret"] = jnp.float32(0.0)
            c["dpow"] = jnp.float32(1.0)
        if buffered:
            c["buf_s"] = jnp.zeros((T,), jnp.int32)
            c["buf_a"] = jnp.zeros((T,), jnp.int32)
            c["buf_r"] = jnp.zeros((T,), jnp.float32)
        c = lax.while_loop(lambda c: ~c["done"], step, c)
        L = end_of_episode(c["L"], c) if buffered else c["L"]
        g = {"L": L, "t": c["t"], "explore": c["explore"], "visited": c["visited"]}
        rec = (c["ret"], c["i"], c["dret"] if spec.discounted else jnp.zeros((0,)))
        return g, rec

    q0 = x.q0.reshape(S, A)
    if greedy_policy:
        L0: dict[str, Any] = {"Q": q0}
    else:
        L0 = {"theta": q0, "V": jnp.zeros((S,), jnp.float32)}
    if algo == "dyna_q":
        L0["model"] = (
            jnp.zeros((S, A), bool),
            jnp.zeros((S, A), jnp.float32),
            jnp.zeros((S, A), jnp.int32),
            jnp.zeros((S, A), bool),
        )
    g0 = {
        "L": L0,
        "t": jnp.uint32(0),
        "explore": jnp.int32(0),
        "visited": jnp.zeros((S,), bool).at[start].set(True),
    }
    g, (rets, lens, drets) = lax.scan(episode, g0, jnp.arange(spec.n_episodes))
    table = g["L"]["Q"] if greedy_policy else g["L"]["theta"]
    return LaneOutputs(
        returns=rets,
        lengths=lens,
        discounted=drets.reshape(-1) if spec.discounted else jnp.zeros((0,), jnp.float32),
        q=table.reshape(-1),
        explore=g["explore"],
        visited=jnp.sum(g["visited"]).astype(jnp.int32),
        steps=g["t"].astype(jnp.int32),
    )


# --------------------------------------------------------------------------- compiled batch

_COMPILED: dict[tuple, Any] = {}


def compiled_runner(spec: EpisodicSpec, devices: tuple[jax.Device, ...]):
    """A jitted ``f(inputs, eps_table) -> LaneOutputs`` over a lane-first batch.

    The lane axis (a multiple of ``len(devices)``) is sharded across ``devices``.
    """
    key = (spec, devices)
    if key in _COMPILED:
        return _COMPILED[key]

    def local(x: EpisodicInputs, eps_table):
        return jax.vmap(lambda xi: run_lane(spec, xi, eps_table))(x)

    if len(devices) > 1:
        from jax.sharding import PartitionSpec as P

        mesh = jax.sharding.Mesh(np.asarray(devices), ("lanes",))
        lanes = P("lanes")

        def fn(x, eps_table):
            return jax.shard_map(
                local,
                mesh=mesh,
                in_specs=(jax.tree.map(lambda _: lanes, x), P()),
                out_specs=lanes,
                check_vma=False,
            )(x, eps_table)
    else:
        fn = local
    runner = jax.jit(fn)
    _COMPILED[key] = runner
    return runner


# --------------------------------------------------------------------------- train


def train_episodic(
    env: Environment,
    sweep: Any,
    extra: dict[str, tuple[list[Any], bool]],
    *,
    algo: str,
    n_episodes: int,
    max_steps: int,
    n_seeds: int,
    seed: int,
    first_seed: int,
    tie_break: str,
    q0_all: np.ndarray,
    discounted: bool,
    devices: tuple[jax.Device, ...],
    config: dict[str, Any],
    t_start: float,
) -> Result:
    """The episodic branch of :func:`jaxgrid.train` (arguments already validated).

    Sweep axes are those of ``sweep`` followed by the swept learner-specific arguments
    (``planning_steps``, ``temperature``, ``alpha_baseline``, ``alpha_critic``).
    """
    S, A = env.n_states, env.n_actions
    names = list(extra)
    axes = list(sweep.axes)
    coords = dict(sweep.coords)
    for name in names:
        values, swept = extra[name]
        if swept:
            axes.append(name)
            coords[name] = list(values)
    extra_choices = [range(len(extra[n][0])) if extra[n][1] else [0] for n in names]
    extra_combos = list(itertools.product(*extra_choices))
    n_extra = len(extra_combos)
    base = sweep.setting_arrays()
    n_base = sweep.n_settings
    settings = {k: np.repeat(v, n_extra, axis=0) for k, v in base.items()}
    for j, n in enumerate(names):
        col = [extra[n][0][combo[j]] for combo in extra_combos]
        settings[n] = np.tile(np.asarray(col), n_base)
    n_settings = n_base * n_extra
    n_lanes = n_settings * n_seeds
    setting_of_lane = np.repeat(np.arange(n_settings), n_seeds)
    seed_of_lane = np.tile(np.arange(first_seed, first_seed + n_seeds), n_settings)

    spec = EpisodicSpec(
        env=env,
        algo=algo,
        n_episodes=n_episodes,
        max_steps=max_steps,
        tie_break=tie_break,
        discounted=discounted,
    )
    runner = compiled_runner(spec, devices)
    eps_table = jnp.asarray(sweep.eps_table)
    # Every call holds a multiple of LANE_QUANTUM lanes per device, so the vector loops
    # have no remainder and a lane computes bitwise the same whatever the batch size.
    unit = LANE_QUANTUM * len(devices)
    chunk = min(CHUNK_LANES, -(-n_lanes // unit) * unit)

    returns = np.empty((n_lanes, n_episodes), np.float32)
    lengths = np.empty((n_lanes, n_episodes), np.int32)
    disc = np.empty((n_lanes, n_episodes), np.float32) if discounted else None
    q = np.empty((n_lanes, S * A), np.float32)
    explore = np.empty(n_lanes, np.int64)
    visited = np.empty(n_lanes, np.int32)
    steps = np.zeros(n_lanes, np.int64)
    for lo in range(0, n_lanes, chunk):
        hi = min(lo + chunk, n_lanes)
        q0 = q0_all[lo:hi] if q0_all.shape[0] > 1 else q0_all
        inputs = _inputs(env, settings, setting_of_lane[lo:hi], seed_of_lane[lo:hi], seed, q0,
                         chunk)
        out = runner(inputs, eps_table)
        n = hi - lo
        returns[lo:hi] = np.asarray(out.returns)[:n]
        lengths[lo:hi] = np.asarray(out.lengths)[:n]
        if disc is not None:
            disc[lo:hi] = np.asarray(out.discounted)[:n]
        q[lo:hi] = np.asarray(out.q)[:n]
        explore[lo:hi] = np.asarray(out.explore)[:n]
        visited[lo:hi] = np.asarray(out.visited)[:n]
        steps[lo:hi] = np.asarray(out.steps)[:n]

    for what, arr in (("returns", returns), ("values", q)):
        bad = ~np.isfinite(arr)
        if bad.any():
            lane = int(np.argwhere(bad)[0][0])
            raise FloatingPointError(
                f"non-finite {what} for setting {lane // n_seeds}, seed {lane % n_seeds}; "
                "check the step sizes, temperature and rewards"
            )
    shape = (*(len(coords[a]) for a in axes), n_seeds)
    config = dict(config)
    for name in names:
        values, swept = extra[name]
        config[name] = list(values) if swept else values[0]
    return Result(
        returns=returns.reshape(*shape, n_episodes),
        lengths=lengths.reshape(*shape, n_episodes),
        q=q.reshape(*shape, S, A),
        explore_counts=explore.reshape(shape),
        states_visited=visited.reshape(shape),
        discounted_returns=None if disc is None else disc.reshape(*shape, n_episodes),
        axes=tuple(axes),
        coords=coords,
        config=config,
        total_steps=int(steps.sum()),
        wall_time=time.perf_counter() - t_start,
    )


def _inputs(env, settings, setting_idx, seed_idx, seed, q0, chunk) -> EpisodicInputs:
    n = len(setting_idx)

    def padded(a: np.ndarray) -> np.ndarray:
        return pad_lanes(a, chunk)

    keys = lane_keys(seed, padded(seed_idx))

    def col(name: str, dtype) -> np.ndarray:
        if name in settings:
            return padded(settings[name][setting_idx].astype(dtype))
        return np.full(chunk, DEFAULTS[name], dtype)

    q0 = np.broadcast_to(q0, (n, q0.shape[-1])) if q0.shape[0] == 1 else q0
    return EpisodicInputs(
        k0=keys[:, 0],
        k1=keys[:, 1],
        alpha=padded(settings["alpha"][setting_idx]),
        gamma=padded(settings["gamma"][setting_idx]),
        eps_row=padded(settings["epsilon"][setting_idx]),
        planning_steps=col("planning_steps", np.int32),
        temperature=col("temperature", np.float32),
        alpha_baseline=col("alpha_baseline", np.float32),
        alpha_critic=col("alpha_critic", np.float32),
        q0=padded(np.ascontiguousarray(q0, np.float32)),
        env_params=lane_env_params(env, settings, setting_idx, chunk),
    )
