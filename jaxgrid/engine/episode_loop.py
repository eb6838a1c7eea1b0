"""The episode loop over a block of lanes, for learners that learn from whole episodes.

A block's lanes play their episodes in lockstep: episode ``e`` of every lane starts
together (at the start state, or at a start drawn at the lane's step count, see
:mod:`jaxgrid.rng`), each lane steps until it terminates or reaches
``max_steps`` (lanes that are done wait, their state unchanged), then the learner's
``end_episode`` learns from the block's :class:`~jaxgrid.learners.Episode` buffers and
the next episode begins. Every lane's random stream advances only with its own steps, so
a lane's numbers do not depend on the other lanes (tested bitwise). Because all lanes are
at the same step of an episode, the buffers and records are written at one index for the
whole block: no scatter.

Step semantics are the step loop's (:mod:`jaxgrid.engine.step_loop`): epsilon per
episode, truncation at ``max_steps`` is not termination, undiscounted (and with
``discounted=True`` discounted) returns, distinct states seen, exploration actions as
``Action.explore`` says.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from jaxgrid import rng
from jaxgrid.engine.lanes import (
    LaneInputs,
    LaneOutputs,
    component_major,
    context,
    count_visited,
    env_reads_tables,
    from_component_major,
    start_states,
    visit_bits,
)
from jaxgrid.engine.step_loop import Packing
from jaxgrid.engine.strategy import SELECTS, Strategy
from jaxgrid.envs.base import Environment
from jaxgrid.layout.fusion import RowStore, barrier
from jaxgrid.learners.protocol import Context, Episode, Learner

Array = jax.Array


@dataclasses.dataclass(frozen=True)
class EpisodeSpec:
    """Static structure of a compiled episode loop (with the devices, its cache key)."""

    env: Environment
    learner: Learner
    n_episodes: int
    max_steps: int  # static: the episode buffers have max_steps rows
    tie_break: str = "first"
    learn: bool = True
    discounted: bool = False
    strategy: Strategy = SELECTS  # how tables are stored (the numbers do not depend on it)

    def __post_init__(self) -> None:
        Packing.of(self.env)


class Lanes(NamedTuple):
    """What carries over from episode to episode."""

    learner: Any
    t: Array  # uint32 [B]: each lane's steps so far (its random-stream index)
    explore: Array  # int32 [B]
    visited: Array  # uint32 [W, B]: bit set of the states seen
    records: tuple  # returns [B, E], lengths [B, E], discounted [B, E or 0]


class Play(NamedTuple):
    """State of one episode of the block."""

    s: Array  # int32 [B]
    i: Array  # int32 []: step index within the episode (the same for every active lane)
    done: Array  # bool [B]
    length: Array  # int32 [B]
    ret: Array  # float32 [B]
    dret: Array  # float32 [B] ([0] unless discounted)
    dpow: Array  # float32 [B] ([0] unless discounted)
    t: Array  # uint32 [B]
    explore: Array  # int32 [B]
    visited: Array  # uint32 [W, B]: bit set of the states seen
    buffers: tuple  # states, actions, rewards [T, B]


@dataclasses.dataclass(frozen=True)
class Block:
    """What every episode of one block shares: the spec, the inputs and the block's
    constants (traced arrays built once, outside the loops)."""

    spec: EpisodeSpec
    x: LaneInputs
    eps_table: Array  # float32 [rows, E]: epsilon per schedule row and episode
    one: Array  # int32 []: a runtime 1 for the barriers
    pT: Any  # env params, vector fields component-major (lanes.component_major)
    ctx: Context
    env_gathers: bool  # the environment's step reads tables (lanes.env_reads_tables)
    rows: RowStore  # the learner's [B, A] rows, stored actions-first between phases
    kept: Any  # which leaves of the learner's state are such rows (RowStore.mask)

    @property
    def B(self) -> int:
        return self.x.k0.shape[0]

    @property
    def disc_shape(self) -> tuple[int]:
        return (self.B,) if self.spec.discounted else (0,)


def run_block(spec: EpisodeSpec, x: LaneInputs, eps_table: Array, one) -> LaneOutputs:
    """Train every lane of one block for ``n_episodes`` episodes, one :func:`episode`
    after another."""
    env, learner, E, B = spec.env, spec.learner, spec.n_episodes, x.k0.shape[0]
    pT = component_major(x.env_params)
    ctx = context(spec, x, eps_table[x.eps_row, 0], one)
    env_gathers = env_reads_tables(env, x)
    rows = RowStore(B, env.n_actions)
    state0 = learner.init(ctx)
    b = Block(spec, x, eps_table, one, pT, ctx, env_gathers, rows, rows.mask(state0))
    first = Lanes(
        learner=rows.store(state0, b.kept), t=jnp.zeros((B,), jnp.uint32),
        explore=jnp.zeros((B,), jnp.int32),
        visited=visit_bits(ctx.s0, env.n_states),
        records=(jnp.zeros((B, E), jnp.float32), jnp.zeros((B, E), jnp.int32),
                 jnp.zeros((B, E if spec.discounted else 0), jnp.float32)))
    g = lax.fori_loop(0, E, lambda e, g: episode(b, e, g), first)
    returns, lengths, disc = g.records
    q = learner.values(ctx, rows.load(g.learner, b.kept))
    return LaneOutputs(
        returns=returns, lengths=lengths, discounted_returns=disc, q=q,
        explore_counts=g.explore, states_visited=count_visited(g.visited),
        steps=g.t.astype(jnp.int32),
        finite_returns=jnp.all(jnp.isfinite(returns), axis=1),
        finite_q=jnp.all(jnp.isfinite(q), axis=1))


def episode(b: Block, e: Array, g: Lanes) -> Lanes:
    """Episode ``e`` of every lane: play it to its end with the learner's state of its
    start, then ``end_episode`` and the episode's records."""
    spec, x, ctx, env = b.spec, b.x, b.ctx, b.spec.env
    B, T = b.B, spec.max_steps
    eps = b.eps_table[x.eps_row, e]
    s0, visited = ctx.s0, g.visited
    if env.n_start_uniforms:  # drawn for episode e, as in the step loop
        s0 = start_states(env, x, e.astype(jnp.uint32), from_component_major(b.pT))
        visited = visited | visit_bits(s0, env.n_states)
    play = Play(
        s=s0, i=jnp.int32(0), done=~x.live,
        length=jnp.zeros((B,), jnp.int32), ret=jnp.zeros((B,), jnp.float32),
        dret=jnp.zeros(b.disc_shape, jnp.float32), dpow=jnp.ones(b.disc_shape, jnp.float32),
        t=g.t, explore=g.explore, visited=visited,
        buffers=(jnp.zeros((T, B), jnp.int32), jnp.zeros((T, B), jnp.int32),
                 jnp.zeros((T, B), jnp.float32)))
    view = b.rows.load(g.learner, b.kept)  # once per episode, not at every step
    play = lax.while_loop(lambda c: jnp.any(~c.done), lambda c: play_step(b, c, view, eps),
                          play)
    state = g.learner
    if spec.learn:
        ended = spec.learner.end_episode(ctx, view, Episode(*play.buffers, play.length, play.i))
        state = b.rows.store(ended, b.kept)
    returns, lengths, disc = g.records
    records = (returns.at[:, e].set(play.ret), lengths.at[:, e].set(play.length),
               disc.at[:, e].set(play.dret) if spec.discounted else disc)
    return Lanes(state, play.t, play.explore, play.visited, records)


