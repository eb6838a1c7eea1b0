# %% [markdown]
# # Sutton & Barto, chapter 6: temporal-difference learning
#
# Figure 6.3: interim and asymptotic performance of Sarsa, Expected Sarsa and Q-learning on
# the cliff-walking task (Example 6.6) against the step size, at the book's run counts:
# 50,000 runs of 100 episodes (interim) and 10 runs of 100,000 episodes (asymptotic), the
# study the reference code cut to 10 runs of 1,000 episodes "due to limited capacity". The
# asymptotic half is run at 10x the book's count as well, so that the CI bands show how much
# a 10-run curve can move.
#
# Settings (binding, as the book): epsilon = 0.1, gamma = 1, Q0 = 0, greedy ties broken at
# random (Expected Sarsa's expectation is the same whichever tied maximiser gets the
# greedy share: they have equal values), Expected Sarsa's next action chosen after the
# update (the book's order; the reference code chooses it before). Interim: the mean
# return of the first 100 episodes; asymptotic: the mean
# return of all 100,000 episodes, the first 100 included. No step cap in the book: the
# interim runs cap episodes at 10^6 steps and the asymptotic ones at 20,000 (jaxgrid's
# n_episodes x max_steps < 2^31 per run); the script counts the episodes that hit the cap.
#
# Run: `python experiments/sutton_barto/run_all.py --figures 6.3 --out DIR`.

# %%
from __future__ import annotations

import sys
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

HERE = Path(__file__).resolve().parent if "__file__" in globals() else Path.cwd()
sys.path.insert(0, str(HERE))

import _book as B  # noqa: E402

import jaxgrid  # noqa: E402
from jaxgrid import solvers  # noqa: E402

METHODS = ("sarsa", "expected_sarsa", "q_learning")
ALPHAS = [round(0.1 * k, 1) for k in range(1, 11)]


def cliff_returns(algo: str, runs: int, episodes: int, max_steps: int, seed: int):
    """``(returns [alpha, run, episode], capped episodes, steps)`` of one method."""
    res = jaxgrid.train("cliffwalking", algo=algo, alpha=ALPHAS, gamma=1.0, epsilon=0.1,
                        q_init=0.0, tie_break="random", n_episodes=episodes,
                        max_steps=max_steps, n_seeds=runs, seed=seed, progress=False)
    return res.returns, int((res.lengths >= max_steps).sum()), res.total_steps


# %% [markdown]
# ## Figure 6.3

# %%
@B.figure("6.3", 6, "cliff walking: interim and asymptotic performance against alpha",
          book_runs=50_000)
def figure_6_3(size: B.Size) -> B.Figure:
    interim_runs = size.runs(50_000, quick=64)
    episodes = size.pick(100_000, 100)
    # at quick size the asymptotic runs take the interim runs' shapes (one compilation)
    asym_runs = {"book": size.runs(10, quick=8), "10x": size.runs(100, quick=64)}
    curves, steps, capped, notes = B.Curves("6.3"), 0, 0, []
    interim, asym = {}, {}
    for i, algo in enumerate(METHODS):
        ret, cap, n = cliff_returns(algo, interim_runs, 100, 1_000_000, seed=10 + i)
        steps, capped = steps + n, capped + cap
        interim[algo] = ret.mean(-1)  # [alpha, run]
        curves.runs("interim", B.series_label(method=algo), ALPHAS, interim[algo].T)
        # one run of the 10x count; the book's 10 runs are its first 10 seeds
        ret, cap, n = cliff_returns(algo, asym_runs["10x"], episodes, 20_000, seed=20 + i)
        steps, capped = steps + n, capped + cap
        asym[algo, "10x"] = ret.mean(-1)
        asym[algo, "book"] = asym[algo, "10x"][:, :asym_runs["book"]]
        curves.runs("asymptotic", B.series_label(method=algo), ALPHAS, asym[algo, "book"].T)
        curves.runs("asymptotic", B.series_label(method=algo, runs=asym_runs["10x"]), ALPHAS,
                    asym[algo, "10x"].T)
    notes.append(f"{capped} episodes hit the step cap")
    verdicts = _verdicts_6_3(interim, asym, episodes)
    fig = _plot_6_3(curves, asym_runs)
    units = len(METHODS) * len(ALPHAS) * (interim_runs * 100 + asym_runs["10x"] * episodes)
    return B.Figure(curves, verdicts, fig, runs=interim_runs, steps=steps, notes=notes,
                    units=units)


