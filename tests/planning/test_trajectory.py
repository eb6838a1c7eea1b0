"""Trajectory sampling (Figure 8.8): the compiled expected updates against a one-agent NumPy
loop on the same task and random words (the greedy policies at every checkpoint equal),
the exact start values against a direct linear solve, the seed contract and validation."""

from __future__ import annotations

import numpy as np
import pytest

from jaxgrid import rng
from jaxgrid.planning import trajectory as tr

S, B, U, EVERY = 12, 3, 240, 40


def numpy_policies(seed: int, run: int, distribution: str, B: int = B
                   ) -> tuple[np.ndarray, ...]:
    """The book's expected updates, one loop per update, float32 (the same draws)."""
    key = rng.lane_keys(seed, np.asarray([run]))[0]
    nxt, rew = (np.asarray(a) for a in tr.task(key[0], key[1], S, B))
    t = np.arange(U, dtype=np.uint32)
    k0, k1 = np.full(U, key[0]), np.full(U, key[1])
    a0, a1 = (np.asarray(rng.uniform24(w)) for w in rng.random_words(k0, k1, t, rng.AGENT))
    e0, e1 = (np.asarray(rng.uniform24(w)) for w in rng.random_words(k0, k1, t, rng.ENV))
    q = np.zeros((S, 2), np.float32)
    s, out = 0, []
    for k in range(U):
        if distribution == "uniform":
            s, a = divmod(k % (S * 2), 2)
        elif a0[k] < np.float32(0.1):
            a = min(int(a1[k] * np.float32(2)), 1)
        else:
            ties = np.flatnonzero(q[s] == q[s].max())
            a = int(ties[min(int(a1[k] * np.float32(len(ties))), len(ties) - 1)])
        q[s, a] = np.float32(0.9) * np.mean(rew[s, a] + q[nxt[s, a]].max(axis=1),
                                            dtype=np.float32)
        if distribution == "on_policy":
            branch = min(int(e1[k] * np.float32(B)), B - 1)
            s = 0 if e0[k] < np.float32(0.1) else int(nxt[s, a, branch])
        if (k + 1) % EVERY == 0:
            out.append(q.argmax(axis=1))
    return nxt, rew, np.asarray(out)


@pytest.mark.parametrize("distribution", tr.DISTRIBUTIONS)
@pytest.mark.parametrize("B", [1, B])  # b = 1: the deterministic path; b > 1: the bounds
def test_matches_numpy_and_exact_values(distribution, B):
    res = tr.run(distribution, n_states=S, branches=B, n_updates=U, eval_every=EVERY,
                 n_runs=2, seed=4)
    np.testing.assert_array_equal(res["updates"], np.arange(EVERY, U + 1, EVERY))
    for i in range(2):
        nxt, rew, policies = numpy_policies(4, i, distribution, B)
        # the greedy policies' exact start values: v = (I - P_pi)^-1 r_pi over the S states
        # (the terminal state's value is 0), solved directly here
        want = []
        for pi in policies:
            P = np.zeros((S, S))
            for b in range(B):
                np.add.at(P, (np.arange(S), nxt[np.arange(S), pi, b]), 0.9 / B)
            r = 0.9 * rew[np.arange(S), pi].astype(np.float64).mean(axis=1)
            want.append(np.linalg.solve(np.eye(S) - P, r)[0])
        # within run's tol = 1e-10 of the exact values
        np.testing.assert_allclose(res["start_value"][i], want, rtol=0, atol=1.5e-10)
    later = tr.run(distribution, n_states=S, branches=B, n_updates=U, eval_every=EVERY,
                   n_runs=1, seed=4, first_run=1)
    np.testing.assert_array_equal(later["start_value"][0], res["start_value"][1])


def test_bad_arguments():
    with pytest.raises(ValueError, match=r"unknown distribution .on-policy.*on_policy"):
        tr.run("on-policy")
    with pytest.raises(ValueError, match=r"eval_every must divide n_updates = 100, got 30"):
        tr.run("uniform", n_updates=100, eval_every=30)
    with pytest.raises(ValueError, match=r"branches must be a positive integer, got 0"):
        tr.run("uniform", branches=0)
    with pytest.raises(ValueError, match=r"termination"):
        tr.run("uniform", termination=0.0)
    with pytest.raises(ValueError, match=r"tol must be in \(0, inf\), got 0"):
        tr.run("uniform", tol=0)


def test_start_values_within_tol_on_a_larger_task():
    """The bounds on a 300-state task with 10 branches (few sweeps) and the deterministic
    path with 1 branch, against a dense linear solve, at two tolerances."""
    key = rng.lane_keys(9, np.asarray([0]))[0]
    gen = np.random.default_rng(3)
    for b in (1, 10):
        nxt, rew = (np.asarray(a) for a in tr.task(key[0], key[1], 300, b))
        policies = gen.integers(0, 2, size=(4, 300))
        want = []
        for pi in policies:
            P = np.zeros((300, 300))
            for i in range(b):
                np.add.at(P, (np.arange(300), nxt[np.arange(300), pi, i]), 0.9 / b)
            r = 0.9 * rew[np.arange(300), pi].astype(np.float64).mean(axis=1)
            want.append(np.linalg.solve(np.eye(300) - P, r)[0])
        for tol in (1e-4, 1e-11):
            got = tr.start_values(nxt, rew, policies, 0.1, tol)
            assert np.abs(got - want).max() <= tol * (1 + 1e-6), (b, tol)
