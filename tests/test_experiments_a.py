"""Smoke tests of the tutorial experiment scripts (intro, exploration, mdp, discounting,
value_function): each ``main`` runs with tiny settings, writes its figures and data, and
prints well-formed verdict lines."""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import numpy as np
import pytest

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"
VERDICT = re.compile(r"^VERDICT: .+ -> (SUPPORTED|NOT SUPPORTED) \(p=.+, effect=.+\)$")

CASES = {
    "intro": ["--seeds", "4", "--episodes", "20"],
    "exploration": ["--seeds", "4", "--episodes", "20"],
    "mdp": ["--seeds", "3", "--episodes", "10"],
    "discounting": ["--seeds", "2", "--episodes", "1"],
    "value_function": ["--seeds", "3", "--episodes", "40"],
}
FIGURES = {
    "intro": {"rl_demo_distribution.png", "state_visitation.png"},
    "exploration": {"learning_curves.png", "final_reward_states.png"},
    "mdp": {"mc_returns.png", "value_vs_gamma.png"},
    "discounting": {"discounting.png"},
    "value_function": {"value_heatmaps.png", "value_vs_distance.png"},
}


def load(name: str):
    if str(EXPERIMENTS) not in sys.path:
        sys.path.insert(0, str(EXPERIMENTS))
    path = EXPERIMENTS / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"experiments_a_{name}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("name", list(CASES))
def test_script_runs_and_reports(name, tmp_path, capsys):
    module = load(name)
    report = module.main([*CASES[name], "--out", str(tmp_path)])
    out = capsys.readouterr().out
    lines = [ln for ln in out.splitlines() if ln.startswith("VERDICT:")]
    assert lines, f"{name} printed no verdict"
    for ln in lines:
        assert VERDICT.match(ln), ln
    assert len(lines) == len(report["verdicts"])
    written = {p.name for p in tmp_path.glob("*.png")}
    assert FIGURES[name] <= written
    for p in tmp_path.glob("*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000
    assert report["data"] and all(Path(p).exists() for p in report["data"])


def test_value_function_kernel_matches_tutorial_loop():
    """The JAX every-visit estimator equals the tutorial's loop on the same actions."""
    import jax

    vf = load("value_function")
    n_episodes = 25
    key = jax.random.PRNGKey(3)
    sums, counts = (np.asarray(x)[0] for x in vf.repetitions(key[None], n_episodes))
    bits = np.asarray(jax.random.bits(key, (vf.WORDS, n_episodes), np.uint32))
    shifts = 2 * np.arange(16, dtype=np.uint32)
    ref_sums, ref_counts = np.zeros(vf.S), np.zeros(vf.S)
    for e in range(n_episodes):
        actions = ((bits[:, e, None] >> shifts) & 3).reshape(-1)[: vf.MAX_STEPS]
        state, episode = 0, []
        for a in actions:
            r, c = divmod(state, 4)
            r, c = [(max(r - 1, 0), c), (r, min(c + 1, 3)), (min(r + 1, 3), c),
                    (r, max(c - 1, 0))][int(a)]
            nxt = r * 4 + c
            done = nxt == vf.GOAL
            episode.append((state, 1.0 if done else -0.01))
            state = nxt
            if done:
                episode.append((state, 0.0))
                break
        G = 0.0
        for s, rew in reversed(episode):
            G = rew + vf.GAMMA * G
            ref_sums[s] += G
            ref_counts[s] += 1
    np.testing.assert_array_equal(counts, ref_counts)
    np.testing.assert_allclose(sums, ref_sums, rtol=1e-4, atol=1e-4)
