# %% [markdown]
# # Exercise 2: epsilon decay comparison
#
# Four Q-learning agents on the 4x4 grid world (alpha=0.1, gamma=0.99, 1000 episodes of at
# most 100 steps), differing only in the exploration schedule:
#
# | schedule | epsilon at episode e |
# |---|---|
# | fixed 0.1 | 0.1 |
# | linear | 1.0 -> 0.01 linearly over the 1000 episodes |
# | exponential | 0.99^e |
# | fixed 0.5 | 0.5 |
#
# The tutorial asks for the average reward per 100-episode block, the total number of
# exploration actions and the final policy quality (average reward over 100 greedy-only test
# episodes), and claims "the linear and exponential decay agents should outperform both
# fixed schedules".
#
# All four schedules train in ONE `jaxgrid.train` call (a list of epsilons is a sweep axis);
# seed i of every schedule uses the same random key, so schedules are compared paired by
# seed (common random numbers). The greedy test replays each learned table with learning
# off (`learn=False`, epsilon=0, `q_init` = the learned tables).
#
# Run: `python experiments/epsilon_decay.py [--seeds N] [--episodes N] [--out DIR]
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
from jaxgrid import stats  # noqa: E402
from jaxgrid.report import exact_reference, format_ci, format_rate  # noqa: E402
from jaxgrid.report.figures import band, optimum_line  # noqa: E402

ALPHA, GAMMA, MAX_STEPS = 0.1, 0.99, 100
TEST_EPISODES = 100
NAMES = ("fixed 0.1", "linear 1.0->0.01", "exponential 0.99^e", "fixed 0.5")
DECAY, FIXED = (1, 2), (0, 3)
ENV = jaxgrid.make("simple")


def schedules(n_episodes: int) -> list[Any]:
    return [0.1, f"linear:1.0:0.01:{n_episodes}", "exp:1.0:0.99", 0.5]


# %% tags=["parameters"]
QUICK = False  # True (or JAXGRID_QUICK=1): 100 seeds x 300 episodes, in seconds

# %%
args = C.setup("epsilon_decay", "Exercise 2: epsilon decay comparison", seeds=1000,
               episodes=1000, quick=QUICK, quick_size={"seeds": 100, "episodes": 300})


# %% [markdown]
# ## 1. Training (one call, four schedules) and the greedy test

# %%
res = jaxgrid.train(
    ENV, alpha=ALPHA, gamma=GAMMA, epsilon=schedules(args.episodes),
    n_episodes=args.episodes, max_steps=MAX_STEPS, n_seeds=args.seeds, seed=0,
)
S, A = res.q.shape[-2:]
test = jaxgrid.train(
    ENV, alpha=ALPHA, gamma=GAMMA, epsilon=0.0, n_episodes=TEST_EPISODES,
    max_steps=MAX_STEPS, n_seeds=res.q[..., 0, 0].size, seed=1,
    q_init=res.q.reshape(-1, S, A), learn=False,
)
print(f"trained 4 schedules x {res.n_seeds} seeds x {res.n_episodes} episodes in "
      f"{res.wall_time:.1f} s; greedy test in {test.wall_time:.1f} s")
eps_table = np.stack([jaxgrid.schedules.parse(s).values(res.n_episodes)
                      if isinstance(s, str) else np.full(res.n_episodes, s)
                      for s in schedules(res.n_episodes)])
test_returns = test.returns.reshape(4, res.n_seeds, -1).mean(-1)
# The best expected reward within MAX_STEPS (finite-horizon DP, gamma=1): 0.95, the 6-step
# path (five -0.01 steps, then +1); the same for every schedule.
OPTIMAL_RETURN = float(exact_reference(res, greedy=False).optimum.flat[0])
print(f"exact optimum within {MAX_STEPS} steps: {OPTIMAL_RETURN:.4f}")


# %% [markdown]
# ## 2. Tables: block averages, exploration, greedy test
#
# Rows are 100-episode blocks; each cell is the mean over seeds of the seed's block-average
# reward with a 95% t-interval. The greedy test is deterministic here (epsilon=0 in a
# deterministic grid), so each seed's 100 test episodes are identical; the number is the
# reward of the greedy path (0.95 for the 6-step optimum, -1.0 for a policy that never
# reaches the goal within 100 steps).

