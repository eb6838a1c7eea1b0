"""Smoke tests of the tutorial experiment scripts (intro, exploration, mdp, discounting,
value_function): each runs as a script (``python experiments/<name>.py --quick --out DIR``,
in-process) at its quick size, the size the notebook test runs, so both share the compiled
programs in the compilation cache; it writes its figures and data and prints well-formed
verdict lines."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import numpy as np
import pytest

from tests.scripts import run_script

VERDICT = re.compile(r"^VERDICT: .+ -> (SUPPORTED|NOT SUPPORTED) \(p=.+, effect=.+\)$")

FIGURES = {
    "intro": {"rl_demo_distribution.png", "state_visitation.png"},
    "exploration": {"learning_curves.png", "final_reward_states.png"},
    "mdp": {"mc_returns.png", "value_vs_gamma.png"},
    "discounting": {"discounting.png"},
    "value_function": {"value_heatmaps.png", "value_vs_distance.png"},
}


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    """``quick_run(name)``: the script run once at quick size, as (globals, stdout, out)."""
    runs: dict[str, tuple[dict, str, Path]] = {}

    def run(name: str) -> tuple[dict, str, Path]:
        if name not in runs:
            out = tmp_path_factory.mktemp(name)
            text = io.StringIO()
            with contextlib.redirect_stdout(text):
                ns = run_script(name, "--quick", "--out", str(out))
            runs[name] = (ns, text.getvalue(), out)
        return runs[name]

    return run


@pytest.mark.parametrize("name", list(FIGURES))
def test_script_runs_and_reports(name, quick_run):
    ns, out, folder = quick_run(name)
    report = ns["report"]
    lines = [ln for ln in out.splitlines() if ln.startswith("VERDICT:")]
    assert lines, f"{name} printed no verdict:\n{out[-2000:]}"
    for ln in lines:
        assert VERDICT.match(ln), ln
    assert len(lines) == len(report["verdicts"])
    assert all(isinstance(v["supported"], bool) for v in report["verdicts"])
    written = {p.name for p in folder.glob("*.png")}
    assert FIGURES[name] <= written
    assert {Path(p).name for p in report["figures"]} == written
    for p in folder.glob("*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000
    assert report["data"] and all(Path(p).exists() for p in report["data"])
    assert report["wall_time"] > 0


def test_value_function_estimator_matches_tutorial_loop(quick_run):
    """The script's every-visit estimator (jaxgrid.predict) equals the tutorial's loop on
    the same actions: those of the run's random stream (jaxgrid.rng)."""
    import jaxgrid
    from jaxgrid import rng

    vf = quick_run("value_function")[0]  # the script's globals: its constants
    S, GOAL, GAMMA, MAX_STEPS = vf["S"], vf["GOAL"], vf["GAMMA"], vf["MAX_STEPS"]
    n_episodes, seed, run = 25, 3, 7
    est = jaxgrid.predict(vf["ENV"], "mc_importance_sampling", target_policy="uniform",
                          gamma=GAMMA, n_episodes=n_episodes, n_runs=1, first_run=run,
                          seed=seed, max_steps=MAX_STEPS, record=False)
    k0, k1 = rng.lane_keys(seed, np.asarray([run]))[0]
    t = np.arange(n_episodes * MAX_STEPS, dtype=np.uint32)
    words = np.asarray(rng.random_word(np.full(t.size, k0), np.full(t.size, k1), t, rng.AGENT))
    u = (words >> 8).astype(np.float32) * np.float32(2.0**-24)
    actions = (u >= 0.25).astype(int) + (u >= 0.5) + (u >= 0.75)  # uniform, by inversion
    ref_sums, ref_counts, step = np.zeros(S), np.zeros(S), 0
    for _ in range(n_episodes):
        state, episode = 0, []
        for _ in range(MAX_STEPS):
            r, c = divmod(state, 4)
            r, c = [(max(r - 1, 0), c), (r, min(c + 1, 3)), (min(r + 1, 3), c),
                    (r, max(c - 1, 0))][int(actions[step])]
            step += 1
            nxt = r * 4 + c
            done = nxt == GOAL
            episode.append((state, 1.0 if done else -0.01))
            state = nxt
            if done:
                episode.append((state, 0.0))
                break
        G = 0.0
        for s, rew in reversed(episode):
            G = rew + GAMMA * G
            ref_sums[s] += G
            ref_counts[s] += 1
    assert est.steps[0] == step
    want = np.where(ref_counts > 0, ref_sums / np.maximum(ref_counts, 1), 0.0)
    np.testing.assert_allclose(est.values[0], want, rtol=1e-4, atol=1e-5)
