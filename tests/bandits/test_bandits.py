"""jaxgrid.bandits: the seed contract, instances, exact special cases, aggregates and
validation. Everything here is exact (bitwise or float tolerance); the statistical
comparisons with a NumPy agent are in test_reference.py.

Few compiled shapes: every full-records call has 128 or 384 lanes and 100 steps."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxgrid import bandits
from jaxgrid.bandits import learners as bl
from jaxgrid.rng import lane_keys

T = 100
EG = "epsilon_greedy"


@pytest.fixture(scope="module")
def big():
    """Two settings x 192 runs (one call of 384 lanes)."""
    return bandits.run(EG, epsilon=[0.0, 0.1], n_runs=192, n_steps=T, seed=3)


FIELDS = ("reward", "optimal", "regret", "action", "values")


def test_seed_contract_bitwise(big):
    """Run i's numbers depend only on (seed, setting, i): not on the runs or settings
    beside it, nor on chunking."""
    one = big.sel(epsilon=0.1)
    small = bandits.run(EG, epsilon=0.1, n_runs=40, first_run=100, n_steps=T, seed=3)
    chunked = bandits.run(EG, epsilon=[0.0, 0.1], n_runs=192, n_steps=T, seed=3,
                          chunk_runs=64)
    for name in FIELDS:
        np.testing.assert_array_equal(small.records[name], one.records[name][100:140])
        np.testing.assert_array_equal(chunked.records[name], big.records[name])
    np.testing.assert_array_equal(small.q_star, big.q_star[100:140])
    for q in ("reward", "optimal", "regret"):
        np.testing.assert_array_equal(small.per_run[q], one.per_run[q][100:140])
    # a different root seed is a different experiment
    assert not np.array_equal(bandits.Testbed().instances(4, [0]), big.q_star[:1])


def test_instances_rederive_bitwise_and_follow_mean_and_sd(big):
    bed = bandits.Testbed()
    np.testing.assert_array_equal(bed.instances(3, np.arange(192)), big.q_star)
    np.testing.assert_array_equal(big.instance(7), big.q_star[7])
    np.testing.assert_array_equal(bed.instance(3, 7), big.q_star[7])
    assert big.optimal_arm(7) == int(np.argmax(big.q_star[7]))
    # q* = mean + sd * Z with the same normals, per arm (to float32 rounding: XLA may
    # fuse the multiply-add)
    z = bed.instances(3, [7])
    mean, sd = np.arange(10, dtype=np.float32), np.linspace(0.5, 2, 10).astype(np.float32)
    np.testing.assert_allclose(bandits.Testbed(mean=mean, sd=sd).instances(3, [7]),
                               mean + sd * z, rtol=1e-6, atol=1e-6)
    equal = bandits.Testbed(mean=1.5, walk_sd=0.01, start="equal").instances(3, [7])
    np.testing.assert_array_equal(equal, np.full((1, 10), 1.5, np.float32))


def test_records_are_the_instances_references(big):
    """optimal and regret are exact against each run's q*: stationary, q*_t = q*_0."""
    q = big.q_star[None, :, None, :]  # (1, run, 1, arm)
    a = big.records["action"][..., None]
    pulled = np.take_along_axis(np.broadcast_to(q, (*a.shape[:-1], 10)), a, -1)[..., 0]
    best = big.q_star.max(axis=-1)[None, :, None]
    np.testing.assert_array_equal(big.records["optimal"], pulled == best)
    np.testing.assert_array_equal(big.records["regret"], best - pulled)
    np.testing.assert_allclose(big.per_run["reward"],
                               big.records["reward"].astype(np.float64).mean(-1), rtol=1e-5)
    np.testing.assert_array_equal(big.per_run["optimal"], big.records["optimal"].mean(-1))


def _replay(actions, rewards, k, alpha, q0):
    """One run's estimates from its actions and rewards, float32, in NumPy: Q += step
    (R - Q) with step alpha, or 1/N with the first reward taken as is."""
    q, n = np.full(k, q0, np.float32), np.zeros(k, np.int64)
    for a, r in zip(actions, rewards, strict=True):
        n[a] += 1
        if alpha is None:
            q[a] = r if n[a] == 1 else q[a] + np.float32(1.0 / n[a]) * (r - q[a])
        else:
            q[a] = q[a] + np.float32(alpha) * (r - q[a])
    return q, n


