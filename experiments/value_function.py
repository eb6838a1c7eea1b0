# %% [markdown]
# # The value function of the random policy on the 4x4 grid
#
# The tutorial's `ValueFunctionDemo` estimates V(s) of the uniform random policy by
# every-visit Monte Carlo: 5000 episodes of at most 100 steps, gamma = 0.99; every visit to
# a state contributes its (truncated) discounted return, and the goal gets an extra entry
# (goal, 0.0) when an episode reaches it, so the goal is reported with V = 0.
#
# Here that estimator runs in `jaxgrid.predict`: every-visit sample-average Monte Carlo is
# off-policy Monte Carlo prediction with ordinary importance sampling whose target policy
# is the behaviour policy itself (every ratio is 1, so each state's estimate is the running
# mean of the returns that followed its visits; Sutton & Barto, section 5.6), and the
# goal is terminal, so its value stays 0 as the tutorial's extra entry makes it. It is
# repeated for `--seeds` independent runs (1000 by default), so its sampling
# distribution is visible, and compared with two exact answers:
#
# * **V^pi, infinite horizon**: the linear solve `(I - gamma P_pi) V = r_pi`
#   (`solvers.policy_evaluation`). This is the value the tutorial means.
# * **the truncation-aware target**: the number the every-visit estimator converges to when
#   episodes are cut at 100 steps. A visit to s at step t only sees the remaining 100 - t
#   steps, so its expected return is the finite-horizon value V_{100-t}(s)
#   (`solvers.finite_horizon_evaluation`, batched over horizons). With d_t(s) the
#   probability that the (not yet finished) episode is in s at step t, the estimator's
#   per-state sums and counts average to sum_t d_t(s) V_{100-t}(s) and sum_t d_t(s), and
#   the estimate converges to their ratio. (The ratio of two sample means has an O(1/n)
#   bias as well; with 5000 episodes it is far below the Monte Carlo noise.)
#
# The gap between the two exact answers is the bias that truncation puts into the
# tutorial's estimate. (The per-state deviations of the MC mean from the target are
# correlated across states, because every state's estimate comes from the same episodes, so
# a common sign across cells is expected and is not by itself evidence of bias.)
#
# Claims checked: "states closer to the goal have higher values" (Spearman correlation of V
# with the Manhattan distance to the goal) and "states in the corner opposite the goal have
# the lowest values".
#
# Run: `python experiments/value_function.py [--seeds N] [--episodes N] [--out DIR] [--quick]`
# (`--seeds`: independent repetitions of the whole 5000-episode estimate; `--episodes`:
# episodes per repetition), or open it as a notebook (see experiments/README.md).

# %%
from __future__ import annotations

import sys
import time
from pathlib import Path

import jax
import matplotlib.pyplot as plt
import numpy as np
from scipy import stats as sst

sys.path.insert(0, str(Path(__file__).resolve().parent if "__file__" in globals() else Path.cwd()))

import _common as C  # noqa: E402

import jaxgrid  # noqa: E402
from jaxgrid import solvers, stats  # noqa: E402
from jaxgrid.report import format_ci, grids  # noqa: E402

C.set_plot_style()

DESCRIPTION = (
    "Every-visit Monte Carlo value of the random policy vs exact and "
    "truncation-aware values."
)
ENV = jaxgrid.make("simple")
PARAMS = ENV.default_params()
SIZE = ENV.size
S, A = ENV.n_states, ENV.n_actions
GOAL = ENV.goal_state
GAMMA, MAX_STEPS = 0.99, 100

# %% tags=["parameters"]
QUICK = False  # True (or JAXGRID_QUICK=1): 25 repetitions x 5000 episodes, in seconds

# %%
args = C.setup("value_function", DESCRIPTION, seeds=1000, episodes=5000, quick=QUICK,
               quick_size={"seeds": 25})
report = C.new_report()

# %% [markdown]
# ## The Monte Carlo estimator
# One call runs every repetition: `n_runs` independent runs of `n_episodes` episodes of
# the uniform random policy, each capped at 100 steps (a truncated episode's returns are
# the discounted rewards seen, as in the tutorial).

# %%
t0 = time.perf_counter()
estimate = jaxgrid.predict(ENV, "mc_importance_sampling", policy="uniform",
                           target_policy="uniform", sampling="ordinary", gamma=GAMMA,
                           n_episodes=args.episodes, n_runs=args.seeds,
                           max_steps=MAX_STEPS, record=False)
