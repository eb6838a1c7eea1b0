"""Batch updating (section 6.3): batch TD(0) and batch Monte Carlo against the book's loop
over every stored transition, on the episodes the library played, and against their
closed-form limits (certainty equivalence; the mean of the returns)."""

from __future__ import annotations

import functools

import numpy as np
import pytest

import jaxgrid
from tests.prediction import reference as ref

SEED, EPISODES, V0, S = 5, 10, 0.5, 7
RUNS = 4  # runs checked against the reference (a Python loop: slow)


@functools.cache
def episodes(run_index: int) -> list:
    return ref.library_walk(SEED, run_index, EPISODES)


@functools.cache
def run(learner: str, **kw):
    return jaxgrid.predict("random_walk", learner, v_init=V0, n_episodes=EPISODES,
                           n_runs=RUNS, seed=SEED, states=list(range(S)), **kw)


@pytest.mark.parametrize("method", ["td", "mc"])
def test_batch_updating_matches_the_books_loop(method):
    alpha, tol = 0.01, 1e-4
    res = run(f"batch_{'td0' if method == 'td' else 'mc'}", batch="sweeps", alpha=alpha,
              tolerance=tol)
    for i in range(RUNS):
        want = ref.batch(episodes(i), S, alpha, 1.0, V0, method, tol, 100_000)
        # the stopping rule may fall one sweep apart in float32 and float64: one sweep
        # changes the values by less than the tolerance in sum
        np.testing.assert_allclose(res.named[i, 1:], want, atol=2 * tol, rtol=0,
                                   err_msg=f"run {i}")


@pytest.mark.parametrize("batch,atol", [("limit", 2e-6), ("sweeps", 5e-5)])
def test_batch_limits_are_certainty_equivalence_and_the_mean_return(batch, atol):
    # "limit" solves for them (float32 rounding); "sweeps" is swept as far as float32 goes
    # (the tolerance below its noise: every lane stops at max_sweeps) and stalls where
    # alpha * increment is below half an ulp, up to ~1e-5 off on TD's slowest modes
    kw = dict(batch=batch, alpha=0.02, tolerance=1e-12, max_sweeps=20_000)
    td, mc = run("batch_td0", **kw), run("batch_mc", **kw)
    for i in range(RUNS):
        for k in (1, 4, EPISODES):
            eps = episodes(i)[:k]
            np.testing.assert_allclose(td.named[i, k], ref.certainty_equivalence(eps, S, 1.0, V0),
                                       atol=atol, err_msg=f"run {i}, {k} episodes")
            np.testing.assert_allclose(mc.named[i, k], ref.mean_returns(eps, S, 1.0, V0),
                                       atol=atol, err_msg=f"run {i}, {k} episodes")


def test_batch_td_beats_batch_mc_on_the_walk():
    # Figure 6.2's finding, at 200 runs: the mean RMS of batch TD below batch MC's by 0.01
    # at 50 and 100 episodes. Measured gaps 0.0232 and 0.0199, paired standard errors
    # 0.0025 and 0.0020: a false failure needs a 5-sd deviation (<= 3.6e-7 each, 1e-6 in
    # all; tests/README.md).
    kw = dict(alpha=0.001, v_init=V0, n_episodes=100, n_runs=200, seed=62)
    td = jaxgrid.predict("random_walk", "batch_td0", **kw)
    mc = jaxgrid.predict("random_walk", "batch_mc", **kw)
    for e in (50, 100):
        assert td.rms[:, e].mean() < mc.rms[:, e].mean() - 0.01, e


def test_batch_runs_are_independent_of_their_neighbours():
    kw = dict(alpha=0.001, v_init=V0, n_episodes=6, seed=9)
    big = jaxgrid.predict("random_walk", "batch_td0", n_runs=130, **kw)
    small = jaxgrid.predict("random_walk", "batch_td0", n_runs=2, first_run=70, **kw)
    np.testing.assert_array_equal(small.rms, big.rms[70:72])
    np.testing.assert_array_equal(small.values, big.values[70:72])


@pytest.mark.parametrize("kw,message", [
    (dict(tolerance=0.0), "tolerance must be in (0, inf], got 0"),
    (dict(max_sweeps=0), "max_sweeps must be"),
    (dict(batch="exact"), "unknown batch 'exact'"),
])
def test_bad_batch_settings_are_one_line_errors(kw, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")
                       .replace("[", r"\[").replace("]", r"\]")):
        jaxgrid.predict("random_walk", "batch_mc", n_runs=2, **kw)