def _verdicts_6_3(interim, asym, episodes) -> list[dict]:
    from scipy import stats as sst

    # Expected Sarsa above Sarsa at every alpha: one-sided Welch tests, Holm over alphas
    p = [sst.ttest_ind(interim["expected_sarsa"][j], interim["sarsa"][j], equal_var=False,
                       alternative="greater").pvalue for j in range(len(ALPHAS))]
    p_max = float(max(p))
    above = all(interim["expected_sarsa"][j].mean() > interim["sarsa"][j].mean()
                for j in range(len(ALPHAS)))
    gaps = [interim["expected_sarsa"][j].mean() - interim["sarsa"][j].mean()
            for j in range(len(ALPHAS))]
    out = [B.verdict("interim: Expected Sarsa outperforms Sarsa at every step size",
                     above and p_max < 0.05 / len(ALPHAS), f"gap {min(gaps):.2f} .. "
                     f"{max(gaps):.2f} per episode", p=p_max)]
    es = interim["expected_sarsa"].mean(-1)
    out.append(B.verdict("interim: Expected Sarsa's performance holds up to alpha = 1 "
                         "(within 5% of its best), where Sarsa's falls off",
                         es[-1] >= es.max() - 0.05 * abs(es.max())
                         and interim["sarsa"].mean(-1)[-1] < interim["sarsa"].mean(-1).max()
                         - 0.05 * abs(interim["sarsa"].mean(-1).max()),
                         f"Expected Sarsa at alpha=1: {es[-1]:.2f} (best {es.max():.2f}); "
                         f"Sarsa at 1: {interim['sarsa'].mean(-1)[-1]:.2f} (best "
                         f"{interim['sarsa'].mean(-1).max():.2f})"))
    # asymptotic claims, on the 10x runs (the tighter curve)
    es_a, sa_a = asym["expected_sarsa", "10x"].mean(-1), asym["sarsa", "10x"].mean(-1)
    ql_a = asym["q_learning", "10x"].mean(-1)
    out.append(B.verdict(
        f"asymptotic ({episodes} episodes): Expected Sarsa can set alpha = 1 without "
        "degrading its asymptotic performance (within 2% of its best)",
        es_a[-1] >= es_a.max() - 0.02 * abs(es_a.max()),
        f"Expected Sarsa at alpha=1: {es_a[-1]:.2f}, best {es_a.max():.2f}"))
    out.append(B.verdict(
        "asymptotic: Sarsa performs well in the long run only at a small alpha (at "
        "alpha = 1 at least 5% below its alpha = 0.1 value)",
        sa_a[-1] < sa_a[0] - 0.05 * abs(sa_a[0]),
        f"Sarsa at alpha=0.1: {sa_a[0]:.2f}, at alpha=1: {sa_a[-1]:.2f}"))
    out.append(B.verdict(
        "asymptotic: Expected Sarsa retains the advantage of an on-policy method over "
        "Q-learning at every alpha", bool(np.all(es_a > ql_a)),
        f"Expected Sarsa - Q-learning {np.min(es_a - ql_a):.2f} .. "
        f"{np.max(es_a - ql_a):.2f} per episode"))
    return out


