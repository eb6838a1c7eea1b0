"""The compiled REINFORCE loop: lanes = settings x runs, episode after episode.

Per episode, every lane of a block of :data:`LANES` lanes

1. plays its episode under its current policy ``pi(.|., theta)`` (weights fixed while it
   plays), in lockstep with the block, into ``[T, B]`` buffers of states, actions and
   rewards, until the environment's terminal state or ``max_steps`` steps;
2. computes the returns ``G_t = R_{t+1} + gamma G_{t+1}`` from the end;
3. learns, for ``t = 0, 1, ..., T - 1`` in order, *in place* (Sutton & Barto 2018, the
   boxes of Secs. 13.3 and 13.4): with a baseline ``delta = G_t - w^T x_v(S_t)`` and
   ``w += alpha_w delta x_v(S_t)``, without one ``delta = G_t``; then ``theta += alpha
   gamma^t delta grad ln pi(A_t | S_t, theta)`` at the weights updated so far in this
   episode (:mod:`.policy`);
4. records the episode's total (undiscounted) reward, its length and the policy's
   probabilities in ``record_state`` after the update.

Random numbers (:mod:`jaxgrid.rng`): lane ``l`` has the key of its run index; its action
at its ``t``-th step (counted over all its episodes) is the inversion of the uniform of
stream ``rng.AGENT`` at ``t`` (action ``a`` where the uniform first falls below the
cumulative probability of ``0..a``), the environment's uniforms are ``rng.env_uniforms``
at ``t``, a random start of episode ``e`` comes from the streams ``rng.START + j`` at
``e``. A lane's numbers therefore depend only on its key and setting: not on the lanes
beside it, the block, chunking or the device count (tested bitwise).
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from jaxgrid import rng
from jaxgrid.engine.lanes import shard_lanes, start_states
from jaxgrid.envs.base import Environment
from jaxgrid.layout.fusion import barrier
from jaxgrid.policy_gradient.policy import eligibility, probs

Array = jax.Array
#: Lanes per block (a multiple of the 8 float32 lanes of AVX2; the block's buffers stay
#: in cache).
LANES = 64


@dataclasses.dataclass(frozen=True)
class Spec:
    """The static structure of a compiled loop (its cache key)."""

    env: Environment
    n_episodes: int
    max_steps: int
    baseline: bool
    clip: float
    blind: bool  # the policy's features are the same in every state
    blind_v: bool  # so are the baseline's
    record_state: int


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Inputs:
    """Per-lane inputs, lane axis first."""

    k0: Array  # uint32 [L]
    k1: Array  # uint32 [L]
    alpha: Array  # float32 [L]
    alpha_w: Array  # float32 [L]
    gamma: Array  # float32 [L]
    live: Array  # bool [L]: False for padding


class Shared(NamedTuple):
    """What every lane shares: the features ``x`` ``[S, A, d]``, the baseline's ``x_v``
    ``[S, d_v]``, the initial weights ``theta0`` ``[d]`` and the environment's params."""

    x: Array
    x_v: Array
    theta0: Array
    params: Any


class Outputs(NamedTuple):
    total_reward: Array  # float32 [L, E]
    length: Array  # int32 [L, E]
    probs: Array  # float32 [L, E, A]: pi(.|record_state) after each episode's update
    theta: Array  # float32 [L, d]
    w: Array  # float32 [L, d_v]
    truncated: Array  # int32 [L]: episodes cut at max_steps
    steps: Array  # uint32 [L]


class Play(NamedTuple):
    s: Array
    i: Array
    done: Array
    length: Array
    terminated: Array
    total: Array
    t: Array
    states: Array
    actions: Array
    rewards: Array


def _features(spec: Spec, sh: Shared):
    """``feats(s) -> [A, d, B or 1]`` and ``vfeats(s) -> [d_v, B or 1]``."""
    def feats(s: Array) -> Array:
        return sh.x[0][..., None] if spec.blind else jnp.moveaxis(sh.x[s], 0, -1)

    def vfeats(s: Array) -> Array:
        return sh.x_v[0][:, None] if spec.blind_v else sh.x_v[s].T

    return feats, vfeats


def _act(pi: Array, u: Array) -> Array:
    """The action by inversion: the number of cumulative probabilities ``<= u``."""
    cum = jnp.cumsum(pi, axis=0)
    return sum((u >= cum[j]).astype(jnp.int32) for j in range(pi.shape[0] - 1))


