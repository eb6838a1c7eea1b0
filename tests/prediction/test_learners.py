"""Every value learner against a one-agent NumPy reference of the book's algorithm, on the
very episodes the library played (to float32 precision) and, for TD(0), Monte Carlo,
n-step TD and TD(lambda), statistically on independent episodes; and the exact special
cases between the learners (bit for bit where the arithmetic is the same)."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from scipy import stats as sst

import jaxgrid
from tests.budget import ALPHA as ALPHA_FAIL
from tests.prediction import reference as ref

SEED, RUNS, EPISODES, ALPHA, V0 = 3, 200, 20, 0.1, 0.5
S = 7  # the 5-state walk and its two ends
ALL = list(range(S))
CHECKED = 6  # runs compared with the reference on the library's own episodes
TOL = 2e-5  # float32 tables against float64 references over 20 episodes


@functools.cache
def run(learner: str, **kw):
    kw = {k: list(v) if isinstance(v, tuple) else v for k, v in kw.items()}
    return jaxgrid.predict("random_walk", learner, v_init=V0, n_episodes=EPISODES,
                           n_runs=RUNS, seed=SEED, states=ALL, **kw)


@functools.cache
def episodes(run_index: int, p_left: float = 0.5) -> list:
    return ref.library_walk(SEED, run_index, EPISODES, p_left=p_left)


def check_runs(named: np.ndarray, reference) -> None:
    """``named[run, episode, state]`` of the first runs against ``reference(episodes)``."""
    for i in range(CHECKED):
        want = reference(episodes(i))
        np.testing.assert_allclose(named[i, 1:], want, atol=TOL, rtol=0,
                                   err_msg=f"run {i}")
        np.testing.assert_array_equal(named[i, 0, 1:-1], np.float32(V0))


@pytest.mark.parametrize("gi,gamma", [(0, 1.0), (1, 0.9)])
def test_td0_and_nstep_match_the_reference(gi, gamma):
    td = run("td0", alpha=ALPHA, gamma=(1.0, 0.9))
    check_runs(td.named[gi], lambda e: ref.td0(e, S, ALPHA, gamma, V0))
    ns = run("nstep", alpha=ALPHA, gamma=(1.0, 0.9), n=(1, 3, 1000))
    for j, n in enumerate((1, 3, 1000)):
        check_runs(ns.named[gi, j], lambda e, n=n: ref.nstep(e, S, ALPHA, gamma, V0, n))


@pytest.mark.parametrize("trace", ["accumulating", "replacing", "dutch"])
def test_td_lambda_matches_the_reference(trace):
    r = run("td_lambda", alpha=ALPHA, lam=(0.0, 0.8), trace=("accumulating", "replacing",
                                                              "dutch"))
    j = ["accumulating", "replacing", "dutch"].index(trace)
    for i, lam in enumerate((0.0, 0.8)):
        check_runs(r.named[i, j], lambda e, lam=lam: ref.td_lambda(e, S, ALPHA, 1.0, V0, lam,
                                                                   trace))


def test_monte_carlo_matches_the_reference():
    r = run("mc", alpha=ALPHA, visits=("every", "first"))
    check_runs(r.named[0], lambda e: ref.mc(e, S, ALPHA, 1.0, V0))
    check_runs(r.named[1], lambda e: ref.mc(e, S, ALPHA, 1.0, V0, first_visit=True))


def test_lambda_return_algorithms_match_the_reference():
    off = run("offline_lambda_return", alpha=ALPHA, lam=(0.5, 1.0))
    check_runs(off.named[0], lambda e: ref.offline_lambda(e, S, ALPHA, 1.0, V0, 0.5))
    # true online TD(lambda) equals the online lambda-return algorithm at the end of
    # every episode (section 12.5), here to float32 precision
    on = run("true_online_td_lambda", alpha=ALPHA, lam=(0.5, 0.9))
    for i, lam in enumerate((0.5, 0.9)):
        check_runs(on.named[i], lambda e, lam=lam: ref.online_lambda(e, S, ALPHA, 1.0, V0,
                                                                     lam))


def test_off_policy_monte_carlo_matches_the_reference():
    behaviour = np.tile([0.7, 0.3], (S, 1))
    r = jaxgrid.predict("random_walk", "mc_importance_sampling", policy=behaviour,
                        target_policy="uniform", sampling=["ordinary", "weighted"],
                        v_init=V0, n_episodes=EPISODES, n_runs=RUNS, seed=SEED, states=ALL)
    for j, weighted in enumerate((False, True)):
        for i in range(CHECKED):
            want = ref.off_policy_mc(episodes(i, 0.7), S, 1.0, V0, 0.5 / 0.3, 0.5 / 0.7,
                                     weighted)
            np.testing.assert_allclose(r.named[j, i, 1:], want, rtol=1e-5, atol=TOL)
    np.testing.assert_allclose(r.v_true[0, 1:-1], np.arange(1, 6) / 6)  # v of the target
    first = jaxgrid.predict("random_walk", "mc_importance_sampling", policy=behaviour,
                            target_policy="uniform", sampling=["ordinary", "weighted"],
                            visits="first", v_init=V0, n_episodes=EPISODES, n_runs=RUNS,
                            seed=SEED, states=ALL)
    for j, weighted in enumerate((False, True)):
        for i in range(CHECKED):
            want = ref.off_policy_mc(episodes(i, 0.7), S, 1.0, V0, 0.5 / 0.3, 0.5 / 0.7,
                                     weighted, first_visit=True)
            np.testing.assert_allclose(first.named[j, i, 1:], want, rtol=1e-5, atol=TOL)


def test_exact_special_cases():
    td = run("td0", alpha=ALPHA, gamma=(1.0, 0.9))
    ns = run("nstep", alpha=ALPHA, gamma=(1.0, 0.9), n=(1, 3, 1000))
    np.testing.assert_array_equal(ns.named[:, 0], td.named)  # n = 1 is TD(0), bitwise
    mc = run("mc", alpha=ALPHA, visits=("every", "first")).isel(visits=0)
    # n >= T is Monte Carlo, and so is the offline lambda-return with lambda = 1 (the same
    # updates; Monte Carlo makes them online, as the rewards arrive: float32 rounding)
    np.testing.assert_allclose(ns.named[0, 2], mc.named, atol=2e-6, rtol=0)
    lam = run("td_lambda", alpha=ALPHA, lam=(0.0, 0.8), trace=("accumulating", "replacing",
                                                                "dutch"))
    for j in range(3):  # lambda = 0 is TD(0) with every trace
        np.testing.assert_array_equal(lam.named[0, j], td.named[0])
    off = run("offline_lambda_return", alpha=ALPHA, lam=(0.5, 1.0))
    np.testing.assert_allclose(off.named[1], mc.named, atol=2e-6, rtol=0)
    np.testing.assert_array_equal(off.named[1], ns.named[0, 2])  # bitwise: one arithmetic
    np.testing.assert_array_equal(ns.rms[:, 0], td.rms)


# --- statistical agreement on independent episodes --------------------------------------
# 4 learners x 3 episodes, Welch's t against 400 NumPy runs below the two-sided 1e-6
# critical value of t with 199 degrees of freedom (5.05; Welch's degrees of freedom are at
# least 199 here, and fewer make the tails heavier): 1e-6 each, false-failure rate
# <= 1.2e-5 (tests/README.md).
Z_MAX = float(sst.t.isf(ALPHA_FAIL / 2, RUNS - 1))
CASES = {
    "td0": ({"alpha": ALPHA, "gamma": (1.0, 0.9)}, lambda e: ref.td0(e, S, ALPHA, 1.0, V0)),
    "mc": ({"alpha": ALPHA, "visits": ("every", "first")},
           lambda e: ref.mc(e, S, ALPHA, 1.0, V0)),
    "nstep": ({"alpha": ALPHA, "gamma": (1.0, 0.9), "n": (1, 3, 1000)},
              lambda e: ref.nstep(e, S, ALPHA, 1.0, V0, 3)),
    "td_lambda": ({"alpha": ALPHA, "lam": (0.0, 0.8),
                   "trace": ("accumulating", "replacing", "dutch")},
                  lambda e: ref.td_lambda(e, S, ALPHA, 1.0, V0, 0.8, "accumulating")),
}
PICK = {"td0": (0,), "mc": (0,), "nstep": (0, 1), "td_lambda": (1, 0)}


@pytest.mark.parametrize("learner", list(CASES))
def test_agrees_with_independent_numpy_runs(learner):
    kw, reference = CASES[learner]
    r = run(learner, **kw)
    rms = r.rms[PICK[learner]]
    gen = np.random.default_rng(20251225)
    v_true = np.arange(S) / (S - 1.0)
    w = np.r_[0, np.ones(5), 0] / 5
    numpy_rms = np.asarray([ref.rms(reference(ref.numpy_walk(gen, EPISODES)), v_true, w)
                            for _ in range(400)])
    for e in (5, 10, EPISODES):  # (after one episode the error hardly varies)
        res = sst.ttest_ind(rms[:, e], numpy_rms[:, e - 1], equal_var=False)
        assert abs(res.statistic) < Z_MAX, (learner, e, res)
