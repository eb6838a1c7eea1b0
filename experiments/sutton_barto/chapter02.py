# %% [markdown]
# # Sutton & Barto, chapter 2: multi-armed bandits
#
# The 10-armed testbed (section 2.3): every run draws a new bandit, q*(a) ~ N(0, 1), and
# rewards are N(q*(a), 1); 2000 runs of 1000 steps, the book's counts
# (`jaxgrid.bandits.run`). Figures 2.2 (epsilon-greedy with sample averages), 2.3
# (optimistic initial values), 2.4 (UCB), 2.5 (the gradient bandit, q* ~ N(4, 1)), 2.6
# (the parameter study) and Exercise 2.5 (a walking testbed: sample averages against a
# constant step size). Greedy ties are broken at random; UCB plays untried arms first and
# uses ln t with t the 1-based step; the gradient bandit's baseline is the mean of the
# rewards up to and including the current one (`baseline="including"`, the book's
# incremental average R-bar_t, which the reference code uses too).

# %%
from __future__ import annotations

import sys
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

HERE = Path(__file__).resolve().parent if "__file__" in globals() else Path.cwd()
sys.path.insert(0, str(HERE))

import _book as B  # noqa: E402

from jaxgrid import bandits  # noqa: E402

MEASURES = {"reward": "average_reward", "optimal": "optimal_action"}


def add_curves(curves: B.Curves, res, series: list[str], quantities=("reward", "optimal"),
               first: int | None = None) -> None:
    """Per-step mean and band of every setting of ``res`` (flattened in C order)."""
    for q in quantities:
        c = res.curve(q)
        mean, lo, hi = (np.asarray(a).reshape(-1, res.n_steps) for a in (c.mean, c.lo, c.hi))
        steps = range(1, (first or res.n_steps) + 1)
        for j, label in enumerate(series):
            n = len(steps)
            for x, m, lo_, hi_ in zip(steps, mean[j, :n], lo[j, :n], hi[j, :n], strict=True):
                curves.rows.append((curves.figure, MEASURES[q], label, B.x_text(x), float(m),
                                    float(lo_), float(hi_), res.n_runs))


def plot_steps(curves: B.Curves, measure: str, series: list[str], ax, labels=None) -> None:
    for j, s in enumerate(series):
        curves.band(ax, measure, s, lw=1, label=labels[j] if labels else s)
    ax.set_xlabel("Steps")
    ax.set_ylabel({"average_reward": "Average reward",
                   "optimal_action": "% Optimal action (fraction)"}[measure])
    ax.legend(fontsize=8)


def crossing(a: np.ndarray, b: np.ndarray, window: int) -> int | None:
    """The first step (1-based) from which the moving average of ``a`` stays above that
    of ``b`` to the end, or None."""
    k = np.ones(window) / window
    d = np.convolve(a - b, k, mode="valid")
    below = np.flatnonzero(d <= 0)
    if len(below) == 0:
        return window
    last = below[-1] + 1
    return None if last >= len(d) else int(last + window)


# %% [markdown]
# ## Figure 2.2: epsilon-greedy with sample averages

