"""Blackjack (Sutton & Barto 2018, Example 5.1): the exact model against an independent
exact computation and the book's numbers, and the sampled step, deal and episodes against
the model.

False-failure rates (fixed keys; each family at ``budget.ALPHA`` = 1e-6): the sampled
step, 3 families (tests/test_envs.py's check); the two start distributions, 1 chi-square
each; the episodes, 1 chi-square. 6e-6 in all.
"""

from __future__ import annotations

from fractions import Fraction
from functools import cache

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

import jaxgrid
from jaxgrid.envs import Blackjack
from jaxgrid.envs import blackjack as bj
from jaxgrid.rng import uniform24
from jaxgrid.solvers import policy_evaluation, value_iteration
from tests import budget
from tests.test_envs import _check_sampled_against_model

ENV = Blackjack("example_5_4")


def _q(card: int) -> Fraction:
    return Fraction(4, 13) if card == 10 else Fraction(1, 13)


@cache
def _dealer(total: int, soft: bool) -> tuple[tuple[int, Fraction], ...]:
    """The dealer's final value (22 = bust) from a value ``total`` (soft: an ace counted
    11), in exact fractions: a second statement of the rules, by values rather than hard
    sums."""
    if total > 21 and soft:
        total, soft = total - 10, False
    if total >= 17:
        return ((min(total, 22), Fraction(1)),)
    acc: dict[int, Fraction] = {}
    for c in range(1, 11):
        t, s = total + c, soft
        if c == 1 and total + 11 <= 21:
            t, s = total + 11, True
        for v, p in _dealer(t, s):
            acc[v] = acc.get(v, Fraction(0)) + _q(c) * p
    return tuple(sorted(acc.items()))


@cache
def _stick20(total: int, soft: bool, dealer: int) -> Fraction:
    """Exact expected return of Example 5.1's policy (stick on 20 and 21)."""
    if total > 21 and soft:
        total, soft = total - 10, False
    if total > 21:
        return Fraction(-1)
    if total >= 20:
        up = (11, True) if dealer == 1 else (dealer, False)
        return sum((p * (1 if v > 21 or v < total else 0 if v == total else -1)
                    for v, p in _dealer(*up)), Fraction(0))
    return sum((_q(c) * _stick20(total + c, soft, dealer) for c in range(1, 11)), Fraction(0))


def _model_and_policy():
    m = ENV.model()
    return m, ENV.stick_policy(20)


def test_example_5_4_value_of_the_target_policy():
    """V^pi of (13, usable ace, dealer 2) under "stick on 20 and 21": the model's value
    equals an exact rational computation, -0.27720 to 5 decimals. The book's -0.27726 is
    the mean of 10^8 sampled episodes; it lies within 1 standard error of that mean (the
    sd of a return computed exactly from the model's outcome probabilities)."""
    m, pi = _model_and_policy()
    V = policy_evaluation(m.P, m.R, m.terminal, pi, 1.0)
    exact = _stick20(13, True, 2)
    assert abs(V[bj.EXAMPLE_5_4] - float(exact)) < 1e-12
    assert round(float(V[bj.EXAMPLE_5_4]), 5) == -0.27720
    assert m.start_value(V) == V[bj.EXAMPLE_5_4]
    # P(draw) by the same solve with the one-step draw probability as the reward
    p_draw = policy_evaluation(m.P, m.P[..., bj.DRAW], m.terminal, pi, 1.0)[bj.EXAMPLE_5_4]
    sd = np.sqrt(1.0 - p_draw - V[bj.EXAMPLE_5_4] ** 2)  # returns are -1, 0 or +1
    assert abs(-0.27726 - V[bj.EXAMPLE_5_4]) < sd / np.sqrt(1e8)


