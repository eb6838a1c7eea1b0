"""The training loop's random numbers (:mod:`jaxgrid.rng`): the cipher against JAX's, the
two words of a block, and which words each draw takes."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.extend.random import threefry_2x32
from scipy import stats

import jaxgrid
from jaxgrid import rng
from jaxgrid.learners.protocol import Context
from tests import reference


def test_threefry_is_jax_threefry_2x32_in_both_words():
    gen = np.random.default_rng(0)
    keys = gen.integers(0, 2**32, size=(6, 2), dtype=np.uint32)
    keys[0] = 0  # the all-zero key, and the largest counter words below
    x0 = gen.integers(0, 2**32, size=50, dtype=np.uint32)
    x1 = gen.integers(0, 2**32, size=50, dtype=np.uint32)
    x0[0] = x1[0] = np.uint32(2**32 - 1)
    for k0, k1 in keys:
        y0, y1 = rng.threefry2x32(jnp.full(50, k0), jnp.full(50, k1), jnp.asarray(x0),
                                  jnp.asarray(x1))
        want = np.asarray(threefry_2x32((jnp.uint32(k0), jnp.uint32(k1)),
                                        jnp.concatenate([x0, x1])))
        np.testing.assert_array_equal(np.concatenate([y0, y1]), want)


def test_lane_keys_are_fold_in_of_the_root_key():
    idx = np.array([0, 1, 7, 123456])
    got = rng.lane_keys(42, idx)
    for row, i in zip(got, idx, strict=True):
        np.testing.assert_array_equal(
            row, np.asarray(jax.random.fold_in(jax.random.PRNGKey(42), int(i))))


def _keys(B: int = 257) -> tuple[jax.Array, jax.Array]:
    k = rng.lane_keys(3, np.arange(B))
    return jnp.asarray(k[:, 0]), jnp.asarray(k[:, 1])


def test_a_word_is_the_first_of_its_blocks_two_words():
    k0, k1 = _keys()
    for t, stream in ((0, rng.AGENT), (5, rng.TIE), (2**32 - 1, rng.START + 1)):
        x0, x1 = rng.random_words(k0, k1, jnp.uint32(t), stream)
        want = rng.threefry2x32(k0, k1, jnp.full(k0.shape, t, jnp.uint32),
                                jnp.full(k0.shape, stream, jnp.uint32))
        np.testing.assert_array_equal(x0, want[0])
        np.testing.assert_array_equal(x1, want[1])
        np.testing.assert_array_equal(rng.random_word(k0, k1, jnp.uint32(t), stream), x0)


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_environment_uniforms_take_two_per_block(n):
    k0, k1 = _keys()
    t = jnp.uint32(17)
    u = rng.env_uniforms(k0, k1, t, n)
    assert len(u) == n
    for j in range(n):
        word = rng.random_words(k0, k1, t, rng.ENV + j // 2)[j % 2]
        np.testing.assert_array_equal(u[j], rng.uniform24(word))
    assert rng.learner_stream(n) >= rng.ENV + -(-n // 2)  # the learner's streams are above


def _context(n_actions: int, B: int) -> Context:
    k0, k1 = _keys(B)
    z = jnp.zeros((B,), jnp.int32)
    return Context(n_states=1, n_actions=n_actions, n_lanes=B, start_state=0, s0=z, hp={},
                   q0=jnp.zeros((B, n_actions)), k0=k0, k1=k1, tie_break="first",
                   learner_stream=16, one=jnp.int32(1), eps0=jnp.zeros((B,)))


@pytest.mark.parametrize("n_actions", [4, 6])  # divides 256 or not
def test_epsilon_greedy_draws_coin_and_action_as_documented(n_actions):
    B = 4000
    ctx = _context(n_actions, B)
    t = jnp.uint32(9)
    rows = jnp.zeros((B, n_actions)).at[:, 1].set(1.0)  # greedy action 1
    a, explore = ctx.epsilon_greedy(rows, t, jnp.full((B,), 0.5))
    x0 = ctx.word(t, rng.AGENT)
    np.testing.assert_array_equal(explore, rng.uniform24(x0) < 0.5)
    if 256 % n_actions == 0:  # the coin's low 8 bits
        rand_a = (np.asarray(x0) & 0xFF) * n_actions >> 8
    else:  # a stream of its own
        u = np.asarray(ctx.uniform(t, rng.ACTION))
        rand_a = np.minimum(np.floor(u * n_actions), n_actions - 1)
    np.testing.assert_array_equal(a, np.where(explore, rand_a, 1))
    # the random actions are uniform: a chi-square test at the 1e-6 level (fixed keys, so
    # it either always passes or always fails; 1e-6 is its chance of failing for a
    # uniform draw)
    counts = np.bincount(np.asarray(a)[np.asarray(explore)], minlength=n_actions)
    assert stats.chisquare(counts).pvalue > 1e-6, counts


def test_the_step_loop_acts_on_the_documented_policy_words():
    """With epsilon 1 every action is the AGENT word's low 8 bits, so the grid's episodes
    replay in NumPy from ``random_word(key, t, AGENT)`` alone: the loop draws the word of
    step ``t`` at step ``t`` (it is drawn a step ahead), for every lane and episode."""
    n_seeds, n_episodes, max_steps = 3, 6, 12
    r = jaxgrid.train("simple", n_seeds=n_seeds, n_episodes=n_episodes, epsilon=1.0,
                      max_steps=max_steps, seed=7, progress=False)
    keys = rng.lane_keys(7, np.arange(n_seeds))
    for lane, (k0, k1) in enumerate(keys):
        t, lengths, returns = 0, [], []
        for _ in range(n_episodes):
            s, n, ret = 0, 0, 0.0
            while True:
                w = int(rng.random_word(jnp.uint32(k0), jnp.uint32(k1), jnp.uint32(t),
                                        rng.AGENT))
                s, reward, done = reference.simple_step(s, ((w & 0xFF) * 4) >> 8)
                t, n, ret = t + 1, n + 1, ret + reward
                if done or n == max_steps:
                    break
            lengths.append(n)
            returns.append(ret)
        np.testing.assert_array_equal(r.lengths[lane], lengths)
        np.testing.assert_allclose(r.returns[lane], returns, rtol=1e-5)
