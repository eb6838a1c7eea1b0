"""TD errors, argmax rules and epsilon-greedy probabilities against plain NumPy formulas."""

from __future__ import annotations

from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from jaxgrid.learners import td as _learners
from tests import budget

# The functions under test, jitted (one fused compile per shape is much cheaper than
# running their op-by-op slice chains eagerly); shape checks run at trace time.
learners = SimpleNamespace(
    **{
        name: jax.jit(getattr(_learners, name))
        for name in (
            "q_learning",
            "sarsa",
            "expected_sarsa",
            "double_q_learning",
            "argmax_first",
            "argmax_random",
            "epsilon_greedy_probs",
        )
    },
)

RTOL, ATOL = 1e-5, 1e-5
BATCHES = [(7,), (3, 5)]
A = 4


def _inputs(batch, seed=0):
    rng = np.random.default_rng(seed)
    q_tm1 = rng.normal(size=batch + (A,)).astype(np.float32)
    q_t = rng.normal(size=batch + (A,)).astype(np.float32)
    a_tm1 = rng.integers(A, size=batch).astype(np.int32)
    a_t = rng.integers(A, size=batch).astype(np.int32)
    r_t = rng.normal(size=batch).astype(np.float32)
    # Discounts in [0, 1], some exactly 0 (terminal transitions).
    discount_t = (rng.random(batch) * (rng.random(batch) < 0.8)).astype(np.float32)
    return q_tm1, a_tm1, r_t, discount_t, q_t, a_t


def _take(q, a):
    return np.take_along_axis(q, a[..., None], axis=-1)[..., 0]


@pytest.mark.parametrize("batch", BATCHES)
def test_q_learning(batch):
    q_tm1, a_tm1, r_t, d_t, q_t, _ = _inputs(batch)
    expected = r_t + d_t * q_t.max(-1) - _take(q_tm1, a_tm1)
    got = learners.q_learning(jnp.asarray(q_tm1), a_tm1, r_t, d_t, q_t)
    assert got.shape == batch
    np.testing.assert_allclose(got, expected, rtol=RTOL, atol=ATOL)


@pytest.mark.parametrize("batch", BATCHES)
def test_sarsa(batch):
    q_tm1, a_tm1, r_t, d_t, q_t, a_t = _inputs(batch, 1)
    expected = r_t + d_t * _take(q_t, a_t) - _take(q_tm1, a_tm1)
    got = learners.sarsa(jnp.asarray(q_tm1), a_tm1, r_t, d_t, q_t, a_t)
    assert got.shape == batch
    np.testing.assert_allclose(got, expected, rtol=RTOL, atol=ATOL)


@pytest.mark.parametrize("batch", BATCHES)
def test_expected_sarsa(batch):
    q_tm1, a_tm1, r_t, d_t, q_t, _ = _inputs(batch, 2)
    probs = np.random.default_rng(3).dirichlet(np.ones(A), size=batch).astype(np.float32)
    expected = r_t + d_t * (probs * q_t).sum(-1) - _take(q_tm1, a_tm1)
    got = learners.expected_sarsa(jnp.asarray(q_tm1), a_tm1, r_t, d_t, q_t, probs)
    assert got.shape == batch
    np.testing.assert_allclose(got, expected, rtol=RTOL, atol=ATOL)


def test_expected_sarsa_greedy_limit_is_q_learning():
    q_tm1, a_tm1, r_t, d_t, q_t, _ = _inputs((9,), 4)
    probs = learners.epsilon_greedy_probs(jnp.asarray(q_t), 0.0)
    np.testing.assert_allclose(
        learners.expected_sarsa(jnp.asarray(q_tm1), a_tm1, r_t, d_t, q_t, probs),
        learners.q_learning(jnp.asarray(q_tm1), a_tm1, r_t, d_t, q_t),
        rtol=RTOL,
        atol=ATOL,
    )


@pytest.mark.parametrize("batch", BATCHES)
def test_double_q_learning(batch):
    q_tm1, a_tm1, r_t, d_t, q_value, _ = _inputs(batch, 5)
    q_selector = np.random.default_rng(6).integers(0, 3, size=batch + (A,)).astype(np.float32)
    # Integer-valued selector: many ties, which go to the first maximum.
    expected = r_t + d_t * _take(q_value, np.argmax(q_selector, -1)) - _take(q_tm1, a_tm1)
    got = learners.double_q_learning(jnp.asarray(q_tm1), a_tm1, r_t, d_t, q_value, q_selector)
    assert got.shape == batch
    np.testing.assert_allclose(got, expected, rtol=RTOL, atol=ATOL)


def test_scalar_reward_and_discount_broadcast():
    q_tm1, a_tm1, _, _, q_t, _ = _inputs((6,), 7)
    got = learners.q_learning(jnp.asarray(q_tm1), a_tm1, 0.5, 0.9, q_t)
    np.testing.assert_allclose(
        got, 0.5 + 0.9 * q_t.max(-1) - _take(q_tm1, a_tm1), rtol=RTOL, atol=ATOL
    )


