"""jaxgrid.report.reference: the exact optimum of the plotted quantity and the greedy values,
and the online and greedy gaps of ``jaxgrid report``.

The optima are checked against backward induction written here over the environments'
plain-Python outcomes, the 4x4 grid's by hand (the 6-step path), a greedy value against a
Monte-Carlo estimate from jaxgrid's own sampler (one z-check, false-failure rate 1e-6), and
a trained Q-learning seed set against its calibrated success rate (4.6e-8).
"""

from __future__ import annotations

import numpy as np
import pytest

import jaxgrid
from jaxgrid import io, stats
from jaxgrid.cli import main
from jaxgrid.report import figures, reference, tables
from jaxgrid.report.reference import NoExactModel, exact_reference
from tests import budget

UP, RIGHT, DOWN, LEFT = range(4)
#: The 4x4 grid's step reward as the run uses it (float32 params): -0.01 to 2e-10.
STEP = float(np.float32(-0.01))
TINY = dict(n_episodes=2, n_seeds=2, progress=False)
#: Q-learning on the 4x4 grid at epsilon = 0.1 (tests.calibrate, part "reference").
QL_SETTINGS = dict(alpha=0.5, gamma=0.99, epsilon=0.1, n_episodes=300, max_steps=100)
QL_SEEDS = 256
#: Fraction of seeds whose greedy policy must be optimal (measured 4000/4000).
QL_GREEDY_OPTIMAL = 0.97


def np_optimum(env, params, horizon: int, gamma: float) -> float:
    """Best expected return within ``horizon`` steps from the start: backward induction
    over ``env.outcomes`` (plain Python, independent of ``env.model``)."""
    terminal, S, A = env.terminal_mask(), env.n_states, env.n_actions
    out = {(s, a): env.outcomes(s, a, params) for s in range(S) for a in range(A)
           if not terminal[s]}
    V = np.zeros(S)
    for _ in range(horizon):
        V = np.array([0.0 if terminal[s] else max(
            sum(p * (r + gamma * V[s2]) for p, s2, r in out[s, a]) for a in range(A))
            for s in range(S)])
    return float(env.start_distribution(params) @ V)


def policy_table(env, action_of) -> np.ndarray:
    """A Q-table whose greedy action in state ``s`` is ``action_of(row, col)``."""
    rows, cols = env.grid_shape
    q = np.zeros((env.n_states, env.n_actions), np.float32)
    for s in range(env.n_states):
        q[s, action_of(*divmod(s, cols))] = 1.0
    return q


def right_then_down(row: int, col: int) -> int:
    return RIGHT if col < 3 else DOWN


# --- the optimum ----------------------------------------------------------------------------
def test_optimum_equals_backward_induction_per_setting():
    env = jaxgrid.StochasticGridWorld()
    p_success, gammas, H = [1.0, 0.8, 0.5], [0.9, 1.0], 12
    r = jaxgrid.train(env, env_params={"p_success": p_success}, gamma=gammas, max_steps=H,
                      discounted=True, **TINY)
    assert r.axes == ("gamma", "p_success")
    undiscounted = exact_reference(r, greedy=False)
    discounted = exact_reference(r, quantity="discounted", greedy=False)
    assert undiscounted.greedy is None and undiscounted.max_steps == H
    np.testing.assert_array_equal(discounted.gamma, np.repeat(gammas, 3).reshape(2, 3))
    for i, g in enumerate(gammas):
        for j, p in enumerate(p_success):
            params = env.make_params(p_success=p)
            assert undiscounted.optimum[i, j] == pytest.approx(np_optimum(env, params, H, 1.0),
                                                               abs=1e-12)
            assert discounted.optimum[i, j] == pytest.approx(np_optimum(env, params, H, g),
                                                             abs=1e-12)
    # Each p_success its own optimum, and a longer horizon can only help.
    assert len(set(np.round(undiscounted.optimum[0], 12))) == 3
    longer = exact_reference(r, max_steps=40, greedy=False).optimum
    assert np.all(longer >= undiscounted.optimum - 1e-12)


