"""The reporting helpers the experiments (and users' notebooks) call: interval text, greedy
paths of deterministic grids, grid figures."""

from __future__ import annotations

import io

import numpy as np
import pytest
from scipy import stats as sst

import jaxgrid
from jaxgrid.report import format_ci, format_rate, grids

pytest.importorskip("matplotlib")


def test_format_ci_and_rate():
    assert format_ci(0.5, 0.25, 0.75) == "0.500 [0.250, 0.750]"
    assert format_ci(12.345, 10, 14.5, 1) == "12.3 [10.0, 14.5]"
    ci = sst.binomtest(7, 20).proportion_ci(0.95, method="wilson")
    assert format_rate(7, 20) == f"0.350 [{ci.low:.3f}, {ci.high:.3f}]"


def _policy(env, action):
    return np.full((1, env.n_states), action)


def test_greedy_paths_on_the_simple_grid():
    env = jaxgrid.make("simple")
    model = env.model()
    right, down = 1, 2  # the tutorial's action order: up, right, down, left
    # right until the last column, then down: the 6-step optimum from (0, 0)
    policy = np.where(np.arange(16) % 4 == 3, down, right)
    assert grids.greedy_path_lengths(model, policy[None], env.start_state).tolist() == [6]
    assert grids.path_cells(model, policy, env.start_state) == [0, 1, 2, 3, 7, 11, 15]
    # always up: stays in row 0 forever -> never arrives
    assert grids.greedy_path_lengths(model, _policy(env, 0), env.start_state).tolist() == [-1]
    assert grids.path_cells(model, _policy(env, 0)[0], env.start_state) == [0]
    many = np.stack([policy, _policy(env, 0)[0], _policy(env, right)[0]])
    assert grids.greedy_path_lengths(model, many, env.start_state).tolist() == [6, -1, -1]


def test_greedy_paths_refuse_a_random_model():
    env = jaxgrid.make("stochastic")
    with pytest.raises(ValueError, match="deterministic"):
        grids.greedy_path_lengths(env.model(), _policy(env, 1), env.start_state)


def test_grid_figures_draw_every_cell():
    from matplotlib.figure import Figure

    env = jaxgrid.make("simple")
    fig = Figure()
    ax1, ax2 = fig.subplots(1, 2)
    values = np.arange(16.0).reshape(4, 4)
    values[3, 3] = np.nan
    grids.heatmap(ax1, values, "values", fmt=".1f")
    assert sorted(t.get_text() for t in ax1.texts) == sorted(
        [f"{v:.1f}" for v in range(15)] + ["-"])
    policies = np.stack([np.full(16, 1), np.full(16, 1), np.full(16, 2)])
    optimal = np.zeros((16, 4), bool)
    optimal[:, 1] = True
    grids.policy_arrows(ax2, env, policies, "policy", path=[0, 1], optimal=optimal)
    texts = [t.get_text() for t in ax2.texts]
    assert texts.count("\u2192") == 15 and "G" in texts and texts.count("67%") == 15
    assert all(t.get_color() == "black" for t in ax2.texts if t.get_text() == "\u2192")
    assert len(ax2.patches) == 2  # the outlined path cells
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")  # renders (colour bars, glyphs) without error
    assert buffer.getvalue()[:8] == b"\x89PNG\r\n\x1a\n"
