"""The auto-resetting step loop over a block of lanes, for step learners.

Every lane runs its own episodes back to back: a lane that finishes an episode starts the
next one on the following step, and the block ends when every lane has played
``n_episodes`` episodes. A lane therefore never waits for the slowest episode of the
block, only for the block's total work. The learner (a
:class:`jaxgrid.learners.Learner` with ``evaluate`` and ``apply``) is called in three
phases per step, separated by fusion barriers (:func:`jaxgrid.layout.fusion.barrier`):
act (policy, then the environment), evaluate (TD errors), apply (updates), then this
loop's own bookkeeping.

Step semantics, the same for every learner:

* ``eps`` is the lane's epsilon schedule at its current episode (one value per episode).
* An episode ends when the environment terminates or after ``max_steps`` steps
  (truncation); truncation is not termination (``Transition.discount`` bootstraps
  through it, as the tutorial's agent, which does not know the time limit), and the next
  episode starts at the start state, or, for an environment with a random start
  (``env.n_start_uniforms > 0``), at the one drawn for that episode (its index ``e`` in
  the lane's episodes, :mod:`jaxgrid.rng`). The draws are preloaded with the epsilons at
  each flush, so that a step pays for them only by a select: drawing at every step, as
  the steps that end an episode would need without preloading, made Taxi 3.2x slower.
* ``returns`` are undiscounted sums of rewards (the tutorial's ``total_reward``),
  ``lengths`` the number of steps; with ``discounted=True`` the discounted return
  ``sum_k gamma^k r_k`` of each episode is recorded too.
* ``states_visited`` counts distinct states seen (the start states and every ``s'``),
  what the tutorial's ``len(agent.q_values)`` measures; ``explore_counts`` the steps
  whose ``Action.explore`` was set.

Why the loop is shaped as it is: under XLA:CPU's thunk runtime every operation of a
``while`` body is dispatched separately (about 1.5 us per step of a block), so blocks had
to be large and their tables streamed through L2 every step. XLA:CPU can instead compile a
whole loop into one kernel (``jaxgrid.host.XLA_OPTIONS``), but only a loop with no scatter
in it. So the step loop has none of its own: episode records go to a few per-lane slots
and are flushed to the record arrays between step loops, and the next episodes'
epsilons (and drawn start states) are preloaded at each flush. Tables
(:class:`~jaxgrid.layout.tables.Table`) are read and updated with selects where the
CPU is fast at that, else stored lane-first, read with gathers and updated by loops over
the lanes, which hoist too (:mod:`jaxgrid.engine.strategy`). For an environment that
reads its dynamics from tables, a barrier separates the policy from the environment's
step (:func:`jaxgrid.layout.fusion.reads_tables`). The policy's random word of the
next step (``rng.AGENT``) is drawn at the end of each step and carried
(``Context.drawn``): the same number, drawn among the step's
bookkeeping instead of in the policy's phase, ahead of a barrier (measured against
drawing it in the policy, Q-learning, 10^4 seeds, AMD EPYC: CliffWalking 1.13x,
FrozenLake 8x8 1.07x, Double Q-learning 1.09x, windy 0.97x, Taxi and Expected SARSA
0.98x, the 4x4 and 16x16 grids the same). The
step function is long because the barriers split it into phases that must each see the
whole step's values; each phase is a few lines.
"""

from __future__ import annotations

import dataclasses
import math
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
from jaxgrid.engine.strategy import SELECTS, Strategy
from jaxgrid.envs.base import Environment
from jaxgrid.layout.fusion import RowStore
from jaxgrid.layout.tables import UPDATE_UNROLL, Table, additive_identity
from jaxgrid.learners.protocol import Learner, Transition

#: Episode records buffered per lane between flushes to the record arrays: writing the
#: record arrays needs a scatter, which would keep the step loop from being hoisted.
RECORD_SLOTS = 4

Array = jax.Array


def _bits(n: int) -> int:
    """Bits that hold the integers ``0 .. n - 1``."""
    return max(1, math.ceil(math.log2(n)))


