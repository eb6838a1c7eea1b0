"""The compiled run: every time step of a block of runs in a changing world, top to bottom.

At time step ``t`` (0-based) each run in state ``S_t``

1. looks up the map in force, ``phase = #{switch times <= t}`` (:mod:`.world`);
2. takes one Dyna step (:mod:`.dyna`: act, the world's answer, the real update, the model,
   ``n`` planning updates) or one prioritized-sweeping step (:mod:`.sweeping`: act, the
   model, the queue, up to ``n`` updates);
3. adds ``R_{t+1}`` to its cumulative reward and, on entering a goal, counts the episode
   and restarts at the start state;
4. every ``record_every`` steps records the cumulative reward and the episodes completed
   *up to and including* step ``t`` (the book's y axis at ``t + 1`` time steps), and for
   prioritized sweeping the updates made so far;
5. prioritized sweeping, and Dyna when asked (``Spec.track_solved``): after the step, if
   the greedy policy (ties: the lowest action) now reaches the goal of the map in force
   within ``solved_within`` times its shortest number of steps (rounded down; 1: a
   shortest path), and had not before, notes the time steps played (``solved_step``) and,
   for prioritized sweeping, the updates made so far (``solved_updates``; both -1 if
   never: Example 8.4's "updates until optimal solution");
6. keeps a copy of ``Q`` after each of the run's ``snapshot`` time steps (1-based: after
   that many steps; ``Spec.n_snapshots`` of them, none by default).

With ``Spec.until_solved`` (one record, at the end) a run stops after the step of step 5
that solves it: a ``while_loop`` whose lanes finish one by one (``vmap`` keeps a finished
lane's state), so a block of runs plays only until its slowest run is solved (see
``planning.run``'s ``stop_when_solved``).

A run is one ``vmap`` lane; the call's runs are split over the devices. A run's numbers
depend only on its key and hyperparameters: not on the call's size or the devices (tested
bitwise).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from jaxgrid import rng
from jaxgrid.engine.lanes import shard_lanes
from jaxgrid.planning import dyna, sweeping

DYNA, SWEEPING = "dyna", "sweeping"


class Spec(NamedTuple):
    """The compiled structure of a call (hashable: it keys the compile cache)."""

    n_states: int
    n_steps: int
    record_every: int
    untried: bool
    algorithm: str = DYNA
    queue_size: int = 0
    path_limit: int = 0
    n_max: int = 0
    track_solved: bool = False  # Dyna: note when the greedy path is solved (step 5)
    n_snapshots: int = 0
    until_solved: bool = False  # stop each run once solved (one record, no snapshots)


class Inputs(NamedTuple):
    """Per-run inputs, run axis first: keys ``k0, k1`` (uint32), the hyperparameters and
    the time steps ``snapshot`` int32 ``[max(1, n_snapshots)]`` after which ``Q`` is kept."""

    k0: jax.Array
    k1: jax.Array
    hp: dyna.Hyper
    snapshot: jax.Array


class Tables(NamedTuple):
    """The world, shared by every run: ``next_state``, ``reward``, ``goal`` ``[phase, S,
    A]``, ``switch_at`` int32 ``[phase - 1]``, ``start`` int32."""

    next_state: jax.Array
    reward: jax.Array
    goal: jax.Array
    switch_at: jax.Array
    start: jax.Array
    shortest: jax.Array  # the longest greedy path counted as solved, per phase
    pred: jax.Array  # sweeping.predecessors of the maps, [S, P]


def run_one(spec: Spec, x: Inputs, w: Tables) -> dict[str, jax.Array]:
    """Every time step of one run (the module docstring's steps 1-6)."""
    k0, k1, hp = x.k0, x.k1, x.hp
    sweeps = spec.algorithm == SWEEPING
    checks = sweeps or spec.track_solved

    def step(carry, t):
        agent, s, total, episodes, solved, solved_t, snaps = carry
        phase = jnp.sum((t.astype(jnp.int32) >= w.switch_at).astype(jnp.int32))
        x0, x1 = rng.random_words(k0, k1, t, rng.AGENT)
        a = dyna.act(agent.q[s], hp.epsilon, x0, x1)
        r, s2, goal = w.reward[phase, s, a], w.next_state[phase, s, a], w.goal[phase, s, a]
        if sweeps:
            agent = sweeping.observe(agent, s, a, r, s2, goal, hp, hp.theta, spec.queue_size)
            agent = sweeping.sweep(agent, hp, hp.theta, spec.queue_size, spec.n_max, w.pred)
        else:
            agent = dyna.observe(agent, t, s, a, r, s2, goal, hp)
            agent = dyna.plan(agent, t, k0, k1, hp, spec.untried, spec.n_max)
        played = t.astype(jnp.int32) + 1
        if checks:
            length = sweeping.greedy_path_length(agent.q, w.next_state[phase], w.goal[phase],
                                                 w.start, spec.path_limit)
            first = (solved_t < 0) & (length <= w.shortest[phase])
            solved = jnp.where(first, agent.updates if sweeps else 0, solved)
            solved_t = jnp.where(first, played, solved_t)
        if spec.n_snapshots:
            snaps = jnp.where((x.snapshot == played)[:, None, None], agent.q[None], snaps)
        carry = (agent, jnp.where(goal, w.start, s2), total + r,
                 episodes + goal.astype(jnp.int32), solved, solved_t, snaps)
        return carry, None

    def chunk(carry, t0):
        carry, _ = lax.scan(step, carry, t0 + jnp.arange(spec.record_every, dtype=jnp.uint32))
        updates = carry[0].updates if sweeps else jnp.int32(0)
        return carry, (carry[2], carry[3], updates)

    def until_solved(carry):
        def body(ct):
            return step(ct[0], ct[1])[0], ct[1] + 1

        carry, _ = lax.while_loop(
            lambda ct: (ct[0][5] < 0) & (ct[1] < spec.n_steps), body, (carry, jnp.uint32(0)))
        return carry, (carry[2][None], carry[3][None], carry[0].updates[None] if sweeps
                       else jnp.zeros(1, jnp.int32))

    agent0 = sweeping.init(spec.n_states) if sweeps else dyna.init(spec.n_states)
    snaps0 = jnp.zeros((spec.n_snapshots, *agent0.q.shape), jnp.float32)
    init = (agent0, w.start, jnp.float32(0.0), jnp.int32(0), jnp.int32(-1), jnp.int32(-1),
            snaps0)
    starts = jnp.arange(0, spec.n_steps, spec.record_every, dtype=jnp.uint32)
    (agent, _, total, episodes, solved, solved_t, snaps), (cum, eps, updates) = (
        until_solved(init) if spec.until_solved else lax.scan(chunk, init, starts))
    out = {"cum_reward": cum, "episodes": eps, "q": agent.q, "reward_total": total,
           "episodes_total": episodes}
    if sweeps:
        out |= {"updates": updates, "solved_updates": solved}
    if checks:
        out["solved_step"] = solved_t
    if spec.n_snapshots:
        out["q_snapshots"] = snaps
    return out


_COMPILED: dict[Any, Any] = {}


#: Runs per block: a device's runs go through the time steps a block at a time
#: (``lax.map``), so that a block's tables (Q and the model, about 5 KB a run on the
#: blocking maze) stay in cache; all of a device's runs at once, 10^4 of them, put 50 MB
#: of tables behind every random access (Dyna-Q+ on the blocking maze, 2,048 runs:
#: 3.0 s -> 1.2 s, AMD EPYC Zen 3). The numbers do not depend on it (tested bitwise).
BLOCK = 64


def compiled(spec: Spec, devices: tuple[jax.Device, ...]) -> Any:
    """``f(inputs, tables) -> outputs`` over every run of a call, runs split over
    ``devices`` and each device's runs in blocks of :data:`BLOCK` (or of 8 where they are
    fewer or not a multiple of it); outputs run-first."""
    key = (spec, devices)
    if key not in _COMPILED:
        one = jax.vmap(lambda x, w: run_one(spec, x, w), in_axes=(0, None))

        def local(x: Inputs, w: Tables) -> dict[str, jax.Array]:
            n = x.k0.shape[0]
            b = BLOCK if n % BLOCK == 0 else 8 if n % 8 == 0 else n
            blocks = jax.tree.map(lambda a: a.reshape(n // b, b, *a.shape[1:]), x)
            out = lax.map(lambda xb: one(xb, w), blocks)
            return jax.tree.map(lambda a: a.reshape(n, *a.shape[2:]), out)

        _COMPILED[key] = jax.jit(shard_lanes(local, devices))
    return _COMPILED[key]


def tables(world: Any, solved_within: float = 1.0) -> Tables:
    nxt, rew, goal = world.tables()
    allowed = solved_lengths(world, solved_within)
    return Tables(nxt, rew, goal, np.asarray(world.switch_at, np.int32),
                  np.int32(world.start_state), allowed.astype(np.int32),
                  sweeping.predecessors(nxt))


def solved_lengths(world: Any, solved_within: float) -> np.ndarray:
    """The longest greedy path counted as solved, per phase: ``floor(solved_within *
    shortest)`` (computed in float64, with a 1e-9 margin against round-off)."""
    return np.floor(solved_within * world.shortest_paths() + 1e-9).astype(np.int64)
