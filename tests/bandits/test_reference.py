"""Each bandit learner against a one-agent NumPy implementation written from the book
(Sutton & Barto, chapter 2), with NumPy's own random numbers: the distributions of the
per-run mean reward and fraction of optimal actions over windows of steps must agree.

False-failure rate: per learner configuration, ``m = 7`` Welch statistics of independent
samples (384 jaxgrid runs against 256 NumPy runs; 192 against 192 for the two gradient
settings), each checked at ``|z| < norm.isf(ALPHA / (2 m)) = 5.26`` (Bonferroni,
``ALPHA = 1e-6`` per configuration under normal tails). Welch's degrees of freedom are at
least ``min(n) - 1`` (255, 191), where the t tail at 5.26 is 2.2 (2.7) times the normal's:
each configuration fails falsely with probability at most 2.2e-6 (2.7e-6), the 6
configurations at most 1.4e-5 (tests/README.md).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from jaxgrid import bandits
from tests.budget import ALPHA, welch_z

T = 100
WINDOWS = ((0, 10), (10, 30), (30, 100))


def numpy_agent(learner: str, hp: dict, run: int, mean: float, rng_seed: int) -> tuple:
    """One run: a fresh 10-armed instance, T steps; returns (rewards, optimal, actions)."""
    rng = np.random.default_rng([rng_seed, run])
    k = 10
    q_star = rng.normal(mean, 1.0, k)
    best = q_star.max()
    q, n, h = np.full(k, float(hp.get("q0", 0.0))), np.zeros(k), np.zeros(k)
    rbar = 0.0
    rewards, optimal, actions = np.empty(T), np.empty(T, bool), np.empty(T, int)
    for t in range(T):
        if learner == "gradient":
            pi = np.exp(h - h.max())
            pi /= pi.sum()
            a = rng.choice(k, p=pi)
        elif learner == "ucb" and (n == 0).any():
            a = rng.choice(np.flatnonzero(n == 0))
        elif learner == "ucb":
            bound = q + hp["c"] * np.sqrt(np.log(t + 1) / n)
            a = rng.choice(np.flatnonzero(bound == bound.max()))
        elif rng.random() < hp["epsilon"]:
            a = rng.integers(k)
        else:
            a = rng.choice(np.flatnonzero(q == q.max()))
        r = rng.normal(q_star[a], 1.0)
        if learner == "gradient":
            rbar += (r - rbar) / (t + 1)  # the mean including R_t
            baseline = rbar if hp["baseline"] == "including" else 0.0
            h += hp["alpha"] * (r - baseline) * ((np.arange(k) == a) - pi)
        else:
            n[a] += 1
            step = 1.0 / n[a] if hp.get("alpha", "1/N") == "1/N" else hp["alpha"]
            q[a] += step * (r - q[a])
        rewards[t], optimal[t], actions[t] = r, q_star[a] == best, a
    return rewards, optimal, actions


def statistics(rewards: np.ndarray, optimal: np.ndarray, actions: np.ndarray) -> list:
    """Per-run samples: mean reward and fraction optimal over each window, and the
    fraction of the last 50 steps on the run's most frequent arm there (stickiness)."""
    out = []
    for lo, hi in WINDOWS:
        out.append(rewards[:, lo:hi].mean(-1))
        out.append(optimal[:, lo:hi].mean(-1))
    last = actions[:, 50:]
    out.append(np.array([np.bincount(row, minlength=10).max() / row.size for row in last]))
    return out


CASES = [
    ("epsilon_greedy", {"epsilon": 0.1}, 0.0),
    ("epsilon_greedy", {"epsilon": 0.0}, 0.0),
    ("epsilon_greedy", {"epsilon": 0.0, "alpha": 0.1, "q0": 5.0}, 0.0),
    ("ucb", {"c": 2.0}, 0.0),
]


def _check(ours: list, ref: list) -> None:
    m = len(ours)
    z_max = stats.norm.isf(ALPHA / (2 * m))
    zs = []
    for a, b in zip(ours, ref, strict=True):
        if np.ptp(a) == 0 and np.ptp(b) == 0:  # a constant: UCB's first 10 steps
            assert a[0] == b[0]
        else:
            zs.append(welch_z(a, b))
    assert max(map(abs, zs)) < z_max, np.round(zs, 2)


def _reference(learner: str, hp: dict, mean: float, n: int) -> list:
    runs = [numpy_agent(learner, hp, i, mean, 12345) for i in range(n)]
    return statistics(*(np.stack(x) for x in zip(*runs, strict=True)))


@pytest.mark.parametrize("learner, hp, mean", CASES, ids=lambda c: str(c))
def test_value_learners_agree_with_numpy(learner, hp, mean):
    res = bandits.run(learner, n_runs=384, n_steps=T, seed=11, **hp)
    r = res.records
    _check(statistics(r["reward"], r["optimal"], r["action"]),
           _reference(learner, hp, mean, 256))


def test_gradient_bandit_agrees_with_numpy():
    """Figure 2.5's testbed (q* near +4), with and without the baseline."""
    res = bandits.run("gradient", testbed=bandits.Testbed(mean=4.0), alpha=0.1,
                      baseline=["including", "none"], n_runs=192, n_steps=T, seed=11)
    for baseline in ("including", "none"):
        r = res.sel(baseline=baseline).records
        hp = {"alpha": 0.1, "baseline": baseline}
        _check(statistics(r["reward"], r["optimal"], r["action"]),
               _reference("gradient", hp, 4.0, 192))
    # the preferences of every run still sum to 0 after T steps
    np.testing.assert_allclose(res.records["values"].sum(-1), 0.0, atol=1e-4)