# %%
@B.figure("2.2", 2, "10-armed testbed: epsilon-greedy, sample averages", book_runs=2000)
def figure_2_2(size: B.Size) -> B.Figure:
    runs = size.runs(2000, quick=200)
    eps = [0, 0.01, 0.1]
    res = bandits.run("epsilon_greedy", epsilon=eps, n_runs=runs, n_steps=1000, seed=22,
                      records="aggregate")
    curves = B.Curves("2.2")
    series = [B.series_label(epsilon=e) for e in eps]
    add_curves(curves, res, series)
    # "eventually would perform better on both measures": run on until it does
    horizon = size.pick(20_000, 5_000)
    long = bandits.run("epsilon_greedy", epsilon=[0.01, 0.1], n_runs=runs, n_steps=horizon,
                       seed=22, records="aggregate")
    window = size.pick(1_000, 500)
    cross = {q: crossing(long.step_mean[q][0], long.step_mean[q][1], window)
             for q in ("reward", "optimal")}
    opt = res.step_mean["optimal"]
    early = slice(0, 100)
    verdicts = [
        B.verdict("epsilon = 0.1 finds the optimal action sooner than epsilon = 0.01 (higher "
                  "% optimal over steps 1-100), and the greedy method does worst in the long "
                  "run (% optimal over steps 901-1000)",
                  opt[2, early].mean() > opt[1, early].mean()
                  and opt[0, -100:].mean() < min(opt[1, -100:].mean(), opt[2, -100:].mean()),
                  f"steps 1-100: {opt[2, early].mean():.3f} vs {opt[1, early].mean():.3f}; "
                  f"steps 901-1000 (eps 0, 0.01, 0.1): "
                  + ", ".join(f"{opt[j, -100:].mean():.3f}" for j in range(3))),
        B.verdict("epsilon = 0.01 eventually performs better than epsilon = 0.1 on both "
                  f"measures (within {horizon} steps; {window}-step moving averages)",
                  all(c is not None for c in cross.values()),
                  "from step " + ", ".join(f"{q}: {c}" for q, c in cross.items())),
    ]
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 7), sharex=True,
                                      constrained_layout=True)
    labels = [f"ε = {e}" + (" (greedy)" if e == 0 else "") for e in eps]
    plot_steps(curves, "average_reward", series, top, labels)
    plot_steps(curves, "optimal_action", series, bottom, labels)
    top.set_title(f"Figure 2.2 ({runs} runs; 95% CI bands)")
    return B.Figure(curves, verdicts, fig, runs=runs, steps=runs * (3_000 + 2 * horizon),
                    units=runs * 3, notes=[f"crossings: {cross}"])


# %% [markdown]
# ## Figure 2.3: optimistic initial values

# %%
@B.figure("2.3", 2, "optimistic initial values against realistic ones", book_runs=2000)
def figure_2_3(size: B.Size) -> B.Figure:
    runs = size.runs(2000, quick=200)
    settings = [(5.0, 0.0), (0.0, 0.1)]  # (Q1, epsilon), alpha = 0.1 for both
    curves, series, results = B.Curves("2.3"), [], []
    for q0, e in settings:
        res = bandits.run("epsilon_greedy", epsilon=e, alpha=0.1, q0=q0, n_runs=runs,
                          n_steps=1000, seed=23, records="aggregate")
        label = B.series_label(q0=q0, epsilon=e, alpha=0.1)
        add_curves(curves, res, [label], quantities=("optimal",))
        series.append(label)
        results.append(res.step_mean["optimal"].reshape(-1))
    opt, real = results
    verdicts = [B.verdict(
        "the optimistic method is worse at first (steps 1-10) and better later (steps "
        "201-1000)", opt[:10].mean() < real[:10].mean()
        and opt[200:].mean() > real[200:].mean(),
        f"steps 1-10: {opt[:10].mean():.3f} vs {real[:10].mean():.3f}; steps 201-1000: "
        f"{opt[200:].mean():.3f} vs {real[200:].mean():.3f}")]
    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    plot_steps(curves, "optimal_action", series, ax,
               ["optimistic, greedy: Q1 = 5, ε = 0", "realistic, ε-greedy: Q1 = 0, ε = 0.1"])
    ax.set_title(f"Figure 2.3 ({runs} runs)")
    return B.Figure(curves, verdicts, fig, runs=runs, steps=2 * runs * 1000, units=2 * runs)


# %% [markdown]
# ## Figure 2.4: UCB

