"""Bad input to jaxgrid.planning fails fast (before compiling) with a one-line error naming
the parameter, the value given and what is allowed."""

from __future__ import annotations

import pytest

from jaxgrid import planning
from jaxgrid.planning import World

W = World.blocking()


@pytest.mark.parametrize("kwargs,error,match", [
    ({"n_steps": 1000}, ValueError, r"switch_at\[0\] must be in 1..n_steps - 1 = 999.*1000"),
    ({"n_steps": 3000, "n": -1}, ValueError, r"n must be.*-1"),
    ({"n_steps": 3000, "n": [10, 2.5]}, TypeError, r"n\[1\] must be an integer, got 2.5"),
    ({"n_steps": 3000, "alpha": 0.0}, ValueError, r"alpha"),
    ({"n_steps": 3000, "alpha": 1.5}, ValueError, r"alpha"),
    ({"n_steps": 3000, "epsilon": -0.1}, ValueError, r"epsilon"),
    ({"n_steps": 3000, "gamma": 1.01}, ValueError, r"gamma"),
    ({"n_steps": 3000, "kappa": -1e-4}, ValueError, r"kappa"),
    ({"n_steps": 3000, "kapa": 1e-4}, TypeError, r"unexpected hyperparameter 'kapa'.*kappa"),
    ({"n_steps": 3000, "record_every": 7}, ValueError, r"record_every must divide .*3000.*7"),
    ({"n_steps": 3000, "n_runs": 0}, ValueError, r"n_runs"),
    ({"n_steps": 3000, "untried": "yes"}, TypeError, r"untried"),
])
def test_bad_arguments_fail_fast(kwargs, error, match):
    with pytest.raises(error, match=match) as info:
        planning.run("dyna_q_plus", W, **kwargs)
    assert "\n" not in str(info.value)


def test_bad_learner_and_world():
    with pytest.raises(ValueError, match=r"learner must be one of 'dyna_q'.*'dynaq'"):
        planning.run("dynaq", W, n_steps=3000)
    with pytest.raises(TypeError, match=r"world must be a jaxgrid.planning.World"):
        planning.run("dyna_q", "blocking", n_steps=3000)
    with pytest.raises(TypeError, match=r"'kappa' for learner 'dyna_q'"):
        planning.run("dyna_q", W, n_steps=3000, kappa=1e-3)


def test_bad_schedules():
    before, after = (".G", "S."), ("#G", "S.")
    with pytest.raises(ValueError, match=r"maps\[1\] has shape \(2, 3\), maps\[0\] has \(2, 2\)"):
        World([before, ("..G", "S..")], [5])
    with pytest.raises(ValueError, match=r"one time step per map after the first.*2 maps"):
        World([before, after], [])
    with pytest.raises(ValueError, match=r"strictly increasing"):
        World([before, after, before], [5, 5])
    with pytest.raises(ValueError, match=r"switch_at\[0\] must be a positive integer"):
        World([before, after], [0])
    with pytest.raises(ValueError, match=r"maps\[1\] starts at"):
        World([before, (".G", ".S")], [5])
    with pytest.raises(ValueError, match=r"maps must be a non-empty list"):
        World([], [])


def test_bad_sweeping_arguments():
    with pytest.raises(ValueError, match=r"queue_size must be a positive integer, got 0"):
        planning.run("prioritized_sweeping", W, n_steps=3000, queue_size=0)
    with pytest.raises(ValueError, match=r"theta"):
        planning.run("prioritized_sweeping", W, n_steps=3000, theta=-1.0)
    with pytest.raises(ValueError, match=r"queue_size=4 is prioritized sweeping's"):
        planning.run("dyna_q", W, n_steps=3000, queue_size=4)
    with pytest.raises(ValueError, match=r"learner 'prioritized_sweeping' takes no untried"):
        planning.run("prioritized_sweeping", W, n_steps=3000, untried=True)
    with pytest.raises(TypeError, match=r"'kappa' for learner 'prioritized_sweeping'"):
        planning.run("prioritized_sweeping", W, n_steps=3000, kappa=1e-3)
    with pytest.raises(ValueError, match=r"solved_within"):
        planning.run("prioritized_sweeping", W, n_steps=3000, solved_within=0.5)
    with pytest.raises(ValueError, match=r"factor must be a positive integer, got 0"):
        World.scaled(W.mazes[0], 0)


def test_bad_snapshots():
    with pytest.raises(ValueError, match=r"snapshot_at must be time steps in 1..n_steps = "
                       r"3000 \(after that many steps\), got 0"):
        planning.run("dyna_q", W, n_steps=3000, snapshot_at=[0, 5])
    with pytest.raises(ValueError, match=r"got 3001"):
        planning.run("dyna_q", W, n_steps=3000, snapshot_at=3001)
    with pytest.raises(ValueError, match=r"shape \(2, 4, 'K'\); got shape \(4, 1\)"):
        planning.run("dyna_q", W, n_steps=3000, n=[1, 2], n_runs=4, snapshot_at=[[5]] * 4)
    with pytest.raises(TypeError, match=r"snapshot_at must hold integer time steps"):
        planning.run("dyna_q", W, n_steps=3000, snapshot_at=[2.5])


def test_updates_are_prioritized_sweepings_record():
    res = planning.run("dyna_q", World([(".G", "S.")]), n_steps=4, n=1, n_runs=1)
    with pytest.raises(ValueError, match=r"quantity='updates' is recorded by prioritized"):
        res.curve("updates")
    with pytest.raises(ValueError, match=r"quantity must be one of"):
        res.at(4, "reward")
    with pytest.raises(ValueError, match=r"step must be a recorded time step.*got 5"):
        res.at(5)
