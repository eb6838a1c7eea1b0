"""The compiled run: every step of a block of runs, top to bottom.

At step ``t`` (0-based) each run

1. acts: ``A_t = act(state, t, x0, x1)`` with the words of its block ``(t, AGENT)``;
2. is paid ``R_t = q*_t(A_t) + reward_sd * Z_t``, ``Z_t`` from the block ``(t, ENV)``;
3. records ``R_t``, whether ``q*_t(A_t) = max_a q*_t(a)`` (every arm of the maximal value
   is optimal: with ``start="equal"`` every arm is optimal at step 0) and the regret
   ``max_a q*_t(a) - q*_t(A_t)`` (expected, not sampled, so it is 0 exactly when optimal);
4. learns: ``state = update(state, t, A_t, R_t)``;
5. on a walking testbed, moves every ``q*(a)`` by ``walk_sd`` times a normal of the
   blocks ``(t, WALK + j)``: step ``t + 1`` sees the moved values.

A call runs ``B``-run blocks one after the other (``lax.map``; each block's state stays in
cache for all its steps), blocks sharded over the devices. In ``"full"`` mode it returns
per-run, per-step records; in ``"aggregate"`` mode, per block and step the count of valid
runs, the sums of rewards and regrets with their sums of squared deviations around the
block's mean, and the count of optimal actions (merged on the host in float64), plus
per-run totals. In every mode a call with ``tail > 0`` also returns each run's totals over
its last ``tail`` steps (steps ``n_steps - tail .. n_steps - 1``, 0-based), accumulated in
the step like the totals over all steps. A run's numbers depend only on its key and
hyperparameters: not on its block, the call's size or the devices (tested bitwise).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from jaxgrid import rng
from jaxgrid.bandits.learners import BanditLearner, one_hot
from jaxgrid.bandits.testbed import WALK, Testbed, normal_pair, normals
from jaxgrid.engine.lanes import shard_lanes
from jaxgrid.layout.fusion import barrier

FULL, AGGREGATE = "full", "aggregate"
#: Runs per block (a multiple of the 8 float32 lanes of AVX2).
BLOCK = 64


class Spec(NamedTuple):
    """The compiled structure of a call (hashable: it keys the compile cache)."""

    testbed: Testbed
    learner: BanditLearner
    n_steps: int
    mode: str
    block: int = BLOCK
    tail: int = 0  # also total the last `tail` steps of every run (0: no tail totals)


class Inputs(NamedTuple):
    """Per-run inputs, run axis first: keys ``k0, k1`` (uint32), the hyperparameters (one
    float32 array each), ``valid`` (False for padding, left out of the aggregates)."""

    k0: jax.Array
    k1: jax.Array
    hp: dict[str, jax.Array]
    valid: jax.Array


def run_block(spec: Spec, x: Inputs, one: jax.Array) -> dict[str, jax.Array]:
    """Every step of one block of runs (the module docstring's steps 1-5); ``one`` is a
    runtime 1 for the fusion barriers (:func:`jaxgrid.layout.fusion.barrier`: without
    them XLA recomputes the Threefry blocks and normals in every fusion that reads
    them)."""
    bed, learner, k = spec.testbed, spec.learner, spec.testbed.k
    hp = dict(x.hp)
    if "baseline" in hp:
        hp["baseline"] = hp["baseline"].astype(jnp.int32)
    q_star0 = bed.draw(x.k0, x.k1)
    valid = x.valid.astype(jnp.float32)
    n_valid = jnp.sum(valid)

    def step(carry: tuple, t: jax.Array) -> tuple[tuple, tuple]:
        state, q_star, totals, tails = carry
        x0, x1 = rng.random_words(x.k0, x.k1, t, rng.AGENT)
        z, _ = normal_pair(*rng.random_words(x.k0, x.k1, t, rng.ENV))
        z = barrier(z, one)
        action = barrier(learner.act(state, hp, t, x0, x1), one)
        pulled = jnp.sum(jnp.where(one_hot(k, action), q_star, 0.0), axis=0)
        best = jnp.max(q_star, axis=0)
        reward = pulled + np.float32(bed.reward_sd) * z
        optimal = pulled == best
        regret = best - pulled
        state = learner.update(state, hp, t, action, reward)
        if not bed.stationary:
            q_star = q_star + np.float32(bed.walk_sd) * normals(x.k0, x.k1, t, WALK, k)
        totals = _add(totals, reward, optimal, regret)
        if spec.tail:
            late = t >= np.uint32(spec.n_steps - spec.tail)
            tails = _add(tails, jnp.where(late, reward, 0.0), optimal & late,
                         jnp.where(late, regret, 0.0))
        out = (reward, optimal, regret, action) if spec.mode == FULL else (
            reward, optimal, regret)
        return (state, q_star, totals, tails), out

    zeros = jnp.zeros(x.k0.shape, jnp.float32)
    nothing = (zeros, jnp.zeros(x.k0.shape, jnp.int32), zeros)
    init = (learner.init(k, hp), q_star0, nothing, nothing if spec.tail else ())
    steps = jnp.arange(spec.n_steps, dtype=jnp.uint32)
    (state, _, totals, tails), out = lax.scan(step, init, steps)
    per_run = {"reward_total": totals[0], "optimal_count": totals[1],
               "regret_total": totals[2]}
    if spec.tail:
        per_run |= {"reward_tail": tails[0], "optimal_tail": tails[1],
                    "regret_tail": tails[2]}
    if spec.mode == FULL:
        names = ("reward", "optimal", "regret", "action")
        per_run |= {n: v.T for n, v in zip(names, out, strict=True)}  # [B, T]
        per_run["q_star"] = q_star0.T
        per_run["values"] = learner.values(state).T
        return per_run
    # [T, B] records of the block, reduced over its runs once after the scan (vectorised
    # along the steps; a reduction inside the step measured 2x slower)
    reward, optimal, regret = out
    per_block = {"count": n_valid[None].astype(jnp.int32),
                 "optimal_count_step": jnp.sum(optimal & x.valid, axis=1)[None]}
    for name, v in (("reward", reward), ("regret", regret)):
        total, m2 = _moments(v, valid, n_valid)
        per_block[f"{name}_sum"], per_block[f"{name}_m2"] = total[None], m2[None]
    return per_run | per_block


def _add(totals: tuple, reward: jax.Array, optimal: jax.Array,
         regret: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Per-run running totals of the reward, the optimal actions (int32) and the regret."""
    return (totals[0] + reward, totals[1] + optimal.astype(jnp.int32), totals[2] + regret)


def _moments(x: jax.Array, valid: jax.Array, n_valid: jax.Array) -> tuple[jax.Array, ...]:
    """Per step (``x`` is ``[T, B]``), the sum of the valid runs' ``x`` and the sum of
    squared deviations around their mean."""
    total = jnp.sum(x * valid, axis=1)
    mean = total / jnp.maximum(n_valid, 1.0)
    return total, jnp.sum(valid * (x - mean[:, None]) ** 2, axis=1)


_COMPILED: dict[Any, Any] = {}


def compiled(spec: Spec, devices: tuple[jax.Device, ...]) -> Any:
    """``f(inputs, one) -> outputs`` over every block of a call, blocks sharded over
    ``devices``; per-run outputs run-first, per-block outputs block-first."""
    key = (spec, devices)
    if key not in _COMPILED:
        B = spec.block

        def local(x: Inputs, one: jax.Array) -> dict[str, jax.Array]:
            n_blocks = x.k0.shape[0] // B
            blocks = jax.tree.map(lambda a: a.reshape(n_blocks, B, *a.shape[1:]), x)
            out = lax.map(lambda xi: run_block(spec, xi, one), blocks)
            return jax.tree.map(lambda a: a.reshape(-1, *a.shape[2:]), out)

        _COMPILED[key] = jax.jit(shard_lanes(local, devices))
    return _COMPILED[key]


def call_size(n_runs: int, block: int, n_devices: int) -> int:
    """Padded run count of a call of ``n_runs`` runs: whole blocks, as many per device."""
    unit = block * n_devices
    return -(-n_runs // unit) * unit
