"""The auto-resetting step loop over a block of lanes, for step learners.

Every lane runs its own episodes back to back: a lane that finishes an episode starts the
next one on the following step, and the block ends when every lane has played
``n_episodes`` episodes. A lane therefore never waits for the slowest episode of the
block, only for the block's total work. Each step of every lane is, in order:

1. **act**: the learner's policy (``act``), then the environment's step;
2. **evaluate**: the learner's TD errors or targets of the :class:`Transition`;
3. **apply**: the learner's updates;
4. **record**: the loop's own bookkeeping (returns, lengths, counters, the episode
   records of the lanes whose episode ended).

Fusion barriers (:func:`jaxgrid.layout.fusion.barrier`) separate the phases.

Step semantics, the same for every learner:

* ``eps`` is the lane's epsilon schedule at its current episode (one value per episode).
* An episode ends when the environment terminates or after ``max_steps`` steps
  (truncation); truncation is not termination (``Transition.discount`` bootstraps
  through it, as the tutorial's agent, which does not know the time limit), and the next
  episode starts at the start state, or, for an environment with a random start
  (``env.n_start_uniforms > 0``), at the one drawn for that episode (its index ``e`` in
  the lane's episodes, :mod:`jaxgrid.rng`).
* ``returns`` are undiscounted sums of rewards (the tutorial's ``total_reward``),
  ``lengths`` the number of steps; with ``discounted=True`` the discounted return
  ``sum_k gamma^k r_k`` of each episode is recorded too.
* ``states_visited`` counts distinct states seen (the start states and every ``s'``),
  what the tutorial's ``len(agent.q_values)`` measures; ``explore_counts`` the steps
  whose ``Action.explore`` was set.
* The policy acts at step ``t`` with the word ``rng.AGENT`` of step ``t``
  (``Context.policy_word``), whichever step of the loop draws it.

Why the loop is shaped as it is (the performance guide, ``docs/guides/performance.md``,
"Why the loop is shaped as it is", has the reasons and the measurements): XLA:CPU
compiles a whole ``while`` loop into one kernel only if it has no scatter in it, so the
step loop (:func:`run_until_flush`) has none. Episode records go to a few per-lane slots
and are flushed to the record arrays between step loops (:func:`flush`), where the next
episodes' epsilons and start states are preloaded too (:func:`preload`).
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
from jaxgrid.learners.protocol import Context, Learner, Transition

#: Episode records buffered per lane between flushes to the record arrays: writing the
#: record arrays needs a scatter, which would keep the step loop from being one kernel
#: (performance guide: "Record slots and flushes").
RECORD_SLOTS = 4

Array = jax.Array


def _bits(n: int) -> int:
    """Bits that hold the integers ``0 .. n - 1``."""
    return max(1, math.ceil(math.log2(n)))


@dataclasses.dataclass(frozen=True)
class Packing:
    """The act phase's integers packed into one int32 for its barrier: action, exploration
    flag, environment event and next state, in that order from bit 0 (one array crosses
    the barrier instead of four)."""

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


@dataclasses.dataclass(frozen=True)
class Block:
    """What every step of one block shares: the spec, the inputs and the block's constants
    (traced arrays built once, outside the loops)."""

    spec: StepSpec
    x: LaneInputs
    eps_table: Array  # float32 [rows, E]: epsilon per schedule row and episode
    max_steps: Array  # int32 []: the truncation length
    one: Array  # int32 []: a runtime 1 for the barriers
    slots: Array  # int32 [K, 1]: the record slots' indices
    pT: Any  # env params, vector fields component-major (lanes.component_major)
    ctx: Context
    env_gathers: bool  # the environment's step reads tables (lanes.env_reads_tables)
    rows: RowStore  # the learner's [B, A] rows, stored actions-first between phases
    kept: Any  # which leaves of the learner's state are such rows (RowStore.mask)

    @property
    def env(self) -> Environment:
        return self.spec.env

    @property
    def learner(self) -> Learner:
        return self.spec.learner

    @property
    def E(self) -> int:
        return self.spec.n_episodes

    @property
    def B(self) -> int:
        return self.x.k0.shape[0]

    @property
    def random_start(self) -> bool:
        return self.env.n_start_uniforms > 0

    @property
    def k_table(self) -> Table:
        """The layout of the ``[K, B]`` record slots, whatever the strategy."""
        return Table(RECORD_SLOTS, self.B)

    @property
    def eps_slots(self) -> Table:
        """The layout of the ``[K + 1, B]`` preloaded epsilons."""
        return Table(RECORD_SLOTS + 1, self.B)


def run_block(spec: StepSpec, x: LaneInputs, eps_table: Array, max_steps, one) -> LaneOutputs:
    """Train every lane of one block to completion; arrays have a lane axis of size B.

    Two nested loops: :func:`run_until_flush` steps every lane until some lane has filled
    its ``RECORD_SLOTS`` episode records (or every lane is done); around it, the outer
    loop preloads the next episodes' epsilons and starts (:func:`preload`) and flushes
    the records into the ``[B, E]`` record arrays (:func:`flush`).
    """
    E, K, B = spec.n_episodes, RECORD_SLOTS, x.k0.shape[0]
    slots = jnp.arange(K, dtype=jnp.int32)[:, None]
    pT = component_major(x.env_params)
    ep0 = jnp.where(x.live, 0, E).astype(jnp.int32)
    ctx = context(spec, x, eps_table[x.eps_row, jnp.minimum(ep0, E - 1)], one)
    env_gathers = env_reads_tables(spec.env, x)
    rows = RowStore(B, spec.env.n_actions)
    state0 = spec.learner.init(ctx)
    b = Block(spec, x, eps_table, max_steps, one, slots, pT, ctx, env_gathers, rows,
              rows.mask(state0))

    def outer(oc: tuple) -> tuple:
        c = run_until_flush(b, preload(b, oc[0]))
        if b.random_start:
            c = c._replace(visited=started(b, c))
        return c, flush(b, oc[1], c)

    c, out = lax.while_loop(lambda oc: jnp.any(oc[0].ep < E), outer,
                            (first_carry(b, ep0, state0), empty_records(b)))
    return outputs(b, c, out)


# --------------------------------------------------------------------------- one step
def step(b: Block, c: Carry) -> Carry:
    """One step of every lane: act, evaluate, apply, record."""
    p = b.env.params_at(from_component_major(b.pT), c.t)  # a changing world's phase
    active = c.ep < b.E
    eps = b.eps_slots.get(c.records.eps, c.records.n)  # preloaded (see preload)
    st = b.rows.load(c.learner, b.kept)
    a, explore, event, s2, extra = act(b, c, st, eps, p)
    tr, tep, end = transition(b, c, a, event, s2, extra, eps, active, p)
    ev = b.rows.barrier(b.learner.evaluate(b.ctx, st, tr), b.one)
    state = b.rows.store(b.learner.apply(b.ctx, st, tr, ev), b.kept)
    return record(b, c, tr, tep, end, state, explore, active)


def act(b: Block, c: Carry, st: Any, eps: Array, p: Any) -> tuple:
    """The policy, then the environment's step: ``(a, explore, event, s', extra)``."""
    ctx = dataclasses.replace(b.ctx, policy_word=c.word)  # drawn ahead (see record)
    action = b.learner.act(ctx, st, c.s, c.t, eps)
    u = rng.env_uniforms(ctx.k0, ctx.k1, c.t, b.env.n_uniforms)
    # barriers (performance guide: "Fusion barriers"): before an environment that reads
    # tables, whose gathers would pull the policy into a per-lane loop; after the step,
    # else XLA recomputes its random numbers and environment in every table entry's update
    if b.env_gathers:
        action, u = b.rows.barrier((action, u), b.one)
    s2, event = b.env.transition(c.s, action.a, u, p)
    packing = Packing.of(b.env)
    packed, extra = b.rows.barrier(
        (packing.pack(action.a, action.explore, event, s2), action.extra), b.one)
    a, explore, event, s2 = packing.unpack(packed)
    return a, explore, event, s2, extra


def transition(b: Block, c: Carry, a: Array, event: Array, s2: Array, extra: Any,
               eps: Array, active: Array, p: Any) -> tuple[Transition, Array, Array]:
    """``(tr, tep, end)``: the step's :class:`Transition` for the learner, the lanes'
    steps in their episode with this one, and which lanes' episodes end here (``done`` in
    a lane still playing): terminated, or truncated at ``max_steps``."""
    env, rec = b.env, c.records
    r = env.reward(c.s, a, s2, event, p)
    term = env.is_terminal(s2, p)
    tep = c.tep + 1
    done = term | (tep >= b.max_steps)
    end = done & active
    eps_next = b.eps_slots.get(rec.eps, rec.n + end.astype(jnp.int32))
    s0 = b.k_table.get(rec.starts, rec.n) if b.random_start else env.start_state
    tr = Transition(
        t=c.t, s=c.s, a=a, r=r, s2=s2, terminated=term,
        discount=b.x.hp["gamma"] * (1.0 - term.astype(jnp.float32)), eps=eps,
        learn=active & jnp.asarray(b.spec.learn), done=done,
        s_next=jnp.where(done, s0, s2), eps_next=eps_next, extra=extra)
    return tr, tep, end


def record(b: Block, c: Carry, tr: Transition, tep: Array, end: Array, state: Any,
           explore: Array, active: Array) -> Carry:
    """The loop's bookkeeping after the learner's update: the episode records of the
    lanes whose episode ended, the counters, and the next step's policy word."""
    ret, gamma, rec = c.ret + tr.r, b.x.hp["gamma"], c.records
    put = end[None] & (b.slots == rec.n[None])  # [K, B]: the slot each ended episode takes
    dret, dpow, disc = c.dret, c.dpow, rec.discounted
    if b.spec.discounted:
        dret = c.dret + c.dpow * tr.r
        disc = _into_slot(put, rec.discounted, dret)
        dret = jnp.where(tr.done, 0.0, dret)
        dpow = jnp.where(tr.done, 1.0, c.dpow * gamma)
    records = rec._replace(
        returns=_into_slot(put, rec.returns, ret), lengths=_into_slot(put, rec.lengths, tep),
        discounted=disc, n=rec.n + end.astype(jnp.int32))
    return Carry(
        learner=state, s=tr.s_next, t=c.t + jnp.uint32(1), ep=c.ep + end.astype(jnp.int32),
        tep=jnp.where(tr.done, 0, tep), ret=jnp.where(tr.done, 0.0, ret), dret=dret,
        dpow=dpow, records=records,
        explore=c.explore + (explore & active).astype(jnp.int32),
        steps=c.steps + active.astype(jnp.int32),
        visited=c.visited | visit_bits(tr.s2, b.env.n_states, active),
        # drawn here, among the bookkeeping, not in the next act phase, which it would
        # lengthen (performance guide: "The policy's word, drawn ahead")
        word=b.ctx.word(c.t + jnp.uint32(1), rng.AGENT))


