# %% [markdown]
# # Sutton & Barto, chapter 13: policy gradient methods
#
# Figures 13.1 and 13.2: REINFORCE on the short corridor with switched actions (Example
# 13.1, `jaxgrid.envs.ShortCorridor`): three states and a goal, the start on the left,
# the actions of the second state switched, reward -1 on every step (the one into the
# goal included), gamma = 1. The agent cannot tell the states apart: its policy is a
# linear softmax over features of the action only, x(s, right) = (1, 0), x(s, left) = (0,
# 1) in every state (`jaxgrid.policy_gradient.LinearSoftmax.state_blind`), so it is one
# probability p of *right* everywhere. The exact value of the start state is v(p) = (2p -
# 4) / (p (1 - p)) (`jaxgrid.solvers.policy_evaluation` on the exact model), best at p* =
# 2 - sqrt(2) ~ 0.586 with v* = -(6 + 4 sqrt(2)) ~ -11.66: the book's dashed line at -11.6.
#
# The book does not give the initial weights nor say how episodes are kept finite; these
# follow ShangtongZhang's code (the schema): theta0 = (-1.47, 1.47), so that p starts at
# 0.05 (epsilon-greedy *left*), and the smaller probability clipped up to 0.05, so that no
# policy becomes deterministic (the eligibility vector then uses the clipped
# probabilities, as that code does). theta is updated in place along the episode: the
# step at time t uses the weights updated at 0 .. t-1 (the book's box; that code too).
# The book averages 100 runs; both figures are also run at 1,000.
#
# Where the reference code differs: its corridor gives 0, not -1, on the step into the
# goal, so its totals and returns are 1 higher than the book's (while its dashed line is
# the book's -11.6); its step sizes are 2e-4, 2e-5 and 2e-3 (Figure 13.1) and 2e-4 against
# 2e-3 with alpha_w = 2e-2 (13.2), where the book's (used here) are 2^-12, 2^-13, 2^-14
# and 2^-13 against 2^-9 with alpha_w = 2^-6; and its baseline step computes delta after
# updating w, where the book's box (used here) computes delta once, before.

# %%
from __future__ import annotations

import sys
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from scipy import optimize
from scipy import stats as sst

HERE = Path(__file__).resolve().parent if "__file__" in globals() else Path.cwd()
sys.path.insert(0, str(HERE))

import _book as B  # noqa: E402

from jaxgrid import policy_gradient as pg  # noqa: E402
from jaxgrid import solvers  # noqa: E402
from jaxgrid.envs import ShortCorridor, corridor  # noqa: E402

ENV = ShortCorridor()
POLICY = pg.LinearSoftmax.state_blind(ENV.n_states, [[0, 1], [1, 0]], [-1.47, 1.47],
                                      clip=0.05)  # actions 0 = left, 1 = right
ALPHAS = (2.0**-12, 2.0**-13, 2.0**-14)
BASELINE = {"alpha": 2.0**-9, "alpha_w": 2.0**-6}
EPISODES = 1000
#: Within this fraction of |v*| counts as "approaching" v*.
MARGIN = 0.05
#: Episodes of the trailing mean that decides when a curve is within the margin.
WINDOW = 20


def exact_start_value(p: float) -> float:
    """v(p) of the start state by policy evaluation on the exact model (gamma = 1)."""
    m = ENV.model()
    pi = np.tile([1.0 - p, p], (ENV.n_states, 1))  # the same in every state
    return float(solvers.policy_evaluation(m.P, m.R, m.terminal, pi, 1.0)[ENV.start_state])


def exact_optimum() -> tuple[float, float]:
    """``(p*, v*)``: v(p) maximised over p by bounded Brent on the exact evaluations."""
    best = optimize.minimize_scalar(lambda p: -exact_start_value(p), bounds=(0.01, 0.99),
                                    method="bounded", options={"xatol": 1e-10})
    return float(best.x), float(-best.fun)


def reached(curve: np.ndarray, v_star: float) -> int | None:
    """The first episode (1-based) whose trailing WINDOW-episode mean is within MARGIN of
    v*, or None."""
    smooth = np.convolve(curve, np.ones(WINDOW) / WINDOW, mode="valid")
    near = np.flatnonzero(smooth >= v_star * (1 + MARGIN))
    return int(near[0]) + WINDOW if len(near) else None


def clipped(p_right: np.ndarray) -> int:
    """Runs whose policy ends at the upper clip (p(right) = 0.95): overshot past p*."""
    return int(np.sum(p_right >= np.float32(1 - POLICY.clip)))


