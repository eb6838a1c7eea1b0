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


def test_value_function_kernel_matches_tutorial_loop(quick_run):
    """The JAX every-visit estimator equals the tutorial's loop on the same actions."""
    import jax

    vf = quick_run("value_function")[0]  # the script's globals: its functions and constants
    S, GOAL, GAMMA, MAX_STEPS = vf["S"], vf["GOAL"], vf["GAMMA"], vf["MAX_STEPS"]
    n_episodes = 25
    key = jax.random.PRNGKey(3)
    sums, counts = (np.asarray(x)[0] for x in vf["repetitions"](key[None], n_episodes))
    bits = np.asarray(jax.random.bits(key, (vf["WORDS"], n_episodes), np.uint32))
    shifts = 2 * np.arange(16, dtype=np.uint32)
    ref_sums, ref_counts = np.zeros(S), np.zeros(S)
    for e in range(n_episodes):
        actions = ((bits[:, e, None] >> shifts) & 3).reshape(-1)[:MAX_STEPS]
        state, episode = 0, []
        for a in actions:
            r, c = divmod(state, 4)
            r, c = [(max(r - 1, 0), c), (r, min(c + 1, 3)), (min(r + 1, 3), c),
                    (r, max(c - 1, 0))][int(a)]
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
    np.testing.assert_array_equal(counts, ref_counts)
    np.testing.assert_allclose(sums, ref_sums, rtol=1e-4, atol=1e-4)