def _into_slot(put: Array, buf: Array, value: Array) -> Array:
    """``buf`` ``[K, B]`` with ``value[l]`` in the slots where ``put``: slots are zeroed at
    each flush and written by an addition, ``slot + (value or -0.0)``, which leaves the
    other slots' bits alone (a return is never -0.0: sums from +0.0 are not); a select
    against the buffer itself compiles to masked stores, slow on AMD CPUs (performance
    guide: "Record slots and flushes")."""
    return buf + jnp.where(put, value[None], additive_identity(buf))


# --------------------------------------------------------------------------- the loops
def run_until_flush(b: Block, c: Carry) -> Carry:
    """Step every lane until some lane has filled its record slots or every lane is done:
    no scatter in it, so XLA:CPU compiles it into one kernel."""
    return lax.while_loop(
        lambda c: jnp.any(c.ep < b.E) & jnp.all(c.records.n < RECORD_SLOTS),
        lambda c: step(b, c), c)


def preload(b: Block, c: Carry) -> Carry:
    """Empty record slots, and the epsilons (of the current episode and the next ``K``)
    and start states (of the next ``K``) of every lane: a step then reads its episode's
    epsilon and the next start by a select over the slots instead of a draw or a gather
    (performance guide: "Preloaded epsilons and starts")."""
    E, K, x = b.E, RECORD_SLOTS, b.x
    upcoming = c.ep[None] + jnp.arange(K + 1, dtype=jnp.int32)[:, None]  # [K + 1, B]
    eps = b.eps_table[x.eps_row[None], jnp.minimum(upcoming, E - 1)]
    rec = c.records
    starts = rec.starts
    if b.random_start:
        starts = start_states(b.env, x, upcoming[1:].astype(jnp.uint32),
                              from_component_major(b.pT))
    return c._replace(records=Records(
        jnp.zeros_like(rec.returns), jnp.zeros_like(rec.lengths),
        jnp.zeros_like(rec.discounted), jnp.zeros_like(rec.n), eps, starts))


