# %% [markdown]
# # Sutton & Barto, chapter 5: Monte Carlo methods
#
# Blackjack as in Example 5.1 (`jaxgrid.envs.Blackjack`: an infinite deck, the dealer
# sticks on any sum of 17 or more, a usable ace counts 11), with its exact model, so that
# every Monte Carlo estimate is compared with the exact values of the solvers:
#
# * Figure 5.1: Monte Carlo prediction of the policy that sticks only on 20 and 21, the
#   sample average of the returns after 10,000 and 500,000 episodes (one run, as the book,
#   and 10 runs for the error's band), against the exact v_pi;
# * Figure 5.2: the optimal policy and v* (by value iteration on the exact model; the book
#   finds them by Monte Carlo with exploring starts);
# * Figure 5.3: off-policy estimation of the Example 5.4 state (player sum 13, usable ace,
#   dealer showing 2) under the uniform behaviour policy, ordinary against weighted
#   importance sampling, the mean squared error over runs against the episodes, at the
#   book's 100 runs and at 1,000. `mse` is against the book's -0.27726 (the schema's
#   definition); `mse_exact` against the exact value of the model, -0.277204 (the book's
#   number is itself a sample mean of 10^8 episodes).
#
# State coding of the curves: `x = 10 * (player_sum - 12) + (dealer_showing - 1)` for the
# 100 cells of one panel (dealer 1 = ace); the panel is the series' `usable_ace`.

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
from jaxgrid.envs import blackjack as bj  # noqa: E402

BOOK_5_4 = -0.27726
CELLS = range(100)


def panels(v: np.ndarray) -> np.ndarray:
    """``[2, 100]``: the 200 decision states as (no usable ace, usable ace) x cells."""
    return bj.decision_grid(v).reshape(*np.shape(v)[:-1], 2, 100)


def panel_plot(axes, grids, title: str, cmap="viridis", vmin=None, vmax=None) -> None:
    for ax, usable in zip(axes, (1, 0), strict=True):
        im = ax.imshow(grids[usable].reshape(10, 10), origin="lower", cmap=cmap, vmin=vmin,
                       vmax=vmax, extent=(0.5, 10.5, 11.5, 21.5), aspect="auto")
        ax.set_title(f"{title}, {'usable' if usable else 'no usable'} ace", fontsize=9)
        ax.set_xlabel("Dealer showing (1 = ace)")
        ax.set_ylabel("Player sum")
    plt.colorbar(im, ax=axes[-1])


# %% [markdown]
# ## Figure 5.1

# %%
@B.figure("5.1", 5, "blackjack: MC prediction of the stick-on-20 policy", book_runs=1)
def figure_5_1(size: B.Size) -> B.Figure:
    env = jaxgrid.make("blackjack")
    pi = env.stick_policy(20)
    runs = size.runs(10, quick=4)
    curves, steps, finals = B.Curves("5.1"), 0, {}
    v_true = None
    for n in size.pick((10_000, 500_000), (1_000, 10_000)):
        # on-policy: importance sampling with the target as the behaviour is the plain
        # sample average of the returns (every ratio is 1)
        res = jaxgrid.predict(env, "mc_importance_sampling", policy=pi, target_policy=pi,
                              sampling="ordinary", gamma=1.0, n_episodes=n, n_runs=runs,
                              seed=51, record=False, max_steps=32)
        steps += int(res.steps.sum())
        v_true = res.v_true
        finals[n] = res
        for usable in (True, False):
            grid = panels(res.values)[:, int(usable)]  # [run, 100]
            curves.exact("value", B.series_label(episodes=n, usable_ace=usable, run=0), CELLS,
                         grid[0])
            curves.runs("value", B.series_label(episodes=n, usable_ace=usable), CELLS, grid)
    for usable in (True, False):
        curves.exact("value", B.series_label(v_pi=True, usable_ace=usable), CELLS,
                     panels(v_true)[int(usable)])
    err = {n: np.sqrt(((panels(r.values) - panels(v_true)) ** 2).mean(-1)) for n, r in
           finals.items()}  # [run, panel]
    small, large = sorted(finals)
    verdicts = [
        B.verdict(f"after {large:,} episodes the estimates approximate v_pi well: RMS error "
                  "below 0.05 in both panels (every run)", bool(np.all(err[large] < 0.05)),
                  f"largest RMS over runs and panels {err[large].max():.4f}; after "
                  f"{small:,}: {err[small].max():.4f}"),
        B.verdict(f"after {small:,} episodes the usable-ace panel is the less accurate (its "
                  "states are rarer)", bool(np.all(err[small][:, 1] > err[small][:, 0])),
                  f"RMS usable / no usable ace: {err[small][:, 1].mean():.3f} / "
                  f"{err[small][:, 0].mean():.3f}"),
    ]
    fig, axes = plt.subplots(2, 3, figsize=(13, 7), constrained_layout=True)
    for col, (label, v) in enumerate((
            (f"{small:,} episodes", panels(finals[small].values[0])),
            (f"{large:,} episodes", panels(finals[large].values[0])),
            ("exact v_pi", panels(v_true)))):
        panel_plot(axes[:, col], v, label, vmin=-1, vmax=1)
    fig.suptitle("Figure 5.1: the stick-on-20 policy (run 0)")
    return B.Figure(curves, verdicts, fig, runs=runs, steps=steps,
                    units=runs * sum(finals) / 1000)