def test_optimum_from_a_start_distribution():
    P = np.zeros((4, 2, 4))
    P[0, 0, 3] = P[1, 0, 2] = P[2, 0, 3] = 1.0  # action 0 walks on: 1 -> 2 -> 3, 0 -> 3
    P[0, 1, 0] = P[1, 1, 1] = P[2, 1, 2] = 1.0  # action 1 stays
    P[3, :, 3] = 1.0
    R = np.array([[-1.0, 0.0], [0.0, -0.5], [2.0, 0.0], [0.0, 0.0]])
    env = jaxgrid.TabularMDP(P, R, terminal=[False, False, False, True],
                             start=[0.5, 0.25, 0.25, 0.0])
    r = jaxgrid.train(env, max_steps=3, **TINY)
    with pytest.raises(NoExactModel, match="cannot rebuild the environment"):
        exact_reference(r)
    assert exact_reference(r, missing="none") is None
    # From 0: stay (0) forever; from 1: walk to 2, then to 3 (+2); from 2: +2 at once.
    ref = exact_reference(r, env=env)
    assert float(ref.optimum) == pytest.approx(0.5 * 0 + 0.25 * 2 + 0.25 * 2, abs=1e-15)
    m = env.model()
    V = np.zeros(4)
    for _ in range(3):
        V = np.where(m.terminal, 0.0, (m.R + m.P @ V).max(-1))
    assert float(ref.optimum) == pytest.approx(float(m.start_probs @ V), abs=1e-15)
    assert exact_reference(r, env=env, max_steps=1).optimum == pytest.approx(0.5, abs=1e-15)


def test_simple_grid_optimum_is_the_six_step_path():
    """Entering the goal earns +1, every other step -0.01 (SimpleGridWorld's docstring):
    the shortest path has 6 steps, 5 of them -0.01, so 0.95; within 5 steps the goal is out
    of reach and the best is 5 steps of -0.01 (float32 rewards, as the run's)."""
    env = jaxgrid.SimpleGridWorld(4)
    for H, best in ((100, 1 + 5 * STEP), (6, 1 + 5 * STEP), (5, 5 * STEP), (1, STEP)):
        r = jaxgrid.train(env, max_steps=H, **TINY)
        assert float(exact_reference(r).optimum) == pytest.approx(best, abs=1e-12)
    assert reference.optimal_returns(env, max_steps=6) == pytest.approx(1 + 5 * STEP, abs=1e-12)
    rewards = env.make_params(goal_reward=10.0, step_reward=-1.0)
    assert reference.optimal_returns(env, [rewards], max_steps=6)[0] == pytest.approx(5.0)


# --- greedy values --------------------------------------------------------------------------
@pytest.mark.parametrize("action_of, H, value", [
    (right_then_down, 100, 1 + 5 * STEP),    # an optimal path
    (right_then_down, 6, 1 + 5 * STEP),
    (right_then_down, 4, 4 * STEP),          # truncated before the goal
    (lambda row, col: UP, 20, 20 * STEP),    # bumps into the top wall until truncated
    (lambda row, col: DOWN if row < 3 else RIGHT, 10, 1 + 5 * STEP),  # the other one
])
def test_greedy_value_of_known_policies_on_the_simple_grid(action_of, H, value):
    """Exact on the deterministic grid: the frozen greedy agent's sampled returns (epsilon
    0, no learning) equal the exact greedy value, and so do the gaps."""
    env = jaxgrid.SimpleGridWorld(4)
    q = policy_table(env, action_of)
    r = jaxgrid.train(env, q_init=q, learn=False, epsilon=0.0, max_steps=H, n_episodes=3,
                      n_seeds=2, progress=False)
    ref = exact_reference(r)
    np.testing.assert_allclose(ref.greedy, value, atol=1e-12)
    np.testing.assert_allclose(r.returns, value, atol=1e-6)  # float32 sums
    np.testing.assert_allclose(ref.greedy_gap(), float(ref.optimum) - value, atol=1e-12)
    np.testing.assert_allclose(ref.online_gap(r, 3), ref.greedy_gap(), atol=1e-6)