# %%
@B.figure("2.4", 2, "UCB against epsilon-greedy", book_runs=2000)
def figure_2_4(size: B.Size) -> B.Figure:
    runs = size.runs(2000, quick=200)
    ucb = bandits.run("ucb", c=2.0, n_runs=runs, n_steps=1000, seed=24, records="aggregate")
    eg = bandits.run("epsilon_greedy", epsilon=0.1, n_runs=runs, n_steps=1000, seed=24,
                     records="aggregate")
    curves = B.Curves("2.4")
    series = [B.series_label(method="ucb", c=2), B.series_label(method="epsilon_greedy",
                                                                  epsilon=0.1)]
    add_curves(curves, ucb, series[:1], quantities=("reward",))
    add_curves(curves, eg, series[1:], quantities=("reward",))
    u, e = ucb.step_mean["reward"].reshape(-1), eg.step_mean["reward"].reshape(-1)
    spike = int(np.argmax(u[:20])) + 1
    verdicts = [
        B.verdict("UCB generally performs better than epsilon-greedy after the first k "
                  "steps (mean reward over steps 11-1000)", u[10:].mean() > e[10:].mean(),
                  f"{u[10:].mean():.3f} vs {e[10:].mean():.3f}"),
        B.verdict("UCB's curve spikes at step 11, after every arm has been tried once",
                  spike == 11, f"highest of steps 1-20 at step {spike}"),
    ]
    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    plot_steps(curves, "average_reward", series, ax, ["UCB c = 2", "ε-greedy ε = 0.1"])
    ax.set_title(f"Figure 2.4 ({runs} runs)")
    return B.Figure(curves, verdicts, fig, runs=runs, steps=2 * runs * 1000, units=2 * runs)


# %% [markdown]
# ## Figure 2.5: the gradient bandit, q* ~ N(4, 1)

# %%
@B.figure("2.5", 2, "gradient bandit with and without a baseline", book_runs=2000)
def figure_2_5(size: B.Size) -> B.Figure:
    runs = size.runs(2000, quick=200)
    res = bandits.run("gradient", testbed=bandits.Testbed(mean=4.0), alpha=[0.1, 0.4],
                      baseline=["including", "none"], n_runs=runs, n_steps=1000, seed=25,
                      records="aggregate")
    curves = B.Curves("2.5")
    series = [B.series_label(alpha=a, baseline=b == "including") for a in (0.1, 0.4)
              for b in ("including", "none")]
    add_curves(curves, res, series, quantities=("optimal",))
    opt = res.step_mean["optimal"]  # [alpha, baseline, step]
    verdicts = [B.verdict(
        "with the baseline the gradient bandit does much better than without it, for "
        "both step sizes (% optimal over steps 901-1000)",
        bool(np.all(opt[:, 0, -100:].mean(-1) > opt[:, 1, -100:].mean(-1) + 0.1)),
        "with / without: " + ", ".join(f"alpha={a}: {opt[i, 0, -100:].mean():.3f} / "
                                       f"{opt[i, 1, -100:].mean():.3f}"
                                       for i, a in enumerate((0.1, 0.4))))]
    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    plot_steps(curves, "optimal_action", series, ax)
    ax.set_title(f"Figure 2.5 ({runs} runs)")
    return B.Figure(curves, verdicts, fig, runs=runs, steps=4 * runs * 1000, units=4 * runs)


# %% [markdown]
# ## Figure 2.6: the parameter study
#
# The mean reward over the first 1000 steps against each method's parameter on a log
# scale: epsilon-greedy's epsilon (sample averages), the gradient bandit's alpha (with the
# baseline), UCB's c and the greedy method's optimistic Q1 (alpha = 0.1).

# %%
STUDY = {
    "epsilon_greedy": ("epsilon", [2.0**k for k in range(-7, -1)], {}),
    "gradient": ("alpha", [2.0**k for k in range(-5, 3)], {}),
    "ucb": ("c", [2.0**k for k in range(-4, 3)], {}),
    "greedy_optimistic": ("q0", [2.0**k for k in range(-2, 3)], {"epsilon": 0.0,
                                                                 "alpha": 0.1}),
}


