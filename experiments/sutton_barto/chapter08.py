# %% [markdown]
# # Sutton & Barto, chapter 8: planning and learning with tabular methods
#
# Figure 8.2: Dyna-Q on the Dyna maze (6x9, Example 8.1) with 0, 5 and 50 planning steps per
# real step: the steps per episode over the first 50 episodes, averaged over runs. The
# book's settings: alpha = 0.1, epsilon = 0.1, gamma = 0.95, Q0 = 0, greedy ties at random;
# the model holds the last observed transition of each pair, and planning picks a
# previously observed state at random and then an action previously taken there (the
# book's box; `jaxgrid.learners.dyna_q`). The book averages 30 runs; the figure is also run
# at 300. No step cap in the book: episodes are capped at 100,000 steps (the script counts
# the capped ones).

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

PLANNING = (0, 5, 50)
EPISODES, CAP = 50, 100_000


@B.figure("8.2", 8, "Dyna maze: steps per episode with 0, 5 and 50 planning steps",
          book_runs=30)
def figure_8_2(size: B.Size) -> B.Figure:
    book, more = size.runs(30, quick=8), size.runs(300, quick=32)
    env = jaxgrid.make("dyna_maze")
    res = jaxgrid.train(env, algo="dyna_q", planning_steps=list(PLANNING), alpha=0.1,
                        gamma=0.95, epsilon=0.1, tie_break="random", n_episodes=EPISODES,
                        max_steps=CAP, n_seeds=more, seed=82, progress=False)
    model = env.model()
    V = np.asarray(solvers.value_iteration(model.P, model.R, model.terminal, 0.95)[0])
    shortest = int(round(np.log(V[env.start_state]) / np.log(0.95))) + 1  # 0.95^(k-1)
    curves = B.Curves("8.2")
    episodes = list(range(1, EPISODES + 1))
    for j, n in enumerate(PLANNING):
        curves.runs("steps_per_episode", B.series_label(planning_steps=n), episodes,
                    res.lengths[j, :book])
        curves.runs("steps_per_episode", B.series_label(planning_steps=n, runs=more), episodes,
                    res.lengths[j])
    mean = res.lengths.mean(1)  # [planning, episode]
    near = np.flatnonzero(mean[2] <= shortest * 1.25)
    verdicts = [
        B.verdict(f"with n = 50 the agent is near the optimal path ({shortest} steps) by "
                  "about the third episode (mean within 25% of it by episode 4)",
                  len(near) > 0 and near[0] + 1 <= 4,
                  f"first episode within 25% of {shortest}: "
                  f"{near[0] + 1 if len(near) else 'none'}; episode 3 mean "
                  f"{mean[2, 2]:.1f} steps"),
        B.verdict("more planning learns faster: over episodes 2-10, n = 50 < n = 5 < n = 0 "
                  "(mean steps)", mean[2, 1:10].mean() < mean[1, 1:10].mean()
                  < mean[0, 1:10].mean(),
                  "mean steps over episodes 2-10: " + ", ".join(
                      f"n={n}: {mean[j, 1:10].mean():.1f}" for j, n in enumerate(PLANNING))),
        B.verdict("the first episode takes the same for every n (planning from a model "
                  "without reward changes nothing until the goal is found)",
                  bool(np.ptp(mean[:, 0]) < 0.2 * mean[:, 0].mean()),
                  "first episode: " + ", ".join(f"n={n}: {mean[j, 0]:.0f}"
                                                for j, n in enumerate(PLANNING))),
    ]
    fig, ax = plt.subplots(figsize=(6.5, 4.5), constrained_layout=True)
    for n in PLANNING:
        curves.band(ax, "steps_per_episode", B.series_label(planning_steps=n, runs=more),
                    alpha=0.25, label=f"{n} planning steps")
    ax.set_ylim(0, 800)
    ax.set_xlabel("Episodes")
    ax.set_ylabel("Steps per episode")
    ax.legend()
    ax.set_title(f"Figure 8.2 ({more} runs; 95% CI bands)")
    notes = [f"{int((res.lengths >= CAP).sum())} episodes hit the step cap"]
    return B.Figure(curves, verdicts, fig, runs=more, steps=res.total_steps, notes=notes,
                    units=len(PLANNING) * more * EPISODES)


