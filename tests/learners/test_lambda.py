"""Watkins's Q(lambda) and SARSA(lambda): a one-agent NumPy implementation as the oracle,
lambda = 0 as the one-step learners bitwise, and the --lam flag of the command line."""

from __future__ import annotations

import numpy as np
import pytest

import jaxgrid
from jaxgrid.cli import main
from tests import reference
from tests.budget import Z_MAX
from tests.budget import welch_z as _welch_z

EPISODES = 60
N_REF = 200
KW = dict(alpha=0.2, gamma=0.99, epsilon=0.1, n_episodes=EPISODES, max_steps=100)


def _metrics(lengths: np.ndarray) -> dict[str, np.ndarray]:
    lengths = lengths.astype(float)
    return {"first1": lengths[:, 0], "first20": lengths[:, :20].mean(-1),
            "last20": lengths[:, -20:].mean(-1)}


@pytest.mark.parametrize("trace", ["accumulating", "replacing"])
@pytest.mark.parametrize("algo", ["q_lambda", "sarsa_lambda"])
def test_agrees_with_a_one_agent_numpy_implementation(algo, trace):
    """Learning-curve summaries of 20 x 200 seeds against 200 reference seeds (lambda 0.9).

    Three |z| < Z_MAX checks per case (t tails at 199 degrees of freedom: 2.1e-6 each).
    The same check rejects lambda = 0 (the one-step learner): expected z of the most
    sensitive summary 11 to 25 over the four cases (measured on 4000 other seeds), so the
    power check fails falsely with probability below 1e-9.
    """
    ref = _metrics(np.array([
        reference.run_lambda(algo.split("_")[0], "simple", EPISODES, 100, KW["alpha"],
                             KW["gamma"], KW["epsilon"], 0.9, trace, seed)["lengths"]
        for seed in range(N_REF)]))
    common = dict(algo=algo, trace=trace, n_seeds=20 * N_REF, seed=3, **KW)
    ours = _metrics(jaxgrid.train("simple", lam=0.9, **common).lengths)
    for key in ours:
        z = _welch_z(ours[key], ref[key])
        assert abs(z) < Z_MAX, (key, ours[key].mean(), ref[key].mean(), z)
    one_step = _metrics(jaxgrid.train("simple", lam=0.0, **common).lengths)
    assert max(abs(_welch_z(one_step[k], ref[k])) for k in ref) > Z_MAX


@pytest.mark.parametrize(
    ("env", "kw"),
    [("simple", {}), ("windy", {"max_steps": 300, "alpha": 0.5, "gamma": 1.0}),
     ("stochastic", {"env_params": {"p_success": 0.8}, "tie_break": "random"})],
)
@pytest.mark.parametrize(("algo", "one_step"), [("q_lambda", "q_learning"),
                                                 ("sarsa_lambda", "sarsa")])
def test_lambda_zero_is_the_one_step_learner_bitwise(algo, one_step, env, kw):
    args = dict(epsilon=0.1, n_seeds=64, n_episodes=30, seed=5, **kw)
    base = jaxgrid.train(env, algo=one_step, **args)
    for trace in ("accumulating", "replacing"):
        lam0 = jaxgrid.train(env, algo=algo, lam=0.0, trace=trace, **args)
        for name in ("returns", "lengths", "q", "explore_counts", "states_visited"):
            np.testing.assert_array_equal(getattr(lam0, name), getattr(base, name), name)
    traced = jaxgrid.train(env, algo=algo, lam=0.9, **args)
    assert not np.array_equal(traced.q, base.q)


def test_lambda_and_trace_are_sweep_axes_and_flags(tmp_path, capsys):
    r = jaxgrid.train("simple", algo="q_lambda", lam=[0.0, 0.5, 0.9],
                      trace=["accumulating", "replacing"], n_seeds=4, n_episodes=5)
    assert r.axes == ("lam", "trace") and r.returns.shape == (3, 2, 4, 5)
    assert r.coords == {"lam": [0.0, 0.5, 0.9], "trace": ["accumulating", "replacing"]}
    assert r.config["lam"] == [0.0, 0.5, 0.9]
    out = tmp_path / "lam"
    argv = ["sweep", "--env", "simple", "--algo", "sarsa_lambda", "--lam", "0,0.5,0.9",
            "--trace", "replacing", "--episodes", "10", "--seeds", "64", "--no-progress",
            "--out", str(out)]
    assert main(argv) == 0
    res = jaxgrid.load(out)
    assert res.axes == ("lam",) and res.coords["lam"] == [0.0, 0.5, 0.9]
    assert res.config["trace"] == "replacing"
    ref = jaxgrid.train("simple", algo="sarsa_lambda", lam=[0.0, 0.5, 0.9], trace="replacing",
                        n_episodes=10, n_seeds=64)
    np.testing.assert_array_equal(res.q, ref.q)
    capsys.readouterr()
    assert main([*argv[:-2], "--trace", "dutch", "--out", str(tmp_path / "x")]) == 2
    assert "unknown trace 'dutch'" in capsys.readouterr().err
    assert main([*argv[:3], "--algo", "q_learning", "--lam", "0.5", "--out",
                 str(tmp_path / "y")]) == 2
    assert "lam is not used by algorithm 'q_learning'" in capsys.readouterr().err