def test_untouched_q_tables_are_first_maximum_policies():
    """An all-zero Q-table's greedy action is the first maximum, 0 = up: the agent bumps into
    the top wall until truncated (as Result.greedy_policy and the training loop)."""
    r = jaxgrid.train("simple", learn=False, epsilon=0.0, max_steps=7, **TINY)
    np.testing.assert_allclose(exact_reference(r).greedy, 7 * STEP, atol=1e-12)


def test_greedy_value_matches_the_sampler_on_the_stochastic_grid():
    """A fixed greedy policy on the noisy grid (p_success = 0.8, 30 steps): the mean of
    20,000 sampled returns from jaxgrid's own loop agrees with the exact greedy value,
    |z| < Z_MAX (normal tails of a mean of bounded returns: false-failure rate 1e-6)."""
    env = jaxgrid.StochasticGridWorld()
    q = policy_table(env, right_then_down)
    r = jaxgrid.train(env, env_params={"p_success": 0.8}, q_init=q, learn=False, epsilon=0.0,
                      max_steps=30, n_episodes=50, n_seeds=400, seed=7, progress=False)
    ref = exact_reference(r)
    exact = float(ref.greedy[0])
    np.testing.assert_allclose(ref.greedy, exact, rtol=0, atol=0)  # one policy, every seed
    G = r.returns.astype(np.float64).ravel()
    z = (G.mean() - exact) / (G.std(ddof=1) / np.sqrt(G.size))
    assert abs(z) < budget.Z_MAX, (G.mean(), exact, z)
    assert 0.0 < exact < float(ref.optimum)  # slips cost, and this path is not the best


@pytest.mark.parametrize("case", ["windy", "stochastic"])
def test_greedy_values_equal_the_solvers_policy_evaluation(case):
    """The early-stopping evaluation equals finite_horizon_evaluation of the one-hot greedy
    policies: on the windy grid after 30 episodes (many policies loop forever, gamma = 1)
    and on the noisy grid, undiscounted and discounted, for every setting."""
    from jaxgrid import solvers

    if case == "windy":
        kw = dict(alpha=0.5, gamma=1.0, n_episodes=30, max_steps=500)
        env = jaxgrid.WindyGridWorld()
    else:
        kw = dict(env_params={"p_success": [0.8, 0.5]}, alpha=0.5, gamma=[0.9, 1.0],
                  n_episodes=50, max_steps=100, discounted=True)
        env = jaxgrid.StochasticGridWorld()
    r = jaxgrid.train(env, epsilon=0.1, n_seeds=64, seed=3, progress=False, **kw)
    settings = r.settings() if r.axes else [{}]
    policies = r.greedy_policy().reshape(len(settings), 64, env.n_states)
    for quantity in ("return", "discounted"):
        ref = exact_reference(r, quantity=quantity)
        greedy = ref.greedy.reshape(len(settings), 64)
        for i, s in enumerate(settings):
            m = env.model(env.make_params(**{k: v for k, v in s.items() if k == "p_success"}))
            gamma = s.get("gamma", r.config["gamma"]) if quantity == "discounted" else 1.0
            V = solvers.finite_horizon_evaluation(m.P, m.R, m.terminal,
                                                  np.eye(env.n_actions)[policies[i]], gamma,
                                                  kw["max_steps"])
            np.testing.assert_allclose(greedy[i], m.start_value(V), rtol=0, atol=1e-12)
    if case == "windy":
        assert np.mean(ref.greedy_gap() > 1) > 0.1  # the loops are there