V_mc = estimate.values.astype(np.float64)  # [repetition, S]; the goal's V is 0
print(f"{args.seeds} repetitions x {args.episodes} episodes of <= {MAX_STEPS} steps on "
      f"{len(jax.local_devices())} device(s) in {time.perf_counter() - t0:.1f} s")


# %% [markdown]
# ## Exact values
# `P_pi` is the random policy's state-transition matrix. The occupancy d_t of non-terminal
# states is propagated with the terminal columns removed (a finished episode records no
# more visits); the goal's count is the probability of finishing within 100 steps.


# %%
def exact_values() -> dict[str, np.ndarray]:
    model = ENV.model()
    pi = np.full((S, A), 1.0 / A)
    v_inf = np.asarray(solvers.policy_evaluation(model.P, model.R, model.terminal, pi, GAMMA),
                       dtype=np.float64)
    horizons = np.arange(MAX_STEPS, 0, -1)  # remaining steps at t = 0..99
    v_h = np.asarray(solvers.finite_horizon_evaluation(
        model.P, model.R, model.terminal, pi, GAMMA, horizons), dtype=np.float64)  # [T, S]
    nonterm = ~model.terminal
    P_pi = np.einsum("sa,sat->st", pi, model.P) * nonterm[:, None]
    d = np.zeros((MAX_STEPS, S))
    d[0] = model.start_probs
    for t in range(1, MAX_STEPS):
        d[t] = (d[t - 1] @ P_pi) * nonterm
    num = (d * v_h).sum(axis=0)
    cnt = d.sum(axis=0)
    finished = 1.0 - (d[-1] @ P_pi * nonterm).sum()  # P(goal reached within 100 steps)
    cnt[GOAL] = finished
    v_trunc = np.where(nonterm, num / np.where(cnt > 0, cnt, 1.0), 0.0)
    return {"inf": v_inf, "trunc": v_trunc, "visits_per_episode": cnt,
            "p_finish": np.float64(finished), "v_first_visit_start": v_h[0]}


ex = exact_values()
report["data"] += C.save_results(
    args.out, "value_function_mc", V=V_mc, steps=estimate.steps, V_exact_infinite=ex["inf"],
    V_exact_truncated=ex["trunc"], gamma=GAMMA, max_steps=MAX_STEPS, episodes=args.episodes)
print("(per-repetition estimates saved with np.savez; estimate.to_xarray() has them "
      "labelled)")


# %% [markdown]
# ## The tutorial's printout, with 95% CIs across repetitions


# %%
def print_grid(title: str, V: np.ndarray, lo=None, hi=None) -> None:
    print(f"\n{title}")
    for row in range(SIZE):
        cells = []
        for col in range(SIZE):
            s = row * SIZE + col
            text = f"{V[s]:>7.3f}"
            if lo is not None:
                text += f" [{lo[s]:.3f},{hi[s]:.3f}]"
            cells.append(text)
        print("  ".join(cells))


def manhattan() -> np.ndarray:
    r, c = np.divmod(np.arange(S), SIZE)
    gr, gc = divmod(GOAL, SIZE)
    return np.abs(r - gr) + np.abs(c - gc)


m, lo, hi = stats.mean_ci(V_mc, axis=0)
print(f"=== Value Function (Random Policy): mean [95% CI] of {args.seeds} repetitions of "
      f"{args.episodes} episodes ===")
print_grid("V(s) for each grid cell, Monte Carlo:", m, lo, hi)
print_grid("Exact, truncation-aware (what the estimator converges to):", ex["trunc"])
print_grid("Exact, infinite-horizon V^pi:", ex["inf"])
print_grid("Truncation bias, exact target - V^pi:", ex["trunc"] - ex["inf"])
print(f"\nGoal (3, 3): V={m[GOAL]:.3f}")
print(f"Start (0,0): V={format_ci(m[0], lo[0], hi[0], 4)} (exact truncation-aware "
      f"{ex['trunc'][0]:.4f}, infinite-horizon {ex['inf'][0]:.4f})")
print(f"States with estimates: {(V_mc != 0).sum(1).mean():.2f} (mean over repetitions)")
print(f"P(random episode reaches the goal within {MAX_STEPS} steps) = "
      f"{float(ex['p_finish']):.4f}; steps per episode: MC "
      f"{estimate.steps.mean() / args.episodes:.2f}")


# %% [markdown]
# ## Figures
# Heat maps of the Monte Carlo mean and the two exact answers, with the deviations between
# them; then every cell's value against its distance to the goal.