@B.figure("2.6", 2, "parameter study of the bandit algorithms", book_runs=2000)
def figure_2_6(size: B.Size) -> B.Figure:
    runs = size.runs(2000, quick=200)
    curves, best, steps = B.Curves("2.6"), {}, 0
    for method, (param, values, fixed) in STUDY.items():
        learner = "epsilon_greedy" if method == "greedy_optimistic" else method
        res = bandits.run(learner, n_runs=runs, n_steps=1000, seed=26, records="aggregate",
                          **{param: values}, **fixed)
        study = res.study()
        for x, m, lo, hi in zip(values, study["mean"], study["lo"], study["hi"], strict=True):
            curves.rows.append(("2.6", "average_reward", B.series_label(method=method),
                                B.x_text(x), float(m), float(lo), float(hi), runs))
        best[method] = (values[int(np.argmax(study["mean"]))], float(np.max(study["mean"])))
        interior = 0 < int(np.argmax(study["mean"])) < len(values) - 1
        best[method] += (interior,)
        steps += runs * 1000 * len(values)
    top = max(best, key=lambda m: best[m][1])
    verdicts = [
        B.verdict("every method is best at an intermediate value of its parameter (the "
                  "inverted-U shapes)", all(b[2] for b in best.values()),
                  ", ".join(f"{m}: best at {b[0]:g}" for m, b in best.items())),
        B.verdict("UCB performs best on this problem", top == "ucb",
                  ", ".join(f"{m} {b[1]:.3f}" for m, b in best.items())),
    ]
    fig, ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
    for method in STUDY:
        curves.band(ax, "average_reward", B.series_label(method=method), marker="o", ms=3,
                    label=method)
    ax.set_xscale("log", base=2)
    ax.set_xlabel("ε   α   c   Q1")
    ax.set_ylabel("Average reward over first 1000 steps")
    ax.legend(fontsize=8)
    ax.set_title(f"Figure 2.6 ({runs} runs)")
    return B.Figure(curves, verdicts, fig, runs=runs, steps=steps,
                    units=runs * sum(len(v[1]) for v in STUDY.values()))


# %% [markdown]
# ## Exercise 2.5: a nonstationary testbed
#
# Every q*(a) starts equal (at 0) and takes an independent N(0, 0.01) step after every
# step; epsilon-greedy with epsilon = 0.1, sample averages against a constant alpha = 0.1,
# 10,000 steps. The exercise sets no run count; 2000 as the testbed.

# %%
@B.figure("2.5ex", 2, "nonstationary testbed: sample averages against constant alpha",
          book_runs=2000)
def exercise_2_5(size: B.Size) -> B.Figure:
    runs, n_steps = size.runs(2000, quick=200), size.pick(10_000, 2_000)
    res = bandits.run("epsilon_greedy", testbed=bandits.Testbed(walk_sd=0.01, start="equal"),
                      epsilon=0.1, alpha=["1/N", 0.1], n_runs=runs, n_steps=n_steps, seed=255,
                      records="aggregate")
    curves = B.Curves("2.5ex")
    series = [B.series_label(alpha="1/N"), B.series_label(alpha=0.1)]
    add_curves(curves, res, series)
    r, o = res.step_mean["reward"], res.step_mean["optimal"]
    last = slice(-n_steps // 5, None)
    verdicts = [B.verdict(
        "on a walking testbed the constant step size beats sample averages on both "
        f"measures (the last {n_steps // 5} steps)",
        r[1, last].mean() > r[0, last].mean() and o[1, last].mean() > o[0, last].mean(),
        f"reward {r[1, last].mean():.3f} vs {r[0, last].mean():.3f}; % optimal "
        f"{o[1, last].mean():.3f} vs {o[0, last].mean():.3f}")]
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 7), sharex=True,
                                      constrained_layout=True)
    plot_steps(curves, "average_reward", series, top, ["sample averages", "α = 0.1"])
    plot_steps(curves, "optimal_action", series, bottom, ["sample averages", "α = 0.1"])
    top.set_title(f"Exercise 2.5 ({runs} runs)")
    return B.Figure(curves, verdicts, fig, runs=runs, steps=2 * runs * n_steps,
                    units=2 * runs * n_steps / 1000)