# --- the gaps of a trained seed set -------------------------------------------------------------
def test_q_learning_greedy_gap_is_zero_and_online_gap_positive():
    """Q-learning on the 4x4 grid with epsilon = 0.1: the greedy policies are optimal (>= 97%
    of 256 seeds with greedy gap 0; measured 4000/4000 by tests.calibrate: false-failure
    rate 4.6e-8 at the lower end of the rate's 99.9% interval), while the behaviour still
    explores: every seed's online gap is positive. Returns on this grid never exceed 0.95,
    so a seed's online gap is 0 only if all its last 100 episodes took a shortest path; each
    of the 6 steps leaves every shortest path with probability >= 0.1 * 2/4 (two of the four
    actions move away from the goal), so that has probability <= 0.95^600 < 1e-13 per seed."""
    r = jaxgrid.train("simple", n_seeds=QL_SEEDS, progress=False, **QL_SETTINGS)
    ref = exact_reference(r)
    greedy, online = ref.greedy_gap(), ref.online_gap(r, last=100)
    assert np.mean(np.abs(greedy) < 1e-12) >= QL_GREEDY_OPTIMAL
    assert np.all(online > 0) and online.mean() < 0.05
    frame = tables.summary_columns(r, 100, ref)["columns"]
    m, lo, hi = stats.mean_ci(online)
    assert (frame["online_gap_mean"][0], frame["online_gap_lo"][0],
            frame["online_gap_hi"][0]) == (m, lo, hi)
    assert lo > 0 and frame["optimum"][0] == pytest.approx(1 + 5 * STEP, abs=1e-12)
    assert frame["greedy_gap_mean"][0] == pytest.approx(greedy.mean(), abs=1e-15)