def _plot_6_3(curves: B.Curves, asym_runs: dict) -> plt.Figure:
    fig, ax = plt.subplots(figsize=(7, 5), constrained_layout=True)
    colors = dict(zip(METHODS, ("tab:blue", "tab:red", "k"), strict=True))
    for algo in METHODS:
        for measure, style in (("interim", "--"), ("asymptotic", "-")):
            curves.band(ax, measure, B.series_label(method=algo), style, color=colors[algo],
                        label=f"{algo} ({measure})",
                        marker="o" if measure == "interim" else "v")
    ax.set_xlabel("alpha")
    ax.set_ylabel("Sum of rewards per episode")
    ax.set_ylim(-160, 0)
    ax.legend(fontsize=8)
    ax.set_title("Figure 6.3 (bands: 95% CI over runs)")
    return fig


# %% [markdown]
# ## Example 6.5: the windy gridworld
#
# Sarsa with epsilon = 0.1, alpha = 0.5, Q0 = 0 (the book's settings), gamma = 1, 170
# episodes; greedy ties at random. The book plots one run (episodes completed against time
# steps); here x is the episode and y the time step at which it ended, the mean over runs
# with its band (and run 0 alone, the book's single curve). jaxgrid's windy grid gives 0
# on the step that enters the goal (the tutorial's reward) where the book gives -1: the
# episode lengths, which the figure plots, are the same.

# %%
from jaxgrid.report import grids  # noqa: E402

WINDY_EPISODES, WINDY_OPTIMAL = 170, 15


@B.figure("6.5ex", 6, "windy gridworld: Sarsa, episodes against time steps", book_runs=1)
def example_6_5(size: B.Size) -> B.Figure:
    runs = size.runs(1_000, quick=64)
    env = jaxgrid.make("windy")
    res = jaxgrid.train(env, algo="sarsa", alpha=0.5, gamma=1.0, epsilon=0.1,
                        tie_break="random", n_episodes=WINDY_EPISODES, max_steps=100_000,
                        n_seeds=runs, seed=65, progress=False)
    ends = np.cumsum(res.lengths, axis=-1)  # [run, episode]: the step each episode ends
    episodes = list(range(1, WINDY_EPISODES + 1))
    curves = B.Curves("6.5ex")
    curves.runs("time_steps", B.series_label(method="sarsa"), episodes, ends)
    curves.exact("time_steps", B.series_label(method="sarsa", run=0), episodes, ends[0])
    paths = grids.greedy_path_lengths(env.model(), res.greedy_policy(), env.start_state)
    late = res.lengths[:, -20:].mean(-1)
    ci = B.stats.mean_ci(late)
    by_8000 = (ends <= 8000).sum(-1)
    verdicts = [
        B.verdict("by the end (the book: by 8000 time steps) the greedy policy is optimal "
                  f"({WINDY_OPTIMAL} steps) in at least 95% of runs",
                  (paths == WINDY_OPTIMAL).mean() >= 0.95,
                  f"{(paths == WINDY_OPTIMAL).mean():.1%} of {runs} runs; episodes done by "
                  f"step 8000: median {np.median(by_8000):.0f}"),
        B.verdict("continued exploration keeps the average episode at about 17 steps, two "
                  "more than the minimum of 15 (the last 20 episodes: 16-18.5)",
                  16 <= ci.estimate <= 18.5,
                  f"mean length {B.ci_text(ci.estimate, ci.lo, ci.hi)} steps"),
    ]
    fig, ax = plt.subplots(figsize=(6, 4.5), constrained_layout=True)
    x, m = curves.lookup("time_steps", B.series_label(method="sarsa"))
    lo = np.array([r[5] for r in curves.rows if r[2] == B.series_label(method="sarsa")])
    hi = np.array([r[6] for r in curves.rows if r[2] == B.series_label(method="sarsa")])
    ax.plot(m, x, label=f"mean of {runs} runs")
    ax.fill_betweenx(x, lo, hi, alpha=0.3)
    ax.plot(ends[0], episodes, "k", lw=0.8, label="run 0 (the book plots one)")
    ax.set_xlabel("Time steps")
    ax.set_ylabel("Episodes")
    ax.legend()
    ax.set_title("Example 6.5: windy gridworld, Sarsa")
    notes = ["the reference code's Sarsa (chapter06/windy_grid_world.py, 200 runs of its "
             "episode function) also averages 22.8 steps over episodes 151-170"]
    return B.Figure(curves, verdicts, fig, runs=runs, steps=res.total_steps, notes=notes,
                    units=runs * WINDY_EPISODES)


