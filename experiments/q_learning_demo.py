# %% [markdown]
# # QLearningDemo, replicated across seeds
#
# The tutorial trains one Q-learning agent on the 4x4 grid world (alpha=0.1, gamma=0.99,
# epsilon=0.2, 1000 episodes of at most 100 steps; +1 at the goal, -0.01 per step) and
# prints a learning-progress table, the greedy policy as arrows and the max-Q map. It then
# claims that "arrows should point right and down along the optimal path, and the
# Q-values should be highest near the goal and decrease smoothly toward the start".
#
# One agent is one sample. Here every number is measured over many independent seeds
# (default 1000) in one `jaxgrid.train` call and given with a 95% confidence interval
# across seeds:
#
# * the learning-progress table (episode blocks 0, 100, 300, 500, 900; 100 episodes each);
# * the policy: the majority greedy action per cell across seeds and the fraction agreeing;
# * the max-Q map beside the exact optimum Q* (value iteration on `env.model()`);
# * the fraction of seeds whose greedy path from the start reaches the goal in the
#   optimal 6 steps (6 steps = every move is right or down).
#
# Run: `python experiments/q_learning_demo.py [--seeds N] [--episodes N] [--out DIR]
# [--quick]`, or open it as a notebook (see experiments/README.md).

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
from jaxgrid.report import exact_reference, format_ci, format_rate, grids  # noqa: E402
from jaxgrid.report.figures import band, majority_policy, optimum_line  # noqa: E402

ALPHA, GAMMA, EPSILON, MAX_STEPS = 0.1, 0.99, 0.2, 100
BLOCKS = (0, 100, 300, 500, 900)
#: A claim about "the" learned agent holds when at least this fraction of seeds shows it.
RATE = 0.9

# %% tags=["parameters"]
QUICK = False  # True (or JAXGRID_QUICK=1): 100 seeds x 300 episodes, in seconds

# %%
args = C.setup("q_learning_demo", "QLearningDemo across seeds", seeds=1000, episodes=1000,
               quick=QUICK, quick_size={"seeds": 100, "episodes": 300})


# %% [markdown]
# ## 1. Training and the learning-progress table
#
# Each row averages one seed's reward (and steps) over the 100 episodes of the block; the
# interval is across seeds. With epsilon=0.2 the agent keeps exploring, so even a perfect
# greedy policy averages more than the optimal 6 steps during training.

# %%
env = jaxgrid.make("simple")
res = jaxgrid.train(
    env, alpha=ALPHA, gamma=GAMMA, epsilon=EPSILON, n_episodes=args.episodes,
    max_steps=MAX_STEPS, n_seeds=args.seeds, seed=0,
)
print(f"trained {res.n_seeds} seeds x {res.n_episodes} episodes in {res.wall_time:.1f} s "
      f"({res.total_steps / res.wall_time / 1e6:.1f} M steps/s)")


# %%
def progress_table(res: jaxgrid.Result) -> None:
    rows = []
    for i in BLOCKS:
        if i >= res.n_episodes:
            continue
        j = min(i + 100, res.n_episodes)
        rows.append([f"{i}-{j - 1}", format_ci(*stats.mean_ci(res.returns[:, i:j].mean(-1))),
                     format_ci(*stats.mean_ci(res.lengths[:, i:j].mean(-1)), 2)])
    C.print_table(f"Q-learning training ({res.n_seeds} seeds, mean [95% CI])",
                  ["episodes", "avg reward", "avg steps"], rows)