# %% [markdown]
# ## Figure 5.2: the optimal policy and v*

# %%
#: Figure 5.2's optimal policy, cell by cell, as (usable ace, player sum, dealers that
#: stick); every other decision cell hits. Soft 18 against an ace is left out: the book's
#: figure shows a notch there that, as the book remarks, differs from Thorp's strategy.
BOOK_5_2_STICK = [(True, s, range(1, 11)) for s in (19, 20, 21)] + [
    (True, 18, range(2, 9))] + [(False, s, range(1, 11)) for s in range(17, 22)] + [
    (False, s, range(2, 7)) for s in (13, 14, 15, 16)] + [(False, 12, range(4, 7))]


@B.figure("5.2", 5, "blackjack: the optimal policy and v*", book_runs=1)
def figure_5_2(size: B.Size) -> B.Figure:
    env = jaxgrid.make("blackjack")
    model = env.model()
    V, Q, policy = (np.asarray(a) for a in solvers.value_iteration(
        model.P, model.R, model.terminal, 1.0, tol=1e-12))
    curves = B.Curves("5.2")
    for usable in (True, False):
        curves.exact("policy", B.series_label(usable_ace=usable), CELLS,
                     panels(policy)[int(usable)])
        curves.exact("value", B.series_label(usable_ace=usable), CELLS, panels(V)[int(usable)])
    stick = np.zeros((2, 10, 10), bool)  # [usable, sum - 12, dealer - 1]
    for usable, s, dealers in BOOK_5_2_STICK:
        for d in dealers:
            stick[int(usable), s - 12, d - 1] = True
    mine = panels(policy).reshape(2, 10, 10) == bj.STICK
    checked = np.ones((2, 10, 10), bool)
    checked[1, 18 - 12, 0] = False  # soft 18 against an ace (see above)
    wrong = np.argwhere((mine != stick) & checked)
    verdicts = [B.verdict(
        "the optimal policy is the book's Figure 5.2 (every cell but soft 18 against an "
        "ace, the book's notch)", len(wrong) == 0,
        f"{len(wrong)} cells differ" + (": " + ", ".join(
            f"{'usable' if u else 'no usable'} ace, sum {s + 12}, dealer {d + 1}"
            for u, s, d in wrong[:6]) if len(wrong) else "") +
        f"; soft 18 against an ace: {'stick' if mine[1, 6, 0] else 'hit'}")]
    fig, axes = plt.subplots(2, 2, figsize=(9, 7), constrained_layout=True)
    panel_plot(axes[:, 0], panels(policy), "π* (1 = hit)", cmap="coolwarm", vmin=0, vmax=1)
    panel_plot(axes[:, 1], panels(V), "v*", vmin=-1, vmax=1)
    fig.suptitle("Figure 5.2: exact optimal policy and value (value iteration)")
    return B.Figure(curves, verdicts, fig, runs=1)


# %% [markdown]
# ## Figure 5.3: ordinary against weighted importance sampling