def started(b: Block, c: Carry) -> Array:
    """The states seen, with the starts of the episodes begun since the last flush: added
    here, once per flush, rather than at the step that begins them (performance guide:
    "Record slots and flushes")."""
    rec, seen, E = c.records, c.visited, b.E
    begun = (b.slots < rec.n[None]) & ((c.ep - rec.n)[None] + b.slots + 1 < E)  # [K, B]
    for j in range(RECORD_SLOTS):
        seen = seen | visit_bits(rec.starts[j], b.env.n_states, begun[j])
    return seen


def flush(b: Block, out: tuple, c: Carry) -> tuple:
    """Each lane's ``K`` slots to its episodes ``first .. first + K - 1`` of the
    lane-first ``[B, E + K]`` records, one lane after another, as one slice per lane.

    Slots past ``n`` write zeros to episodes not yet recorded (a later flush writes them)
    or to the ``K`` columns past ``E``, which are cut off at the end; a scatter of the
    ``n`` used slots was slower (performance guide: "Record slots and flushes")."""
    rec = c.records
    first = (c.ep - rec.n).astype(jnp.uint32)  # episode of slot 0: at most E
    bufs = (rec.returns, rec.lengths) + ((rec.discounted,) if b.spec.discounted else ())

    def lane(l: Array, arrays: tuple) -> tuple:
        at = (l.astype(jnp.uint32), first[l])
        return tuple(lax.dynamic_update_slice(o, buf[:, l][None], at)
                     for o, buf in zip(arrays, bufs, strict=True))

    written = lax.fori_loop(0, b.B, lane, out[:len(bufs)], unroll=UPDATE_UNROLL)
    return written + out[len(bufs):]