# --- the report -----------------------------------------------------------------------------
def test_report_prints_the_gaps_and_draws_the_optima(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert main(["sweep", "--env", "stochastic", "--p-success", "1.0,0.8", "--epsilon", "0.1",
                 "--alpha", "0.5", "--seeds", "32", "--episodes", "150", "--max-steps", "40",
                 "--out", str(out), "--no-progress"]) == 0
    capsys.readouterr()
    assert main(["report", str(out), "--last", "50"]) == 0
    text = capsys.readouterr().out
    header = next(line for line in text.splitlines() if line.lstrip().startswith("p_success"))
    assert header.split()[-9:] == ["optimum", "online", "gap", "95%", "CI", "greedy", "gap",
                                   "95%", "CI"]
    assert "max_steps=40, by finite-horizon DP" in text
    result = io.load(out)
    frame = result.summary_frame(last=50, gaps=True)
    assert list(frame.columns)[-7:] == ["optimum", "online_gap_mean", "online_gap_lo",
                                        "online_gap_hi", "greedy_gap_mean", "greedy_gap_lo",
                                        "greedy_gap_hi"]
    rows = [line for line in text.splitlines() if line.lstrip().startswith(("1.0", "0.8"))]
    assert len(rows) == 2
    for line, (_, row) in zip(rows, frame.iterrows(), strict=True):
        cells = line.split()
        assert cells[-7] == f"{row['optimum']:.4f}"
        assert cells[-6] == tables._number(row["online_gap_mean"])
        assert cells[-3] == tables._number(row["greedy_gap_mean"])
    env = result.environment()
    for i, p in enumerate((1.0, 0.8)):
        best = np_optimum(env, env.make_params(p_success=p), 40, 1.0)
        assert frame["optimum"][i] == pytest.approx(best, abs=1e-12)
    assert (out / "figures" / "learning_curves.png").read_bytes()[:4] == b"\x89PNG"


def test_report_without_an_exact_model_skips_the_gaps(tmp_path, capsys):
    pytest.importorskip("xarray")
    P = np.zeros((2, 2, 2))
    P[0, :, 1] = P[1, :, 1] = 1.0
    env = jaxgrid.TabularMDP(P, np.array([[1.0, 0.0], [0.0, 0.0]]), terminal=[False, True])
    path = jaxgrid.save(jaxgrid.train(env, max_steps=3, **TINY), tmp_path / "r.nc")
    assert main(["report", str(path), "--no-figures"]) == 0
    text = capsys.readouterr().out
    assert "no exact optimum or gaps: cannot rebuild the environment" in text
    assert "online gap" not in text and "IQM" in text


def test_learning_curves_draw_each_optimum_dashed_in_its_colour():
    pytest.importorskip("matplotlib")
    r = jaxgrid.train("stochastic", env_params={"p_success": [1.0, 0.6]}, max_steps=30,
                      n_episodes=20, n_seeds=4, progress=False)
    ref = exact_reference(r, greedy=False)
    ax = figures.learning_curves(r, reference=ref).axes[0]
    solid = [ln for ln in ax.get_lines() if ln.get_linestyle() == "-"]
    dashed = [ln for ln in ax.get_lines() if ln.get_linestyle() == "--" and len(ln.get_ydata())]
    assert len(solid) == len(dashed) == 2
    for curve, line, best in zip(solid, dashed, ref.optimum, strict=True):
        assert line.get_color() == curve.get_color()
        np.testing.assert_array_equal(line.get_ydata(), [best, best])
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels[-1] == "exact optimum within max_steps=30"
    same = figures.learning_curves(r, reference=list(ref.optimum)).axes[0]
    assert [ln.get_ydata()[0] for ln in same.get_lines() if ln.get_linestyle() == "--"
            and len(ln.get_ydata())] == list(ref.optimum)
    line = figures.optimum_line(ax, 0.5, label="optimum")
    assert line.get_linestyle() == "--" and line.get_label() == "optimum"


# --- bad input ------------------------------------------------------------------------------
def test_bad_input_fails_fast():
    r = jaxgrid.train("simple", max_steps=5, **TINY)
    other = jaxgrid.train("stochastic", env_params={"p_success": [1.0, 0.5]}, max_steps=5,
                          **TINY)
    with pytest.raises(ValueError, match="unknown quantity 'discount'.*'return', 'discounted'"):
        exact_reference(r, quantity="discount")
    with pytest.raises(ValueError, match="missing.*'raise', 'none'"):
        exact_reference(r, missing="skip")
    with pytest.raises(ValueError, match="max_steps must be a positive integer, got 0"):
        exact_reference(r, max_steps=0)
    with pytest.raises(TypeError, match="greedy must be True or False, got 1"):
        exact_reference(r, greedy=1)
    with pytest.raises(ValueError, match=r"env=StochasticGridWorld.*is not the environment"):
        exact_reference(r, env=jaxgrid.StochasticGridWorld())
    ref_other = exact_reference(other)
    with pytest.raises(ValueError, match=r"its optimum has shape \(2,\), the result's sweep"):
        tables.result_table(r, 2, ref_other)
    with pytest.raises(ValueError, match="recorded none; train with discounted=True"):
        exact_reference(r, quantity="discounted").online_gap(r)
    with pytest.raises(ValueError, match="the table compares undiscounted returns"):
        tables.summary_columns(r, 2, exact_reference(r, quantity="discounted"))
    with pytest.raises(ValueError, match="no greedy values"):
        exact_reference(r, greedy=False).greedy_gap()
    with pytest.raises(ValueError, match="env= is used only with gaps=True"):
        r.summary_frame(env=jaxgrid.SimpleGridWorld())
    with pytest.raises(ValueError, match="gamma must be a discount in"):
        reference.optimal_returns(jaxgrid.SimpleGridWorld(), max_steps=3, gamma=1.5)
    with pytest.raises(NoExactModel, match="has no exact model"):
        reference.optimal_returns(_NoModel(), max_steps=3)
    pytest.importorskip("matplotlib")
    with pytest.raises(ValueError, match="reference must be a Reference or 1 finite optima"):
        figures.learning_curves(r, reference=[0.9, 0.8])
    with pytest.raises(ValueError, match="value must be a finite number, got nan"):
        figures.optimum_line(figures.learning_curves(r).axes[0], float("nan"))


class _NoModel(jaxgrid.SimpleGridWorld):
    """A grid whose dynamics are sampled only (no ``outcomes``)."""

    def outcomes(self, s, a, params):
        raise NotImplementedError