# %%
POINTS = [k * 10**e for e in range(4) for k in range(1, 10)] + [10_000]


@B.figure("5.3", 5, "blackjack: ordinary and weighted importance sampling", book_runs=100)
def figure_5_3(size: B.Size) -> B.Figure:
    env = jaxgrid.make("blackjack", start="example_5_4")
    book, more = size.runs(100, quick=16), size.runs(1_000, quick=64)
    n = size.pick(10_000, 1_000)
    res = jaxgrid.predict(env, "mc_importance_sampling", policy="uniform",
                          target_policy=env.stick_policy(20),
                          sampling=["ordinary", "weighted"], gamma=1.0, n_episodes=n,
                          n_runs=more, seed=53, states=[bj.EXAMPLE_5_4], max_steps=32)
    exact = float(res.v_true[0][bj.EXAMPLE_5_4])
    xs = [x for x in POINTS if x <= n]
    est = res.named[..., xs, 0].astype(np.float64)  # [sampling, run, point]
    curves = B.Curves("5.3")
    for j, method in enumerate(("ordinary", "weighted")):
        for measure, target in (("mse", BOOK_5_4), ("mse_exact", exact)):
            sq = (est[j] - target) ** 2
            curves.runs(measure, B.series_label(method=method), xs, sq[:book])
            curves.runs(measure, B.series_label(method=method, runs=more), xs, sq)
    mse = ((est - exact) ** 2).mean(1)  # [sampling, point]
    verdicts = [
        B.verdict("the weighted estimate has much lower error at the beginning (mean "
                  "squared error over the first 10 episodes' points)",
                  mse[1, :10].mean() < 0.5 * mse[0, :10].mean(),
                  f"{mse[1, :10].mean():.3f} against ordinary {mse[0, :10].mean():.3f}"),
        B.verdict(f"the error approaches zero for both (below 0.01 after {xs[-1]:,} "
                  "episodes)", bool(np.all(mse[:, -1] < 0.01)),
                  f"ordinary {mse[0, -1]:.2e}, weighted {mse[1, -1]:.2e}"),
        B.verdict("the exact value of the Example 5.4 state is the book's -0.27726 to 4 "
                  "decimals", abs(exact - BOOK_5_4) < 1e-4,
                  f"exact {exact:.6f}; the book's -0.27726 is a mean of 10^8 episodes"),
    ]
    fig, ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
    for method in ("ordinary", "weighted"):
        curves.band(ax, "mse_exact", B.series_label(method=method, runs=more), alpha=0.25,
                    label=f"{method} importance sampling")
    ax.set_xscale("log")
    ax.set_ylim(0, 5)
    ax.set_xlabel("Episodes (log scale)")
    ax.set_ylabel(f"Mean square error (average over {more} runs)")
    ax.legend()
    ax.set_title("Figure 5.3")
    return B.Figure(curves, verdicts, fig, runs=more, steps=int(res.steps.sum()),
                    units=2 * more * n / 1000)


# %% [markdown]
# ## Figure 5.4: infinite variance of ordinary importance sampling (Example 5.5)
#
# The one-state MDP (`jaxgrid.make("one_state")`): *left* returns to the state with
# probability 0.9 (reward 0) or ends the episode with +1, *right* ends it with 0; the target
# policy always goes left (v = 1), the behaviour picks each action with probability 1/2.
# Off-policy first-visit Monte Carlo with ordinary importance sampling, as the book (its
# figure follows 10 runs; the reference code runs 10 runs of 100,000 episodes), and
# weighted importance sampling beside it for the book's remark on it. Here: 100
# runs (the book's 10 are the first 10: they cost the same, a block of lanes) of 10^7
# episodes, a hundred times the reference code's, recorded at 10 points a decade. The
# book's axis goes to 10^8 episodes: that would take about 40 minutes on the 2-core
# machine (a few runs fill one block of lanes, whose episode loop waits for its longest
# episode), and a run's n_episodes x max_steps must stay below 2^31 (jaxgrid's 32-bit step
# counters), which at 10^8 episodes would cut episodes at 21 steps (P = 0.45^21 = 5e-8
# each, so about 5 episodes a run). Episodes here are cut at 200 steps (P = 1e-69).