# %%
def plot_heatmaps(V_mc, ex, se, out: Path, report) -> None:
    mean = V_mc.mean(0)
    fig, axes = plt.subplots(2, 3, figsize=(17, 9.5), gridspec_kw={"hspace": 0.35, "wspace": 0.4})
    vmax = max(mean.max(), ex["inf"].max())
    grids.heatmap(axes[0, 0], mean.reshape(SIZE, SIZE), f"Monte Carlo mean of {len(V_mc)} "
                 "repetitions\n"
                 f"(tutorial's estimator, {args.episodes} episodes each)", vmin=0, vmax=vmax,
                 label="V(s)")
    grids.heatmap(axes[0, 1], ex["trunc"].reshape(SIZE, SIZE),
                 "Exact: truncation-aware target\n(expectation of the estimator, 100-step cap)",
                 vmin=0, vmax=vmax, label="V(s)")
    grids.heatmap(axes[0, 2], ex["inf"].reshape(SIZE, SIZE),
                 "Exact: infinite-horizon V^pi\n(linear solve)", vmin=0, vmax=vmax, label="V(s)")
    z = np.where(se > 0, (mean - ex["trunc"]) / np.where(se > 0, se, 1), 0.0)
    grids.heatmap(axes[1, 0], z.reshape(SIZE, SIZE),
                 "MC mean - truncation-aware target,\nin standard errors (z)", fmt="+.2f",
                 cmap="coolwarm", vmin=-4, vmax=4, label="z")
    bias = mean - ex["inf"]
    m = np.abs(bias).max()
    grids.heatmap(axes[1, 1], bias.reshape(SIZE, SIZE),
                 "MC mean - infinite-horizon V^pi\n(truncation bias)", fmt="+.4f",
                 cmap="coolwarm", vmin=-m, vmax=m, label="difference")
    sd = V_mc.std(0, ddof=1)
    grids.heatmap(axes[1, 2], sd.reshape(SIZE, SIZE),
                 "Spread of one tutorial run:\nstd of the estimate across repetitions",
                 fmt=".4f", cmap="magma", label="std")
    fig.suptitle("Random policy on the 4x4 grid (start top-left, goal bottom-right), "
                 "gamma = 0.99, episodes capped at 100 steps", fontsize=12)
    report["figures"].append(C.save_figure(fig, out, "value_heatmaps"))


se = V_mc.std(0, ddof=1) / np.sqrt(len(V_mc))
plot_heatmaps(V_mc, ex, se, args.out, report)


# %%
def plot_distance(V_mc, ex, out: Path, report) -> None:
    dist = manhattan()
    m, lo, hi = stats.mean_ci(V_mc, axis=0)
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    jitter = (np.arange(S) % SIZE - 1.5) * 0.06
    ax.errorbar(dist + jitter, m, yerr=[m - lo, hi - m], fmt="o", capsize=3,
                label="Monte Carlo mean (95% CI)")
    ax.plot(dist + jitter, ex["inf"], "x", color="C3", ms=8, label="exact infinite-horizon V^pi")
    ax.plot(dist + jitter, ex["trunc"], "+", color="k", ms=9, label="exact truncation-aware")
    for s in (0, GOAL):
        ax.annotate({0: "start (0,0)", GOAL: "goal (V = 0 by definition)"}[s],
                    (dist[s] + jitter[s], m[s]), xytext=(8, 10), textcoords="offset points",
                    fontsize=8)
    ax.set_xlabel("Manhattan distance to the goal")
    ax.set_ylabel("V(s) under the random policy")
    ax.set_title("Value vs distance to the goal (each point is one cell)")
    ax.legend(loc="upper right")
    report["figures"].append(C.save_figure(fig, out, "value_vs_distance"))


plot_distance(V_mc, ex, args.out, report)


# %% [markdown]
# ## Verdicts
# * MC vs the truncation-aware target: per-state one-sample t-tests across repetitions
#   (Holm-corrected); the estimator should be unbiased for that target.
# * MC vs infinite-horizon V^pi: the same tests; a significant difference is the truncation
#   bias.
# * "Closer to the goal -> higher value": Spearman's rho between the MC mean value and the
#   Manhattan distance over the 15 non-goal cells (and per repetition, for a CI); also
#   whether every cell at distance d is worth more than every cell at distance d + 1.
# * "The corner opposite the goal has the lowest value": the start cell (0, 0) against the
#   next-lowest non-goal cell, paired by repetition (one-sided), and how often (0, 0) is
#   the minimum.