def play_step(b: Block, c: Play, state: Any, eps: Array) -> Play:
    """One step of every lane still playing (the others keep their state): act, the
    environment's step, then the episode's buffers and counters."""
    env, ctx = b.spec.env, b.ctx
    p = env.params_at(from_component_major(b.pT), c.t)  # a changing world's phase
    active = ~c.done
    act = b.spec.learner.act(ctx, state, c.s, c.t, eps)
    u = rng.env_uniforms(ctx.k0, ctx.k1, c.t, env.n_uniforms)
    if b.env_gathers:  # a gather would pull the policy into its per-lane loop
        act, u = b.rows.barrier((act, u), b.one)
    s2, event = env.transition(c.s, act.a, u, p)
    packing = Packing.of(env)
    # the step's random numbers and environment computed once (performance guide:
    # "Fusion barriers")
    a, explore, event, s2 = packing.unpack(
        barrier(packing.pack(act.a, act.explore, event, s2), b.one))
    r = env.reward(c.s, a, s2, event, p).astype(jnp.float32)
    term = env.is_terminal(s2, p)
    states, actions, rewards = c.buffers
    dret, dpow = c.dret, c.dpow
    if b.spec.discounted:
        gamma = b.x.hp["gamma"]
        dret = jnp.where(active, c.dret + c.dpow * r, c.dret)
        dpow = jnp.where(active, c.dpow * gamma, c.dpow)
    length = c.length + active.astype(jnp.int32)
    return Play(
        s=jnp.where(active, s2, c.s), i=c.i + 1,
        done=c.done | (active & (term | (length >= b.spec.max_steps))), length=length,
        ret=jnp.where(active, c.ret + r, c.ret), dret=dret, dpow=dpow,
        t=c.t + active.astype(jnp.uint32),
        explore=c.explore + (explore & active).astype(jnp.int32),
        visited=c.visited | visit_bits(s2, env.n_states, active),
        buffers=(states.at[c.i].set(c.s), actions.at[c.i].set(a), rewards.at[c.i].set(r)))
