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
# Run: `python experiments/windy.py [--seeds N] [--episodes N] [--out DIR] [--quick]`, or
# open it as a notebook (see experiments/README.md).

# %%
from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent if "__file__" in globals() else Path.cwd()))

import _common as C  # noqa: E402

import jaxgrid  # noqa: E402
from jaxgrid import solvers, stats  # noqa: E402
from jaxgrid.report import format_ci, format_rate, grids  # noqa: E402
from jaxgrid.report.figures import band, majority_policy  # noqa: E402

ALPHA, GAMMA, EPSILON, MAX_STEPS = 0.5, 1.0, 0.1, 10_000
OPTIMAL_STEPS = 15
RATE = 0.9
UP, DOWN = 0, 2

# %% tags=["parameters"]
QUICK = False  # True (or JAXGRID_QUICK=1): 64 seeds x 200 episodes, in seconds

# %%
args = C.setup("windy", "Exercise 1: windy grid world", seeds=1000, episodes=500,
               quick=QUICK, quick_size={"seeds": 64, "episodes": 200})


# %% [markdown]
# ## 1. Training, (b) steps over the last 50 episodes, (c) states visited

# %%
env = jaxgrid.make("windy")
res = jaxgrid.train(
    env, alpha=ALPHA, gamma=GAMMA, epsilon=EPSILON, n_episodes=args.episodes,
    max_steps=MAX_STEPS, n_seeds=args.seeds, seed=0,
)
print(f"trained {res.n_seeds} seeds x {res.n_episodes} episodes in {res.wall_time:.1f} s "
      f"({res.total_steps / res.wall_time / 1e6:.1f} M steps/s)")
model = env.model()
V, Q, _ = solvers.value_iteration(model.P, model.R, model.terminal, GAMMA)
Q = np.asarray(Q)
optimal = np.isclose(Q, Q.max(-1, keepdims=True), rtol=0.0, atol=1e-6)
print(f"value iteration: V*(start) = {float(V[env.start_state]):.1f} "
      f"(the optimal path takes {OPTIMAL_STEPS} steps)")
steps = grids.greedy_path_lengths(model, res.greedy_policy(), env.start_state)


# %%
def reachable(env) -> int:
    """Number of states reachable from the start (breadth-first search on the model)."""
    P = np.asarray(env.model().P)
    seen, frontier = {env.start_state}, [env.start_state]
    while frontier:
        nxt = {int(t) for s in frontier for t in np.flatnonzero(P[s].sum(0))} - seen
        seen |= nxt
        frontier = list(nxt)
    return len(seen)


def print_summary(env, res, steps) -> None:
    last = min(50, res.n_episodes)
    n = res.n_seeds
    truncated = int((res.lengths >= MAX_STEPS).sum())
    rows = [
        ["first episode length", format_ci(*stats.mean_ci(res.lengths[:, 0]), 1),
         f"max {res.lengths[:, 0].max()}"],
        [f"avg steps, last {last} episodes",
         format_ci(*stats.mean_ci(res.lengths[:, -last:].mean(-1)), 2), f"optimum {OPTIMAL_STEPS}"],
        [f"avg reward, last {last} episodes",
         format_ci(*stats.mean_ci(res.returns[:, -last:].mean(-1)), 2),
         f"optimum {-(OPTIMAL_STEPS - 1)}"],
        ["states visited", format_ci(*stats.mean_ci(res.states_visited), 2),
         f"range {res.states_visited.min()}-{res.states_visited.max()}; "
         f"{reachable(env)} of {env.n_states} reachable"],
        ["exploration actions", format_ci(*stats.mean_ci(res.explore_counts), 0), ""],
        [f"greedy path = {OPTIMAL_STEPS} steps", format_rate(int((steps == OPTIMAL_STEPS).sum()),
                                                             n), "fraction of seeds"],
        ["greedy path never reaches goal", format_rate(int((steps < 0).sum()), n),
         "fraction of seeds"],
        ["truncated episodes (any seed)", str(truncated), f"max_steps={MAX_STEPS}"],
    ]
    C.print_table(f"Windy grid, Q-learning ({n} seeds x {res.n_episodes} episodes, "
                  "mean [95% CI])", ["quantity", "value", "note"], rows)


print_summary(env, res, steps)
major, frac = majority_policy(res.greedy_policy(), env.n_actions)
print("\n(a) Learned policy (majority greedy action; G goal, S start):")
for r in range(env.rows):
    print("  " + " ".join("G" if r * env.cols + c == env.goal_state
                          else env.action_glyphs[major[r * env.cols + c]]
                          for c in range(env.cols)))
print("  " + " ".join(str(w) for w in np.asarray(env.default_params().wind)) + "  (wind)")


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
    major, _ = majority_policy(pol, env.n_actions)
    path = grids.path_cells(model, major, env.start_state)
    fig, ax = plt.subplots(figsize=(10, 5.2), layout="constrained")
    grids.policy_arrows(ax, env, pol, f"majority greedy action across {res.n_seeds} seeds "
                  f"(outlined: its path, {len(path) - 1} steps)", path=path, optimal=optimal)
    wind = np.asarray(env.default_params().wind)
    ax.set_xticks(range(env.cols), [f"{c}\nwind {w}" for c, w in enumerate(wind)])
    return C.save_figure(fig, out, "policy")


figs = {"policy": plot_policy(env, res, optimal, args.out)}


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
    band(ax, t, m, lo, hi, f"Q-learning, mean of {res.n_seeds} seeds (95% CI)")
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


figs["episodes"] = plot_episodes(res, args.out)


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
        any(pol[i, s] == DOWN for s in grids.path_cells(model, pol[i], env.start_state)[:-1])
        for i in range(n)])
    opt = steps == OPTIMAL_STEPS
    p = stats.rate_test(k, n, RATE)
    other = np.unique(steps[(steps > 0) & ~opt]).tolist()
    return [C.verdict(
        "the greedy path curves to compensate for the wind (optimal 15 steps)",
        k / n >= RATE and p < C.ALPHA, p, f"{format_rate(k, n)} of seeds",
        why=f"{downs[opt].mean() if opt.any() else 0:.1%} of the 15-step paths move down "
            f"against the wind after being carried up; {n - k} seeds are not optimal "
            f"(path lengths {other or 'none'}, {int((steps < 0).sum())} never reach the goal)",
        figure=figs["policy"])]



verdict_list = verdicts(env, res, steps, figs)

# %% [markdown]
# ## 5. Saved data

# %%
C.save_results(args.out, "windy", res, greedy_steps=steps)
report = C.finish(args, {"result": res, "verdicts": verdict_list, "figures": figs})