# %%
def verdicts(V_mc: np.ndarray, ex: dict, report) -> None:
    n = len(V_mc)
    mean = V_mc.mean(0)
    nongoal = np.arange(S) != GOAL
    p_tr = np.ones(S)
    p_inf = np.ones(S)
    for s in np.flatnonzero(nongoal):
        p_tr[s] = sst.ttest_1samp(V_mc[:, s], ex["trunc"][s]).pvalue
        p_inf[s] = sst.ttest_1samp(V_mc[:, s], ex["inf"][s]).pvalue
    adj_tr, adj_inf = stats.holm(p_tr[nongoal]), stats.holm(p_inf[nongoal])
    dev_tr = np.abs(mean - ex["trunc"])[nongoal].max()
    report["verdicts"].append(C.verdict(
        "the every-visit MC estimate is unbiased for the truncation-aware target "
        "(no state differs)", bool(adj_tr.min() >= 0.05), float(adj_tr.min()),
        f"max |MC - target| = {dev_tr:.5f} over non-goal states"))
    bias = (mean - ex["inf"])[nongoal]
    k = int(np.argmax(np.abs(bias)))
    report["verdicts"].append(C.verdict(
        "truncating episodes at 100 steps biases the MC estimate of V^pi "
        "(some state differs)", bool(adj_inf.min() < 0.05), float(adj_inf.min()),
        f"bias MC - V^pi from {bias.min():+.4f} to {bias.max():+.4f} "
        f"(largest at state {divmod(int(np.flatnonzero(nongoal)[k]), SIZE)}); "
        f"exact target - V^pi max |.| = {np.abs(ex['trunc'] - ex['inf'])[nongoal].max():.4f}"))

    dist = manhattan()
    rho, p = sst.spearmanr(mean[nongoal], dist[nongoal])
    rho_goal, _ = sst.spearmanr(mean, dist)
    per_rep = np.array([sst.spearmanr(v[nongoal], dist[nongoal])[0] for v in V_mc])
    r_m, r_lo, r_hi = stats.mean_ci(per_rep) if n > 1 else (per_rep[0],) * 3
    levels = sorted(set(dist[nongoal]))
    ordered = all(mean[nongoal & (dist == d)].min() > mean[nongoal & (dist == d + 1)].max()
                  for d in levels[:-1])
    ordered_exact = all(
        ex["inf"][nongoal & (dist == d)].min() > ex["inf"][nongoal & (dist == d + 1)].max()
        for d in levels[:-1])
    print(f"\nSpearman rho(V, distance), 15 non-goal cells: {rho:.3f} (p = {p:.2g}); "
          f"per repetition {format_ci(r_m, r_lo, r_hi, 3)}; with the goal's V = 0 included: "
          f"{rho_goal:.3f}. Strictly ordered by distance: MC {ordered}, exact {ordered_exact}.")
    report["verdicts"].append(C.verdict(
        "states closer to the goal have higher values", bool(rho < 0 and C.sig(p)),
        float(p), f"Spearman rho = {rho:.3f} (per-rep {r_m:.3f} [{r_lo:.3f}, {r_hi:.3f}]); "
        f"strictly ordered by distance: {ordered}; goal itself is V=0 (rho incl. goal "
        f"{rho_goal:.3f})"))

    corner = 0  # (0, 0), opposite the goal
    others = np.flatnonzero(nongoal & (np.arange(S) != corner))
    nxt = int(others[np.argmin(mean[others])])
    t = stats.paired_difference(V_mc[:, corner], V_mc[:, nxt], alternative="less")
    is_min = np.argmin(np.where(nongoal, V_mc, np.inf), axis=1) == corner
    print(f"(0,0): V = {mean[corner]:.4f}; next lowest {divmod(nxt, SIZE)}: V = {mean[nxt]:.4f}; "
          f"(0,0) is the lowest non-goal cell in {is_min.mean():.1%} of repetitions; exact "
          f"V^pi: (0,0) {ex['inf'][corner]:.4f} vs {divmod(nxt, SIZE)} {ex['inf'][nxt]:.4f}. "
          f"Counting the goal's printed V = 0, the goal is the lowest cell.")
    report["verdicts"].append(C.verdict(
        "the corner opposite the goal, (0,0), has the lowest value (non-goal cells)",
        bool(C.sig(t.pvalue) and t.mean_diff < 0), float(t.pvalue),
        f"V(0,0) - V{divmod(nxt, SIZE)} = {t.mean_diff:+.4f} [{t.lo:+.4f}, {t.hi:+.4f}]; "
        f"lowest in {is_min.mean():.1%} of repetitions"))


verdicts(V_mc, ex, report)

# %%
report = C.finish(args, report)