def test_optimal_policy_matches_figure_5_2():
    """value_iteration (gamma = 1; the game is acyclic) against the cells of Figure 5.2.

    No usable ace: stick on 17 or more against every card, on 13-16 against 2-6, on 12
    against 4-6; hit otherwise. Usable ace: stick on 19 or more, on 18 against 2-8, hit
    18 against 9 and 10, and hit 17 or less. Soft 18 against an ace (the exact optimum
    hits) is left out: the book's figure has a notch in that column that it notes is
    not in Thorp's basic strategy."""
    m = ENV.model()
    V, _, pol = value_iteration(m.P, m.R, m.terminal, 1.0)

    def act(total, dealer, usable):
        return "SH"[pol[bj.state_index(total, dealer, usable)]]

    for d in range(1, 11):
        for total in range(17, 22):
            assert act(total, d, False) == "S", (total, d)
        for total in range(13, 17):
            assert act(total, d, False) == ("S" if 2 <= d <= 6 else "H"), (total, d)
        assert act(12, d, False) == ("S" if 4 <= d <= 6 else "H"), (12, d)
        for total in (19, 20, 21):
            assert act(total, d, True) == "S", (total, d)
        for total in range(12, 18):
            assert act(total, d, True) == "H", (total, d)
    assert [act(18, d, True) for d in range(2, 11)] == ["S"] * 7 + ["H"] * 2
    grid = bj.decision_grid(pol)  # [usable, sum - 12, dealer - 1], the figure's panels
    assert grid[0, 0].tolist() == [1, 1, 1, 0, 0, 0, 1, 1, 1, 1]  # hard 12: hit vs A, 2, 3
    assert grid[1, 6].tolist() == [1, 0, 0, 0, 0, 0, 0, 0, 1, 1]  # soft 18
    # the optimum is at least as good as the target policy everywhere
    Vpi = policy_evaluation(m.P, m.R, m.terminal, ENV.stick_policy(20), 1.0)
    assert np.all(V - Vpi >= -1e-12)


def test_model_structure():
    m = ENV.model()
    np.testing.assert_allclose(m.P.sum(-1), 1.0, rtol=0, atol=1e-12)
    assert m.terminal.tolist() == [False] * 210 + [True] * 3
    # a natural wins unless the dealer has one: 1 - 4/13 against an ace, 1 - 1/13 against a 10
    np.testing.assert_allclose(m.R[bj.NATURAL:bj.NATURAL + 10, 0],
                               [9 / 13] + [1.0] * 8 + [12 / 13], atol=1e-15)
    # a hit never busts a soft hand and always busts a hard 21
    soft = [bj.state_index(t, d, True) for t in range(12, 22) for d in range(1, 11)]
    assert np.all(m.P[soft, bj.HIT, bj.LOSE] == 0)
    np.testing.assert_allclose(m.P[bj.state_index(21, 5, False), bj.HIT, bj.LOSE], 1.0)
    # the dealer's play resolved exactly equals the second statement of the rules
    for d in range(1, 11):
        up = (11, True) if d == 1 else (d, False)
        ref = dict(_dealer(*up))
        got = bj.dealer_final(d, d == 1)
        np.testing.assert_allclose(got, [float(ref.get(v, 0)) for v in range(17, 23)],
                                   atol=1e-15)
    # the unrolled dealer covers the longest dealer hand, the deal the longest deal
    assert max(bj.dealer_draws_needed(d, d == 1) for d in range(1, 11)) == bj.DEALER_DRAWS
    deal = Blackjack().start_distribution()
    np.testing.assert_allclose(deal.sum(), 1.0, atol=1e-14)
    np.testing.assert_allclose(deal[bj.NATURAL:bj.LOSE].sum(), 2 * (1 / 13) * (4 / 13))
    assert np.all(deal[:bj.LOSE] > 0) and np.all(deal[bj.LOSE:] == 0)


def test_sampled_step_matches_model(sample_step):
    """Every state and action, 4000 draws each (3 families at ALPHA: tests/test_envs.py)."""
    m = ENV.model()
    s, a = np.meshgrid(np.arange(bj.N_STATES), np.arange(2), indexing="ij")
    n = 4000
    smallest = m.P[m.P > 0].min()
    assert n * smallest >= 5, "too few draws for the chi-square approximation"
    _check_sampled_against_model(sample_step, ENV, None, s.ravel(), a.ravel(), n,
                                 jax.random.PRNGKey(51))


#: Starts per draw, one compiled shape for ``initial_state`` (the sampler's chunk).
N_STARTS = 1 << 19
_INITIAL: dict = {}


