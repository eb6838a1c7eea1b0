"""Smoke tests of the exercise experiments: each script's ``main`` on tiny settings.

Checks that the figures are written, the verdict lines are printed with computed
p-values and every verdict carries a boolean outcome. Sizes are small, so the verdicts
themselves are not checked.
"""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import pytest

pytest.importorskip("matplotlib")
pytest.importorskip("scipy")

EXPERIMENTS = Path(__file__).resolve().parent.parent / "experiments"
VERDICT = re.compile(r"^VERDICT: .+ -> (SUPPORTED|NOT SUPPORTED) \(p=\S+, effect=.+\)$", re.M)

# The stochastic dense sweep uses as many episodes as the main run, so its compiled loop is
# reused (same episode count and lane block) and the test compiles once.
CASES = {
    "q_learning_demo": (["--seeds", "16", "--episodes", "120"],
                        {"learning_curve", "policy", "q_values"}, 4),
    "windy": (["--seeds", "8", "--episodes", "40"], {"policy", "episodes_vs_steps"}, 1),
    "epsilon_decay": (["--seeds", "16", "--episodes", "120"],
                      {"training_curves", "comparison"}, 3),
    "stochastic": (["--seeds", "16", "--episodes", "120", "--dense-points", "4",
                    "--dense-episodes", "120"],
                   {"learning_curves", "policies", "q_spread", "dense_sweep"}, 3),
    # three learners (both verdicts need Q-learning, Dyna-Q and a policy-gradient learner)
    # on the 4x4 grid only: three compilations
    "landscape": (["--seeds", "16", "--episodes", "40", "--envs", "simple", "--learners",
                   "q_learning,dyna_q,actor_critic"], {"curves_simple", "final_gaps"}, 2),
}


def load(name: str):
    if str(EXPERIMENTS) not in sys.path:
        sys.path.insert(0, str(EXPERIMENTS))
    spec = importlib.util.spec_from_file_location(f"_exp_{name}", EXPERIMENTS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("name", sorted(CASES))
def test_experiment_runs(name, tmp_path, capsys):
    argv, figures, n_verdicts = CASES[name]
    out = tmp_path / name
    report = load(name).main([*argv, "--out", str(out)])
    text = capsys.readouterr().out
    lines = VERDICT.findall(text)
    assert len(lines) == n_verdicts, text
    assert len(report["verdicts"]) == n_verdicts
    for v in report["verdicts"]:
        assert isinstance(v["supported"], bool)
    written = {p.stem for p in out.glob("*.png")}
    assert figures <= written, written
    for stem in figures:
        assert (out / f"{stem}.png").stat().st_size > 5000
    assert any(out.glob("*.nc")) or any(out.glob("*.npz"))
    assert "95% CI" in text or "[95% CI]" in text


def test_common_helpers():
    import numpy as np

    C = load("_common")
    assert C.holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert C.fmt_p(0.0) == "<1e-300"
    same = C.compare_paired(np.ones(5), np.ones(5))
    assert same["identical"] and same["p_paired"] == 1.0
    better = C.compare_paired(np.arange(10.0) + 1.0, np.arange(10.0) + np.linspace(0, 0.5, 10))
    assert better["diff"] > 0 and better["p_paired"] < 0.05
    assert C.rate_test(10, 10, 0.5) == pytest.approx(0.5**10)