def add_runs(curves: B.Curves, label: dict, res: pg.PolicyGradientResult, idx: tuple,
             book: int, more: int) -> None:
    """The book's runs and all of them, for total_reward and the learned p(right)."""
    episodes = list(range(1, res.config["n_episodes"] + 1))
    total, p_right = res.total_reward[idx], res.probs[idx][..., 1]
    for measure, data in (("total_reward", total), ("p_right", p_right)):
        curves.runs(measure, B.series_label(**label), episodes, data[:book])
        curves.runs(measure, B.series_label(**label, runs=more), episodes, data)


def last_mean(res: pg.PolicyGradientResult, idx: tuple, n: int = 100) -> np.ndarray:
    """Per run, the mean total reward of the last ``n`` episodes."""
    return res.total_reward[idx][:, -n:].mean(axis=1).astype(np.float64)


def v_star_line(ax, v_star: float, n: int) -> None:
    ax.axhline(v_star, color="0.3", ls="--", lw=1, label=f"v*(s0) = {v_star:.2f}")
    ax.set_xlim(1, n)
    ax.set_ylim(-90, -10)
    ax.set_xlabel("Episode")
    ax.set_ylabel("Total reward on episode\n(averaged over runs)")


# %% [markdown]
# ## Figure 13.1: REINFORCE with three step sizes
#
# The caption's "approaches the optimal value" is tested as: the best of the three steps
# has a mean total reward over the last 100 episodes within 5% of v* (1,000 runs); the
# evidence also gives the first episode at which a 20-episode trailing mean comes within
# 5%. At 2^-12 the curve is still closing in at episode 1000 and sits at the edge of that
# margin, so the verdict turns on a few tenths of a reward (its evidence has the numbers,
# at the book's 100 runs too). Part of the gap is a few runs whose policy overshot past
# p* to the upper clip (p = 0.95, v = -44.2) and is still there at episode 1000; the
# median run's policy is within a fraction of a reward of v*. The right panel is Example
# 13.1's plot: the exact v(p), its optimum, and where each step size's policy ends (mean
# p after episode 1000).

# %%
@B.figure("13.1", 13, "short corridor: REINFORCE with alpha = 2^-12, 2^-13, 2^-14",
          book_runs=100)
