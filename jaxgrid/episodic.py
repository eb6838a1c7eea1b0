"""Episode-structured tabular learners: REINFORCE, actor-critic, Monte Carlo control.

Each learner is a small pure function over ONE lane (one seed of one setting); lanes are
batched with ``jax.vmap`` and sharded over devices outside. A lane plays ``n_episodes``
episodes one after another (``lax.scan`` over episodes); inside an episode the steps run in
a ``lax.while_loop`` that stops at termination or after ``max_steps`` steps. Under
``vmap`` a batch of lanes steps until its slowest lane has finished the episode, and the
lanes that are done keep their state unchanged (the batched loop selects per lane), so
the padded steps after termination change nothing. (The epsilon-greedy one-step
learners, Dyna-Q included, run in the faster auto-resetting :mod:`jaxgrid.loop`. Monte
Carlo control and REINFORCE update from the whole episode at its end; actor-critic, a
one-step learner, is here because it shares REINFORCE's softmax policy and state-value
table.)

Random numbers come from :mod:`jaxgrid.rng` as in :mod:`jaxgrid.loop`: at its global step
``t`` (real environment steps taken so far, over all episodes) a lane draws
``threefry2x32(key, (t, stream))``. Streams: 0 the agent (epsilon coin and random action,
or the softmax sample), 1 the random action when ``n_actions`` does not divide 256, 2
tie-breaking, 3 and up the environment's uniforms, and for an environment with a random
start (``env.n_start_uniforms > 0``) ``jaxgrid.loop.START_STREAM + j`` its ``j``-th start
uniform, drawn at the global step of the episode's first step, exactly as in the step loop
(so both loops start a lane's episodes in the same states while their step counts agree).
A lane's result depends only on its key and its setting, never on the other lanes (tested
bitwise).

Learners (Sutton & Barto 2018):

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
``mc_control`` and the final logits ``theta`` for ``reinforce`` and
``actor_critic`` (so ``Result.greedy_policy()`` is the most probable action).
``explore`` counts epsilon-coin explorations, or for softmax policies the steps whose
sampled action differs from ``argmax theta[s]`` (first maximum).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from jaxgrid import learners
from jaxgrid.algorithms import DEFAULTS
from jaxgrid.envs.base import Environment
from jaxgrid.loop import (
    START_STREAM,
    LaneOutputs,
    _materialize,
    epsilon_greedy_action,
    lane_env_params,
    shard_lanes,
)
from jaxgrid.rng import lane_keys, random_word, uniform24

#: Learners that act epsilon-greedily (the others sample a softmax policy).
EPSILON_GREEDY = ("mc_control",)
_AGENT, _ACTION, _TIE, _ENV = 0, 1, 2, 3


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
    temperature: jax.Array  # float32
    alpha_baseline: jax.Array  # float32
    alpha_critic: jax.Array  # float32
    q0: jax.Array  # float32 [S*A], initial Q-table or logits
    env_params: Any


# --------------------------------------------------------------------------- one lane


# Indexed updates of one lane's tables and buffers (reads are plain indexing). Under
# ``vmap`` they become scatters and gathers, whose cost does not grow with the table
# (masked selects over every entry were 1.5-2.4x slower on the 280-entry windy grid and
# no faster on the 4x4 grid). Every index is a state, action or step below the table's
# size, so the bounds checks are dropped.
def _set(M, i, value):
    return M.at[i].set(value, mode="promise_in_bounds")


def _add(M, i, delta):
    return M.at[i].add(delta, mode="promise_in_bounds")


def _set2(M, i, j, value):
    return M.at[i, j].set(value, mode="promise_in_bounds")


def _oh(i, n: int):
    return jnp.arange(n, dtype=jnp.int32) == i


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


def run_lane(spec: EpisodicSpec, x: EpisodicInputs, eps_table: jax.Array, one) -> LaneOutputs:
    """Train one lane for ``spec.n_episodes`` episodes; unbatched scalars and tables.

    ``one`` is an unbatched runtime 1 for the fusion barrier of :func:`jaxgrid.loop._materialize`
    (without it XLA recomputes the random numbers and the move in every table update; the
    barrier halved actor-critic's run time).
    """
    env, algo = spec.env, spec.algo
    S, A, T = env.n_states, env.n_actions, spec.max_steps
    p = x.env_params
    k0, k1 = x.k0, x.k1
    greedy_policy = algo in EPSILON_GREEDY
    buffered = algo in ("reinforce", "mc_control")
    random_start = env.n_start_uniforms > 0
    start = None if random_start else jnp.int32(env.start_state)

    def start_state(t):
        """The episode's start: fixed, or drawn at its first global step ``t``."""
        if not random_start:
            return start
        u = tuple(uniform24(random_word(k0, k1, t, START_STREAM + j))
                  for j in range(env.n_start_uniforms))
        return jnp.asarray(env.initial_state(u, p), jnp.int32)

    def step(c):
        s, t, L = c["s"], c["t"], c["L"]
        if greedy_policy:
            a, explore = epsilon_greedy_action(spec, L["Q"][s], k0, k1, t, c["eps"])
        else:
            a, explore = _sample_softmax(spec, L["theta"][s], x.temperature, k0, k1, t)
        u = tuple(uniform24(random_word(k0, k1, t, _ENV + j)) for j in range(env.n_uniforms))
        s2, event = env.transition(s, a, u, p)
        a, s2, event, explore = _materialize((a, s2, event, explore), one)
        r = env.reward(s, a, s2, event, p).astype(jnp.float32)
        term = env.is_terminal(s2, p)
        disc = x.gamma * (1.0 - term.astype(jnp.float32))
        L = dict(L)
        if algo == "actor_critic":
            V, theta = L["V"], L["theta"]
            delta = r + disc * V[s2] - V[s]
            L["V"] = _add(V, s, x.alpha_critic * delta)
            g = _grad_log_pi(theta[s], a, x.temperature)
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
                G = x.gamma * G + buf_r[k]
                s, a = buf_s[k], buf_a[k]
                return k, G, _set2(target, s, a, G), _set2(hit, s, a, True)

            init = (n, jnp.float32(0.0), jnp.zeros((S, A), jnp.float32), jnp.zeros((S, A), bool))
            _, _, target, hit = lax.while_loop(lambda bc: bc[0] > 0, back, init)
            Q = L["Q"]
            L["Q"] = jnp.where(hit, Q + x.alpha * (target - Q), Q)
        else:  # reinforce
            def returns(bc):
                k, G, out = bc
                k = k - 1
                G = x.gamma * G + buf_r[k]
                return k, G, _set(out, k, G)

            init = (n, jnp.float32(0.0), jnp.zeros((T,), jnp.float32))
            _, _, G_buf = lax.while_loop(lambda bc: bc[0] > 0, returns, init)

            def forward(fc):
                k, V, theta = fc
                s, a = buf_s[k], buf_a[k]
                delta = G_buf[k] - V[s]
                V = _add(V, s, x.alpha_baseline * delta)
                g = _grad_log_pi(theta[s], a, x.temperature)
                return k + 1, V, _add(theta, s, x.alpha * delta * g)

            _, L["V"], L["theta"] = lax.while_loop(
                lambda fc: fc[0] < n, forward, (jnp.int32(0), L["V"], L["theta"])
            )
        return L

    def episode(g, ep):
        s0 = start_state(g["t"])
        c = {
            "L": g["L"],
            "s": s0,
            "i": jnp.int32(0),
            "done": jnp.bool_(False),
            "t": g["t"],
            "eps": eps_table[x.eps_row, ep],
            "ret": jnp.float32(0.0),
            "explore": g["explore"],
            "visited": (g["visited"] | _oh(s0, S)) if random_start else g["visited"],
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
    g0 = {
        "L": L0,
        "t": jnp.uint32(0),
        "explore": jnp.int32(0),
        "visited": (jnp.zeros((S,), bool) if random_start
                    else jnp.zeros((S,), bool).at[start].set(True)),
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
        finite_returns=jnp.all(jnp.isfinite(rets)),
        finite_q=jnp.all(jnp.isfinite(table)),
    )


# --------------------------------------------------------------------------- compiled batch

_COMPILED: dict[tuple, Any] = {}


def compiled_runner(spec: EpisodicSpec, devices: tuple[jax.Device, ...]):
    """A jitted ``f(inputs, eps_table, one) -> LaneOutputs`` over a lane-first batch.

    The lane axis (a multiple of ``len(devices)``) is sharded across ``devices``.
    """
    key = (spec, devices)
    if key in _COMPILED:
        return _COMPILED[key]

    def local(x: EpisodicInputs, eps_table, one):
        return jax.vmap(lambda xi: run_lane(spec, xi, eps_table, one))(x)

    runner = jax.jit(shard_lanes(local, devices))
    _COMPILED[key] = runner
    return runner


# --------------------------------------------------------------------------- inputs


def lane_inputs(
    env: Environment,
    settings: dict[str, np.ndarray],
    setting_idx: np.ndarray,
    seed_idx: np.ndarray,
    seed: int,
    q0: np.ndarray,
) -> EpisodicInputs:
    """Host-side inputs of one call (indices already padded to the call's lane count).

    ``settings`` holds per-setting values (``Sweep.setting_arrays``); hyperparameters a
    learner does not use take their defaults.
    """
    n = len(setting_idx)
    keys = lane_keys(seed, seed_idx)

    def col(name: str) -> np.ndarray:
        if name in settings:
            return settings[name][setting_idx].astype(np.float32)
        return np.full(n, DEFAULTS[name], np.float32)

    q0 = np.broadcast_to(q0, (n, q0.shape[-1])) if q0.shape[0] == 1 else q0
    return EpisodicInputs(
        k0=keys[:, 0],
        k1=keys[:, 1],
        alpha=settings["alpha"][setting_idx],
        gamma=settings["gamma"][setting_idx],
        eps_row=settings["epsilon"][setting_idx],
        temperature=col("temperature"),
        alpha_baseline=col("alpha_baseline"),
        alpha_critic=col("alpha_critic"),
        q0=np.ascontiguousarray(q0, np.float32),
        env_params=lane_env_params(env, settings, setting_idx, n),
    )
