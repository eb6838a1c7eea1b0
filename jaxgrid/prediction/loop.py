"""The compiled prediction loop: lanes = settings x runs, episode after episode.

Per episode, every lane of a block of :data:`LANES` lanes plays its episode under the
fixed behaviour policy, in lockstep, into ``[T, B]`` buffers (the environment's own
``transition``/``reward``/``is_terminal`` and jaxgrid's random streams); then the value
learner's ``update_episode`` learns from it, and the error of the new values against the
exact ``v_pi`` is recorded. Blocks run one after the other (``lax.map``), lanes split
over the CPU devices, as the control loops do (:mod:`jaxgrid.engine.lanes`).

Random numbers (:mod:`jaxgrid.rng`): lane ``l`` has the key of its run index; its action
at its ``t``-th step (counted over all its episodes) is the inversion of the uniform of
stream ``rng.AGENT`` at ``t``, the environment's uniforms are ``rng.env_uniforms`` at
``t``, a random start of episode ``e`` is drawn from the streams ``rng.START + j`` at
``e``. A lane's numbers therefore depend only on its key and setting: not on the lanes
beside it, the block size, chunking or the device count.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from jaxgrid import rng
from jaxgrid.engine.lanes import shard_lanes, start_states
from jaxgrid.envs.base import Environment
from jaxgrid.layout.fusion import barrier
from jaxgrid.layout.tables import Table
from jaxgrid.prediction.protocol import Context, Episode, Step, ValueLearner

Array = jax.Array
#: Lanes per block: the episode buffers and tables of a block stay in cache.
LANES = 64


@dataclasses.dataclass(frozen=True)
class Spec:
    """The static structure of a compiled prediction loop (its cache key)."""

    env: Environment
    learner: ValueLearner
    n_episodes: int
    max_steps: int
    state_free: bool  # the behaviour policy is the same in every state (e.g. uniform)
    record: bool = True  # record the error after every episode (else only at the end)
    states: tuple[int, ...] = ()  # states whose estimates are recorded per episode
    choices: tuple[tuple[str, tuple[str, ...]], ...] = ()
    select_max: int = 64
    points: tuple[int, ...] = ()  # record after these episodes only (sorted); () all of them

    @property
    def n_records(self) -> int:
        """Records per lane: one per episode and one before any, the ``points``, or two
        (before and after) without per-episode records."""
        if self.points:
            return len(self.points)
        return self.n_episodes + 1 if self.record else 2


def record_slot(spec: Spec, e: Array) -> tuple[Array, Array]:
    """``(slot, hit)``: the record row of episode count ``e`` (``[]`` or ``[B]``) and whether
    it is one of ``spec.points`` (a binary search over them: no table of E entries)."""
    P = jnp.asarray(spec.points, jnp.int32)
    slot = jnp.minimum(jnp.searchsorted(P, e), len(spec.points) - 1)
    return slot, P[slot] == e


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Inputs:
    """Per-lane inputs, lane axis first."""

    k0: Array  # uint32 [L]
    k1: Array  # uint32 [L]
    hp: dict[str, Array]  # [L] each
    v0: Array  # float32 [L, S]
    v_true: Array  # float32 [L, S]: exact v_pi of the lane's setting
    weights: Array  # float32 [L, S]: the error's state weighting (sums to 1)
    cum: Array  # float32 [L, A-1] (state_free) or [L, S*(A-1)]: behaviour thresholds
    rho: Array  # float32 [L, S*A] (off-policy) or [L, 0]
    live: Array  # bool [L]


class Outputs(NamedTuple):
    rms: Array  # float32 [L, E+1] (or [L, 2] without per-episode records: first, last)
    named: Array  # float32 [L, E+1, k]
    values: Array  # float32 [L, S]
    steps: Array  # uint32 [L]


class Play(NamedTuple):
    s: Array
    i: Array
    done: Array
    length: Array
    terminated: Array
    t: Array
    states: Array
    actions: Array
    rewards: Array
    rho: Array


def error(tab: Table, V: Array, v_true: Array, w: Array) -> Array:
    r"""float32 ``[B]``: :math:`\sqrt{\sum_s w(s) (V(s) - v_\pi(s))^2}` per lane (``w``
    normalised on the host; tables of ``tab``'s layout)."""
    d = V - v_true
    sq = w * d * d  # summed in the table's own layout: no transpose per record
    return jnp.sqrt(sq[:, :tab.n].sum(axis=1) if tab.lane_first else sq.sum(axis=0))


def _policy(spec: Spec, x: Inputs, B: int):
    """``act(s, u) -> a``: the behaviour's action by inversion of the uniforms ``u``."""
    A = spec.env.n_actions
    if spec.state_free:
        cum = x.cum.T  # [A-1, B]
        return lambda s, u: sum((u >= cum[j]).astype(jnp.int32) for j in range(A - 1))
    ptab = Table(spec.env.n_states * (A - 1), B, spec.select_max)
    P = ptab.from_lane_first(x.cum)

    def act(s: Array, u: Array) -> Array:
        cum = ptab.row(P, s, A - 1)
        return jnp.sum(u[:, None] >= cum, axis=1).astype(jnp.int32)

    return act


def run_block(spec: Spec, x: Inputs, params: Any, one: Array) -> Outputs:
    """Play and learn ``n_episodes`` episodes on every lane of one block."""
    env, learner = spec.env, spec.learner
    S, A, E, T = env.n_states, env.n_actions, spec.n_episodes, spec.max_steps
    B = x.k0.shape[0]
    tab = Table(S, B, spec.select_max)
    ctx = Context(S, B, x.hp, tab.from_lane_first(x.v0), jnp.asarray(env.terminal_mask()),
                  spec.select_max, dict(spec.choices), one)
    v_true, w = tab.from_lane_first(x.v_true), tab.from_lane_first(x.weights)
    act = _policy(spec, x, B)
    if learner.off_policy:
        rtab = Table(S * A, B, spec.select_max)
        R = rtab.from_lane_first(x.rho)

    def step(c: Play) -> Play:
        active = ~c.done
        a = act(c.s, rng.uniform24(rng.random_word(x.k0, x.k1, c.t, rng.AGENT)))
        u = rng.env_uniforms(x.k0, x.k1, c.t, env.n_uniforms)
        s2, event = env.transition(c.s, a, u, params)
        r = env.reward(c.s, a, s2, event, params).astype(jnp.float32)
        term = env.is_terminal(s2, params)
        a, s2, r, term = barrier((a, s2, r, term), one)  # the step once, not per consumer
        length = c.length + active.astype(jnp.int32)
        rho = c.rho
        if learner.off_policy:
            rho = rho.at[c.i].set(rtab.get(R, c.s * A + a))
        return Play(
            s=jnp.where(active, s2, c.s), i=c.i + 1,
            done=c.done | (active & (term | (length >= T))), length=length,
            terminated=c.terminated | (active & term), t=c.t + active.astype(jnp.uint32),
            states=c.states.at[c.i + 1].set(jnp.where(active, s2, c.s)),
            actions=c.actions.at[c.i].set(a),
            rewards=c.rewards.at[c.i].set(jnp.where(active, r, 0.0)), rho=rho)

    def record(recs: tuple[Array, Array], e: Array, V: Array) -> tuple[Array, Array]:
        rms, named = recs
        rms = lax.dynamic_update_index_in_dim(rms, error(tab, V, v_true, w), e, 0)
        if spec.states:
            vals = jnp.stack([tab.fixed_row(V, s, 1)[:, 0] for s in spec.states])
            named = lax.dynamic_update_index_in_dim(named, vals.T, e, 0)
        return rms, named

    def episode(e: Array, c: tuple) -> tuple:
        state, t, recs, bufs = c
        s0 = start_states(env, x, e.astype(jnp.uint32), params)
        # The buffers carry over from the episode before: rows past a lane's length are
        # never read (the learners mask them), so they need no clearing.
        states, actions, rewards, rho = bufs
        play = Play(
            s=s0, i=jnp.int32(0), done=~x.live, length=jnp.zeros((B,), jnp.int32),
            terminated=jnp.zeros((B,), bool), t=t, states=states.at[0].set(s0),
            actions=actions, rewards=rewards, rho=rho)
        play = lax.while_loop(lambda p: jnp.any(~p.done), step, play)
        ep = Episode(play.states, play.actions, play.rewards, play.length, play.terminated,
                     play.i, play.rho if learner.off_policy else None)
        state = learner.update_episode(ctx, state, ep)
        if spec.points:  # only after the listed episodes
            slot, hit = record_slot(spec, e + 1)
            recs = lax.cond(hit, lambda r: record(r, slot, learner.values(ctx, state)),
                            lambda r: r, recs)
        elif spec.record:
            recs = record(recs, e + 1, learner.values(ctx, state))
        return state, play.t, recs, (play.states, play.actions, play.rewards, play.rho)

    n_rec = spec.n_records
    recs = (jnp.zeros((n_rec, B), jnp.float32),
            jnp.zeros((n_rec, B, len(spec.states)), jnp.float32))
    state0 = learner.init(ctx)
    if not spec.points or spec.points[0] == 0:
        recs = record(recs, jnp.int32(0), learner.values(ctx, state0))
    bufs = (jnp.zeros((T + 1, B), jnp.int32), jnp.zeros((T, B), jnp.int32),
            jnp.zeros((T, B), jnp.float32),
            jnp.ones((T if learner.off_policy else 0, B), jnp.float32))
    state, t, recs, _ = lax.fori_loop(0, E, episode,
                                      (state0, jnp.zeros((B,), jnp.uint32), recs, bufs))
    V = learner.values(ctx, state)
    if not spec.record and not spec.points:
        recs = record(recs, jnp.int32(1), V)
    return Outputs(rms=recs[0].T, named=jnp.moveaxis(recs[1], 0, 1),
                   values=tab.to_lane_first(V), steps=t)


class Walk(NamedTuple):
    """What the online loop carries from step to step."""

    s: Array  # int32 [B]
    length: Array  # int32 [B]: steps so far in the current episode
    episode: Array  # int32 [B]: episodes finished
    first: Array  # bool [B]: the next transition starts an episode
    t: Array  # uint32 [B]
    state: Any
    recs: tuple[Array, Array]


def run_block_online(spec: Spec, x: Inputs, params: Any, one: Array) -> Outputs:
    """As :func:`run_block`, for a learner with a ``step``: each lane walks through its
    episodes at its own pace (a finished episode restarts at once, no lane waits for the
    block's longest episode), updating after every transition, and records its error
    when an episode ends. The same numbers as :func:`run_block`, bit for bit: a lane's
    random numbers follow its own step count and episode index either way, and
    ``update_episode`` is the replay of ``step``."""
    env, learner = spec.env, spec.learner
    S, E, T = env.n_states, spec.n_episodes, spec.max_steps
    B = x.k0.shape[0]
    tab = Table(S, B, spec.select_max)
    ctx = Context(S, B, x.hp, tab.from_lane_first(x.v0), jnp.asarray(env.terminal_mask()),
                  spec.select_max, dict(spec.choices), one)
    v_true, w = tab.from_lane_first(x.v_true), tab.from_lane_first(x.weights)
    act = _policy(spec, x, B)
    lanes = jnp.arange(B)
    n_rec = spec.n_records

    def record(recs: tuple[Array, Array], at: Array, V: Array) -> tuple[Array, Array]:
        """Write the lanes' records at rows ``at`` ([B]; rows past the end are dropped)."""
        rms, named = recs
        rms = rms.at[at, lanes].set(error(tab, V, v_true, w), mode="drop")
        if spec.states:
            vals = jnp.stack([tab.fixed_row(V, s, 1)[:, 0] for s in spec.states])
            named = named.at[at, lanes].set(vals.T, mode="drop")
        return rms, named

    def step(c: Walk) -> Walk:
        active = x.live & (c.episode < E)
        a = act(c.s, rng.uniform24(rng.random_word(x.k0, x.k1, c.t, rng.AGENT)))
        u = rng.env_uniforms(x.k0, x.k1, c.t, env.n_uniforms)
        s2, event = env.transition(c.s, a, u, params)
        r = env.reward(c.s, a, s2, event, params).astype(jnp.float32)
        term = env.is_terminal(s2, params)
        s2, r, term = barrier((s2, r, term), one)  # the step once, not per table entry
        st = Step(s=c.s, r=r, s2=s2, live=active, boot=~term, rho=jnp.float32(1.0))
        state = learner.step(ctx, c.state, st, c.first)
        length = c.length + 1
        ended = active & (term | (length >= T))
        episode = c.episode + ended.astype(jnp.int32)
        recs = c.recs
        if spec.points:  # only where an episode ends at one of the listed counts
            slot, hit = record_slot(spec, episode)
            hit = ended & hit
            at = jnp.where(hit, slot, n_rec)
            recs = lax.cond(jnp.any(hit), lambda r: record(r, at, learner.values(ctx, state)),
                            lambda r: r, recs)
        elif spec.record:  # only in the steps where an episode ends (about half of them)
            at = jnp.where(ended, episode, n_rec)
            recs = lax.cond(jnp.any(ended), lambda r: record(r, at, learner.values(ctx, state)),
                            lambda r: r, recs)
        s0 = start_states(env, x, episode.astype(jnp.uint32), params)
        return Walk(s=jnp.where(ended, s0, jnp.where(active, s2, c.s)),
                    length=jnp.where(ended, 0, length), episode=episode,
                    first=jnp.where(active, ended, c.first),
                    t=c.t + active.astype(jnp.uint32), state=state, recs=recs)

    recs = (jnp.zeros((n_rec, B), jnp.float32),
            jnp.zeros((n_rec, B, len(spec.states)), jnp.float32))
    state0 = learner.init(ctx)
    at0 = jnp.full((B,), 0 if not spec.points or spec.points[0] == 0 else n_rec, jnp.int32)
    recs = record(recs, at0, learner.values(ctx, state0))
    first = Walk(s=start_states(env, x, jnp.uint32(0), params), length=jnp.zeros((B,), jnp.int32),
                 episode=jnp.where(x.live, 0, E).astype(jnp.int32), first=jnp.ones((B,), bool),
                 t=jnp.zeros((B,), jnp.uint32), state=state0, recs=recs)
    c = lax.while_loop(lambda c: jnp.any(c.episode < E), step, first)
    V = learner.values(ctx, c.state)
    last = spec.record or spec.points
    recs = c.recs if last else record(c.recs, jnp.ones((B,), jnp.int32), V)
    return Outputs(rms=recs[0].T, named=jnp.moveaxis(recs[1], 0, 1),
                   values=tab.to_lane_first(V), steps=c.t)


_COMPILED: dict[tuple, Any] = {}


def compiled(spec: Spec, devices: tuple[jax.Device, ...]) -> Any:
    """A jitted ``f(inputs, params, one) -> Outputs`` (``one``: a runtime int32 1) over
    blocks of :data:`LANES` lanes, lanes sharded over ``devices`` (cached by ``spec`` and
    the devices); a learner with a ``step`` runs in :func:`run_block_online`."""
    key = (spec, devices)
    online = spec.learner.step is not None and not spec.learner.off_policy
    runner = run_block_online if online else run_block
    if key not in _COMPILED:
        def local(x: Inputs, params: Any, one: Array) -> Outputs:
            n = x.k0.shape[0] // LANES
            blocks = jax.tree.map(lambda a: a.reshape(n, LANES, *a.shape[1:]), x)
            out = lax.map(lambda xb: runner(spec, xb, params, one), blocks)
            return jax.tree.map(lambda a: a.reshape(n * LANES, *a.shape[2:]), out)

        _COMPILED[key] = jax.jit(shard_lanes(local, devices))
    return _COMPILED[key]


def lane_unit(devices: tuple[jax.Device, ...]) -> int:
    """Lanes per call are a multiple of this."""
    return LANES * len(devices)


def pad_to(n: int, unit: int) -> int:
    return int(np.ceil(max(n, 1) / unit)) * unit