# %%
def _log_points(n: int, per_decade: int = 10) -> list[int]:
    decades = int(round(np.log10(n)))
    return sorted({int(round(x)) for x in np.logspace(0, decades, decades * per_decade + 1)})


@B.figure("5.4", 5, "one-state MDP: ordinary importance sampling's infinite variance",
          book_runs=10)
def figure_5_4(size: B.Size) -> B.Figure:
    env = jaxgrid.make("one_state")
    book, more = size.runs(10, quick=10), size.runs(100, quick=32)
    n = size.pick(10**7, 10**3)
    target = np.zeros((env.n_states, env.n_actions))
    target[:, 0] = 1.0  # always left
    points = _log_points(n)
    kw = dict(policy="uniform", target_policy=target, visits="first", gamma=1.0,
              n_episodes=n, seed=54, states=[0], max_steps=200)
    res = jaxgrid.predict(env, "mc_importance_sampling", sampling=["ordinary", "weighted"],
                          n_runs=more, record=points, **kw)
    est = res.named[0, ..., 0].astype(np.float64)  # ordinary: [run, point]
    curves = B.Curves("5.4")
    for i in range(book):
        curves.exact("estimate", B.series_label(method="ordinary", run=i), points, est[i])
    curves.runs("estimate", B.series_label(method="ordinary", runs=more), points, est)
    verdicts = _verdicts_5_4(res, est, points, res.named[1, ..., 0], more)
    fig, ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
    for i in range(book):
        ax.plot(points, est[i], lw=0.8)
    ax.axhline(1.0, color="k", ls="--", lw=0.8, label="v = 1")
    ax.set_xscale("log")
    ax.set_ylim(0, 3)
    ax.set_xlabel("Episodes (log scale)")
    ax.set_ylabel("Monte-Carlo estimate of v with ordinary importance sampling")
    ax.set_title(f"Figure 5.4 ({book} runs)")
    ax.legend()
    return B.Figure(curves, verdicts, fig, runs=more, steps=int(res.steps.sum()),
                    units=more * n / 1000)


def _verdicts_5_4(res, est, points, w, runs) -> list[dict]:
    # a finite-variance average's spread across runs shrinks as 1/sqrt(n); infinite
    # variance makes it shrink slower: compare the spread at the last point with the spread
    # at 100 episodes scaled by sqrt(100 / n)
    j100, last = points.index(100), len(points) - 1
    sd = est.std(axis=0, ddof=1)
    expected = sd[j100] * np.sqrt(100 / points[last])
    # weighted: [run, point]; 0 while every weight is 0, then 1 at every recorded point
    exact_after = all(np.all(w[i, np.argmax(w[i] > 0):] == np.float32(1.0))
                      for i in range(len(w)) if np.any(w[i] > 0))
    started = int(sum(np.any(w[i] > 0) for i in range(len(w))))
    return [
        B.verdict("the target policy's value is 1", abs(float(res.v_true[0, 0]) - 1) < 1e-12,
                  f"v(s) = {float(res.v_true[0, 0]):.12f} (exact, by policy evaluation)"),
        B.verdict("ordinary importance sampling's estimates do not settle: their spread "
                  f"across {runs} runs shrinks much slower than a finite variance's 1/sqrt(n) "
                  f"(more than twice that rate's value at {points[last]:,} episodes)",
                  bool(sd[last] > 2 * expected),
                  f"sd across runs {sd[j100]:.3f} at 100 episodes, {sd[last]:.4f} at "
                  f"{points[last]:,} (1/sqrt(n) from 100 would give {expected:.4f}); the "
                  f"runs' estimates there range {est[:, last].min():.3f} .. "
                  f"{est[:, last].max():.3f}"),
        B.verdict("weighted importance sampling gives exactly 1 from the first episode that "
                  "ends with the left action on (at every recorded point from then)",
                  bool(exact_after) and started == len(w),
                  f"{started} of {len(w)} runs had such an episode within {points[-1]:,} "
                  "episodes; each then stays at exactly 1"),
    ]


# %% tags=["parameters"]
QUICK = False

# %%
if __name__ == "__main__":
    for fid in ("5.1", "5.2", "5.3", "5.4"):
        B.run(B.REGISTRY[fid], B.Size(quick=QUICK), None)