# %% [markdown]
# ## Example 6.6: cliff walking, Sarsa against Q-learning
#
# epsilon = 0.1 (the book), alpha = 0.5 and 500 episodes (the reference code's choice; the
# book gives neither), gamma = 1, Q0 = 0, random ties. The sum of rewards per episode,
# averaged over runs (the book smooths its curves; the CI bands here are over runs).

# %%
CLIFF_OPTIMAL, CLIFF_SAFE = 13, 17


@B.figure("6.6ex", 6, "cliff walking: Sarsa and Q-learning online", book_runs=1)
def example_6_6(size: B.Size) -> B.Figure:
    runs, episodes = size.runs(1_000, quick=64), 500
    env = jaxgrid.make("cliffwalking")
    curves, verdicts, total, paths, online = B.Curves("6.6ex"), [], 0, {}, {}
    for i, algo in enumerate(("sarsa", "q_learning")):
        res = jaxgrid.train(env, algo=algo, alpha=0.5, gamma=1.0, epsilon=0.1,
                            tie_break="random", n_episodes=episodes, max_steps=100_000,
                            n_seeds=runs, seed=66 + i, progress=False)
        total += res.total_steps
        curves.runs("sum_of_rewards", B.series_label(method=algo), range(1, episodes + 1),
                    res.returns)
        paths[algo] = grids.greedy_path_lengths(env.model(), res.greedy_policy(),
                                                env.start_state)
        online[algo] = res.returns[:, 100:].mean(-1)
    from scipy import stats as sst

    p = sst.ttest_ind(online["sarsa"], online["q_learning"], equal_var=False,
                      alternative="greater").pvalue
    verdicts.append(B.verdict(
        "Q-learning's online performance is worse than Sarsa's (episodes 101-500)",
        online["sarsa"].mean() > online["q_learning"].mean() and p < 0.05,
        f"Sarsa {online['sarsa'].mean():.1f}, Q-learning {online['q_learning'].mean():.1f} "
        "per episode", p=float(p)))
    verdicts.append(B.verdict(
        f"Q-learning learns the optimal path along the cliff ({CLIFF_OPTIMAL} steps), Sarsa "
        "the longer but safer path (in most runs)",
        (paths["q_learning"] == CLIFF_OPTIMAL).mean() > 0.5
        and (paths["sarsa"] > CLIFF_OPTIMAL).mean() > 0.5,
        f"Q-learning optimal in {(paths['q_learning'] == CLIFF_OPTIMAL).mean():.0%} of runs; "
        f"Sarsa's greedy path longer in {(paths['sarsa'] > CLIFF_OPTIMAL).mean():.0%} "
        f"(median {np.median(paths['sarsa']):.0f} steps)"))
    fig, ax = plt.subplots(figsize=(6, 4.5), constrained_layout=True)
    for algo, color in (("sarsa", "tab:blue"), ("q_learning", "tab:red")):
        curves.band(ax, "sum_of_rewards", B.series_label(method=algo), alpha=0.25,
                    color=color, label=algo)
    ax.set_ylim(-100, 0)
    ax.set_xlabel("Episodes")
    ax.set_ylabel("Sum of rewards during episode")
    ax.legend()
    ax.set_title(f"Example 6.6: cliff walking ({runs} runs)")
    return B.Figure(curves, verdicts, fig, runs=runs, steps=total, units=2 * runs * episodes)


