"""``jaxgrid bandit`` and ``jaxgrid plan``: the studies of chapters 2 and 8 from the command
line, their results saved and read back exactly, and ``jaxgrid report`` on their folders."""

from __future__ import annotations

import numpy as np
import pytest

from jaxgrid import bandits, planning
from jaxgrid.cli import main
from jaxgrid.envs.maze import BLOCKING_MAZE


@pytest.mark.parametrize("records", ["full", "aggregate"])
def test_bandit_results_are_saved_and_read_back_exactly(tmp_path, records):
    r = bandits.run("epsilon_greedy", epsilon=[0.0, 0.1], n_runs=64, n_steps=50,
                    records=records, tail=10)
    back = bandits.load(r.save(tmp_path / "b.npz"))
    assert back.summary() == r.summary() and back.testbed == r.testbed
    for group in ("per_run", "records", "step_mean", "step_var", "tail_mean"):
        a, b = getattr(r, group), getattr(back, group)
        assert (a is None) == (b is None), group
        for k in a or {}:
            np.testing.assert_array_equal(a[k], b[k])
    np.testing.assert_array_equal(back.instance(5), r.instance(5))


def test_the_bandit_command_runs_bandits_run(tmp_path, capsys):
    out = tmp_path / "ucb"
    assert main(["bandit", "--learner", "ucb", "--c", "0.5,2", "--alpha", "1/N", "--runs",
                 "64", "--steps", "100", "--seed", "3", "--out", str(out)]) == 0
    want = bandits.run("ucb", c=[0.5, 2.0], n_runs=64, n_steps=100, seed=3)
    got = bandits.load(out / "bandit.npz")
    np.testing.assert_array_equal(got.records["reward"], want.records["reward"])
    assert want.summary() in capsys.readouterr().out
    assert main(["report", str(out)]) == 0
    text = capsys.readouterr().out
    assert want.summary() in text and "parameter_study.png" in text
    assert (out / "figures" / "parameter_study.png").is_file()


def test_the_plan_command_runs_planning_run(tmp_path, capsys):
    maps = tmp_path / "maze.txt"
    maps.write_text("\n".join(BLOCKING_MAZE["before"]) + "\n---\n"
                    + "\n".join(BLOCKING_MAZE["after"]) + "\n")
    out = tmp_path / "blocking"
    assert main(["plan", "--learner", "dyna_q_plus", "--world", str(maps), "--switch-at",
                 "150", "--steps", "300", "--n", "0,5", "--kappa", "1e-3", "--runs", "8",
                 "--out", str(out)]) == 0
    world = planning.World([BLOCKING_MAZE["before"], BLOCKING_MAZE["after"]], [150])
    want = planning.run("dyna_q_plus", world, n_steps=300, n=[0, 5], kappa=1e-3, n_runs=8)
    got = planning.load(out / "planning.npz")
    np.testing.assert_array_equal(got.cum_reward, want.cum_reward)
    np.testing.assert_array_equal(got.q, want.q)
    assert got.config == want.config and got.summary() == want.summary()
    assert main(["report", str(out), "--no-figures"]) == 0
    assert want.summary() in capsys.readouterr().out


@pytest.mark.parametrize("argv,message", [
    (["bandit", "--learner", "ucbb"], "unknown bandit learner 'ucbb' (did you mean ucb?)"),
    (["bandit", "--learner", "gradient", "--epsilon", "0.1"],
     "--epsilon is not a hyperparameter of learner 'gradient'"),
    (["bandit", "--epsilon", "0.1,x"], "--epsilon: cannot read 'x' as float"),
    (["bandit", "--arms", "1"], "k must be an integer >= 2"),
    (["plan", "--learner", "dyna_q", "--kappa", "0.1"],
     "--kappa is not a hyperparameter of learner 'dyna_q'"),
    (["plan", "--world", "nowhere.txt"], "--world: 'nowhere.txt' is neither"),
    (["plan", "--world", "blocking", "--switch-at", "5000", "--steps", "3000"],
     "switch_at[0] must be in 1..n_steps - 1"),
])
def test_bad_input_is_one_line_and_writes_nothing(tmp_path, capsys, monkeypatch, argv, message):
    monkeypatch.chdir(tmp_path)
    assert main([*argv, "--out", "never"]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err, err
    assert not (tmp_path / "never").exists()