@dataclasses.dataclass(frozen=True)
class Packing:
    """The act phase's integers packed into one int32 for its barrier: action, exploration
    flag, environment event and next state, in that order from bit 0."""

    a_bits: int
    event_bits: int

    @classmethod
    def of(cls, env: Environment) -> Packing:
        a_bits, e_bits, s_bits = _bits(env.n_actions), _bits(env.n_events), _bits(env.n_states)
        if a_bits + 1 + e_bits + s_bits > 31:
            raise ValueError(
                f"{env!r} has too many states, actions or events for the step loop: "
                f"{env.n_states} states, {env.n_actions} actions and {env.n_events} event "
                f"codes need {a_bits + 1 + e_bits + s_bits} bits, at most 31 fit")
        return cls(a_bits, e_bits)

    def pack(self, a, explore, event, s2):
        e0 = self.a_bits + 1
        return (a | (explore.astype(jnp.int32) << self.a_bits) | (event << e0)
                | (s2 << (e0 + self.event_bits)))

    def unpack(self, packed):
        e0 = self.a_bits + 1
        a = packed & ((1 << self.a_bits) - 1)
        explore = ((packed >> self.a_bits) & 1).astype(bool)
        event = (packed >> e0) & ((1 << self.event_bits) - 1)
        return a, explore, event, packed >> (e0 + self.event_bits)


@dataclasses.dataclass(frozen=True)
class StepSpec:
    """Static structure of a compiled step loop (with the devices, its compile-cache key)."""

    env: Environment
    learner: Learner
    n_episodes: int
    tie_break: str = "first"
    learn: bool = True
    discounted: bool = False
    strategy: Strategy = SELECTS  # how tables are stored (the numbers do not depend on it)

    def __post_init__(self) -> None:
        Packing.of(self.env)  # refuse what does not fit, before tracing


class Records(NamedTuple):
    """Episodes ended since the last flush, per lane."""

    returns: Array  # float32 [K, B]: slot j holds the j-th of them (0 until then)
    lengths: Array  # int32 [K, B]
    discounted: Array  # float32 [K, B] ([0, B] unless discounted=True)
    n: Array  # int32 [B]: slots in use
    eps: Array  # float32 [K + 1, B]: epsilon after the j-th episode end (preloaded; j=0: now)
    starts: Array  # int32 [K, B]: start state after the (j+1)-th ([0, B] for a fixed start)


class Carry(NamedTuple):
    """State of the step loop."""

    learner: Any  # the learner's state
    s: Array  # int32 [B]: current state
    t: Array  # uint32 []: the step's index in every lane's random streams
    ep: Array  # int32 [B]: episodes finished (E: the lane is done, or padding)
    tep: Array  # int32 [B]: steps of the current episode so far
    ret: Array  # float32 [B]: its return so far
    dret: Array  # float32 [B]: its discounted return so far ([0] unless discounted)
    dpow: Array  # float32 [B]: gamma^tep ([0] unless discounted)
    records: Records
    explore: Array  # int32 [B]: exploration actions
    steps: Array  # int32 [B]: steps taken
    visited: Array  # uint32 [W, B]: bit set of the states seen
    word: Array  # uint32 [B]: the policy's word (rng.AGENT) of step t, drawn ahead