# %% [markdown]
# ## Example 6.2: the random walk, TD(0) against constant-alpha Monte Carlo
#
# The 5-state walk (0 off the left end, +1 off the right, gamma = 1, the uniform policy),
# V0 = 0.5 for every non-terminal state. Left: the values of one run of TD(0) (alpha = 0.1)
# after 0, 1, 10 and 100 episodes, with the mean over runs and its band; right: the RMS
# error over the five states against episodes (x = 0 before any update), averaged over the
# book's 100 runs and over 1,000. Monte Carlo is every-visit, its updates applied after
# the episode in order.

# %%
TD_ALPHAS, MC_ALPHAS = [0.15, 0.1, 0.05], [0.01, 0.02, 0.03, 0.04]
SNAPSHOTS = (0, 1, 10, 100)


@B.figure("6.2ex", 6, "random walk: TD(0) against constant-alpha MC", book_runs=100)
def example_6_2(size: B.Size) -> B.Figure:
    book, more = size.runs(100, quick=16), size.runs(1_000, quick=64)
    curves, steps, final = B.Curves("6.2ex"), 0, {}
    episodes = list(range(101))
    for method, learner, alphas in (("td", "td0", TD_ALPHAS), ("mc", "mc", MC_ALPHAS)):
        res = jaxgrid.predict("random_walk", learner, alpha=alphas, gamma=1.0, v_init=0.5,
                              n_episodes=100, n_runs=more, seed=62, states=[1, 2, 3, 4, 5])
        steps += int(res.steps.sum())
        for j, alpha in enumerate(alphas):
            rms = res.rms[j]  # [run, episode]
            curves.runs("rms_error", B.series_label(method=method, alpha=alpha), episodes,
                        rms[:book])
            curves.runs("rms_error", B.series_label(method=method, alpha=alpha, runs=more),
                        episodes, rms)
            final[method, alpha] = rms[:, 100]
        if method == "td":
            j = alphas.index(0.1)
            for k in SNAPSHOTS:
                curves.exact("value", B.series_label(method="td", alpha=0.1, episodes=k,
                                                     run=0), "ABCDE", res.named[j, 0, k])
                curves.runs("value", B.series_label(method="td", alpha=0.1, episodes=k),
                            list("ABCDE"), res.named[j, :, k])
            curves.exact("value", "v_pi", "ABCDE", res.v_true[j][1:6])
            v_true, run0 = res.v_true[j][1:6], res.named[j, 0]
    verdicts = _verdicts_6_2(curves, final, more, v_true, run0)
    return B.Figure(curves, verdicts, _plot_6_2(curves, more, v_true), runs=more,
                    steps=steps, units=(len(TD_ALPHAS) + len(MC_ALPHAS)) * more * 100)


def _verdicts_6_2(curves, final, runs, v_true, run0) -> list[dict]:
    from scipy import stats as sst

    def curve(method, alpha):
        return curves.lookup("rms_error", B.series_label(method=method, alpha=alpha,
                                                          runs=runs))[1]
    td_best = np.min([curve("td", a) for a in TD_ALPHAS], axis=0)
    mc_best = np.min([curve("mc", a) for a in MC_ALPHAS], axis=0)
    later = np.arange(10, 101)
    td_a = min(TD_ALPHAS, key=lambda a: final["td", a].mean())
    mc_a = min(MC_ALPHAS, key=lambda a: final["mc", a].mean())
    p = sst.ttest_ind(final["td", td_a], final["mc", mc_a], equal_var=False,
                      alternative="less").pvalue
    return [
        B.verdict("TD is consistently better than MC: from episode 10 on, the best TD "
                  "curve is below the best MC curve at every episode",
                  bool(np.all(td_best[later] < mc_best[later])),
                  f"at episode 100: TD (alpha={td_a}) {final['td', td_a].mean():.3f}, "
                  f"MC (alpha={mc_a}) {final['mc', mc_a].mean():.3f}", p=float(p)),
        B.verdict("after 100 episodes one run's TD(0) estimates (alpha = 0.1) are close "
                  "to the true values (within 0.1) but still fluctuate (not equal)",
                  bool(np.all(np.abs(run0[100] - v_true) < 0.1)
                       and np.any(run0[100] != run0[99])),
                  "largest |V - v_pi| after 100 episodes: "
                  f"{np.max(np.abs(run0[100] - v_true)):.3f}"),
        B.verdict("the exact values are 1/6 .. 5/6", bool(np.allclose(v_true,
                                                                       np.arange(1, 6) / 6)),
                  "v_pi = " + ", ".join(f"{v:.4f}" for v in v_true)),
    ]