# %% [markdown]
# ## Exercise 2.11: the parameter study on the walking testbed
#
# Figure 2.6's study on Exercise 2.5's nonstationary testbed (every q*(a) starts at 0 and
# takes an independent N(0, 0.01^2) step after every step): each method's mean reward over
# the last 100,000 of 200,000 steps (`bandits.run(..., tail=100_000)`: per-run means over
# the last steps, no per-step records), against its parameter on Figure 2.6's log2 grids,
# plus the exercise's addition, epsilon-greedy with a constant step alpha = 0.1. The other
# methods are Figure 2.6's: epsilon-greedy with sample averages, UCB with sample averages,
# the gradient bandit (constant alpha on the preferences, with the "including" baseline,
# a sample average of the rewards) and the greedy method with optimistic Q1 and
# alpha = 0.1. The exercise gives no run count and the reference code has no script for
# it: 128 runs here (two blocks of 64), which keeps the full size to about three minutes
# on two cores. The runs' means spread widely (the walks drift apart: the best arm's
# value after 10^5 steps is several units from 0), so one setting's 95% CI is about
# +-0.3 to +-0.55; but every setting plays the same 128 walks (common random numbers),
# and the comparisons below are paired by run, with CIs of about +-0.1 to +-0.25. The same
# grids on the stationary testbed (1000 steps, Figure 2.6's measure) give the ranking to
# compare with.

# %%
WALK_STUDY = {"epsilon_greedy,alpha=0.1": ("epsilon", STUDY["epsilon_greedy"][1],
                                           {"alpha": 0.1}), **STUDY}


def _study_runs(testbed: bandits.Testbed, runs: int, n_steps: int, tail: int,
                seed: int) -> dict[str, tuple[list[float], np.ndarray]]:
    """Per method ``(values, per-run means [value, run])`` over the last ``tail`` steps."""
    out = {}
    for method, (param, values, fixed) in WALK_STUDY.items():
        learner = method.split(",")[0]
        learner = "epsilon_greedy" if learner == "greedy_optimistic" else learner
        res = bandits.run(learner, testbed=testbed, n_runs=runs, n_steps=n_steps, seed=seed,
                          records="aggregate", tail=tail if tail < n_steps else 0,
                          **{param: values}, **fixed)
        out[method] = (values, res.tail_mean["reward"] if tail < n_steps
                       else res.per_run["reward"])
    return out


def _best(study: dict[str, tuple[list[float], np.ndarray]]) -> dict[str, tuple[float, float]]:
    """Per method, its best parameter value and mean."""
    return {m: (v[int(np.argmax(x.mean(-1)))], float(x.mean(-1).max()))
            for m, (v, x) in study.items()}


def _at_best(study: dict[str, tuple[list[float], np.ndarray]], method: str) -> np.ndarray:
    """The per-run means of ``method`` at its best parameter value."""
    x = study[method][1]
    return x[int(np.argmax(x.mean(-1)))]


@B.figure("2.11ex", 2, "parameter study on the walking testbed (last 100,000 steps)",
          book_runs=128)