def test_step_sizes_sample_average_and_constant():
    """alpha='1/N' is the sample average of each arm's rewards (q0 gone after its first
    pull); a constant alpha weights q0 by (1 - alpha)^N: both replayed in NumPy."""
    res = bandits.run(EG, epsilon=0.1, alpha=["1/N", 0.1], q0=5.0, n_runs=64, n_steps=T)
    for which, alpha in (("1/N", None), (0.1, 0.1)):
        r = res.sel(alpha=which)
        for i in range(0, 64, 9):
            acts, rews = r.records["action"][i], r.records["reward"][i]
            q, n = _replay(acts, rews, 10, alpha, 5.0)
            np.testing.assert_allclose(r.records["values"][i], q, rtol=2e-6, atol=2e-6)
            if alpha is None:
                means = [rews[acts == j].astype(np.float64).mean() if n[j] else 5.0
                         for j in range(10)]
                np.testing.assert_allclose(r.records["values"][i], means, rtol=1e-5,
                                           atol=1e-5)


def test_ucb_with_c_zero_is_greedy_with_untried_arms_first(big):
    """UCB with c = 0 takes the same actions, bitwise, as greedy sample averages whose
    untried arms look best (q0 = 1e30): the same ties, broken by the same word."""
    ucb = bandits.run("ucb", c=0.0, n_runs=384, n_steps=T, seed=3)
    greedy = bandits.run(EG, epsilon=0.0, q0=1e30, n_runs=384, n_steps=T, seed=3)
    for name in ("action", "reward", "values"):
        np.testing.assert_array_equal(ucb.records[name], greedy.records[name])
    # the first k steps try every arm once
    first = np.sort(ucb.records["action"][:, :10], axis=-1)
    np.testing.assert_array_equal(first, np.broadcast_to(np.arange(10), first.shape))


def test_greedy_acts_on_a_maximiser_of_its_estimates(big):
    """epsilon = 0, q0 = 0: every action maximises the estimates replayed in NumPy
    before that step (so the learner picks an arm and sticks while its estimate leads)."""
    greedy = big.sel(epsilon=0.0).records
    for i in range(0, 192, 17):
        acts, rews = greedy["action"][i], greedy["reward"][i]
        for t in range(T):
            q, _ = _replay(acts[:t], rews[:t], 10, None, 0.0)
            assert q[acts[t]] >= q.max() - 1e-6, (i, t)  # float32 rounding


def test_gradient_preferences_sum_to_zero_and_baselines():
    """The pure functions over a block: sum_a H(a) stays 0 at every step, pi is the
    soft-max of H; 'before' leaves H unchanged at step 1 (its baseline is R_1)."""
    k, n = 10, 64
    keys = lane_keys(0, np.arange(n))
    rng = np.random.default_rng(0)
    act, update = jax.jit(bl.gradient_act), jax.jit(bl.gradient_update)
    for kind in range(3):
        hp = {"alpha": jnp.full(n, 0.4, jnp.float32),
              "baseline": jnp.full(n, kind, jnp.int32)}
        s = bl.gradient_init(k, hp)
        for t in range(60):
            a = act(s, hp, jnp.uint32(t), jnp.asarray(keys[:, 0]),
                                jnp.asarray(keys[:, 1] + np.uint32(t)))
            r = jnp.asarray(rng.normal(1.0 + np.asarray(a) / 5, 1.0).astype(np.float32))
            new = update(s, hp, jnp.uint32(t), a, r)
            if t == 0 and kind == 1:
                np.testing.assert_array_equal(new.h, s.h)
            np.testing.assert_allclose(np.asarray(new.h).sum(0), 0.0, atol=1e-5)
            np.testing.assert_allclose(new.pi, bl.softmax(new.h), rtol=1e-6)
            s = new
        assert np.all(np.abs(np.asarray(s.h)).sum(0) > 0)