def _plot_6_2(curves, runs, v_true) -> plt.Figure:
    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4.5), constrained_layout=True)
    for k in SNAPSHOTS:
        _, v = curves.lookup("value", B.series_label(method="td", alpha=0.1, episodes=k,
                                                     run=0))
        left.plot(range(5), v, marker="o", label=f"{k} episodes")
    left.plot(range(5), v_true, "k--", label="true values")
    left.set_xticks(range(5), list("ABCDE"))
    left.set_xlabel("State")
    left.set_ylabel("Estimated value")
    left.legend(fontsize=8)
    left.set_title("TD(0), alpha = 0.1, one run")
    for method, alphas, style in (("td", TD_ALPHAS, "-"), ("mc", MC_ALPHAS, "--")):
        for alpha in alphas:
            curves.band(right, "rms_error", B.series_label(method=method, alpha=alpha,
                                                           runs=runs), style,
                        label=f"{method.upper()} alpha={alpha}")
    right.set_xlabel("Walks / Episodes")
    right.set_ylabel("Empirical RMS error, averaged over states")
    right.legend(fontsize=7)
    right.set_title(f"Example 6.2 ({runs} runs; 95% CI bands)")
    return fig



# %% [markdown]
# ## Figure 6.2: batch updating on the random walk
#
# Batch TD(0) against batch Monte Carlo (section 6.3) on Example 6.2's walk, V0 = 0.5:
# after every episode, all episodes so far are presented again and again, the increments
# of a presentation summed and applied at once, until the values converge
# (`jaxgrid.prediction`'s `batch_td0` / `batch_mc`). The book says only that alpha was
# "sufficiently small"; as the reference code, alpha = 0.001 and a presentation is the last
# when it would change the values by less than 1e-3 in sum (that one is not applied).
# That rule stops batch TD before it moves after a first episode (its first sweep would
# change the values by 5e-4), so the figure uses the values the sweeps converge to, which
# the book says are independent of alpha: solved directly (`batch="limit"`, the default;
# `tests/prediction/test_batch.py` checks the sweeps converge to them). RMS over the five
# states against episodes (x = 0 before any episode), the book's 100 runs and 1,000.

