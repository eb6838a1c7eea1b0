# %% [markdown]
# # Exploration vs exploitation: epsilon-greedy on the 4x4 grid world
#
# The tutorial trains one Q-learning agent per epsilon in {0, 0.1, 0.3, 1.0} (500 episodes of
# at most 50 steps, alpha=0.1, gamma=0.99) and prints the average reward over the last 100
# episodes and the number of states visited. One run per epsilon cannot tell a real
# difference from luck, so here every epsilon trains `--seeds` independent agents (1000 by
# default) in a single `jaxgrid.train` call with `epsilon` as a sweep list, and every number
# comes with a 95% confidence interval across seeds.
#
# Claims checked against the data:
#
# * "The sweet spot (usually around 0.1) lets the agent mostly exploit its best known
#   strategy while occasionally trying something new": is epsilon=0.1 the best of the four
#   on last-100 reward? (one-sided paired t-tests of 0.1 against each other epsilon,
#   Holm-corrected).
# * "With epsilon=0.0, the agent never explores -- it picks the first action that worked and
#   sticks with it, missing potentially better strategies": does epsilon=0 end up worse
#   than epsilon=0.1 (and visit fewer states)?
#
# Seeds are paired across epsilons: seed i of every setting uses the same random key
# (common random numbers), so paired tests are valid and more powerful than unpaired ones.
#
# Run: `python experiments/exploration.py [--seeds N] [--episodes N] [--out DIR] [--quick]`,
# or open it as a notebook (see experiments/README.md).

# %%
from __future__ import annotations

import sys
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent if "__file__" in globals() else Path.cwd()))

import _common as C  # noqa: E402

import jaxgrid  # noqa: E402
from jaxgrid import solvers, stats  # noqa: E402
from jaxgrid.report import format_ci, format_rate, reference  # noqa: E402
from jaxgrid.report.figures import optimum_line  # noqa: E402

C.set_plot_style()

DESCRIPTION = "Epsilon-greedy Q-learning for epsilon in {0, 0.1, 0.3, 1.0} across many seeds."
EPSILONS = [0.0, 0.1, 0.3, 1.0]
ALPHA, GAMMA, MAX_STEPS = 0.1, 0.99, 50
ENV = jaxgrid.make("simple")

# %% tags=["parameters"]
QUICK = False  # True (or JAXGRID_QUICK=1): 64 seeds x 200 episodes, in seconds

# %%
args = C.setup("exploration", DESCRIPTION, seeds=1000, episodes=500, quick=QUICK,
               quick_size={"seeds": 64, "episodes": 200})
report = C.new_report()
last = min(100, args.episodes)

# %% [markdown]
# ## Train every epsilon at once
# One compiled call trains `4 x seeds` agents. Q starts at 0 everywhere (the tutorial's
# lazily created zero rows) and greedy ties go to the first action (`np.argmax`), as in the
# tutorial. The final greedy policy of each agent is scored exactly: its undiscounted
# 50-step return from the start, by finite-horizon policy evaluation on the known model.


# %%
def greedy_start_return(q: np.ndarray, horizon: int = MAX_STEPS) -> np.ndarray:
    """Exact undiscounted ``horizon``-step return from the start of each greedy policy
    (first-max ties, like np.argmax), each distinct policy evaluated once."""
    policies = np.argmax(q, axis=-1)
    unique, inverse = np.unique(policies.reshape(-1, ENV.n_states), axis=0, return_inverse=True)
    values = reference.policy_returns(ENV.model(), unique, 1.0, horizon)
    return values[inverse.reshape(-1)].reshape(policies.shape[:-1])


def optimal_start_return() -> float:
    model = ENV.model()
    _, Q, _ = solvers.value_iteration(model.P, model.R, model.terminal, GAMMA)
    return float(greedy_start_return(np.asarray(Q)))


def train_all(args, report, *, q_init: float = 0.0, epsilons=EPSILONS, n_seeds=None, seed=0,
              name="exploration"):
    result = jaxgrid.train(
        ENV, algo="q_learning", alpha=ALPHA, gamma=GAMMA, epsilon=list(epsilons),
        n_episodes=args.episodes, max_steps=MAX_STEPS, n_seeds=n_seeds or args.seeds,
        seed=seed, q_init=q_init,
    )
    print(f"trained {result.returns.shape[0]} x {result.n_seeds} agents (Q0={q_init}), "
          f"{result.total_steps:,} steps in {result.wall_time:.1f} s")
    report["data"] += C.save_results(args.out, name, result)
    return result


optimum = optimal_start_return()
result = train_all(args, report)


# %% [markdown]
# ## The tutorial's table, with 95% CIs across seeds
# `avg reward (last 100)` and `states visited` are the tutorial's columns. Two more columns
# explain them: the number of exploration actions (epsilon coin flips that came up
# "explore"), and the fraction of seeds whose final greedy policy is optimal (its exact
# 50-step return from the start equals the optimum, 0.95 = 1 - 5 x 0.01).