# %% [markdown]
# ## Figures 8.4 and 8.5: the blocking and shortcut mazes
#
# Dyna-Q against Dyna-Q+ in continuing time (`jaxgrid.planning`): the wall changes exactly
# after time step 1000 of 3000 (8.4, n = 10, kappa = 1e-4) or 3000 of 6000 (8.5, n = 50,
# kappa = 1e-3), not at the end of the episode running then; alpha = 1.0, epsilon = 0.1,
# gamma = 0.95; the kappa sqrt(tau) bonus in planning only; actions never tried from a
# state enter Dyna-Q+'s model as leading back to it with reward 0, last tried at time 1
# (the book's footnote). The cumulative reward at step t counts the rewards received up to
# t. The book does not give its run count; the reference code averages 10 runs; here 10
# and 100.

# %%
from jaxgrid import planning  # noqa: E402

CHANGING = {"8.4": ("blocking", 3000, 1000, 10, 1e-4), "8.5": ("shortcut", 6000, 3000, 50, 1e-3)}


def changing_maze(fid: str, size: B.Size) -> B.Figure:
    kind, n_steps, switch, n, kappa = CHANGING[fid]
    book, more = size.runs(10, quick=4), size.runs(100, quick=16)
    world = getattr(planning.World, kind)(switch_at=switch)
    common = dict(n_steps=n_steps, n=n, alpha=1.0, epsilon=0.1, gamma=0.95, n_runs=more,
                  seed=84 if fid == "8.4" else 85)
    res = {"dyna_q": planning.run("dyna_q", world, **common),
           "dyna_q_plus": planning.run("dyna_q_plus", world, kappa=kappa, **common)}
    curves = B.Curves(fid)
    steps = list(range(1, n_steps + 1))
    for method, r in res.items():
        cum = r.cum_reward.reshape(more, -1)
        curves.runs("cumulative_reward", B.series_label(method=method), steps, cum[:book])
        curves.runs("cumulative_reward", B.series_label(method=method, runs=more), steps, cum)
    from scipy import stats as sst

    end = {m: r.at(n_steps).reshape(-1) for m, r in res.items()}
    after = {m: (r.at(n_steps) - r.at(switch)).reshape(-1) for m, r in res.items()}
    p = sst.ttest_rel(end["dyna_q_plus"], end["dyna_q"], alternative="greater").pvalue
    verdicts = [
        B.verdict(f"Dyna-Q+ ends with more reward than Dyna-Q ({n_steps} steps; paired by "
                  "run)", end["dyna_q_plus"].mean() > end["dyna_q"].mean() and p < 0.05,
                  f"{end['dyna_q_plus'].mean():.1f} against {end['dyna_q'].mean():.1f}",
                  p=float(p)),
        B.verdict(f"after the change (steps {switch + 1}-{n_steps}) Dyna-Q+ collects more "
                  "reward than Dyna-Q (it finds the new path sooner)",
                  after["dyna_q_plus"].mean() > after["dyna_q"].mean(),
                  f"{after['dyna_q_plus'].mean():.1f} against {after['dyna_q'].mean():.1f}"),
    ]
    fig, ax = plt.subplots(figsize=(6.5, 4.5), constrained_layout=True)
    for method in res:
        curves.band(ax, "cumulative_reward", B.series_label(method=method, runs=more),
                    alpha=0.25, label=method)
    ax.axvline(switch, color="0.6", lw=0.8)
    ax.set_xlabel("Time steps")
    ax.set_ylabel("Cumulative reward")
    ax.legend()
    ax.set_title(f"Figure {fid}: the {kind} maze ({more} runs; 95% CI bands)")
    return B.Figure(curves, verdicts, fig, runs=more, steps=2 * more * n_steps,
                    units=2 * more * n_steps / 1000)


@B.figure("8.4", 8, "blocking maze: Dyna-Q against Dyna-Q+", book_runs=10)
def figure_8_4(size: B.Size) -> B.Figure:
    return changing_maze("8.4", size)


@B.figure("8.5", 8, "shortcut maze: Dyna-Q against Dyna-Q+", book_runs=10)
def figure_8_5(size: B.Size) -> B.Figure:
    return changing_maze("8.5", size)


# %% tags=["parameters"]
QUICK = False

# %%
if __name__ == "__main__":
    for fid in ("8.2", "8.4", "8.5"):
        B.run(B.REGISTRY[fid], B.Size(quick=QUICK), None)