# %%
@B.figure("6.2", 6, "random walk: batch TD(0) against batch Monte Carlo", book_runs=100)
def figure_6_2(size: B.Size) -> B.Figure:
    book, more = size.runs(100, quick=16), size.runs(1_000, quick=64)
    episodes = size.pick(100, 30)
    curves, steps, rms = B.Curves("6.2"), 0, {}
    for method in ("td", "mc"):
        res = jaxgrid.predict("random_walk", f"batch_{'td0' if method == 'td' else 'mc'}",
                              alpha=0.001, tolerance=1e-3, gamma=1.0, v_init=0.5,
                              n_episodes=episodes, n_runs=more, seed=620)
        steps += int(res.steps.sum())
        rms[method] = res.rms  # [run, episode]
        xs = list(range(episodes + 1))
        curves.runs("rms_error", B.series_label(method=method), xs, res.rms[:book])
        curves.runs("rms_error", B.series_label(method=method, runs=more), xs, res.rms)
    # paired (the runs share their episodes), from episode 2: after one episode both limits
    # are that episode's outcome at every state it visited (one terminal reached)
    gap = (rms["mc"] - rms["td"])[:, 2:]
    lo = gap.mean(0) - 1.96 * gap.std(0, ddof=1) / np.sqrt(more)
    same = float(np.abs(rms["mc"][:, 1] - rms["td"][:, 1]).max())
    verdicts = [B.verdict(
        "batch TD is consistently better than batch Monte Carlo: its mean RMS error is "
        "below batch MC's after every episode from the second on (paired 95% intervals of "
        "the gap above 0)", bool(np.all(lo > 0)),
        f"gap MC - TD {gap.mean(0).min():.4f} .. {gap.mean(0).max():.4f}; smallest lower "
        f"bound {lo.min():.4f} (episode {int(np.argmin(lo)) + 2}); after episode 1 the two "
        f"differ by at most {same:.1e} in any run")]
    fig, ax = plt.subplots(figsize=(6.5, 4.5), constrained_layout=True)
    for method, label in (("td", "TD"), ("mc", "MC")):
        curves.band(ax, "rms_error", B.series_label(method=method, runs=more), label=label)
    ax.set_xlabel("Walks / Episodes")
    ax.set_ylabel("RMS error, averaged over states")
    ax.set_ylim(0, 0.25)
    ax.legend()
    ax.set_title(f"Figure 6.2: batch training ({more} runs; 95% CI bands)")
    return B.Figure(curves, verdicts, fig, runs=more, steps=steps, units=2 * more * episodes)


# %% [markdown]
# ## Figure 6.5: maximization bias (Example 6.7)
#
# The MDP of Example 6.7 (`jaxgrid.make("maximization_bias")`): A offers left and right,
# right ends the episode with 0, left leads to B with 0; B's 10 actions (the book says
# "many", the reference code uses 10) end it with a reward drawn from N(-0.1, 1). The
# book's settings: epsilon = 0.1, alpha = 0.1, gamma = 1, Q0 = 0, 300 episodes, 10,000
# runs; greedy ties at random (the reference code's choice too). An episode that went
# left from A takes two steps, one that went right one step: the % of left actions from A
# at episode k is the fraction of runs whose k-th episode has length 2. The environment
# offers two actions in A (`available_actions`), so epsilon-greedy explores A as a
# two-action state and the optimum (always right) still goes left with probability
# epsilon / 2 = 5%. Differences from the reference code (chapter06/maximization_bias.py):
# it averages 1,000 runs, not the book's 10,000; its Double Q-learning breaks ties of the
# target's argmax at random, jaxgrid's takes the first maximiser (ties happen only while
# B's estimates are equal, before its actions have been tried); its rewards are float64
# normals, jaxgrid's the 2^23 midpoint quantiles of the normal (float32).

# %%
BIAS_EPISODES, BIAS_EPSILON = 300, 0.1


@B.figure("6.5", 6, "maximization bias: Q-learning against Double Q-learning",
          book_runs=10_000)