def test_shape_checks_raise():
    q_tm1, a_tm1, r_t, d_t, q_t, a_t = _inputs((5,))
    q = jnp.asarray(q_tm1)
    with pytest.raises(ValueError):
        learners.q_learning(q, a_tm1[:4], r_t, d_t, q_t)
    with pytest.raises(ValueError):
        learners.q_learning(q, a_tm1, r_t[:3], d_t, q_t)
    with pytest.raises(ValueError):
        learners.q_learning(q, a_tm1, r_t, np.ones((5, 1), np.float32), q_t)
    with pytest.raises(ValueError):
        learners.sarsa(q, a_tm1, r_t, d_t, q_t, a_t[:2])
    with pytest.raises(ValueError):
        learners.expected_sarsa(q, a_tm1[None], r_t, d_t, q_t, q_t)
    with pytest.raises(ValueError):
        learners.double_q_learning(q, a_tm1, r_t[:1], d_t, q_t, q_t)
    with pytest.raises(ValueError):
        learners.q_learning(jnp.float32(1.0), 0, 0.0, 0.9, q_t)


# --------------------------------------------------------------------------------------
# Argmax rules.
# --------------------------------------------------------------------------------------


def _tied_values(n=2000, seed=0):
    """Small integers, so most rows have ties (including all-equal rows)."""
    return np.random.default_rng(seed).integers(0, 3, size=(n, A)).astype(np.float32)


def test_argmax_first_matches_numpy_with_ties():
    q = _tied_values()
    q[:5] = 1.0  # all tied -> 0
    got = np.asarray(learners.argmax_first(jnp.asarray(q)))
    assert got.dtype == np.int32
    np.testing.assert_array_equal(got, np.argmax(q, -1))
    q3 = q.reshape(40, 50, A)
    np.testing.assert_array_equal(learners.argmax_first(jnp.asarray(q3)), np.argmax(q3, -1))
    # Continuous values (no ties) and -inf entries.
    qc = np.random.default_rng(1).normal(size=(100, 7)).astype(np.float32)
    qc[::3, 0] = -np.inf
    np.testing.assert_array_equal(learners.argmax_first(jnp.asarray(qc)), np.argmax(qc, -1))


def test_argmax_random_never_picks_a_non_maximiser():
    q = _tied_values(4000, seed=2)
    u = np.random.default_rng(3).random(len(q)).astype(np.float32)
    u[:10] = np.float32(1.0 - 2.0**-24)  # the largest 24-bit uniform
    u[10:20] = 0.0
    got = np.asarray(learners.argmax_random(jnp.asarray(q), jnp.asarray(u)))
    assert np.all(q[np.arange(len(q)), got] == q.max(-1))


@pytest.mark.parametrize(
    "row", [[1.0, 1.0, 0.0, 1.0], [2.0, 2.0, 2.0, 2.0], [0.0, 3.0, -1.0, 3.0], [5.0, 1.0, 1.0, 0.0]]
)
def test_argmax_random_is_uniform_over_ties(row):
    """Chi-square goodness of fit at budget.ALPHA: false-failure rate 1e-6 per row."""
    n = 20_000
    q = np.tile(np.asarray(row, np.float32), (n, 1))
    u = np.random.default_rng(sum(map(int, row))).random(n).astype(np.float32)
    got = np.asarray(learners.argmax_random(jnp.asarray(q), jnp.asarray(u)))
    ties = np.flatnonzero(np.asarray(row) == max(row))
    counts = np.bincount(got, minlength=A)
    assert counts.sum() == counts[ties].sum() == n
    if len(ties) > 1:
        res = stats.chisquare(counts[ties])
        assert res.pvalue > budget.ALPHA, (row, counts)


def test_argmax_random_maps_u_to_the_kth_tie():
    """With ties {0, 1, 3}: u in [0, 1/3) -> 0, [1/3, 2/3) -> 1, [2/3, 1) -> 3."""
    q = jnp.tile(jnp.asarray([1.0, 1.0, 0.0, 1.0]), (6, 1))
    u = jnp.asarray([0.0, 0.33, 0.34, 0.66, 0.67, 0.999])
    np.testing.assert_array_equal(learners.argmax_random(q, u), [0, 0, 1, 1, 3, 3])


# --------------------------------------------------------------------------------------
# Epsilon-greedy.
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("epsilon", [0.0, 0.1, 0.5, 1.0])
def test_epsilon_greedy_probs_scalar_epsilon(epsilon):
    q = _tied_values(500, seed=4)
    probs = np.asarray(learners.epsilon_greedy_probs(jnp.asarray(q), epsilon))
    expected = np.full(q.shape, epsilon / A)
    expected[np.arange(len(q)), np.argmax(q, -1)] += 1.0 - epsilon
    assert probs.shape == q.shape
    np.testing.assert_allclose(probs.sum(-1), 1.0, rtol=0, atol=1e-6)
    np.testing.assert_allclose(probs, expected, rtol=0, atol=1e-6)


def test_epsilon_greedy_probs_batched_epsilon():
    rng = np.random.default_rng(5)
    q = rng.normal(size=(3, 8, 5)).astype(np.float32)
    eps = rng.random((3, 8)).astype(np.float32)
    probs = np.asarray(learners.epsilon_greedy_probs(jnp.asarray(q), jnp.asarray(eps)))
    expected = np.repeat(eps[..., None] / 5, 5, axis=-1)
    greedy = np.argmax(q, -1)
    np.put_along_axis(
        expected, greedy[..., None], _take(expected, greedy)[..., None] + 1 - eps[..., None], -1
    )
    np.testing.assert_allclose(probs.sum(-1), 1.0, rtol=0, atol=1e-6)
    np.testing.assert_allclose(probs, expected, rtol=0, atol=1e-6)
    assert np.all(probs >= 0)