def run_block(spec: Spec, x: Inputs, sh: Shared, one: Array) -> Outputs:
    """Play and learn ``n_episodes`` episodes on every lane of one block (the module
    docstring's steps 1-4)."""
    env, T, params = spec.env, spec.max_steps, sh.params
    B = x.k0.shape[0]
    feats, vfeats = _features(spec, sh)

    def step(theta: Array, c: Play) -> Play:
        active = ~c.done
        pi = probs(feats(c.s), theta, spec.clip)
        a = _act(pi, rng.uniform24(rng.random_word(x.k0, x.k1, c.t, rng.AGENT)))
        u = rng.env_uniforms(x.k0, x.k1, c.t, env.n_uniforms)
        s2, event = env.transition(c.s, a, u, params)
        r = env.reward(c.s, a, s2, event, params).astype(jnp.float32)
        term = env.is_terminal(s2, params)
        a, s2, r, term = barrier((a, s2, r, term), one)  # the step once, not per consumer
        length = c.length + active.astype(jnp.int32)
        return Play(
            s=jnp.where(active, s2, c.s), i=c.i + 1,
            done=c.done | (active & (term | (length >= T))), length=length,
            terminated=c.terminated | (active & term),
            total=c.total + jnp.where(active, r, 0.0), t=c.t + active.astype(jnp.uint32),
            states=c.states.at[c.i].set(c.s), actions=c.actions.at[c.i].set(a),
            rewards=c.rewards.at[c.i].set(jnp.where(active, r, 0.0)))

    def learn(theta: Array, w: Array, p: Play) -> tuple[Array, Array]:
        def back(c):  # the returns, from the end; rows past a lane's length stay 0
            k, G, out = c
            k = k - 1
            G = jnp.where(k < p.length, p.rewards[k] + x.gamma * G, 0.0)
            return k, G, out.at[k].set(G)

        G0 = jnp.zeros((B,), jnp.float32)
        returns = lax.while_loop(lambda c: c[0] > 0, back, (p.i, G0, p.rewards))[2]

        def forward(c):
            k, theta, w, discount = c
            live = k < p.length
            s, a, G = p.states[k], p.actions[k], returns[k]
            x_s = feats(s)
            if spec.baseline:
                xv = vfeats(s)
                delta = G - jnp.sum(w * xv, axis=0)
                w = jnp.where(live, w + x.alpha_w * delta * xv, w)
            else:
                delta = G
            grad = eligibility(x_s, probs(x_s, theta, spec.clip), a)
            theta = jnp.where(live, theta + x.alpha * discount * delta * grad, theta)
            return k + 1, theta, w, discount * x.gamma

        c = (jnp.int32(0), theta, w, jnp.ones((B,), jnp.float32))
        _, theta, w, _ = lax.while_loop(lambda c: c[0] < p.i, forward, c)
        return theta, w

    def episode(e: Array, c: tuple) -> tuple:
        theta, w, t, trunc, recs, bufs = c
        s0 = start_states(env, x, e.astype(jnp.uint32), params)
        zero = jnp.zeros((B,), jnp.int32)
        # The buffers carry over from the episode before: rows past a lane's length are
        # never read (masked above), so they need no clearing.
        play = Play(s=s0, i=jnp.int32(0), done=~x.live, length=zero,
                    terminated=jnp.zeros((B,), bool), total=jnp.zeros((B,), jnp.float32),
                    t=t, states=bufs[0], actions=bufs[1], rewards=bufs[2])
        play = lax.while_loop(lambda p: jnp.any(~p.done), lambda p: step(theta, p), play)
        theta, w = learn(theta, w, play)
        pi = probs(feats(jnp.full((B,), spec.record_state, jnp.int32)), theta, spec.clip)
        recs = tuple(lax.dynamic_update_index_in_dim(r, v, e, 0) for r, v in
                     zip(recs, (play.total, play.length, pi.T), strict=True))
        trunc = trunc + (x.live & ~play.terminated).astype(jnp.int32)
        return theta, w, play.t, trunc, recs, (play.states, play.actions, play.rewards)

    E, A = spec.n_episodes, env.n_actions
    theta0 = jnp.broadcast_to(sh.theta0[:, None], (sh.theta0.shape[0], B))
    w0 = jnp.zeros((sh.x_v.shape[1], B), jnp.float32)
    recs = (jnp.zeros((E, B), jnp.float32), jnp.zeros((E, B), jnp.int32),
            jnp.zeros((E, B, A), jnp.float32))
    bufs = (jnp.zeros((T, B), jnp.int32), jnp.zeros((T, B), jnp.int32),
            jnp.zeros((T, B), jnp.float32))
    init = (theta0, w0, jnp.zeros((B,), jnp.uint32), jnp.zeros((B,), jnp.int32), recs, bufs)
    theta, w, t, trunc, recs, _ = lax.fori_loop(0, E, episode, init)
    return Outputs(total_reward=recs[0].T, length=recs[1].T, probs=jnp.moveaxis(recs[2], 0, 1),
                   theta=theta.T, w=w.T, truncated=trunc, steps=t)


_COMPILED: dict[tuple, Any] = {}


def compiled(spec: Spec, devices: tuple[jax.Device, ...]) -> Any:
    """A jitted ``f(inputs, shared, one) -> Outputs`` (``one``: a runtime int32 1 for the
    fusion barrier) over blocks of :data:`LANES` lanes, lanes sharded over ``devices``
    (cached by ``spec`` and the devices)."""
    key = (spec, devices)
    if key not in _COMPILED:
        def local(x: Inputs, sh: Shared, one: Array) -> Outputs:
            n = x.k0.shape[0] // LANES
            blocks = jax.tree.map(lambda a: a.reshape(n, LANES, *a.shape[1:]), x)
            out = lax.map(lambda xb: run_block(spec, xb, sh, one), blocks)
            return jax.tree.map(lambda a: a.reshape(n * LANES, *a.shape[2:]), out)

        _COMPILED[key] = jax.jit(shard_lanes(local, devices))
    return _COMPILED[key]