def figure_13_1(size: B.Size) -> B.Figure:
    book, more = size.runs(100, quick=8), size.runs(1_000, quick=16)
    n = size.pick(EPISODES, 200)
    res = pg.run("reinforce", ENV, POLICY, alpha=list(ALPHAS), n_episodes=n, n_runs=more,
                 seed=131)
    p_star, v_star = exact_optimum()
    curves = B.Curves("13.1")
    for j, alpha in enumerate(ALPHAS):
        add_runs(curves, {"alpha": alpha}, res, (j,), book, more)
    grid = np.round(np.arange(1, 100) / 100, 2)
    curves.exact("start_value", "exact=true", grid, [exact_start_value(p) for p in grid])
    closed = ENV.start_value(p_star)
    rows, ends = [], {}
    for j, alpha in enumerate(ALPHAS):
        tail = sst.t.interval(0.95, more - 1, loc=last_mean(res, (j,)).mean(),
                              scale=sst.sem(last_mean(res, (j,))))
        ends[alpha] = float(res.total_reward[j][:, -100:].mean())
        rows.append(f"alpha = 2^{int(np.log2(alpha))}: last 100 episodes "
                    f"{B.ci_text(ends[alpha], *tail)} ({ends[alpha] / v_star - 1:.1%} below v*; "
                    f"the book's {book} runs: {res.total_reward[j][:book, -100:].mean():.2f}), "
                    f"within {MARGIN:.0%} of v* from episode "
                    f"{reached(res.total_reward[j].mean(0), v_star) or 'never'}, final p(right) "
                    f"{res.probs[j, :, -1, 1].mean():.3f} ({clipped(res.probs[j, :, -1, 1])} "
                    "runs at the upper clip 0.95; the median run's final policy has the exact "
                    f"value {np.median([ENV.start_value(p) for p in res.probs[j, :, -1, 1]]):.2f})")
    best = max(ends, key=ends.get)
    whole = [float(res.total_reward[j].mean()) for j in range(len(ALPHAS))]
    verdicts = [
        B.verdict("the exact value of the start state of the best policy is v* ~ -11.6 at "
                  "p ~ 0.59 (Example 13.1; policy_evaluation maximised over p)",
                  abs(v_star + 11.6) < 0.1 and abs(p_star - 0.59) < 0.01
                  and abs(v_star - corridor.V_OPTIMAL) < 1e-9 and abs(closed - v_star) < 1e-9,
                  f"v* = {v_star:.6f} at p* = {p_star:.6f} (closed form -(6 + 4 sqrt 2) = "
                  f"{corridor.V_OPTIMAL:.6f} at 2 - sqrt 2 = {corridor.P_OPTIMAL:.6f})"),
        B.verdict("with a good step size, the total reward per episode approaches the optimal "
                  f"value of the start state (the best of the three within {MARGIN:.0%} of v* "
                  f"over the last 100 of {n} episodes)",
                  ends[best] >= v_star * (1 + MARGIN), "; ".join(rows)),
        B.verdict("the larger of these step sizes learns faster (mean total reward over "
                  f"episodes 1..{n}: 2^-12 > 2^-13 > 2^-14; the figure)",
                  whole[0] > whole[1] > whole[2],
                  ", ".join(f"2^{int(np.log2(a))}: {w:.2f}" for a, w in zip(ALPHAS, whole,
                                                                           strict=True))),
    ]
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4.5), constrained_layout=True,
                                  gridspec_kw={"width_ratios": [1.6, 1]})
    for alpha in ALPHAS:
        curves.band(ax, "total_reward", B.series_label(alpha=alpha, runs=more),
                    label=f"α = 2^{int(np.log2(alpha))}")
    v_star_line(ax, v_star, n)
    ax.legend(loc="lower right")
    ax.set_title(f"Figure 13.1: REINFORCE ({more} runs; 95% CI bands)")
    ax2.plot(grid, curves.lookup("start_value", "exact=true")[1], color="C3")
    ax2.plot([p_star], [v_star], "k*", ms=10, label=f"optimum p* = {p_star:.3f}")
    for j, alpha in enumerate(ALPHAS):
        p_end = float(res.probs[j, :, -1, 1].mean())
        ax2.plot([p_end], [exact_start_value(p_end)], "o", color=f"C{j}",
                 label=f"α = 2^{int(np.log2(alpha))} after {n} episodes")
    ax2.set_ylim(-100, 0)
    ax2.set_xlabel("probability of right")
    ax2.set_ylabel("v(start), exact")
    ax2.legend(fontsize=8, loc="lower center")
    ax2.set_title("Example 13.1: the exact value")
    notes = [f"{int(res.truncated.sum())} episodes hit the 10,000-step cap"]
    return B.Figure(curves, verdicts, fig, runs=more, steps=int(res.lengths.sum()),
                    notes=notes, units=len(ALPHAS) * more * n)


# %% [markdown]
# ## Figure 13.2: REINFORCE with a baseline
#
# Plain REINFORCE at 2^-13 against REINFORCE with a learned baseline (alpha^theta = 2^-9,
# alpha^w = 2^-6). The corridor's states look alike, so the baseline is one number w (one
# feature 1 in every state), w0 = 0. Both methods draw the same random numbers run by
# run, so the comparison is paired. The caption also says that 2^-13 is where plain
# REINFORCE performs best, to the nearest power of two: checked on a sweep of 2^-10 ..
# 2^-15 (the mean total reward over the 1000 episodes; the right panel). With this
# corridor's start (p = 0.05) and clip, 2^-12 and 2^-11 do better than 2^-13 (the
# verdict's evidence), so that part of the caption does not hold here; the book gives
# neither its theta0 nor how it kept episodes finite, which may be where it differs.

# %%
SWEEP = tuple(2.0**-k for k in range(10, 16))


@B.figure("13.2", 13, "short corridor: REINFORCE against REINFORCE with baseline",
          book_runs=100)