# --------------------------------------------------------------------------- start and end
def first_carry(b: Block, ep0: Array, state0: Any) -> Carry:
    """The loop's state before the first step (``ep0``: 0, or ``E`` for padding lanes)."""
    B, K, ctx = b.B, RECORD_SLOTS, b.ctx
    Kd, Bd = (K, B) if b.spec.discounted else (0, 0)
    return Carry(
        learner=b.rows.store(state0, b.kept), s=ctx.s0, t=jnp.uint32(0),
        ep=ep0, tep=jnp.zeros((B,), jnp.int32), ret=jnp.zeros((B,), jnp.float32),
        dret=jnp.zeros((Bd,), jnp.float32), dpow=jnp.ones((Bd,), jnp.float32),
        records=Records(jnp.zeros((K, B), jnp.float32), jnp.zeros((K, B), jnp.int32),
                        jnp.zeros((Kd, B), jnp.float32), jnp.zeros((B,), jnp.int32),
                        jnp.zeros((K + 1, B), jnp.float32),
                        jnp.zeros((K if b.random_start else 0, B), jnp.int32)),
        explore=jnp.zeros((B,), jnp.int32), steps=jnp.zeros((B,), jnp.int32),
        visited=visit_bits(ctx.s0, b.env.n_states), word=ctx.word(jnp.uint32(0), rng.AGENT))


def empty_records(b: Block) -> tuple:
    """The lane-first record arrays ``[B, E + K]`` (returns, lengths, discounted returns),
    ``K`` columns wider than needed so that each flush writes whole slices."""
    B, EK = b.B, b.E + RECORD_SLOTS
    Ed = EK if b.spec.discounted else 0
    return (jnp.zeros((B, EK), jnp.float32), jnp.zeros((B, EK), jnp.int32),
            jnp.zeros((B, Ed), jnp.float32))


def outputs(b: Block, c: Carry, out: tuple) -> LaneOutputs:
    """The block's :class:`LaneOutputs` from the final state and record arrays."""
    returns, lengths, disc = (o[:, :b.E] for o in out)
    q = b.learner.values(b.ctx, b.rows.load(c.learner, b.kept))
    return LaneOutputs(
        returns=returns, lengths=lengths, discounted_returns=disc, q=q,
        explore_counts=c.explore, states_visited=count_visited(c.visited), steps=c.steps,
        finite_returns=jnp.all(jnp.isfinite(returns), axis=1),
        finite_q=jnp.all(finite_entries(b.spec.env, q), axis=1))


def finite_entries(env: Environment, q: Array) -> Array:
    """bool ``[B, S * A]``: the entries of ``q`` that are finite or an unavailable action's
    (``-inf`` by design, :meth:`~jaxgrid.envs.Environment.available_actions`)."""
    offered = env.available_actions()
    if offered is None:
        return jnp.isfinite(q)
    return jnp.isfinite(q) | ~jnp.asarray(offered.reshape(-1))[None]