def _draw_starts(env: Blackjack, key: jax.Array) -> np.ndarray:
    """``N_STARTS`` start states of ``env`` from its ``initial_state`` (compiled once per
    start rule)."""
    if env not in _INITIAL:
        _INITIAL[env] = jax.jit(env.initial_state)
    bits = jax.random.bits(key, (env.n_start_uniforms, N_STARTS), jnp.uint32)
    u = tuple(uniform24(bits[j]) for j in range(env.n_start_uniforms))
    return np.asarray(_INITIAL[env](u, env.default_params()))


@pytest.mark.parametrize("start", ["deal", "uniform"])
def test_start_states_match_the_start_distribution(start):
    """Chi-square of 2^19 drawn starts against ``start_distribution`` (ALPHA each)."""
    env = Blackjack(start)
    s0 = _draw_starts(env, jax.random.PRNGKey(5))
    probs = env.start_distribution()
    support = probs > 0
    counts = np.bincount(s0, minlength=bj.N_STATES)
    assert not counts[~support].any()
    expected = N_STARTS * probs[support]
    assert expected.min() >= 5
    chi2 = float(np.sum((counts[support] - expected) ** 2 / expected))
    assert chi2 < stats.chi2.isf(budget.ALPHA, int(support.sum()) - 1)


def test_episodes_of_the_target_policy_match_the_model(sample_step):
    """2^19 dealt episodes of "stick on 20 and 21", step by sampled step: every one ends
    within 10 steps (at most nine hits, from soft 12, and the stick), and the frequencies
    of win, draw and lose match the model's absorption probabilities from the deal
    (chi-square, df 2, at ALPHA)."""
    deal = Blackjack()
    m = deal.model()
    pi = deal.stick_policy(20)
    s = _draw_starts(deal, jax.random.PRNGKey(8))
    ret, done = np.zeros(len(s)), np.zeros(len(s), bool)
    for t, key in enumerate(jax.random.split(jax.random.PRNGKey(9), 10)):
        # the transitions do not depend on the start rule: ENV's compiled step serves
        s2, _, r, term = sample_step(ENV, None, s, pi.argmax(1)[s], key)
        ret += np.where(done, 0.0, r)
        assert np.all(np.where(done, s2 == s, True)), t  # terminal states absorb
        s, done = s2, done | term
    assert bool(np.all(done))
    counts = np.array([np.sum(ret == r) for r in (-1.0, 0.0, 1.0)])
    assert counts.sum() == len(s)
    probs = [m.start_value(policy_evaluation(m.P, m.P[..., t], m.terminal, pi, 1.0))
             for t in (bj.LOSE, bj.DRAW, bj.WIN)]
    np.testing.assert_allclose(sum(probs), 1.0, atol=1e-12)
    expected = len(s) * np.asarray(probs)
    chi2 = float(np.sum((counts - expected) ** 2 / expected))
    assert chi2 < stats.chi2.isf(budget.ALPHA, 2), (counts / len(s), probs)


def test_trains_and_is_registered():
    env = jaxgrid.make("blackjack", start="uniform")
    assert env == Blackjack("uniform")
    assert jaxgrid.envs.env_from_config({"env_name": "blackjack",
                                         "env_args": env.init_args()}) == env
    result = jaxgrid.train(env, epsilon=0.1, alpha=0.1, gamma=1.0, n_episodes=20,
                           max_steps=12, n_seeds=4)
    returns = np.asarray(result.returns)
    assert set(np.unique(returns)) <= {-1.0, 0.0, 1.0}
    assert np.all(np.asarray(result.lengths) >= 1)


def test_bad_input_fails_fast():
    with pytest.raises(ValueError, match="unknown start 'exploring'.*'uniform'"):
        Blackjack("exploring")
    with pytest.raises(ValueError, match="threshold must be an integer in 12..22, got 23"):
        ENV.stick_policy(23)
    with pytest.raises(ValueError, match="player_sum must be in 12..21"):
        bj.state_index(11, 2, False)
    with pytest.raises(ValueError, match="x must have a last axis of 213 states"):
        bj.decision_grid(np.zeros(200))