def plot_learning(res: jaxgrid.Result, out: Path) -> Path:
    window = 1
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.6), layout="constrained")
    for ax, data, label in ((axes[0], res.returns, "reward per episode"),
                            (axes[1], res.lengths, "steps per episode")):
        lc = stats.learning_curve(data, axis_seed=0, window=window)
        band(ax, lc.episodes + 1, lc.mean, lc.lo, lc.hi,
               f"mean of {res.n_seeds} seeds, 95% CI")
        for b in BLOCKS:
            if b < res.n_episodes:
                ax.axvspan(b + 1, min(b + 101, res.n_episodes), color="grey", alpha=0.1, lw=0)
        ax.set_xscale("log")
        ax.set_xlabel("episode (log scale, 1 = first)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    # the best expected reward within max_steps (finite-horizon DP), from jaxgrid.report
    best = float(exact_reference(res, greedy=False).optimum)
    optimum_line(axes[0], best, label=f"exact optimum {best:.2f}")
    axes[1].axhline(6, color="k", ls=":", label="optimal path (6 steps)")
    axes[1].set_ylim(0, None)
    axes[1].legend(fontsize=8)
    axes[0].legend(fontsize=8, loc="lower right")
    fig.suptitle("QLearningDemo learning curve (shaded columns: the table's blocks)")
    return C.save_figure(fig, out, "learning_curve")


progress_table(res)
figs = {"learning": plot_learning(res, args.out)}


# %% [markdown]
# ## 2. Policy arrows and the greedy path
#
# The tutorial prints one agent's `argmax` arrows. Across seeds we show the majority arrow
# per cell and the fraction of seeds that agree, and follow each seed's own greedy policy
# from the start (the environment is deterministic): a path of exactly 6 steps is a
# shortest path, i.e. "right and down along the optimal path". Red glyphs mark cells whose
# majority action is not optimal under Q*.

# %%
def optimum(env) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    m = env.model()
    V, Q, _ = solvers.value_iteration(m.P, m.R, m.terminal, GAMMA)
    Q = np.asarray(Q)
    optimal = np.isclose(Q, Q.max(-1, keepdims=True), rtol=0.0, atol=1e-6)
    return np.asarray(V), Q, optimal


def plot_policy(env, res, steps, optimal, out: Path) -> Path:
    pol = res.greedy_policy()
    major, _ = majority_policy(pol, env.n_actions)
    path = grids.path_cells(env.model(), major, env.start_state)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2), layout="constrained",
                             width_ratios=[1, 1, 0.9])
    grids.policy_arrows(axes[0], env, pol, f"majority greedy action ({res.n_seeds} seeds)",
                  path=path, optimal=optimal)
    good = optimal[np.arange(env.n_states), pol].mean(0)
    good[env.goal_state] = np.nan
    grids.heatmap(axes[1], good.reshape(env.grid_shape),
                   "fraction of seeds whose greedy action is optimal", vmin=0, vmax=1,
                   fmt=".0%", label="fraction of seeds", nan_text="G")
    bins = np.arange(-1, max(8, steps.max()) + 2) - 0.5
    axes[2].hist(np.where(steps < 0, -1, steps), bins=bins, color="tab:blue")
    axes[2].axvline(6, color="k", ls=":", label="optimal: 6 steps")
    axes[2].set_title(f"greedy path from the start: {(steps == 6).mean():.1%} of seeds take "
                      "6 steps", fontsize=10)
    axes[2].set_xlabel("steps to the goal (-1: never reaches it)")
    axes[2].set_ylabel("seeds")
    axes[2].legend(fontsize=8)
    fig.suptitle("Policy (outlined: the majority policy's path from S; red glyph: majority "
                 "action not optimal)")
    return C.save_figure(fig, out, "policy")



V, Q, optimal = optimum(env)
pol = res.greedy_policy()
steps = grids.greedy_path_lengths(env.model(), pol, env.start_state)
major, frac = majority_policy(pol, env.n_actions)
rows, cols = env.grid_shape
print("\nLearned policy (majority greedy action across seeds, % agreeing):")
for r in range(rows):
    print("  " + " ".join(
        "   G    " if r * cols + c == env.goal_state
        else f" {env.action_glyphs[major[r * cols + c]]} {frac[r * cols + c]:4.0%} "
        for c in range(cols)))
lengths = np.where(steps < 0, np.nan, steps)
print(f"\nGreedy path from the start: {format_rate(int((steps == 6).sum()), res.n_seeds)} "
      f"of seeds reach the goal in the optimal 6 steps; {(steps < 0).mean():.1%} never reach "
      f"it; mean length {np.nanmean(lengths):.2f}")
figs["policy"] = plot_policy(env, res, steps, optimal, args.out)

# %% [markdown]
# ## 3. Max-Q map beside Q*
#
# "Decrease smoothly toward the start" is read as a local property: moving one cell away
# from the goal (every grid neighbour is one step closer or farther) always lowers
# max_a Q. We check it over the whole grid and, separately, along each seed's own greedy
# path (the states the agent actually uses). Q* satisfies both exactly.