def run_block(spec: StepSpec, x: LaneInputs, eps_table: Array, max_steps, one) -> LaneOutputs:
    """Train every lane of one block to completion; arrays have a lane axis of size B.

    Two nested loops: ``run_until_flush`` steps every lane until some lane has filled its
    ``RECORD_SLOTS`` episode records (or every lane is done). It contains no scatter, so
    XLA:CPU can compile it into one kernel. The outer loop flushes the records into the
    ``[B, E]`` record arrays and preloads the next episodes' epsilons.
    """
    env, learner, packing = spec.env, spec.learner, Packing.of(spec.env)
    S, E, K = env.n_states, spec.n_episodes, RECORD_SLOTS
    B = x.k0.shape[0]
    start, random_start = env.start_state, env.n_start_uniforms > 0
    slots = jnp.arange(K, dtype=jnp.int32)[:, None]
    kt, kt1 = Table(K, B), Table(K + 1, B)  # the records' own layout, whatever the strategy
    pT = component_major(x.env_params)
    gamma = x.hp["gamma"]
    ep0 = jnp.where(x.live, 0, E).astype(jnp.int32)
    eps0 = eps_table[x.eps_row, jnp.minimum(ep0, E - 1)]
    ctx = context(spec, x, eps0, one)
    env_gathers = env_reads_tables(env, x)
    rows = RowStore(B, env.n_actions)  # the learner's rows, stored actions-first
    state0 = learner.init(ctx)
    kept = rows.mask(state0)

    def started(c: Carry) -> Array:
        """The states seen, with the starts of the episodes begun since the last flush.

        Added here rather than at the step that begins them, where the start state (a
        select over the record slots) was recomputed for every word of the bit set: Taxi
        1.2x faster (AMD EPYC)."""
        rec, seen = c.records, c.visited
        begun = (slots < rec.n[None]) & ((c.ep - rec.n)[None] + slots + 1 < E)  # [K, B]
        for j in range(K):
            seen = seen | visit_bits(rec.starts[j], S, begun[j])
        return seen

    def step(c: Carry) -> Carry:
        p = from_component_major(pT)
        t, s, active = c.t, c.s, c.ep < E
        # --- act: policy and environment -------------------------------------------
        rec = c.records
        eps = kt1.get(rec.eps, rec.n)
        st = rows.load(c.learner, kept)
        act = learner.act(dataclasses.replace(ctx, drawn=(t, c.word)), st, s, t, eps)
        u = rng.env_uniforms(ctx.k0, ctx.k1, t, env.n_uniforms)
        if env_gathers:  # keep the policy vectorised (see env_reads_tables)
            act, u = rows.barrier((act, u), one)
        s2, event = env.transition(s, act.a, u, p)
        packed, extra = rows.barrier((packing.pack(act.a, act.explore, event, s2), act.extra),
                                     one)
        a, explore, event, s2 = packing.unpack(packed)
        # --- evaluate: the learner's TD errors -------------------------------------------
        r = env.reward(s, a, s2, event, p)
        term = env.is_terminal(s2, p)
        tep = c.tep + 1
        done = term | (tep >= max_steps)
        end = done & active
        eps_next = kt1.get(rec.eps, rec.n + end.astype(jnp.int32))
        s0 = kt.get(rec.starts, rec.n) if random_start else start
        tr = Transition(
            t=t, s=s, a=a, r=r, s2=s2, terminated=term,
            discount=gamma * (1.0 - term.astype(jnp.float32)), eps=eps,
            learn=active & jnp.asarray(spec.learn), done=done,
            s_next=jnp.where(done, s0, s2), eps_next=eps_next, extra=extra)
        ev = rows.barrier(learner.evaluate(ctx, st, tr), one)
        # --- apply: the learner's updates, then the loop's bookkeeping -----------------
        state = rows.store(learner.apply(ctx, st, tr, ev), kept)
        ret = c.ret + r
        # Records go to a small per-lane buffer, zeroed at each flush, by an addition:
        # slot + (value or -0.0) is the value in the slot it goes to and leaves the others'
        # bits alone (a return is never -0.0: sums from +0.0 are not), while a select
        # against the buffer itself would compile to masked stores, slow on AMD CPUs.
        # flush() moves them on.
        put = end[None] & (slots == rec.n[None])

        def record(buf: Array, value: Array) -> Array:
            return buf + jnp.where(put, value[None], additive_identity(buf))

        dret, dpow, disc = c.dret, c.dpow, rec.discounted
        if spec.discounted:
            dret = c.dret + c.dpow * r
            disc = record(rec.discounted, dret)
            dret, dpow = jnp.where(done, 0.0, dret), jnp.where(done, 1.0, c.dpow * gamma)
        records = rec._replace(
            returns=record(rec.returns, ret), lengths=record(rec.lengths, tep),
            discounted=disc, n=rec.n + end.astype(jnp.int32))
        return Carry(
            learner=state, s=tr.s_next, t=t + jnp.uint32(1), ep=c.ep + end.astype(jnp.int32),
            tep=jnp.where(done, 0, tep), ret=jnp.where(done, 0.0, ret), dret=dret, dpow=dpow,
            records=records,
            explore=c.explore + (explore & active).astype(jnp.int32),
            steps=c.steps + active.astype(jnp.int32),
            visited=c.visited | visit_bits(s2, S, active),
            word=ctx.word(t + jnp.uint32(1), rng.AGENT))

    Kd, Bd = (K, B) if spec.discounted else (0, 0)
    carry = Carry(
        learner=rows.store(state0, kept), s=ctx.s0, t=jnp.uint32(0),
        ep=ep0, tep=jnp.zeros((B,), jnp.int32), ret=jnp.zeros((B,), jnp.float32),
        dret=jnp.zeros((Bd,), jnp.float32), dpow=jnp.ones((Bd,), jnp.float32),
        records=Records(jnp.zeros((K, B), jnp.float32), jnp.zeros((K, B), jnp.int32),
                        jnp.zeros((Kd, B), jnp.float32), jnp.zeros((B,), jnp.int32),
                        jnp.zeros((K + 1, B), jnp.float32),
                        jnp.zeros((K if random_start else 0, B), jnp.int32)),
        explore=jnp.zeros((B,), jnp.int32), steps=jnp.zeros((B,), jnp.int32),
        visited=visit_bits(ctx.s0, S), word=ctx.word(jnp.uint32(0), rng.AGENT))

    def run_until_flush(c: Carry) -> Carry:
        return lax.while_loop(lambda c: jnp.any(c.ep < E) & jnp.all(c.records.n < K), step, c)

    def flush(out: tuple, c: Carry) -> tuple:
        """Each lane's ``K`` slots to its episodes ``first .. first + K - 1`` of the
        lane-first ``[B, E + K]`` records, one lane after another. Slots past ``n`` write
        zeros to episodes not yet recorded (a later flush writes them) or to the ``K``
        columns past ``E``, which are cut off at the end. As a scatter of the ``n`` used
        slots (a loop over every slot with its own clamped index, stored one by one), the
        flushes took a tenth of the 4x4 grid's time: this way, Q-learning, 10^4 seeds, same
        process, Intel Xeon: 4x4 grid 1.10-1.13x, stochastic grid 1.12-1.24x, windy
        1.04-1.07x, Taxi 1.07x, SARSA 1.00-1.11x, with AVX-512 and limited to AVX2."""
        rec = c.records
        first = (c.ep - rec.n).astype(jnp.uint32)  # episode of slot 0: at most E
        bufs = (rec.returns, rec.lengths) + ((rec.discounted,) if spec.discounted else ())

        def lane(l: Array, arrays: tuple) -> tuple:
            at = (l.astype(jnp.uint32), first[l])
            return tuple(lax.dynamic_update_slice(o, b[:, l][None], at)
                         for o, b in zip(arrays, bufs, strict=True))

        written = lax.fori_loop(0, B, lane, out[:len(bufs)], unroll=UPDATE_UNROLL)
        return written + out[len(bufs):]

    def preload(c: Carry) -> Carry:
        """Empty record slots, and the epsilons (of the current episode and the next
        ``K``) and start states (of the next ``K``) of every lane."""
        upcoming = c.ep[None] + jnp.arange(K + 1, dtype=jnp.int32)[:, None]  # [K + 1, B]
        eps = eps_table[x.eps_row[None], jnp.minimum(upcoming, E - 1)]
        rec = c.records
        starts = rec.starts
        if random_start:
            starts = start_states(env, x, upcoming[1:].astype(jnp.uint32),
                                  from_component_major(pT))
        return c._replace(records=Records(
            jnp.zeros_like(rec.returns), jnp.zeros_like(rec.lengths),
            jnp.zeros_like(rec.discounted), jnp.zeros_like(rec.n), eps, starts))

    def outer(oc: tuple) -> tuple:
        c, out = oc
        c = run_until_flush(preload(c))
        if random_start:
            c = c._replace(visited=started(c))
        return c, flush(out, c)

    Ed = E + K if spec.discounted else 0
    out0 = (jnp.zeros((B, E + K), jnp.float32), jnp.zeros((B, E + K), jnp.int32),
            jnp.zeros((B, Ed), jnp.float32))
    c, out = lax.while_loop(lambda oc: jnp.any(oc[0].ep < E), outer, (carry, out0))
    returns, lengths, disc = (o[:, :E] for o in out)
    q = learner.values(ctx, rows.load(c.learner, kept))
    return LaneOutputs(
        returns=returns, lengths=lengths, discounted_returns=disc, q=q,
        explore_counts=c.explore, states_visited=count_visited(c.visited), steps=c.steps,
        finite_returns=jnp.all(jnp.isfinite(returns), axis=1),
        finite_q=jnp.all(jnp.isfinite(q), axis=1))
