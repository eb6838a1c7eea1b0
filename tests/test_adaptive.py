"""Adaptive sweeps (jaxgrid.sweep.adaptive): seeds in rounds until a rule decides.

Every training run here is small (the 4x4 stochastic grid, 60 episodes of at most 100
steps, rounds of 16 seeds); the decision error is checked by simulation on synthetic
data, where the true means are known, without training.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import stats as sst

import jaxgrid
from jaxgrid.sweep import adaptive
from jaxgrid.sweep.adaptive import decide_round, run_adaptive, seed_statistics
from tests import budget

GRID = dict(env_params={"p_success": [0.6, 0.9]}, n_episodes=60, last=30, round_seeds=16,
            progress=False)


@pytest.fixture(scope="module")
def best_run():
    return run_adaptive("stochastic", decide="best", max_seeds=480, **GRID)


def test_decide_best_on_the_stochastic_grid(best_run):
    r = best_run
    assert r.decision[1] == "best" and r.best == 1
    assert r.decision[0].startswith("eliminated after round ")
    assert r.labels == ["p_success=0.6", "p_success=0.9"]
    # it stopped by itself, before the budget, and the eliminated setting stopped training
    assert r.seeds_used.max() < 480 and r.seeds_used[0] <= r.seeds_used[1]
    assert r.seeds_used[1] % 16 == 0 and len(r.history) == r.seeds_used[1] // 16
    assert np.all(r.lo <= r.estimate) and np.all(r.estimate <= r.hi)
    # bounds from the environment: rewards -0.01 per step, 1 at the goal, 100 steps
    np.testing.assert_allclose(r.bounds, [[-1, 1], [-1, 1]], atol=1e-6)
    assert "is never eliminated" in r.guarantee and "0.95" in r.guarantee


def test_per_seed_data_are_those_of_a_fixed_sweep(best_run):
    """Bitwise: seed i of a setting is the same whichever round (and sub-grid) trained it."""
    r = best_run
    n = int(r.seeds_used.max())
    fixed = jaxgrid.train("stochastic", env_params=GRID["env_params"], n_episodes=60,
                          n_seeds=n, progress=False)
    ref = seed_statistics(fixed, 30)
    for i in range(2):
        np.testing.assert_array_equal(r.statistics[i], ref[i, : r.seeds_used[i]])


def test_halfwidth_on_two_axes_trains_only_the_undecided():
    """Settings stop one by one; the sub-grids of the undecided ones give the same seeds."""
    kw = dict(env_params={"p_success": [0.5, 1.0]}, alpha=[0.1, 0.5], n_episodes=60, last=30,
              progress=False)
    r = run_adaptive("stochastic", until_halfwidth=0.14, max_seeds=160, round_seeds=16, **kw)
    # p_success = 1 varies less across seeds: its sequences narrow first
    assert r.labels[1] == "alpha=0.1, p_success=1.0"
    assert r.seeds_used.tolist() == [160, 96, 160, 96]
    assert r.decision == ["halfwidth reached after round 10", "halfwidth reached after round 6"] * 2
    assert np.all((r.hi - r.lo) / 2 <= 0.14)
    fixed = jaxgrid.train("stochastic", n_seeds=int(r.seeds_used.max()), **{
        k: v for k, v in kw.items() if k not in ("last", "progress")}, progress=False)
    ref = seed_statistics(fixed, 30).reshape(4, -1)
    for i in range(4):
        np.testing.assert_array_equal(r.statistics[i], ref[i, : r.seeds_used[i]])
    # each round trained exactly the settings undecided before it
    for prev, rec in zip([None, *r.history[:-1]], r.history, strict=True):
        before = [0, 1, 2, 3] if prev is None else [i for i, s in enumerate(prev["status"])
                                                    if s == "active"]
        assert rec["trained"] == before


def test_resume_after_a_kill(tmp_path, monkeypatch, best_run):
    """Killed after round 2 and rerun: the same final state as the uninterrupted run."""
    calls = []
    real = adaptive._train_round

    def dying(*args, **kwargs):
        if len(calls) == 2:
            raise KeyboardInterrupt
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(adaptive, "_train_round", dying)
    with pytest.raises(KeyboardInterrupt):
        run_adaptive("stochastic", tmp_path, decide="best", max_seeds=480, **GRID)
    state = adaptive.read_state(tmp_path)
    assert len(state["history"]) == 2 and len(state["stats"][0]) == 32
    assert not list(tmp_path.glob(".adaptive-*"))  # no temporary file left behind
    monkeypatch.setattr(adaptive, "_train_round", real)
    resumed = run_adaptive("stochastic", tmp_path, decide="best", max_seeds=480, **GRID)
    assert resumed.decision == best_run.decision
    np.testing.assert_array_equal(resumed.seeds_used, best_run.seeds_used)
    for a, b in zip(resumed.statistics, best_run.statistics, strict=True):
        np.testing.assert_array_equal(a, b)
    assert resumed.history == json.loads(json.dumps(best_run.history))
    # a finished run reruns without training; other arguments are refused
    monkeypatch.setattr(adaptive, "_train_round", None)
    again = run_adaptive("stochastic", tmp_path, decide="best", max_seeds=480, **GRID)
    assert again.decision == resumed.decision
    with pytest.raises(ValueError, match="other arguments .differing: max_seeds"):
        run_adaptive("stochastic", tmp_path, decide="best", max_seeds=960, **GRID)


class _NoOutcomes(type(jaxgrid.envs.make("stochastic"))):
    def outcomes(self, s, a, params):
        raise NotImplementedError


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"until_halfwidth": 0.0}, "until_halfwidth must be a finite number > 0"),
        ({"until_halfwidth": -1}, "until_halfwidth=-1"),
        ({"until_halfwidth": float("nan")}, "until_halfwidth=nan"),
        ({"decide": "worst"}, "decide must be 'best' or 'ranking', got decide='worst'"),
        ({"decide": "best", "until_halfwidth": 0.1}, "exactly one stopping rule"),
        ({}, "exactly one stopping rule"),
        ({"decide": "best", "max_seeds": 0}, "max_seeds must be a positive integer"),
        ({"decide": "best", "max_seeds": 10, "round_seeds": 16}, "smaller than one round"),
        ({"decide": "best", "level": 1.5}, "level=1.5"),
        ({"decide": "best", "last": 100}, "last=100 exceeds n_episodes=60"),
        ({"decide": "best", "n_seeds": 10}, "n_seeds is chosen by the rounds"),
        ({"decide": "best", "env_params": {"p_success": 0.6}}, "at least two settings"),
        ({"decide": "best", "env": _NoOutcomes()}, r"cannot derive bounds .* bounds=\(lo, hi\)"),
        ({"decide": "best", "bounds": (1.0, 0.0)}, "lo < hi"),
    ],
)
def test_validation_before_any_training(monkeypatch, kwargs, match):
    def no_training(*a, **k):
        raise AssertionError("trained before validating")

    monkeypatch.setattr(adaptive, "_train_round", no_training)
    kw = {**GRID, "max_seeds": 64, **kwargs}
    env = kw.pop("env", "stochastic")
    with pytest.raises(ValueError, match=match):
        run_adaptive(env, **kw)


def test_bounds_are_normalised_to_one_row_per_setting():
    """Given bounds become ``[K, 2]``: one pair repeated, or one pair per setting, each
    checked finite with lo < hi (the row named); a run with the same pair per setting
    is the run with the pair."""
    from jaxgrid.sweep.bounds import per_setting_bounds

    np.testing.assert_array_equal(per_setting_bounds((0, 1), 3), [[0.0, 1.0]] * 3)
    rows = [[0.0, 1.0], [-1.0, 2.0]]
    np.testing.assert_array_equal(per_setting_bounds(rows, 2), rows)
    with pytest.raises(ValueError, match=r"bounds must be a pair \(lo, hi\) of numbers or one "
                                         r"pair per setting \(\[3, 2\]\), got bounds=\[0, 1, 2\]"):
        per_setting_bounds([0, 1, 2], 3)
    with pytest.raises(ValueError, match="bounds must be a pair"):
        per_setting_bounds("ab", 2)
    with pytest.raises(ValueError, match=r"finite with lo < hi, got bounds=.* \(setting 1\)"):
        per_setting_bounds([[0.0, 1.0], [2.0, 2.0]], 2)
    with pytest.raises(ValueError, match=r"finite with lo < hi, got bounds=\(0.0, nan\)"):
        per_setting_bounds((0.0, float("nan")), 2)
    pair = run_adaptive("stochastic", decide="best", max_seeds=16, bounds=(-1.0, 1.0), **GRID)
    per = run_adaptive("stochastic", decide="best", max_seeds=16,
                       bounds=[[-1.0, 1.0], [-1.0, 1.0]], **GRID)
    assert per.history == pair.history and per.guarantee == pair.guarantee
    np.testing.assert_array_equal(per.bounds, pair.bounds)


def test_given_bounds_violated_names_the_seed():
    with pytest.raises(ValueError, match=r"seed 0 of setting p_success=0.6 has statistic .*"
                                         r"outside the bounds \[0.0, 0.5\]"):
        run_adaptive("stochastic", decide="best", max_seeds=64, bounds=(0.0, 0.5), **GRID)
    # with bounds that hold, the run uses them
    r = run_adaptive("stochastic", decide="best", max_seeds=16, bounds=(-1.0, 1.0), **GRID)
    assert r.decision == ["budget exhausted"] * 2 and r.seeds_used.tolist() == [16, 16]


def _simulate_best(rng, means, n_runs, level, round_seeds, max_seeds):
    """``decide='best'`` on Bernoulli streams (settings paired by seed through one uniform
    per seed, common random numbers): the decision of each run."""
    K = len(means)
    bounds = np.tile([0.0, 1.0], (K, 1))
    picked = []
    for _ in range(n_runs):
        u = rng.random(max_seeds)
        x = (u[None, :] < np.asarray(means)[:, None]).astype(float)
        status, n, k = ["active"] * K, 0, 0
        used = [0] * K
        while "active" in status:
            n, k = n + round_seeds, k + 1
            for i in range(K):
                if status[i] == "active":
                    used[i] = n
            status, _ = decide_round([x[i, : used[i]] for i in range(K)], status, rule="best",
                                     level=level, bounds=bounds, round_index=k,
                                     max_seeds=max_seeds)
        picked.append(status.index("best") if "best" in status else -1)
    return np.array(picked)


def test_decision_error_of_best_by_simulation():
    """300 simulated runs, 3 settings with means 0.6 > 0.5 > 0.45, level 0.9: the best is
    decided in most runs and a wrong best in at most c runs, with c the smallest count
    with P(Binomial(300, 0.1) > c) < 1e-6 (the false-failure rate of this check when the
    true error rate is alpha = 0.1; the rule's real rate is far below alpha).  Fixed seed,
    so deterministic."""
    alpha, n_runs = 0.1, 300
    c = int(sst.binom.isf(1e-6, n_runs, alpha))
    assert sst.binom.sf(c, n_runs, alpha) < 1e-6
    picked = _simulate_best(np.random.default_rng(21), [0.45, 0.6, 0.5], n_runs, 1 - alpha,
                            round_seeds=20, max_seeds=600)
    wrong = int(np.sum((picked != 1) & (picked != -1)))
    assert wrong <= c, (wrong, c)
    assert np.mean(picked == 1) > 0.9


def test_coverage_of_the_halfwidth_rule_and_of_the_peeked_t_interval():
    """1000 simulated runs of ``until_halfwidth=0.1`` through decide_round (rounds of 20,
    budget 400, level 0.9) on synthetic per-seed data: 0 with probability 0.08, else
    0.9 + 0.1 Beta(2, 2), true mean 0.874, bounds [0, 1].  Fixed seed, deterministic.

    (a) The final confidence sequence misses the mean in at most c_max runs, with c_max
    the smallest count with P(Binomial(1000, 0.1) > c_max) < 1e-6 / 2 (false-failure
    rate of this check when the true rate is alpha = 0.1; it is at most alpha).

    (b) The naive rule (the Student-t interval checked after every round, stopped once
    narrower than 0.1) misses more often than alpha, and this is a certain property of the
    setup: with probability 0.92^20 = 0.189 the first round has no failure, its 20 values
    lie in [0.9, 1], so its t half-width is at most t(0.95, 19) * 0.05 * sqrt(20/19) /
    sqrt(20) = 0.0198 < 0.1 (the rule stops) and its lower end is at least 0.880 > 0.874
    (it misses).  So the count is at least c_min = the 1e-6 / 2 lower quantile of
    Binomial(1000, 0.189), which is above alpha * 1000 = 100.
    """
    from jaxgrid.sweep.adaptive import simulate_coverage

    alpha, runs, r, h = 0.1, 1000, 20, 0.1
    mu = (1 - 0.08) * (1 + 0.9) / 2
    c_max = int(sst.binom.isf(budget.ALPHA / 2, runs, alpha))
    assert sst.binom.sf(c_max, runs, alpha) < budget.ALPHA / 2
    # the worked-out lower bound of the naive miscoverage
    p_first = 0.92**r
    half = sst.t.ppf(1 - alpha / 2, r - 1) * 0.05 * np.sqrt(r / (r - 1)) / np.sqrt(r)
    assert half < h and 0.9 - half > mu
    c_min = int(sst.binom.ppf(budget.ALPHA / 2, runs, p_first))
    assert sst.binom.cdf(c_min - 1, runs, p_first) < budget.ALPHA / 2 and c_min > alpha * runs
    cov = simulate_coverage(halfwidth=h, level=1 - alpha, round_seeds=r, max_seeds=400,
                            runs=runs, seed=21)
    print(cov)
    assert cov.runs == runs and cov.cs_reached == 1.0
    assert cov.cs_misses <= c_max, str(cov)
    assert cov.naive_misses >= c_min, str(cov)
    # the price of validity: more seeds than the naive rule takes
    assert cov.cs_seeds > cov.naive_seeds


def test_best_eliminates_by_any_survivor_not_only_the_leader():
    """B beats C by a steady 0.1 (paired, tiny noise) while the leader A (a coin, mean
    0.503 here) is so noisy that A - C is undecided: C goes, eliminated by B; A and B
    stay.  Comparing against the leader alone would have kept C."""
    rng = np.random.default_rng(1)
    n = 300
    b = np.clip(rng.normal(0.5, 0.02, n), 0, 1)
    x = [rng.choice([0.0, 1.0], n, p=[0.48, 0.52]), b, b - 0.1]
    bounds = np.tile([-0.1, 1.0], (3, 1))
    status, rec = decide_round(x, ["active"] * 3, rule="best", level=0.95, bounds=bounds,
                               round_index=1, max_seeds=1000)
    assert rec["leader"] == 0 == int(np.argmax([v.mean() for v in x]))
    lo_ac, hi_ac = rec["difference"]["2"]
    assert lo_ac < 0 < hi_ac
    assert status == ["active", "active", "eliminated after round 1"]
    assert rec["eliminated_by"] == {"2": 1}


def test_decide_round_ranking_and_budget():
    """Ranking separates every pair with enough data; the budget closes the rest."""
    rng = np.random.default_rng(3)
    x = [np.clip(rng.normal(m, 0.05, 400), 0, 1) for m in (0.2, 0.8, 0.5)]
    sep: dict[str, int] = {}
    status, rec = decide_round(x, ["active"] * 3, rule="ranking", level=0.95,
                               bounds=np.tile([0.0, 1.0], (3, 1)), round_index=1,
                               max_seeds=1000, separated=sep)
    assert status == ["ranked 3 of 3 after round 1", "ranked 1 of 3 after round 1",
                      "ranked 2 of 3 after round 1"]
    tied = [x[0], x[0].copy()]
    status, _ = decide_round(tied, ["active"] * 2, rule="ranking", level=0.95,
                             bounds=np.tile([0.0, 1.0], (2, 1)), round_index=4, max_seeds=400,
                             separated={})
    assert status == ["budget exhausted"] * 2


# --------------------------------------------------------------------------------------
# command line
# --------------------------------------------------------------------------------------

CLI = ["sweep", "--env", "stochastic", "--p-success", "0.6,0.9", "--episodes", "60",
       "--last", "30", "--round-seeds", "16", "--no-progress"]


def test_cli_sweep_decide_best_and_report(tmp_path, capsys, best_run):
    from jaxgrid.cli import main

    out = tmp_path / "run"
    assert main([*CLI, "--decide", "best", "--max-seeds", "480", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert (out / "adaptive.json").is_file() and "wrote" in text
    state = adaptive.read_state(out)
    assert state["status"] == best_run.decision
    assert main(["report", str(out)]) == 0
    report = capsys.readouterr().out
    assert "p_success=0.9" in report and "best" in report and "guarantee:" in report
    assert f"{best_run.seeds_used[0]}" in report and "eliminated after round" in report
    png = out / "figures" / "final_performance.png"
    assert png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"wrote {png}" in report


def test_sequences_figure_draws_each_settings_sequence(best_run):
    pytest.importorskip("matplotlib")
    from jaxgrid import stats
    from jaxgrid.report.adaptive import running_t_interval, sequences_figure

    fig = sequences_figure(best_run)
    axes = [ax for ax in fig.axes if ax.get_visible()]
    assert len(axes) == 2
    for i, ax in enumerate(axes):
        assert ax.get_title() == f"{best_run.labels[i]}\n{best_run.decision[i]}"
        assert ax.get_xlabel() == "seeds" and ax.get_xscale() == "log"
        lines = ax.get_lines()
        assert len(lines) == 5  # CS lower, CS upper, t lower, t upper, mean
        n = int(best_run.seeds_used[i])
        assert all(len(line.get_xdata()) == n for line in lines)
        cs = stats.confidence_sequence(best_run.statistics[i], *best_run.bounds[i],
                                       level=1 - 0.05 / 2)
        np.testing.assert_allclose(lines[0].get_ydata(), cs.lower)
        np.testing.assert_allclose(lines[1].get_ydata(), cs.upper)
        assert lines[1].get_ydata()[-1] == pytest.approx(best_run.hi[i])
        mean, t_lo, _ = running_t_interval(best_run.statistics[i], 1 - 0.05 / 2)
        np.testing.assert_allclose(lines[2].get_ydata(), t_lo)
        np.testing.assert_allclose(lines[4].get_ydata(), mean)
        # the t-interval is the narrower of the two at the end
        assert lines[2].get_ydata()[-1] > lines[0].get_ydata()[-1]
    labels = [t.get_text() for t in axes[0].get_legend().get_texts()]
    assert labels == ["confidence sequence (anytime)", "t-interval (fixed n)", "mean"]


@pytest.mark.parametrize(
    ("flags", "match"),
    [
        (["--max-seeds", "64"], "needs a stopping rule"),
        (["--decide", "best"], "needs a budget: give --max-seeds"),
        (["--decide", "best", "--max-seeds", "64", "--seeds", "10"], "--seeds cannot be"),
        (["--until-halfwidth", "-1", "--max-seeds", "64"], "until_halfwidth=-1.0"),
        (["--decide", "best", "--max-seeds", "8"], "smaller than one round"),
        (["--decide", "best", "--max-seeds", "64", "--bounds", "0"], "--bounds must look"),
    ],
)
def test_cli_sweep_adaptive_errors(tmp_path, capsys, flags, match):
    from jaxgrid.cli import main

    assert main([*CLI, *flags, "--out", str(tmp_path / "x")]) == 2
    assert match in capsys.readouterr().err
    assert not (tmp_path / "x" / "adaptive.json").exists()


def test_cli_plan_seeds(tmp_path, capsys):
    pytest.importorskip("h5netcdf")
    from jaxgrid import io, stats
    from jaxgrid.cli import main

    pilot = jaxgrid.train("stochastic", env_params={"p_success": [0.6, 0.9]}, n_episodes=60,
                          n_seeds=32, progress=False)
    io.save(pilot, tmp_path / "pilot.nc")
    sd = seed_statistics(pilot, 30).std(axis=-1, ddof=1)
    assert main(["plan-seeds", str(tmp_path / "pilot.nc"), "--halfwidth", "0.05",
                 "--last", "30", "--max-seeds", "500"]) == 0
    text = capsys.readouterr().out
    fixed = stats.seeds_for_halfwidth(sd, 0.05)
    rows = [line.split() for line in text.splitlines() if line.startswith("p_success=")]
    assert [int(r[3]) for r in rows] == fixed.tolist()
    assert "adaptive CS" in text and "bounds [-1, 1]" in text
    assert main(["plan-seeds", str(tmp_path / "pilot.nc"), "--delta", "0.05", "--last",
                 "30"]) == 0
    text = capsys.readouterr().out
    n = stats.seeds_for_difference(sd[1], sd[0], 0.05, 0.05, 0.8)
    assert f"  {n}" in text and "best" in text


def test_report_replays_the_rule_on_a_fixed_sweep(tmp_path, capsys, best_run):
    """`jaxgrid report FILE --decide best` on a fixed sweep of 480 seeds, rounds of 16: the
    same seeds, decisions and intervals as the adaptive run that trained in rounds."""
    pytest.importorskip("h5netcdf")
    from jaxgrid import io
    from jaxgrid.cli import main
    from jaxgrid.sweep.adaptive import replay_adaptive

    fixed = jaxgrid.train("stochastic", env_params={"p_success": [0.6, 0.9]}, n_episodes=60,
                          n_seeds=480, progress=False)
    io.save(fixed, tmp_path / "fixed.nc")
    r = replay_adaptive(seed_statistics(fixed, 30), decide="best", round_seeds=16,
                        bounds=best_run.bounds, labels=["p_success=0.6", "p_success=0.9"])
    assert r.decision == best_run.decision
    np.testing.assert_array_equal(r.seeds_used, best_run.seeds_used)
    np.testing.assert_array_equal(r.lo, best_run.lo)
    assert r.max_seeds == 480 and r.history == best_run.history
    assert main(["report", str(tmp_path / "fixed.nc"), "--last", "30", "--decide", "best",
                 "--round-seeds", "16", "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "how many would have sufficed" in text and "against 960 seeds the sweep trained" in text
    rows = {line.split()[0]: line.split() for line in text.splitlines()
            if line.startswith("p_success=")}
    assert int(rows["p_success=0.9"][1]) == best_run.seeds_used[1]
    assert rows["p_success=0.9"][-1] == "best"
    assert " ".join(rows["p_success=0.6"][5:]) == best_run.decision[0]
    # the half-width rule, and its errors
    h = replay_adaptive(seed_statistics(fixed, 30), until_halfwidth=0.2, round_seeds=16,
                        bounds=(-1.0, 1.0))
    assert all(d.startswith("halfwidth reached") for d in h.decision)
    assert np.all((h.hi - h.lo) / 2 <= 0.2) and h.seeds_used.max() < 480
    assert main(["report", str(tmp_path / "fixed.nc"), "--last", "30", "--until-halfwidth",
                 "0.2", "--round-seeds", "16", "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert f"{h.total_seeds} seeds in all" in text and "halfwidth reached after round" in text
    assert main(["report", str(tmp_path / "fixed.nc"), "--last", "30", "--until-halfwidth",
                 "0.2", "--round-seeds", "960", "--no-progress"]) == 2
    assert "fewer than one round" in capsys.readouterr().err
    with pytest.raises(ValueError, match=r"seed \d+ of setting setting 0 has final return "
                                         r".* outside the bounds \[0.99, 1.0\]"):
        replay_adaptive(seed_statistics(fixed, 30), decide="best", bounds=(0.99, 1.0))


def test_greedy_value_statistic():
    """statistic='greedy_value': each seed's exact greedy value, as jaxgrid.report.reference
    computes it for the fixed sweep; bounds from the lowest return to the optimum."""
    from jaxgrid.report import reference

    kw = dict(env_params={"p_success": [0.6, 0.9]}, n_episodes=60)
    r = run_adaptive("stochastic", until_halfwidth=0.3, max_seeds=64, round_seeds=16,
                     statistic="greedy_value", last=30, progress=False, **kw)
    assert r.statistic.startswith("greedy value")
    fixed = jaxgrid.train("stochastic", n_seeds=64, progress=False, **kw)
    ref = reference.exact_reference(fixed)
    np.testing.assert_allclose(r.bounds[:, 1], ref.optimum.ravel(), rtol=1e-8)
    np.testing.assert_allclose(r.bounds[:, 0], [-1, -1], atol=1e-6)
    for i in range(2):
        np.testing.assert_allclose(r.statistics[i], ref.greedy.reshape(2, -1)[i,
                                   : r.seeds_used[i]], rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="statistic must be 'final_return' or 'greedy_value'"):
        run_adaptive("stochastic", until_halfwidth=0.3, max_seeds=64, statistic="q", **kw)