def exercise_2_11(size: B.Size) -> B.Figure:
    runs = size.runs(128, quick=64)
    n_steps = size.pick(200_000, 1_000)
    tail = n_steps // 2
    walk = _study_runs(bandits.Testbed(walk_sd=0.01, start="equal"), runs, n_steps, tail,
                       seed=211)
    # at quick size Figure 2.6's run count, so that its compiled loops are reused
    still_runs = size.runs(128, quick=200)
    still = _study_runs(bandits.Testbed(), still_runs, 1000, 1000, seed=211)
    curves = B.Curves("2.11ex")
    for method, (values, x) in walk.items():
        series = ("method=epsilon_greedy,alpha=1/N" if method == "epsilon_greedy"
                  else f"method={method}")
        curves.runs("average_reward", series, values, x.T)
    best, best_still = _best(walk), _best(still)
    rank, rank_still = (sorted(b, key=lambda m: -b[m][1]) for b in (best, best_still))
    const, avg = walk["epsilon_greedy,alpha=0.1"][1], walk["epsilon_greedy"][1]
    diff = B.stats.mean_ci(const - avg, axis=-1)  # paired by run, per epsilon
    lead = B.stats.mean_ci(_at_best(walk, rank[0]) - _at_best(walk, rank[1]))
    gaps = {f"{c} - {a}": B.stats.mean_ci(_at_best(walk, c) - _at_best(walk, a))
            for c in ("epsilon_greedy,alpha=0.1", "greedy_optimistic")
            for a in ("epsilon_greedy", "ucb")}
    eps = STUDY["epsilon_greedy"][1]
    verdicts = [
        B.verdict(f"on the walking testbed (the last {tail} of {n_steps} steps) "
                  "epsilon-greedy with a constant step alpha = 0.1 beats sample averages at "
                  "every epsilon of the grid (paired 95% CIs of the difference above 0)",
                  bool(np.all(np.asarray(diff.lo) > 0)),
                  ", ".join(f"eps={e:g}: {d:+.3f} [{lo:+.3f}, {hi:+.3f}]" for e, d, lo, hi
                            in zip(eps, diff.estimate, diff.lo, diff.hi, strict=True))),
        B.verdict("the constant-step methods (epsilon-greedy with alpha = 0.1, optimistic "
                  "greedy with alpha = 0.1) beat the sample-average ones (epsilon-greedy, UCB) "
                  "at their best parameters (paired 95% CIs of the differences above 0)",
                  all(ci.lo > 0 for ci in gaps.values()),
                  "; ".join(f"{m} {b[1]:.3f} (at {b[0]:g})" for m, b in best.items())
                  + "; " + ", ".join(f"{k}: {B.ci_text(c.estimate, c.lo, c.hi, 3)}"
                                     for k, c in gaps.items()),
                  why=("" if all(ci.lo > 0 for ci in gaps.values()) else
                       "the optimistic greedy method (epsilon = 0) explores only while its "
                       "optimism lasts, and then tracks the walk no better than sample "
                       "averages with exploration")),
        B.verdict("the ranking of the methods' best settings differs from the stationary "
                  "study's (Figure 2.6's measure, the first 1000 steps)",
                  rank != rank_still,
                  f"walking: {' > '.join(rank)}; best {rank[0]} at {best[rank[0]][0]:g}, "
                  f"ahead of {rank[1]} by {B.ci_text(lead.estimate, lead.lo, lead.hi, 3)} "
                  f"(paired); stationary: {' > '.join(rank_still)}",
                  why="the exercise's question, not a claim of the book"),
    ]
    fig, ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
    for series in dict.fromkeys(r[2] for r in curves.rows):
        curves.band(ax, "average_reward", series, marker="o", ms=3,
                    label=series.removeprefix("method="))
    ax.set_xscale("log", base=2)
    ax.set_xlabel("ε   α   c   Q1")
    ax.set_ylabel(f"Average reward over the last {tail} steps")
    ax.legend(fontsize=8)
    ax.set_title(f"Exercise 2.11: walking testbed ({runs} runs)")
    settings = sum(len(v[1]) for v in WALK_STUDY.values())
    edges = [m for m, b in best.items() if b[0] in (WALK_STUDY[m][1][0], WALK_STUDY[m][1][-1])]
    notes = ["stationary best: " + ", ".join(f"{m} {b[1]:.3f} at {b[0]:g}"
                                             for m, b in best_still.items()),
             "best at an end of the grid on the walk: " + (", ".join(edges) or "none")]
    return B.Figure(curves, verdicts, fig, runs=runs,
                    steps=settings * (runs * n_steps + still_runs * 1000),
                    units=settings * runs * n_steps / 1000, notes=notes)


# %% tags=["parameters"]
QUICK = False

# %%
if __name__ == "__main__":
    for fid in ("2.2", "2.3", "2.4", "2.5", "2.6", "2.5ex", "2.11ex"):
        B.run(B.REGISTRY[fid], B.Size(quick=QUICK), None)
