"""Adaptive prediction studies: rounds of runs whose statistics are those of one
``jaxgrid.predict`` call, decided with lower errors better, resumable; and the range of a
run's error that the confidence sequences need."""

from __future__ import annotations

import numpy as np
import pytest

import jaxgrid
from jaxgrid import sweep
from jaxgrid.cli import main
from jaxgrid.prediction import prepare
from jaxgrid.sweep import prediction_adaptive as pa
from jaxgrid.sweep.rule import decide_round

KW = dict(alpha=[0.05, 0.1, 0.15], v_init=0.5, n_episodes=100, seed=7)


def test_rounds_are_one_predict_call_and_the_best_alpha_is_found(tmp_path):
    r = sweep.run_prediction_adaptive("random_walk", "td0", tmp_path, decide="best",
                                      max_runs=3000, round_runs=500, progress=False, **KW)
    assert r.unit == "runs" and r.decision[1] == "best", r.decision
    assert all(d.startswith("eliminated") for d in (r.decision[0], r.decision[2]))
    whole = jaxgrid.predict("random_walk", "td0", n_runs=int(r.seeds_used.max()), **KW)
    for i, stats in enumerate(r.statistics):
        np.testing.assert_array_equal(stats, whole.area()[i, :len(stats)].astype(np.float64))
    # the estimates are mean errors, inside the bounds from the returns: [0, 1]
    assert np.all(r.bounds == [0.0, 1.0]) and np.all((r.lo > 0) & (r.hi < 0.2))
    # a rerun reads the state back and runs nothing
    def fail(*a, **k):
        raise AssertionError("ran again")
    import jaxgrid.prediction.api as api
    real, api.PredictionPlan.run = api.PredictionPlan.run, fail
    try:
        again = sweep.run_prediction_adaptive("random_walk", "td0", tmp_path, decide="best",
                                              max_runs=3000, round_runs=500, progress=False,
                                              **KW)
    finally:
        api.PredictionPlan.run = real
    assert again.decision == r.decision
    np.testing.assert_array_equal(again.estimate, r.estimate)


def test_the_lowest_mean_is_best_with_lower_is_better():
    gen = np.random.default_rng(0)
    stats = [0.3 + 0.05 * gen.random(400), 0.6 + 0.05 * gen.random(400)]
    bounds = np.array([[0.0, 1.0], [0.0, 1.0]])
    kw = dict(rule="best", level=0.95, bounds=bounds, round_index=0, max_seeds=1000)
    low, _ = decide_round(stats, ["active"] * 2, lower_is_better=True, **kw)
    high, _ = decide_round(stats, ["active"] * 2, **kw)
    assert low == ["best", "eliminated after round 0"]
    assert high == ["eliminated after round 0", "best"]


def test_value_range_holds_the_estimates_of_bounded_learners():
    walk = prepare("random_walk", "td0", v_init=0.5)
    lo, hi = pa.value_range(walk, 1.0)
    np.testing.assert_array_equal(hi[1:-1], 1.0)
    np.testing.assert_array_equal(lo[1:-1], 0.0)
    big = prepare("random_walk", "td0", v_init=2.0)
    np.testing.assert_array_equal(pa.value_range(big, 1.0)[1][1:-1], 2.0)
    walk19 = prepare(jaxgrid.make("random_walk", n=19), "td0",
                     env_params={"left_reward": -1.0})
    np.testing.assert_array_equal(pa.error_bounds(walk19), [[0.0, 2.0]])
    # blackjack (rewards -1, 0, +1), alpha = 1: every estimate inside the range
    for learner, hp in (("td0", {}), ("nstep", {"n": 3}), ("mc", {})):
        plan = prepare("blackjack", learner, alpha=1.0, n_episodes=50, n_runs=64, **hp)
        lo, hi = pa.value_range(plan, 1.0)
        values = plan.run().values
        assert np.all(values >= lo - 1e-6) and np.all(values <= hi + 1e-6), learner
    with pytest.raises(ValueError, match="learner 'td_lambda' are not confined"):
        pa.error_bounds(prepare("random_walk", "td_lambda"))


def test_the_adaptive_command_and_its_report(tmp_path, capsys):
    out = str(tmp_path / "best")
    args = ["predict", "--learner", "td0", "--alpha", "0.05,0.1,0.15", "--v-init", "0.5",
            "--seed", "7", "--decide", "best", "--max-runs", "3000", "--round-runs", "500",
            "--out", out, "--no-progress"]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "alpha=0.1" in text and "best" in text and "lowest true mean" in text
    assert main(["report", out, "--no-figures"]) == 0
    assert "alpha=0.1" in capsys.readouterr().out
    assert main(["predict", "--learner", "td0", "--max-runs", "10", "--out", out]) == 2
    assert "--max-runs is the budget of an adaptive study" in capsys.readouterr().err