# %%
def tables(res, test_returns, eps_table) -> None:
    E = res.n_episodes
    block = 100 if E >= 200 else max(1, E // 5)
    rows = []
    for b in range(0, E - block + 1, block):
        rows.append([f"{b}-{b + block - 1}"]
                    + [format_ci(*stats.mean_ci(res.returns[k, :, b:b + block].mean(-1)))
                       for k in range(4)])
    C.print_table(f"Average reward per {block}-episode block ({res.n_seeds} seeds, mean "
                  "[95% CI])", ["episodes", *NAMES], rows)
    rows = [
        ["mean epsilon", *(f"{eps_table[k].mean():.3f}" for k in range(4))],
        ["total exploration actions",
         *(format_ci(*stats.mean_ci(res.explore_counts[k]), 0) for k in range(4))],
        ["total steps", *(format_ci(*stats.mean_ci(res.lengths[k].sum(-1)), 0) for k in range(4))],
        ["avg training reward (all)",
         *(format_ci(*stats.mean_ci(res.returns[k].mean(-1))) for k in range(4))],
        [f"greedy test reward ({TEST_EPISODES} ep.)",
         *(format_ci(*stats.mean_ci(test_returns[k])) for k in range(4))],
        ["greedy test optimal (0.95)",
         *(format_rate(int(np.isclose(test_returns[k], OPTIMAL_RETURN, atol=1e-4).sum()),
                      res.n_seeds) for k in range(4))],
    ]
    C.print_table("Per schedule", ["quantity", *NAMES], rows)


tables(res, test_returns, eps_table)

# %%
def plot_training(res, eps_table, out: Path) -> Path:
    E = res.n_episodes
    window = 20 if E >= 200 else max(1, E // 10)
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.2), layout="constrained")
    for k, name in enumerate(NAMES):
        lc = stats.learning_curve(res.returns[k], axis_seed=0, window=window)
        band(axes[0], lc.episodes, lc.mean, lc.lo, lc.hi, name)
        band(axes[1], lc.episodes, lc.mean, lc.lo, lc.hi, name)
        axes[2].plot(np.arange(E), eps_table[k], label=name)
    axes[0].set_ylabel(f"reward per episode ({window}-episode blocks, 95% CI)")
    axes[0].set_title("training reward")
    optimum_line(axes[0], OPTIMAL_RETURN, label=f"exact optimum {OPTIMAL_RETURN:.2f}")
    axes[1].set_ylim(0.85, 0.955)
    optimum_line(axes[1], OPTIMAL_RETURN, label=f"exact optimum {OPTIMAL_RETURN:.2f}")
    axes[1].set_title("zoom: 0.85-0.95")
    axes[2].set_ylabel("epsilon")
    axes[2].set_title("schedules")
    for ax in axes:
        ax.set_xlabel("episode")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return C.save_figure(fig, out, "training_curves")


figs = {"training": plot_training(res, eps_table, args.out)}

# %%
def plot_test(res, test_returns, out: Path) -> Path:
    fig, axes = plt.subplots(1, 3, figsize=(15, 4), layout="constrained")
    x = np.arange(4)
    for ax, data, title in (
        (axes[0], res.returns.mean(-1), "average training reward (all episodes)"),
        (axes[1], res.returns[..., -min(100, res.n_episodes):].mean(-1),
         "average training reward, last 100 episodes"),
        (axes[2], test_returns, f"greedy test reward ({TEST_EPISODES} episodes)"),
    ):
        m, lo, hi = stats.mean_ci(data, axis=-1)
        for k in range(4):
            ax.errorbar([k], [m[k]], yerr=[[m[k] - lo[k]], [hi[k] - m[k]]], fmt="o", ms=7,
                        color=f"C{k}", ecolor="k", capsize=5)
        span = max(float(hi.max() - lo.min()), 0.01)
        ax.set_ylim(float(lo.min()) - 0.25 * span, float(hi.max()) + 0.25 * span)
        for k in range(4):
            ax.annotate(f"{m[k]:.4f}", (k, m[k]), xytext=(8, 0), textcoords="offset points",
                        va="center", fontsize=8)
        ax.set_xlim(-0.5, 3.7)
        ax.set_xticks(x, [n.replace(" ", "\n", 1) for n in NAMES], fontsize=8)
        ax.set_title(title)
        ax.grid(alpha=0.3, axis="y")
    axes[2].axhline(OPTIMAL_RETURN, color="k", ls=":", lw=1)
    fig.suptitle(f"Mean across {res.n_seeds} seeds with 95% CI (each panel has its own y range)")
    return C.save_figure(fig, out, "comparison")


