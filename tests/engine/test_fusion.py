"""The fusion barrier (:mod:`jaxgrid.layout.fusion`).

The barrier test reads the optimized program XLA compiles for one block of the step loop
(no timing): with the engine's barrier between acting and learning, the Threefry rounds
of the environment's uniforms appear once; with an identity in its place XLA duplicates
the random-number and environment chain into the consumers of every table entry.
"""

from __future__ import annotations

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgrid
from jaxgrid import training
from jaxgrid.engine import lanes as L
from jaxgrid.engine import step_loop
from jaxgrid.layout import fusion


def _compiled_block(env: str, algo: str) -> str:
    """The optimized HLO of one block of the step loop (64 lanes, 10 episodes)."""
    plan = training.Plan(env, algo=algo, n_seeds=L.LANES_PER_BLOCK, n_episodes=10, devices=1)
    lanes = np.arange(L.LANES_PER_BLOCK)
    hp = ("alpha", "gamma", *(h.name for h in plan.learner.hyperparams))
    x = L.lane_inputs(plan.env, plan._settings, hp, lanes // plan.n_seeds,
                      plan.first_seed + lanes % plan.n_seeds, plan.seed, plan.q0_all,
                      np.ones(len(lanes), bool))
    shared = (jnp.asarray(plan.grid.eps_table), np.int32(plan.max_steps), np.int32(1))
    run = jax.jit(lambda x, *s: step_loop.run_block(plan.spec, x, *s))
    return run.lower(x, *shared).compile().as_text()


def _count(hlo: str, op: str) -> int:
    return len(re.findall(rf"\s{op}\(", hlo))


class _WithoutBarrier(fusion.RowStore):
    def barrier(self, x, one):
        return x


@pytest.mark.skipif(jax.default_backend() != "cpu", reason="the barrier is XLA:CPU's")
def test_the_engine_barrier_keeps_the_random_numbers_from_being_recomputed(monkeypatch):
    """Without the barrier after ``act``, XLA recomputes the step's Threefry words (its
    ``xor`` rounds) in the fusion of every Q-table entry: more than 4x the ``xor``
    instructions in the compiled stochastic grid, whose two slip uniforms are drawn in the
    step (measured 62 with, 302 without). The policy's word is drawn a step ahead and
    carried, so the 4x4 grid's count is the same either way (42)."""
    monkeypatch.setenv("JAXGRID_AUTOTUNE", "0")
    with_barrier = _count(_compiled_block("stochastic", "q_learning"), "xor")
    monkeypatch.setattr(step_loop, "RowStore", _WithoutBarrier)
    without = _count(_compiled_block("stochastic", "q_learning"), "xor")
    assert with_barrier > 0
    assert without > 4 * with_barrier, (with_barrier, without)


def test_the_learner_s_rows_are_stored_actions_first(monkeypatch):
    """The learner carries its row ``[B, A]`` between steps; the engine stores it ``[A,
    B]`` with the row-major layout (a block's lanes contiguous per action). With a plain
    transpose instead of the layout constraint, XLA gives the carry the lane-strided layout
    ``f32[4,64]{0,1}`` (measured), which the check below sees."""
    monkeypatch.setenv("JAXGRID_AUTOTUNE", "0")
    def strided_carry(hlo: str) -> bool:
        carries = [line for line in hlo.splitlines() if " while(" in line]
        assert carries
        return any(f"f32[4,{L.LANES_PER_BLOCK}]{{0,1}}" in line for line in carries)

    assert not strided_carry(_compiled_block("simple", "q_learning"))
    monkeypatch.setattr(fusion.RowStore, "store",
                        lambda self, x, mask: self.load(x, mask))  # a plain transpose
    assert strided_carry(_compiled_block("simple", "q_learning"))


def test_row_store_round_trips_whatever_the_shapes():
    """store and load are inverses under the mask of the learner-side value, also for an
    array that has the stored shape already (B == A)."""
    rows = fusion.RowStore(B=3, A=3)
    x = {"row": jnp.arange(9.0).reshape(3, 3), "lane": jnp.arange(3), "table": jnp.ones((5, 3))}
    m = rows.mask(x)
    assert m == {"row": True, "lane": False, "table": False}
    np.testing.assert_array_equal(rows.store(x, m)["row"], x["row"].T)
    jax.tree.map(np.testing.assert_array_equal, rows.load(rows.store(x, m), m), x)
    out = jax.jit(rows.barrier)(x, jnp.int32(1))
    jax.tree.map(np.testing.assert_array_equal, out, x)


def test_barrier_is_an_identity():
    tree = {"a": jnp.arange(6.0).reshape(2, 3), "b": (jnp.int32(3), jnp.ones(4, bool))}
    out = jax.jit(fusion.barrier)(tree, jnp.int32(1))
    jax.tree.map(np.testing.assert_array_equal, out, tree)


def test_reads_tables_finds_an_environment_s_look_ups():
    """A table environment's step reads tables (the loops then separate it from the
    policy); the built-in grids compute theirs, and a TabularMDP of at most 64 pairs
    selects its entries (no gather)."""
    def tabular(env):
        model = env.model()
        return jaxgrid.envs.TabularMDP(model.P, model.R, terminal=model.terminal)

    x = jnp.zeros(8, jnp.int32)
    big, small = jaxgrid.envs.make("stochastic", size=8), jaxgrid.envs.make("stochastic")
    for env, expected in ((tabular(big), True), (tabular(small), False), (big, False),
                          (jaxgrid.envs.make("windy"), False)):
        params = jax.tree.map(lambda v: jnp.broadcast_to(jnp.asarray(v), (8, *jnp.shape(v))),
                              env.default_params())
        u = tuple(jnp.zeros(8) for _ in range(env.n_uniforms))
        assert fusion.reads_tables(env.transition, x, x, u, params) is expected, env
    assert fusion.reads_tables(lambda t, i: t[i], jnp.zeros(4), jnp.int32(1))
    assert not fusion.reads_tables(lambda t: t * 2, jnp.zeros(4))
