"""Trajectory sampling (Figure 8.8): the compiled expected updates against a one-agent NumPy
loop on the same task and random words (the greedy policies at every checkpoint equal),
the exact start values against a direct linear solve, the seed contract and validation."""

from __future__ import annotations

import numpy as np
import pytest

from jaxgrid import rng
from jaxgrid.planning import trajectory as tr

S, B, U, EVERY = 12, 3, 240, 40


def numpy_policies(seed: int, run: int, distribution: str) -> tuple[np.ndarray, ...]:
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
def test_matches_numpy_and_exact_values(distribution):
    res = tr.run(distribution, n_states=S, branches=B, n_updates=U, eval_every=EVERY,
                 n_runs=2, seed=4)
    np.testing.assert_array_equal(res["updates"], np.arange(EVERY, U + 1, EVERY))
    for i in range(2):
        nxt, rew, policies = numpy_policies(4, i, distribution)
        # the greedy policies' exact start values: v = (I - P_pi)^-1 r_pi over the S states
        # (the terminal state's value is 0), solved directly here
        want = []
        for pi in policies:
            P = np.zeros((S, S))
            for b in range(B):
                np.add.at(P, (np.arange(S), nxt[np.arange(S), pi, b]), 0.9 / B)
            r = 0.9 * rew[np.arange(S), pi].astype(np.float64).mean(axis=1)
            want.append(np.linalg.solve(np.eye(S) - P, r)[0])
        np.testing.assert_allclose(res["start_value"][i], want, rtol=1e-9, atol=1e-12)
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
