# %% [markdown]
# # Exercise 1: windy grid world
#
# 7x10 grid, start (3, 0), goal (3, 7); columns 3-8 push the agent up after each action
# (1 cell; 2 cells in columns 6-7); -1 per step, 0 on entering the goal. Q-learning with
# epsilon=0.1, alpha=0.5, gamma=1.0 for 500 episodes. The tutorial asks for (a) the learned
# policy as arrows, (b) the average steps-to-goal over the last 50 episodes and (c) the
# number of states visited, and claims "the optimal path should curve to compensate for
# the wind". This is Sutton & Barto's Example 6.5, so we also draw their Figure 6.3:
# episodes completed against time steps.
#
# **Why `max_steps=10_000`.** The exercise sets no step limit. With Q initialised to 0 and
# -1 per step, the first episode is a long random-looking walk (about 950 steps on average,
# up to about 1400 over 1000 seeds). The tutorial's other loops stop at 100 steps; that cap
# here would truncate almost every early episode, cap the "steps to goal" numbers and bend
# the Figure 6.3 curve. 10 000 steps never binds (the script prints the number of truncated
# episodes, which should be 0).
#
# Run: `python experiments/windy.py [--seeds N] [--episodes N] [--out DIR]`.

# %%
from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent if "__file__" in globals() else Path.cwd()))

import _common as C  # noqa: E402

import jaxgrid  # noqa: E402
from jaxgrid import solvers, stats  # noqa: E402

ALPHA, GAMMA, EPSILON, MAX_STEPS = 0.5, 1.0, 0.1, 10_000
OPTIMAL_STEPS = 15
RATE = 0.9
UP, DOWN = 0, 2


# %% [markdown]
# ## 1. Training, (b) steps over the last 50 episodes, (c) states visited

# %%
def train(args) -> jaxgrid.Result:
    return jaxgrid.train(
        "windy", alpha=ALPHA, gamma=GAMMA, epsilon=EPSILON, n_episodes=args.episodes,
        max_steps=MAX_STEPS, n_seeds=args.seeds, seed=0,
    )


def reachable(env) -> int:
    """Number of states reachable from the start (breadth-first search on the model)."""
    P = np.asarray(env.model().P)
    seen, frontier = {env.start_state}, [env.start_state]
    while frontier:
        nxt = {int(t) for s in frontier for t in np.flatnonzero(P[s].sum(0))} - seen
        seen |= nxt
        frontier = list(nxt)
    return len(seen)


def report(env, res, steps) -> None:
    last = min(50, res.n_episodes)
    n = res.n_seeds
    truncated = int((res.lengths >= MAX_STEPS).sum())
    rows = [
        ["first episode length", C.fmt_ci(*stats.mean_ci(res.lengths[:, 0]), 1),
         f"max {res.lengths[:, 0].max()}"],
        [f"avg steps, last {last} episodes",
         C.fmt_ci(*stats.mean_ci(res.lengths[:, -last:].mean(-1)), 2), f"optimum {OPTIMAL_STEPS}"],
        [f"avg reward, last {last} episodes",
         C.fmt_ci(*stats.mean_ci(res.returns[:, -last:].mean(-1)), 2),
         f"optimum {-(OPTIMAL_STEPS - 1)}"],
        ["states visited", C.fmt_ci(*stats.mean_ci(res.states_visited), 2),
         f"range {res.states_visited.min()}-{res.states_visited.max()}; "
         f"{reachable(env)} of {env.n_states} reachable"],
        ["exploration actions", C.fmt_ci(*stats.mean_ci(res.explore_counts), 0), ""],
        [f"greedy path = {OPTIMAL_STEPS} steps", C.fmt_rate(int((steps == OPTIMAL_STEPS).sum()),
                                                             n), "fraction of seeds"],
        ["greedy path never reaches goal", C.fmt_rate(int((steps < 0).sum()), n),
         "fraction of seeds"],
        ["truncated episodes (any seed)", str(truncated), f"max_steps={MAX_STEPS}"],
    ]
    C.print_table(f"Windy grid, Q-learning ({n} seeds x {res.n_episodes} episodes, "
                  "mean [95% CI])", ["quantity", "value", "note"], rows)


# %% [markdown]
# ## 2. (a) Policy arrows
#
# Majority greedy action per cell across seeds (shade: fraction agreeing), the majority
# policy's path from S outlined, the wind strength under each column. Red glyphs: the
# majority action is not optimal under Q* (value iteration with gamma=1 on `env.model()`;
# it converges because every step costs -1).

# %%
def plot_policy(env, res, optimal, out: Path) -> Path:
    pol = res.greedy_policy()
    model = env.model()
    major, _ = C.majority_policy(pol, env.n_actions)
    path = C.path_cells(model, major, env.start_state)
    fig, ax = plt.subplots(figsize=(10, 5.2), layout="constrained")
    C.plot_policy(ax, env, pol, f"majority greedy action across {res.n_seeds} seeds "
                  f"(outlined: its path, {len(path) - 1} steps)", path=path, optimal=optimal)
    wind = np.asarray(env.default_params().wind)
    ax.set_xticks(range(env.cols), [f"{c}\nwind {w}" for c, w in enumerate(wind)])
    return C.save_figure(fig, out, "policy")