def figure_6_5(size: B.Size) -> B.Figure:
    runs = size.runs(10_000, quick=256)
    env = jaxgrid.make("maximization_bias", n_b_actions=10)
    model = env.model()
    V = np.asarray(solvers.value_iteration(model.P, model.R, model.terminal, 1.0)[0])
    curves, left, steps = B.Curves("6.5"), {}, 0
    episodes = range(1, BIAS_EPISODES + 1)
    for i, algo in enumerate(("q_learning", "double_q_learning")):
        res = jaxgrid.train(env, algo=algo, alpha=0.1, gamma=1.0, epsilon=BIAS_EPSILON,
                            q_init=0.0, tie_break="random", n_episodes=BIAS_EPISODES,
                            max_steps=2, n_seeds=runs, seed=65 + i, progress=False)
        if not np.isin(res.lengths, (1, 2)).all():
            raise AssertionError("an episode of Example 6.7 takes one step or two")
        left[algo] = (res.lengths == 2).astype(np.float64)  # [run, episode]
        curves.runs("left_from_a", B.series_label(method=algo), episodes, left[algo])
        steps += res.total_steps
    optimum = BIAS_EPSILON / 2
    curves.exact("left_from_a", "optimal", episodes, np.full(BIAS_EPISODES, optimum))
    verdicts = _verdicts_6_5(curves, V, optimum)
    fig, ax = plt.subplots(figsize=(6.5, 4.5), constrained_layout=True)
    for algo, color in (("q_learning", "tab:red"), ("double_q_learning", "tab:green")):
        curves.band(ax, "left_from_a", B.series_label(method=algo), color=color, label=algo)
    ax.plot(episodes, np.full(BIAS_EPISODES, optimum), "k--", lw=1, label="optimal (ε/2)")
    ax.set_xlabel("Episodes")
    ax.set_ylabel("% left actions from A (fraction)")
    ax.set_ylim(0, 1)
    ax.legend()
    ax.set_title(f"Figure 6.5 ({runs} runs; 95% CI bands)")
    notes = ["the reference code (chapter06/maximization_bias.py, its settings, 1,000 runs, "
             "seed 0) gives Q-learning's peak 0.949 at episode 21 and 0.122 over episodes "
             "251-300, Double Q-learning 0.070 over episodes 251-300"]
    return B.Figure(curves, verdicts, fig, runs=runs, steps=steps, notes=notes,
                    units=2 * runs * BIAS_EPISODES)


def _verdicts_6_5(curves: B.Curves, V: np.ndarray, optimum: float) -> list[dict]:
    def band(algo: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        sel = [r for r in curves.rows if r[1] == "left_from_a"
               and r[2] == B.series_label(method=algo)]
        return tuple(np.array([r[k] for r in sel]) for k in (4, 5, 6))

    q, q_lo, _ = band("q_learning")
    d, d_lo, d_hi = band("double_q_learning")
    peak = int(np.argmax(q))
    late = slice(-50, None)
    return [
        B.verdict("the exact values: right is optimal in A (V*(A) = 0, V*(B) = -0.1)",
                  bool(np.allclose(V[:2], [0.0, -0.1], atol=1e-6)),
                  f"V*(A) = {V[0]:.6f}, V*(B) = {V[1]:.6f}"),
        B.verdict("Q-learning initially learns to take the left action much more often than "
                  "the right action (its left rate rises above 50%: the CI of its peak above "
                  "0.5)", q_lo[peak] > 0.5,
                  f"peak {q[peak]:.3f} (lo {q_lo[peak]:.3f}) at episode {peak + 1}; episode "
                  f"1: {q[0]:.3f}"),
        B.verdict("Q-learning always takes left significantly more often than the 5% of "
                  "epsilon-greedy (the CI above 0.05 at every episode)",
                  bool(np.all(q_lo > optimum)),
                  f"lowest lower bound {q_lo.min():.3f}; episodes 251-300: "
                  f"{q[late].mean():.3f}"),
        B.verdict("Double Q-learning is essentially unaffected by maximization bias: its left "
                  "rate never rises above its first episode's (the initial coin flip between "
                  "equal values), is below Q-learning's at every episode from the 10th on, "
                  "and over episodes 251-300 exceeds the 5% optimum by less than half as "
                  "much as Q-learning's",
                  bool(np.all(d_lo[1:] <= d_hi[0]) and np.all(d[9:] < q[9:])
                       and d[late].mean() - optimum < 0.5 * (q[late].mean() - optimum)),
                  f"episode 1: {d[0]:.3f}, highest later {d[1:].max():.3f}; episodes 251-300: "
                  f"{d[late].mean():.3f} (Q-learning {q[late].mean():.3f}); Q-learning - "
                  f"Double Q-learning from episode 10 on: at least {np.min(q[9:] - d[9:]):.3f}"),
    ]


# %% tags=["parameters"]
QUICK = False

# %%
if __name__ == "__main__":
    for fid in ("6.2ex", "6.2", "6.3", "6.5", "6.5ex", "6.6ex"):
        B.run(B.REGISTRY[fid], B.Size(quick=QUICK), None)