def figure_13_2(size: B.Size) -> B.Figure:
    book, more = size.runs(100, quick=8), size.runs(1_000, quick=16)
    n = size.pick(EPISODES, 200)
    common = dict(n_episodes=n, n_runs=more, seed=132)
    plain = pg.run("reinforce", ENV, POLICY, alpha=list(SWEEP), **common)
    base = pg.run("reinforce_baseline", ENV, POLICY, **BASELINE, **common)
    j13 = SWEEP.index(2.0**-13)
    _, v_star = exact_optimum()
    curves = B.Curves("13.2")
    labels = {"reinforce": {"method": "reinforce", "alpha": 2.0**-13},
              "reinforce_baseline": {"method": "reinforce_baseline", **BASELINE}}
    add_runs(curves, labels["reinforce"], plain, (j13,), book, more)
    add_runs(curves, labels["reinforce_baseline"], base, (), book, more)
    per_run = plain.total_reward.mean(-1).astype(np.float64)  # [alpha, run]
    for j, alpha in enumerate(SWEEP):
        ci = sst.t.interval(0.95, more - 1, loc=per_run[j].mean(), scale=sst.sem(per_run[j]))
        curves.rows.append(("13.2", "mean_total_reward", "method=reinforce", B.x_text(alpha),
                            float(per_run[j].mean()), float(ci[0]), float(ci[1]), more))
    a = base.total_reward.mean(-1).astype(np.float64)
    b = per_run[j13]
    p = sst.ttest_rel(a, b, alternative="greater").pvalue
    at = {"reinforce": reached(plain.total_reward[j13].mean(0), v_star),
          "reinforce_baseline": reached(base.total_reward.mean(0), v_star)}
    faster = at["reinforce_baseline"] is not None and (
        at["reinforce"] is None or at["reinforce_baseline"] < at["reinforce"])
    j_best = int(np.argmax(per_run.mean(1)))
    best = SWEEP[j_best]
    p_best = sst.ttest_rel(per_run[j_best], b).pvalue if best != 2.0**-13 else 1.0
    verdicts = [
        B.verdict("adding a baseline to REINFORCE can make it learn much faster (mean total "
                  f"reward over episodes 1..{n}, paired by run; and the first episode within "
                  f"{MARGIN:.0%} of v*)", a.mean() > b.mean() and p < 0.05 and faster,
                  f"with baseline {a.mean():.2f} against {b.mean():.2f}; within {MARGIN:.0%} "
                  f"of v* = {v_star:.2f} from episode {at['reinforce_baseline'] or 'never'} "
                  f"against {at['reinforce'] or 'never'}; the best plain step of the sweep "
                  f"(2^{int(np.log2(best))}): {per_run.mean(1).max():.2f}", p=float(p)),
        B.verdict("the step size used for plain REINFORCE, 2^-13, is that at which it "
                  "performs best (to the nearest power of two; mean total reward over "
                  f"episodes 1..{n})", best == 2.0**-13,
                  "; ".join(f"2^{int(np.log2(al))}: {m:.2f}" for al, m in
                            zip(SWEEP, per_run.mean(1), strict=True)), p=float(p_best),
                  why="" if best == 2.0**-13 else
                  f"with the clip at 0.05 and theta0 = (-1.47, 1.47), 2^{int(np.log2(best))} "
                  f"does better than 2^-13 over the {n} episodes (paired by run; the "
                  "reference code's REINFORCE step for this figure, 2e-4, is near 2^-12)"),
    ]
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4.5), constrained_layout=True,
                                  gridspec_kw={"width_ratios": [1.6, 1]})
    curves.band(ax, "total_reward", B.series_label(**labels["reinforce"], runs=more),
                label="REINFORCE, α = 2^-13")
    curves.band(ax, "total_reward", B.series_label(**labels["reinforce_baseline"], runs=more),
                label="with baseline, α^θ = 2^-9, α^w = 2^-6")
    v_star_line(ax, v_star, n)
    ax.legend(loc="lower right")
    ax.set_title(f"Figure 13.2: REINFORCE with and without baseline ({more} runs)")
    x, mean = curves.lookup("mean_total_reward", "method=reinforce")
    sel = [r for r in curves.rows if r[1] == "mean_total_reward"]
    ax2.errorbar(x, mean, yerr=[mean - [r[5] for r in sel], [r[6] for r in sel] - mean],
                 fmt="o-", label="REINFORCE")
    ax2.axhline(a.mean(), color="C1", ls=":", label="with baseline (2^-9, 2^-6)")
    ax2.set_xscale("log", base=2)
    ax2.set_xlabel("α (plain REINFORCE)")
    ax2.set_ylabel(f"mean total reward, episodes 1..{n}")
    ax2.legend(fontsize=8)
    ax2.set_title("plain REINFORCE's step size")
    steps = int(plain.lengths.sum() + base.lengths.sum())
    notes = [f"{int(plain.truncated.sum() + base.truncated.sum())} episodes hit the "
             "10,000-step cap"]
    return B.Figure(curves, verdicts, fig, runs=more, steps=steps, notes=notes,
                    units=(len(SWEEP) + 1) * more * n)


# %% tags=["parameters"]
QUICK = False

# %%
if __name__ == "__main__":
    for fid in ("13.1", "13.2"):
        B.run(B.REGISTRY[fid], B.Size(quick=QUICK), None)