figs["comparison"] = plot_test(res, test_returns, args.out)


# %% [markdown]
# ## 3. Verdicts
#
# "Linear and exponential decay outperform both fixed schedules" is four comparisons
# (each decay schedule against each fixed one). For every metric we test each one-sided
# (decay > fixed), paired by seed with the paired t-test, Holm-corrected over the four;
# the claim is SUPPORTED for a metric when all four are significant at 5%. Welch and
# Mann-Whitney (unpaired) p-values and effect sizes (Cohen's d_z of the paired differences,
# probability of improvement) are printed alongside. The metrics: average training reward
# over all episodes (what the agent collected while learning), over the last 100 episodes,
# and the greedy test reward (final policy quality).

# %%
def verdicts(res, test_returns, eps_table, figs) -> list[dict[str, Any]]:
    last = min(100, res.n_episodes)
    metrics = {
        "training reward (all episodes)": (res.returns.mean(-1), figs["training"]),
        f"training reward (last {last} episodes)": (res.returns[..., -last:].mean(-1),
                                                    figs["comparison"]),
        "greedy test reward": (test_returns, figs["comparison"]),
    }
    out = []
    for metric, (data, fig) in metrics.items():
        comps = [(d, f, stats.compare_paired(data[d], data[f])) for d in DECAY for f in FIXED]
        adj = stats.holm([c["p_paired"] for _, _, c in comps])
        rows = [[f"{NAMES[d]} vs {NAMES[f]}", f"{c['diff']:+.4f} [{c['lo']:+.4f}, {c['hi']:+.4f}]",
                 C.fmt_p(a), C.fmt_p(c["p_welch"]), C.fmt_p(c["p_mw"]), f"{c['dz']:+.2f}",
                 f"{c['poi']:.3f}"] for (d, f, c), a in zip(comps, adj, strict=True)]
        C.print_table(f"{metric}: decay - fixed (paired by seed)",
                      ["comparison", "mean diff [95% CI]", "p paired (Holm)", "p Welch",
                       "p Mann-Whitney", "d_z", "P(decay>fixed)"], rows)
        ok = all(a < C.ALPHA and c["diff"] > 0 for (_, _, c), a in zip(comps, adj, strict=True))
        worst = int(np.argmax(adj))
        d, f, c = comps[worst]
        why = ""
        if all(c2["identical"] for _, _, c2 in comps):
            opt = np.isclose(data, OPTIMAL_RETURN, atol=1e-4).mean(-1)
            why = ("every seed of every schedule gets the same value: "
                   + ", ".join(f"{n} {o:.1%} optimal" for n, o in zip(NAMES, opt, strict=True))
                   + "; all four schedules learn the 6-step greedy path, so there is nothing "
                     "to outperform")
        elif not ok:
            losers = [f"{NAMES[d2]} vs {NAMES[f2]} (diff {c2['diff']:+.4f}, p={a2:.2g})"
                      for (d2, f2, c2), a2 in zip(comps, adj, strict=True)
                      if not (a2 < C.ALPHA and c2["diff"] > 0)]
            why = ("fails for " + "; ".join(losers) + "; mean epsilon over training: "
                   + ", ".join(f"{n} {e:.3f}" for n, e in zip(NAMES, eps_table.mean(-1),
                                                               strict=True)))
        out.append(C.verdict(
            f"linear and exponential decay outperform both fixed schedules [{metric}]",
            ok, float(adj[worst]),
            f"weakest pair {NAMES[d]} - {NAMES[f]} = {c['diff']:+.4f} "
            f"[{c['lo']:+.4f}, {c['hi']:+.4f}], d_z={c['dz']:+.2f}",
            why=why, figure=fig))
    return out



verdict_list = verdicts(res, test_returns, eps_table, figs)

# %% [markdown]
# ## 4. Saved data

# %%
C.save_results(args.out, "epsilon_decay", res, greedy_test_returns=test_returns,
               epsilon=eps_table)
report = C.finish(args, {"result": res, "test": test, "verdicts": verdict_list,
                         "figures": figs})