# %% [markdown]
# ## 3. Episodes completed vs time steps (Sutton & Barto, Figure 6.3)
#
# For each seed, the number of episodes finished after t time steps (cumulative episode
# lengths on x); mean across seeds with a 95% band. x stops where the fastest seed has
# finished all its episodes, so no seed is censored. Sutton & Barto's Sarsa curve reaches
# about 170 episodes at 8000 steps; the dotted line has the slope of the 15-step optimum.

# %%
def episodes_vs_steps(res, n_points: int = 300) -> tuple[np.ndarray, np.ndarray]:
    cum = np.cumsum(res.lengths.astype(np.int64), axis=-1)
    t = np.linspace(0, cum[:, -1].min(), n_points)
    done = np.stack([np.searchsorted(c, t, side="right") for c in cum])
    return t, done


def plot_episodes(res, out: Path) -> Path:
    t, done = episodes_vs_steps(res)
    m, lo, hi = stats.mean_ci(done, axis=0)
    fig, ax = plt.subplots(figsize=(7, 4.5), layout="constrained")
    C.band(ax, t, m, lo, hi, f"Q-learning, mean of {res.n_seeds} seeds (95% CI)")
    p10, p90 = np.percentile(done, [10, 90], axis=0)
    ax.plot(t, p10, color="tab:blue", lw=0.7, ls="--", label="10th / 90th percentile seed")
    ax.plot(t, p90, color="tab:blue", lw=0.7, ls="--")
    x0 = t[-1] * 0.6
    y0 = np.interp(x0, t, m)
    xs = np.array([x0, t[-1]])
    ax.plot(xs, y0 + (xs - x0) / OPTIMAL_STEPS, "k:", label="slope 1 episode / 15 steps")
    ax.plot([8000], [170], "rx", ms=9, mew=2,
            label="Sutton & Barto Fig. 6.3 (Sarsa): ~170 episodes at 8000 steps")
    ax.set_xlabel("time steps")
    ax.set_ylabel("episodes completed")
    ax.set_title("Windy grid world: episodes vs time steps (cf. Sutton & Barto Fig. 6.3)",
                 fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    return C.save_figure(fig, out, "episodes_vs_steps")


# %% [markdown]
# ## 4. Verdict
#
# "The optimal path should curve to compensate for the wind" is read as: the seed's greedy
# path from the start reaches the goal in the optimal 15 steps (any such path has to go
# around the wind; the straight line of 7 right moves is blown off course). We also report
# how many of those paths contain a move against the wind (down). SUPPORTED when the exact
# one-sided binomial test rejects "at most 90% of seeds" at the 5% level.

# %%
def verdicts(env, res, steps, figs) -> list[dict[str, Any]]:
    n = res.n_seeds
    k = int((steps == OPTIMAL_STEPS).sum())
    pol = res.greedy_policy()
    model = env.model()
    downs = np.array([
        any(pol[i, s] == DOWN for s in C.path_cells(model, pol[i], env.start_state)[:-1])
        for i in range(n)])
    opt = steps == OPTIMAL_STEPS
    p = C.rate_test(k, n, RATE)
    other = np.unique(steps[(steps > 0) & ~opt]).tolist()
    return [C.verdict(
        "the greedy path curves to compensate for the wind (optimal 15 steps)",
        k / n >= RATE and p < C.ALPHA, p, f"{C.fmt_rate(k, n)} of seeds",
        why=f"{downs[opt].mean() if opt.any() else 0:.1%} of the 15-step paths move down "
            f"against the wind after being carried up; {n - k} seeds are not optimal "
            f"(path lengths {other or 'none'}, {int((steps < 0).sum())} never reach the goal)",
        figure=figs["policy"])]


# %%
def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    args = C.parse_args(argv, "windy", "Exercise 1: windy grid world", seeds=1000,
                        episodes=500)
    env = jaxgrid.make("windy")
    res = train(args)
    print(f"trained {res.n_seeds} seeds x {res.n_episodes} episodes in {res.wall_time:.1f} s "
          f"({res.total_steps / res.wall_time / 1e6:.1f} M steps/s)")
    m = env.model()
    V, Q, _ = solvers.value_iteration(m.P, m.R, m.terminal, GAMMA)
    Q = np.asarray(Q)
    optimal = np.isclose(Q, Q.max(-1, keepdims=True), rtol=0.0, atol=1e-6)
    print(f"value iteration: V*(start) = {float(V[env.start_state]):.1f} "
          f"(the optimal path takes {OPTIMAL_STEPS} steps)")
    steps = C.greedy_path_lengths(m, res.greedy_policy(), env.start_state)
    report(env, res, steps)
    major, frac = C.majority_policy(res.greedy_policy(), env.n_actions)
    print("\n(a) Learned policy (majority greedy action; G goal, S start):")
    rows, cols = env.grid_shape
    for r in range(rows):
        print("  " + " ".join("G" if r * cols + c == env.goal_state
                              else env.action_glyphs[major[r * cols + c]] for c in range(cols)))
    print("  " + " ".join(str(w) for w in np.asarray(env.default_params().wind)) + "  (wind)")
    figs = {"policy": plot_policy(env, res, optimal, args.out),
            "episodes": plot_episodes(res, args.out)}
    out = verdicts(env, res, steps, figs)
    C.save_results(args.out, "windy", res, greedy_steps=steps)
    return C.finish(args, {"result": res, "verdicts": out, "figures": figs})


if __name__ == "__main__":
    main(C.notebook_argv())