# %%
def summary_table(result, last: int, optimum: float) -> dict:
    final = result.final_return(last)  # (eps, seed)
    visited = result.states_visited.astype(float)
    explore = result.explore_counts.astype(float)
    is_opt = np.isclose(greedy_start_return(result.q), optimum, atol=1e-5)
    s = {"final": final, "visited": visited, "explore": explore, "is_opt": is_opt,
         "f": stats.mean_ci(final), "v": stats.mean_ci(visited), "e": stats.mean_ci(explore)}
    n = result.n_seeds
    rows = []
    for i, eps in enumerate(result.coords["epsilon"]):
        k = int(is_opt[i].sum())
        rows.append([
            f"{eps:.1f}",
            format_ci(*(c[i] for c in s["f"]), 4),
            format_ci(*(c[i] for c in s["v"]), 2),
            format_ci(*(c[i] for c in s["e"]), 1),
            format_rate(k, n),
        ])
    C.print_table(f"Exploration vs Exploitation (Q0={result.config['q_init']}; mean [95% CI] "
                f"over {n} seeds)", ["eps", f"avg reward (last {last})", "states visited",
                                     "exploration actions", "greedy policy optimal"], rows)
    return s


s = summary_table(result, last, optimum)


# %% [markdown]
# ## Learning curves
# Mean return per 10-episode block with a pointwise 95% t-band across seeds; the right panel
# zooms into the last episodes of the three exploiting agents.


# %%
def plot_curves(result, optimum: float, out: Path, report) -> None:
    n_ep = result.n_episodes
    window = 10 if n_ep >= 20 else 1
    curve = stats.learning_curve(result.returns, axis_seed=-2, window=window)
    colors = plt.cm.viridis(np.linspace(0, 0.9, len(EPSILONS)))
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    for ax, zoom in zip(axes, (False, True), strict=True):
        for i, eps in enumerate(EPSILONS):
            if zoom and eps == 1.0:
                continue
            ax.plot(curve.episodes, curve.mean[i], color=colors[i], label=f"epsilon = {eps}")
            ax.fill_between(curve.episodes, curve.lo[i], curve.hi[i], color=colors[i], alpha=0.3)
        ax.set_xlabel("episode")
        ax.set_ylabel(f"return (mean of {window}-episode blocks)")
    axes[0].legend(loc="lower right")
    axes[0].set_title(f"Q-learning, 4x4 grid: mean return of {result.n_seeds} seeds (95% CI)")
    optimum_line(axes[0], optimum, label=f"exact optimum {optimum:.2f}")
    optimum_line(axes[1], optimum, label=f"exact optimum {optimum:.2f} (epsilon = 0 lies on it)")
    axes[1].set_xlim(max(0, n_ep - 200), n_ep)
    axes[1].set_ylim(0.85, 0.96)
    axes[1].legend(loc="lower right")
    axes[1].set_title("Zoom: last 200 episodes, epsilon < 1")
    report["figures"].append(C.save_figure(fig, out, "learning_curves"))


plot_curves(result, optimum, args.out, report)


# %% [markdown]
# Last-100 reward and states visited per epsilon, with 95% CIs across seeds.


# %%
def plot_final(s: dict, optimum: float, out: Path, report) -> None:
    (m_f, lo_f, hi_f), (m_v, lo_v, hi_v) = s["f"], s["v"]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4), gridspec_kw={"wspace": 0.35})
    x = np.arange(len(EPSILONS))
    labels = [str(e) for e in EPSILONS]
    axes[0].errorbar(x, m_f, yerr=[m_f - lo_f, hi_f - m_f], fmt="o", capsize=4)
    axes[0].set_title("Average reward, last 100 episodes (95% CI)")
    axes[1].errorbar(x[:3], m_f[:3], yerr=[m_f[:3] - lo_f[:3], hi_f[:3] - m_f[:3]], fmt="o",
                     capsize=4)
    axes[1].axhline(optimum, color="k", ls="--", lw=1, label=f"optimum {optimum:.2f}")
    axes[1].legend()
    axes[1].set_title("Zoom: epsilon < 1")
    axes[2].errorbar(x, m_v, yerr=[m_v - lo_v, hi_v - m_v], fmt="s", capsize=4, color="C1")
    axes[2].set_ylim(0, ENV.n_states + 1)
    axes[2].set_title("States visited during training (95% CI)")
    for j, (ax, ylabel) in enumerate(zip(axes, ("reward", "reward", "distinct states (of 16)"),
                                         strict=True)):
        k = 3 if j == 1 else len(EPSILONS)
        ax.set_xticks(x[:k])
        ax.set_xticklabels(labels[:k])
        ax.set_xlabel("epsilon")
        ax.set_ylabel(ylabel)
    report["figures"].append(C.save_figure(fig, out, "final_reward_states"))


plot_final(s, optimum, args.out, report)


# %% [markdown]
# ## Verdict 1: is epsilon = 0.1 the sweet spot?
# H1 for each other epsilon e: mean last-100 reward of 0.1 > that of e (paired by seed,
# one-sided t-test, Holm correction over the three comparisons). The claim is supported only
# if 0.1 beats all three.