# %%
def monotone_pairs(env) -> list[tuple[int, int]]:
    """Adjacent non-terminal (closer, farther) state pairs by distance to the goal."""
    rows, cols = env.grid_shape
    gr, gc = divmod(env.goal_state, cols)
    dist = {s: abs(s // cols - gr) + abs(s % cols - gc) for s in range(rows * cols)}
    pairs = []
    for s in range(rows * cols):
        for t in (s + 1, s + cols):
            if t >= rows * cols or (t == s + 1 and t % cols == 0):
                continue
            if env.goal_state in (s, t):
                continue
            pairs.append((s, t) if dist[s] < dist[t] else (t, s))
    return pairs


def plot_values(env, res, V, out: Path) -> Path:
    maxq = res.q.max(-1)
    learned = maxq.mean(0)
    fig, axes = plt.subplots(1, 3, figsize=(14, 4), layout="constrained")
    lo, hi = min(learned[:-1].min(), V[:-1].min()), 1.0
    shape = env.grid_shape
    grids.heatmap(axes[0], learned.reshape(shape),
                   f"learned max_a Q, mean of {res.n_seeds} seeds", vmin=lo, vmax=hi)
    grids.heatmap(axes[1], V.reshape(shape), "Q* (value iteration): max_a Q*", vmin=lo,
                   vmax=hi)
    bias = learned - V
    big = float(np.abs(bias).max()) or 1.0
    grids.heatmap(axes[2], bias.reshape(shape), "learned - Q* (negative: under-learned)",
                   vmin=-big, vmax=big, fmt="+.3f", cmap="RdBu")
    fig.suptitle("Max-Q per state; goal is terminal (0). Rarely visited corners stay low.")
    return C.save_figure(fig, out, "q_values")



maxq = res.q.max(-1)
print("\nQ-values (max per state): learned mean across seeds  |  Q*")
for r in range(rows):
    sl = slice(r * cols, (r + 1) * cols)
    print("  " + " ".join(f"{v:7.3f}" for v in maxq[:, sl].mean(0)) + "  |  "
          + " ".join(f"{v:7.3f}" for v in V[sl]))
figs["q_values"] = plot_values(env, res, V, args.out)

# %% [markdown]
# ## 4. Verdicts
#
# Each claim is turned into a per-seed yes/no property; it is SUPPORTED when the exact
# one-sided binomial test rejects "at most 90% of seeds show it" at the 5% level.

# %%
def verdicts(env, res, steps, optimal, figs) -> list[dict[str, Any]]:
    n = res.n_seeds
    out = []
    k = int((steps == 6).sum())
    pol = res.greedy_policy()
    on_opt = optimal[np.arange(env.n_states), pol][:, :-1].mean(-1)
    out.append(C.verdict(
        "arrows point right and down along the optimal path (greedy path = 6 steps)",
        k / n >= RATE and stats.rate_test(k, n, RATE) < C.ALPHA, stats.rate_test(k, n, RATE),
        f"{format_rate(k, n)} of seeds",
        why=f"threshold {RATE:.0%} of seeds; over all 15 non-goal cells the greedy action "
            f"is Q*-optimal in {format_ci(*stats.mean_ci(on_opt))} of cells per seed",
        figure=figs["policy"]))

    maxq = res.q.max(-1)
    pairs = np.asarray(monotone_pairs(env))
    ok_pairs = maxq[:, pairs[:, 0]] > maxq[:, pairs[:, 1]]
    grid_ok = ok_pairs.all(-1)
    # along each seed's own greedy path: max-Q increases at every step toward the goal
    path_ok = np.zeros(n, bool)
    model = env.model()
    for i in range(n):
        cells = grids.path_cells(model, pol[i], env.start_state)
        vals = maxq[i, [c for c in cells if c != env.goal_state]]
        path_ok[i] = cells[-1] == env.goal_state and bool(np.all(np.diff(vals) > 0))
    near = np.argmax(maxq[:, :-1], -1)
    cols = env.grid_shape[1]
    gr, gc = divmod(env.goal_state, cols)
    near_ok = (np.abs(near // cols - gr) + np.abs(near % cols - gc)) == 1
    kn = int(near_ok.sum())
    out.append(C.verdict(
        "Q-values are highest next to the goal",
        kn / n >= RATE and stats.rate_test(kn, n, RATE) < C.ALPHA, stats.rate_test(kn, n, RATE),
        f"{format_rate(kn, n)} of seeds have their largest max-Q in a cell next to the goal",
        figure=figs["q_values"]))
    kg, kp = int(grid_ok.sum()), int(path_ok.sum())
    worst = np.argsort(ok_pairs.mean(0))[:2]
    worst_txt = ", ".join(
        f"maxQ{divmod(int(pairs[w, 0]), cols)} > maxQ{divmod(int(pairs[w, 1]), cols)} holds in "
        f"{ok_pairs[:, w].mean():.0%}" for w in worst)
    out.append(C.verdict(
        "Q-values decrease smoothly toward the start (whole grid)",
        kg / n >= RATE and stats.rate_test(kg, n, RATE) < C.ALPHA, stats.rate_test(kg, n, RATE),
        f"{format_rate(kg, n)} of seeds monotone over all {len(pairs)} neighbour pairs; "
        f"{format_ci(*stats.mean_ci(ok_pairs.mean(-1)))} of pairs per seed",
        why=f"weakest pairs: {worst_txt}; cells off the greedy path are rarely visited with "
            "epsilon=0.2, so their values stay below Q* (see the learned - Q* panel)",
        figure=figs["q_values"]))
    out.append(C.verdict(
        "Q-values decrease smoothly toward the start (along the agent's greedy path)",
        kp / n >= RATE and stats.rate_test(kp, n, RATE) < C.ALPHA, stats.rate_test(kp, n, RATE),
        f"{format_rate(kp, n)} of seeds", figure=figs["q_values"]))
    return out



verdict_list = verdicts(env, res, steps, optimal, figs)

# %% [markdown]
# ## 5. Saved data

# %%
C.save_results(args.out, "q_learning_demo", res, greedy_steps=steps, q_star=Q)
report = C.finish(args, {"result": res, "verdicts": verdict_list, "figures": figs})