def test_argmax_random_picks_among_maximisers_only():
    v = jnp.asarray(np.array([[1.0, 2.0, 3.0, 3.0], [3.0, 2.0, 3.0, 3.0],
                              [0.0, 2.0, 1.0, 3.0]], np.float32))
    u = jnp.asarray(np.array([0.0, 0.5, 0.99, 0.2], np.float32))
    # column b holds v[:, b]; the maximisers {1}, {0, 1, 2}, {0, 1}, {0, 1, 2}: the
    # floor(u * ties)-th of them
    np.testing.assert_array_equal(bl.argmax_random(v, u), [1, 1, 1, 0])


def test_aggregates_match_the_full_records(big):
    """records='aggregate' merges per-step moments chunk by chunk (here 3 calls per
    setting): the per-step means and variances of the full records, and the same per-run
    means bitwise."""
    agg = bandits.run(EG, epsilon=[0.0, 0.1], n_runs=192, n_steps=T, seed=3,
                      records="aggregate", chunk_runs=64)
    assert agg.records is None
    for q in ("reward", "optimal", "regret"):
        x = big.records[q].astype(np.float64)
        np.testing.assert_allclose(agg.step_mean[q], x.mean(axis=-2), rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(agg.step_var[q], x.var(axis=-2, ddof=1), rtol=1e-4,
                                   atol=1e-6)
        np.testing.assert_array_equal(agg.per_run[q], big.per_run[q])
        full_curve, agg_curve = big.curve(q), agg.curve(q)
        np.testing.assert_allclose(agg_curve.lo, full_curve.lo, rtol=1e-4, atol=1e-5)
    assert agg.summary() == big.summary()
    np.testing.assert_array_equal(agg.study()["mean"], big.study()["mean"])
    with pytest.raises(ValueError, match="per-run means over all 100 steps only"):
        agg.study(first=10)


def test_tail_means_are_the_last_steps_of_the_records(big):
    """tail=n keeps each run's means over its last n steps: the records' last n steps (to
    float32 summation), the same bitwise with aggregate records and chunking, and
    study(last=n) their mean; the first steps' totals are untouched."""
    tail = bandits.run(EG, epsilon=[0.0, 0.1], n_runs=192, n_steps=T, seed=3, tail=30)
    for q in ("reward", "optimal", "regret"):
        last = big.records[q][..., -30:].astype(np.float64).mean(-1)
        np.testing.assert_allclose(tail.tail_mean[q], last, rtol=1e-5, atol=1e-6)
        np.testing.assert_array_equal(tail.per_run[q], big.per_run[q])
    np.testing.assert_array_equal(tail.tail_mean["optimal"],
                                  big.records["optimal"][..., -30:].mean(-1))
    agg = bandits.run(EG, epsilon=[0.0, 0.1], n_runs=192, n_steps=T, seed=3, tail=30,
                      records="aggregate", chunk_runs=64)
    for q in ("reward", "optimal", "regret"):
        np.testing.assert_array_equal(agg.tail_mean[q], tail.tail_mean[q])
    reward = big.records["reward"][..., -30:].astype(np.float64).mean(-1).mean(-1)
    np.testing.assert_array_equal(agg.study(last=30)["mean"], tail.study(last=30)["mean"])
    np.testing.assert_allclose(agg.study(last=30)["mean"], reward, rtol=1e-5)
    s = big.study(last=30)  # full records: any window
    assert (s.first, s.last) == (None, 30)
    np.testing.assert_allclose(s["mean"], reward)
    assert agg.sel(epsilon=0.1).tail_mean["reward"].shape == (192,)
    with pytest.raises(ValueError, match="over all 100 steps and the last 30 only; run "
                                         "with tail=20"):
        agg.study(last=20)
    with pytest.raises(ValueError, match="give first or last"):
        big.study(first=10, last=10)
    with pytest.raises(ValueError, match="tail must be at most n_steps"):
        bandits.run(EG, n_steps=T, tail=T + 1)


def test_nonstationary_walk_from_equal_values():
    res = bandits.run(EG, testbed=bandits.Testbed(walk_sd=0.05, start="equal"),
                      epsilon=0.1, alpha=0.1, n_runs=128, n_steps=T)
    optimal, regret = res.records["optimal"], res.records["regret"]
    assert optimal[:, 0].all() and (regret[:, 0] == 0).all()  # every arm equal at step 0
    assert (regret >= 0).all()
    np.testing.assert_array_equal(regret == 0, optimal)
    assert regret[:, -1].mean() > 0.01  # the arms have moved apart


def test_study_and_summary_and_sel(big):
    s = big.study(first=50)
    assert s.axes == ("epsilon",) and s.first == 50 and s["mean"].shape == (2,)
    x = big.records["reward"][..., :50].astype(np.float64).mean(-1)
    np.testing.assert_allclose(s["mean"], x.mean(-1))
    assert (s["lo"] < s["mean"]).all() and (s["mean"] < s["hi"]).all()
    text = big.summary()
    assert len(text.splitlines()) == 4 and "% optimal" in text
    assert big.sel(epsilon=[0.1, 0.0]).coords == {"epsilon": [0.1, 0.0]}
    with pytest.raises(KeyError, match="epsilon=0.5 is not on the axis"):
        big.sel(epsilon=0.5)
    with pytest.raises(ValueError, match="'alpha' is not a sweep axis"):
        big.sel(alpha=0.1)


def test_records_auto_and_memory_planned_before_running():
    from jaxgrid.bandits.experiment import records_mode

    assert records_mode("auto", 3, 2000, 1000) == "full"  # Figure 2.2
    assert records_mode("auto", 1, 100_000, 1000) == "aggregate"
    assert records_mode("full", 1, 100_000, 1000) == "full"
    # 10^9 runs of full records: refused on the host, before anything is compiled
    with pytest.raises(MemoryError, match="bandits.run.* needs about"):
        bandits.run(EG, n_runs=10**9, n_steps=1000, records="full")


@pytest.mark.parametrize("call, message", [
    (lambda: bandits.Testbed(k=1), "k must be an integer >= 2"),
    (lambda: bandits.Testbed(reward_sd=-1.0), "reward_sd must be >= 0, got -1.0"),
    (lambda: bandits.Testbed(walk_sd=-0.1), "walk_sd must be >= 0, got -0.1"),
    (lambda: bandits.Testbed(sd=[1.0, 2.0]), r"sd must be a number or have shape \(10,\)"),
    (lambda: bandits.Testbed(k=3, mean=np.zeros((3, 1))),
     r"mean must be a number or have shape \(3,\) \(one value per arm\), got shape \(3, 1\)"),
    (lambda: bandits.Testbed(sd=-1.0), "sd must be >= 0"),
    (lambda: bandits.Testbed(start="random"), "unknown start 'random'"),
    (lambda: bandits.run(EG, epsilon=1.5), r"epsilon must be in \[0, 1\], got 1.5"),
    (lambda: bandits.run(EG, epsilon=[0.1, -0.1]), r"epsilon\[1\] must be in \[0, 1\]"),
    (lambda: bandits.run(EG, alpha=0.0), r"alpha must be in \(0, 1\], got 0.0"),
    (lambda: bandits.run(EG, alpha=1.5), r"alpha must be in \(0, 1\], got 1.5"),
    (lambda: bandits.run(EG, alpha="1/n2"), "alpha must be '1/N'"),
    (lambda: bandits.run("ucb", c=-1.0), "c must be >= 0, got -1.0"),
    (lambda: bandits.run("gradient", alpha=0.0), "alpha must be a finite number > 0"),
    (lambda: bandits.run("gradient", baseline="mean"), "unknown baseline 'mean'"),
    (lambda: bandits.run("ucb", epsilon=0.1), "unexpected hyperparameter 'epsilon'"),
    (lambda: bandits.run("softmax"), "unknown learner 'softmax'"),
    (lambda: bandits.run(EG, n_runs=1), "n_runs must be an integer >= 2"),
    (lambda: bandits.run(EG, records="some"), "unknown records 'some'"),
    (lambda: bandits.run(EG, tail=-1), "tail must be an integer >= 0"),
])
def test_bad_input_fails_fast_with_one_line(call, message):
    with pytest.raises((ValueError, TypeError)) as err:
        call()
    assert "\n" not in str(err.value)
    assert err.match(message)