# %%
def verdict_sweet_spot(s: dict, report, label: str = "") -> None:
    final = s["final"]
    i01 = EPSILONS.index(0.1)
    others = [i for i in range(len(EPSILONS)) if i != i01]
    tests = [stats.paired_difference(final[i01], final[i], alternative="greater") for i in others]
    p_adj = stats.holm([t.pvalue for t in tests])
    print(f"\n{label}epsilon=0.1 vs others on last-100 reward (paired, one-sided H1: 0.1 better):")
    for i, t, pa in zip(others, tests, p_adj, strict=True):
        print(f"  0.1 - {EPSILONS[i]}: diff = {format_ci(t.mean_diff, t.lo, t.hi, 4)}, "
              f"p(Holm) = {pa:.3g}, d_z = {t.cohens_dz:.2f}")
    worst = int(np.argmax(p_adj))
    t_w = tests[worst]
    report["verdicts"].append(C.verdict(
        f"{label}epsilon=0.1 is the sweet spot (best last-100 reward of {{0, 0.1, 0.3, 1.0}})",
        bool(np.all(p_adj < 0.05)),
        float(p_adj.max()),
        f"0.1 minus eps={EPSILONS[others[worst]]}: {t_w.mean_diff:+.4f} "
        f"[{t_w.lo:+.4f}, {t_w.hi:+.4f}]; best eps = {EPSILONS[int(np.argmax(s['f'][0]))]}",
    ))


verdict_sweet_spot(s, report)


# %% [markdown]
# ## Verdict 2: does epsilon = 0 miss better strategies?
# "Never explores" is literally true: the epsilon coin never comes up. The claim's
# consequence, that the greedy agent sticks with its first working path and misses better
# ones, would show as a lower last-100 reward and fewer visited states than epsilon = 0.1
# (one-sided paired tests).


# %%
def verdict_greedy(s: dict, report, label: str = "") -> None:
    i0, i1 = EPSILONS.index(0.0), EPSILONS.index(0.1)
    final, visited = s["final"], s["visited"]
    t_r = stats.paired_difference(final[i0], final[i1], alternative="less")
    t_s = stats.paired_difference(visited[i0], visited[i1], alternative="less")
    print(f"\n{label}epsilon=0 takes {s['explore'][i0].max():.0f} exploration actions in every "
          f"seed and visits {s['v'][0][i0]:.2f} of {ENV.n_states} states on average "
          f"(epsilon=0.1: {s['v'][0][i1]:.2f}); {s['is_opt'][i0].mean():.1%} of its greedy "
          f"policies are optimal (epsilon=0.1: {s['is_opt'][i1].mean():.1%}).")
    no_var = "n/a (no variance: equal in every seed)"
    report["verdicts"].append(C.verdict(
        f"{label}epsilon=0 misses better strategies (lower last-100 reward than epsilon=0.1)",
        C.sig(t_r.pvalue),
        float(t_r.pvalue) if np.isfinite(t_r.pvalue) else no_var,
        f"eps0 - eps0.1 = {t_r.mean_diff:+.4f} [{t_r.lo:+.4f}, {t_r.hi:+.4f}]",
    ))
    report["verdicts"].append(C.verdict(
        f"{label}epsilon=0 visits fewer states than epsilon=0.1",
        C.sig(t_s.pvalue),
        float(t_s.pvalue) if np.isfinite(t_s.pvalue) else no_var,
        f"eps0 - eps0.1 = {t_s.mean_diff:+.2f} [{t_s.lo:+.2f}, {t_s.hi:+.2f}] states",
    ))


verdict_greedy(s, report)


# %% [markdown]
# ## Why epsilon = 0 explores anyway: optimistic initial values
# Every step costs -0.01, so every action the agent has tried drops below 0 while untried
# actions keep their initial Q = 0: the greedy agent always prefers what it has not tried
# yet and sweeps the whole grid. That is exploration by optimism, not by epsilon. A control
# run with a pessimistic start (Q = -1 everywhere, the value of standing still forever)
# removes it: a tried action keeps Q = -0.01 + 0.99 x (-1) = -1, the first-max tie-break
# picks "up" at the start forever, and epsilon = 0 never leaves the start cell, which is
# the behaviour the tutorial describes. (With this start the exploring agents need far
# longer to find the goal, so within 500 episodes the control speaks mainly to "never
# explores", i.e. states visited, rather than to final reward.) The control trains all
# four epsilons with a quarter of the seeds.


# %%
ctrl = train_all(args, report, q_init=-1.0, epsilons=EPSILONS,
                 n_seeds=max(2, args.seeds // 4), seed=1,
                 name="exploration_pessimistic_control")
s_ctrl = summary_table(ctrl, last, optimum)
verdict_greedy(s_ctrl, report, label="control Q0=-1: ")
verdict_sweet_spot(s_ctrl, report, label="control Q0=-1: ")

# %%
report = C.finish(args, report)
