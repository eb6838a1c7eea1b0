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
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

HERE = Path(__file__).resolve().parent if "__file__" in globals() else Path.cwd()
sys.path.insert(0, str(HERE))

import _book as B  # noqa: E402

import jaxgrid  # noqa: E402
from jaxgrid import solvers, stats  # noqa: E402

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


# %% [markdown]
# ## Figure 8.3: the policies halfway through the second episode
#
# Dyna-Q with n = 0 and n = 50 on the Dyna maze with Figure 8.2's settings (alpha = 0.1,
# epsilon = 0.1, gamma = 0.95, random ties), played in continuing time by
# `jaxgrid.planning` (the goal restarts the episode at the start), which keeps copies of
# Q after given time steps (`snapshot_at`). "Halfway through the second episode" is, per
# run, after `E1 + floor(L2 / 2)` time steps, `E1` the length of its first episode and `L2`
# of its second: a first pass finds them, a second pass with the same runs keeps Q there
# (and at every tenth of the second episode, for the curves). The book draws one run; the
# reference code has no Figure 8.3. Here the arrows are run 0's, and the counts are
# averaged over runs:
#
# * `policy_states`: the free non-goal cells (46) whose four action values are not all
#   equal, the cells the book draws an arrow in;
# * `goal_reaching_states`: those from which the greedy arrows (ties: the first maximum)
#   lead to the goal;
# * `distance_from_start`: the steps from the start to the nearest goal-reaching cell, the
#   goal itself included (14: nothing learned; 0: the start's own greedy path reaches the
#   goal), how far the policy "reaches back" towards the start.
#
# x is the fraction of the second episode played, 0 (its start), 0.1, ..., 1 (its end).

# %%
from jaxgrid.envs.base import STEPS  # noqa: E402
from jaxgrid.envs.maze import DYNA_MAZE  # noqa: E402

FRACTIONS = [round(0.1 * k, 1) for k in range(11)]
POLICY_N = (0, 50)


def _greedy_reach(q: np.ndarray, world: planning.World) -> tuple[np.ndarray, ...]:
    """For Q tables ``[..., S, 4]``: arrows ``[..., S]`` (not all values equal), the cells
    whose arrows lead to the goal, and ``[...]`` the steps from the start to the nearest
    of them or the goal."""
    nxt, _, goal = world.tables()
    nxt, goal = nxt[0], goal[0]
    S = world.n_states
    arrow = q.max(-1) > q.min(-1)
    a = q.argmax(-1)
    cells = np.broadcast_to(np.arange(S), a.shape)
    reaches = np.zeros(a.shape, bool)
    s, alive = cells.copy(), arrow.copy()
    for _ in range(S):  # follow the arrows: a goal ends the walk, a cell without one too
        act = np.take_along_axis(a, s, -1)
        reaches |= alive & goal[s, act]
        alive &= ~goal[s, act]
        s = nxt[s, act]
        alive &= np.take_along_axis(arrow, s, -1)
    dist = _distances(world)
    at_goal = np.array([ch == "G" for row in world.mazes[0].map for ch in row])
    far = np.where(reaches | at_goal, dist, np.inf).min(-1)  # the goal itself: 14 steps
    return arrow, reaches, far


def _distances(world: planning.World) -> np.ndarray:
    """Breadth-first steps from the start to every cell (inf: walls)."""
    nxt, _, _ = world.tables()
    d = np.full(world.n_states, np.inf)
    d[world.start_state], frontier, k = 0, {world.start_state}, 0
    while frontier:
        k += 1
        frontier = {int(s2) for s in frontier for s2 in nxt[0, s] if d[s2] == np.inf}
        for s2 in frontier:
            d[s2] = k
    return d


def _arrows(ax: Any, world: planning.World, q: np.ndarray, title: str) -> None:
    """One run's greedy policy drawn on the maze as the book does."""
    maze = world.mazes[0]
    grid = np.array([[0.0 if ch == "#" else 1.0 for ch in row] for row in maze.map])
    ax.imshow(grid, cmap="gray", vmin=0, vmax=1.2)
    for r, row in enumerate(maze.map):
        for c, ch in enumerate(row):
            s = r * maze.cols + c
            if ch in "SG":
                ax.text(c, r, ch, ha="center", va="center", fontsize=12, weight="bold")
            elif ch != "#" and q[s].max() > q[s].min():
                dr, dc = STEPS[int(q[s].argmax())]
                ax.arrow(c - 0.3 * dc, r - 0.3 * dr, 0.45 * dc, 0.45 * dr, head_width=0.2,
                         length_includes_head=True, color="k")
    ax.set_xticks(np.arange(-0.5, maze.cols), [])
    ax.set_yticks(np.arange(-0.5, maze.rows), [])
    ax.grid(color="0.7", lw=0.5)
    ax.tick_params(length=0)
    ax.set_title(title, fontsize=10)


def _second_episode(res: planning.PlanningResult) -> tuple[np.ndarray, np.ndarray]:
    """Per run ``[n, run]``: the time steps that end its first and second episodes (-1:
    not within the run)."""
    def end(k: int) -> np.ndarray:
        done = res.episodes >= k
        return np.where(done.any(-1), done.argmax(-1) + 1, -1)
    return end(1), end(2)


@B.figure("8.3", 8, "Dyna maze: the greedy policies halfway through the second episode",
          book_runs=1)
def figure_8_3(size: B.Size) -> B.Figure:
    runs = size.runs(1_000, quick=16)
    world = planning.World([DYNA_MAZE])
    n_steps = size.pick(16_000, 8_000)
    common = dict(n=list(POLICY_N), alpha=0.1, epsilon=0.1, gamma=0.95, n_runs=runs,
                  seed=83)
    first = planning.run("dyna_q", world, n_steps=n_steps, **common)
    e1, e2 = _second_episode(first)
    ok = (e2 > 0).all(0)  # runs whose second episode ends within n_steps, for both n
    length = np.where(e2 > 0, e2 - e1, 1)
    at = e1[..., None] + np.floor(np.asarray(FRACTIONS) * length[..., None]).astype(int)
    at = np.where(ok[None, :, None], at, 1)  # a placeholder for the runs left out
    res = planning.run("dyna_q", world, n_steps=int(e2[:, ok].max()), snapshot_at=at,
                       **common)
    q = res.q_snapshots[:, ok]  # [n, run, fraction, S, 4]
    free = np.array([ch not in "#G" for row in DYNA_MAZE for ch in row])
    arrow, reaches, far = _greedy_reach(q, world)
    counts = {"policy_states": (arrow & free).sum(-1),
              "goal_reaching_states": (reaches & free).sum(-1),
              "distance_from_start": far}
    curves = B.Curves("8.3")
    for measure, per_run in counts.items():
        for j, n in enumerate(POLICY_N):
            curves.runs(measure, B.series_label(planning_steps=n), FRACTIONS, per_run[j])
    half = FRACTIONS.index(0.5)
    pol, dist = counts["policy_states"][:, :, half], counts["distance_from_start"]
    m0, m50 = (stats.mean_ci(pol[j].astype(float)) for j in range(2))
    verdicts = [
        B.verdict("without planning only one step (the last) has been learned halfway "
                  "through episode 2 (mean cells with an arrow below 2)", m0.estimate < 2,
                  f"n = 0: {B.ci_text(m0.estimate, m0.lo, m0.hi)} cells; exactly one in "
                  f"{(pol[0] == 1).mean():.0%} of {ok.sum()} runs"),
        B.verdict("with planning an extensive policy has been developed by then (at least "
                  "5 times as many cells with an arrow, CIs apart)",
                  m50.estimate >= 5 * m0.estimate and m50.lo > m0.hi,
                  f"n = 50: {B.ci_text(m50.estimate, m50.lo, m50.hi)} of {int(free.sum())} "
                  f"cells; n = 0: {m0.estimate:.2f}"),
        B.verdict("with planning the policy reaches almost back to the start by the end of "
                  "the episode (median steps from the start to the policy's reach at most "
                  "3 of 14), without planning not (at least 10)",
                  np.median(dist[1, :, -1]) <= 3 and np.median(dist[0, :, -1]) >= 10,
                  f"median steps at the end of episode 2: n = 50: "
                  f"{np.median(dist[1, :, -1]):.0f}, n = 0: {np.median(dist[0, :, -1]):.0f}; "
                  f"the start's own path reaches the goal in "
                  f"{(dist[1, :, -1] == 0).mean():.0%} of runs with n = 50"),
    ]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6), constrained_layout=True)
    for ax, j in zip(axes[:2], range(2), strict=True):
        _arrows(ax, world, q[j, 0, half], f"{'without' if j == 0 else 'with'} planning "
                f"(n = {POLICY_N[j]}), run 0, halfway through episode 2")
    for n in POLICY_N:
        curves.band(axes[2], "policy_states", B.series_label(planning_steps=n), "o-",
                    ms=3, label=f"n = {n}")
    axes[2].set_xlabel("fraction of the second episode played")
    axes[2].set_ylabel("cells with an arrow (of 46)")
    axes[2].legend()
    axes[2].set_title(f"Figure 8.3 ({ok.sum()} runs; 95% CI bands)", fontsize=10)
    notes = [f"{(~ok).sum()} of {runs} runs left out: their second episode did not end "
             f"within {n_steps} steps",
             f"second episode: median {np.median(length[0, ok]):.0f} steps (n = 0), "
             f"{np.median(length[1, ok]):.0f} (n = 50)"]
    steps = int(first.config["n_steps"] + res.config["n_steps"]) * runs * len(POLICY_N)
    return B.Figure(curves, verdicts, fig, runs=int(ok.sum()), steps=steps, notes=notes,
                    units=2 * runs * len(POLICY_N))


# %% [markdown]
# ## Example 8.4: prioritized sweeping on mazes of growing size
#
# The Dyna maze blown up by a factor f (every cell into f x f cells: `World.scaled`, the
# start and the goal single cells at the top-left corners of their blocks), f = 1, 2, 3,
# 4: 47, 188, 423, 752 free cells (the book's sizes run from 47 to 6016; the reference
# code's factors are 1 to 5). Both learners make at most n = 5 updates per real step
# (the book), alpha = 0.5, gamma = 0.95, epsilon = 0.1 and prioritized sweeping's theta =
# 1e-4 (the reference code's; the book gives none of these). The measure is the updates
# made until the greedy policy (ties: the first action) first reaches the goal within 1.2
# times the shortest path (the reference code's "optimal solution" rule), checked after
# every step (the reference checks at the end of each episode). Dyna-Q makes n + 1 updates
# per step (the real one and n planning updates), as the reference counts; prioritized
# sweeping's real step updates nothing (the book's box), so only its pops count, where the
# reference adds one per real step: the evidence gives both counts. Each run plays at most
# a fixed number of steps per size and stops once solved (`stop_when_solved`: the same
# counts, without the steps after); runs that are not solved by then are left out of the
# means and counted. The reference averages 5 runs; here 5 and 50.
#
# Found at full size: prioritized sweeping needs fewer updates at every size (in 94-98% of
# runs), and the difference grows with the size, but the ratio falls (about 7 at 47 cells
# to under 3 at 752, and likewise with the reference's count), so on the book's log scale
# the two curves draw together over these sizes instead of apart: the "gap grows" verdict
# holds in updates, not in ratio, and is NOT SUPPORTED as stated.

# %%
FACTORS = (1, 2, 3, 4)
SWEEP_STEPS = {1: 4_000, 2: 16_000, 3: 40_000, 4: 80_000}


def _solved(res: planning.PlanningResult) -> tuple[np.ndarray, np.ndarray]:
    """``(updates, steps)`` per run until solved, float with NaN where never."""
    u, t = res.solved_updates.astype(float), res.solved_step.astype(float)
    return np.where(u < 0, np.nan, u), np.where(t < 0, np.nan, t)


@B.figure("8.4ex", 8, "prioritized sweeping against Dyna-Q on Dyna mazes of growing size",
          book_runs=5)
def example_8_4(size: B.Size) -> B.Figure:
    book, more = size.runs(5, quick=4), size.runs(50, quick=8)
    factors = size.pick(FACTORS, (1,))
    common = dict(n=5, alpha=0.5, gamma=0.95, epsilon=0.1, solved_within=1.2, n_runs=more,
                  seed=844, stop_when_solved=True)
    got, states, total = {}, [], 0
    for f in factors:
        world = planning.World.scaled(DYNA_MAZE, f)
        n_steps = size.pick(SWEEP_STEPS[f], SWEEP_STEPS[f] // 2)
        states.append(int(sum(ch != "#" for row in world.mazes[0].map for ch in row)))
        ps = planning.run("prioritized_sweeping", world, theta=1e-4, n_steps=n_steps,
                          record_every=n_steps, **common)
        dq = planning.run("dyna_q", world, n_steps=n_steps, record_every=n_steps, **common)
        got[f] = {"prioritized_sweeping": _solved(ps), "dyna_q": _solved(dq)}
        total += sum(int(np.where(r.solved_step < 0, n_steps, r.solved_step).sum())
                     for r in (ps, dq))
    curves = B.Curves("8.4ex")
    for method in ("prioritized_sweeping", "dyna_q"):
        for runs in (book, more):
            label = B.series_label(method=method, **({} if runs == book else {"runs": runs}))
            for f, x in zip(factors, states, strict=True):
                u = got[f][method][0][:runs]
                curves.runs("updates_until_optimal", label, [x], u[~np.isnan(u)][:, None])
    mean = {m: np.array([np.nanmean(got[f][m][0]) for f in factors])
            for m in ("prioritized_sweeping", "dyna_q")}
    ps_u = {f: got[f]["prioritized_sweeping"][0] for f in factors}
    dq_u = {f: got[f]["dyna_q"][0] for f in factors}
    wins = np.array([np.mean(~np.isnan(ps_u[f]) & (np.isnan(dq_u[f]) | (ps_u[f] < dq_u[f])))
                     for f in factors])
    ratio, gap = mean["dyna_q"] / mean["prioritized_sweeping"], mean["dyna_q"] - mean[
        "prioritized_sweeping"]
    with_steps = [np.nanmean(ps_u[f] + got[f]["prioritized_sweeping"][1]) for f in factors]
    unsolved = {m: [int(np.isnan(got[f][m][0]).sum()) for f in factors] for m in mean}
    verdicts = [
        B.verdict("prioritized sweeping maintained a decisive advantage over unprioritized "
                  "Dyna-Q: fewer updates until the optimal solution at every maze size (mean, "
                  "and in at least 90% of runs paired by index)",
                  bool(np.all(mean["prioritized_sweeping"] < mean["dyna_q"])
                       and np.all(wins >= 0.9)),
                  "; ".join(f"{x} states: {p:.0f} against {d:.0f} ({w:.0%} of runs)"
                            for x, p, d, w in zip(states, mean["prioritized_sweeping"],
                                                  mean["dyna_q"], wins, strict=True))
                  + "; with the reference's count (one more per real step) prioritized "
                  "sweeping: " + ", ".join(f"{v:.0f}" for v in with_steps)),
        B.verdict("the gap grows with the maze's size (Dyna-Q's updates minus prioritized "
                  "sweeping's grow at every size, and their ratio is larger at the largest "
                  "size than at the smallest)",
                  bool(np.all(np.diff(gap) > 0) and ratio[-1] > ratio[0]),
                  "ratios " + ", ".join(f"{r:.1f}" for r in ratio) + "; gaps "
                  + ", ".join(f"{g:.0f}" for g in gap)),
    ]
    fig, ax = plt.subplots(figsize=(6.5, 4.5), constrained_layout=True)
    for method, name in (("prioritized_sweeping", "Prioritized sweeping"),
                         ("dyna_q", "Dyna-Q")):
        curves.band(ax, "updates_until_optimal", B.series_label(method=method, runs=more),
                    "o-", alpha=0.25, label=name)
    ax.set_yscale("log")
    ax.set_xlabel("Gridworld size (#states)")
    ax.set_ylabel("Updates until optimal solution")
    ax.legend()
    ax.set_title(f"Example 8.4 ({more} runs; 95% CI bands)")
    notes = [f"runs not solved within the steps played ({', '.join(map(str, states))} "
             f"states): " + "; ".join(f"{m}: {u}" for m, u in unsolved.items())]
    return B.Figure(curves, verdicts, fig, runs=more, steps=total, notes=notes,
                    units=2 * more * len(factors))


# %% [markdown]
# ## Figure 8.8: trajectory sampling
#
# Expected updates on random tasks (`jaxgrid.planning.trajectory`): from each of the 2
# actions of every state, b equally likely next states drawn uniformly, rewards N(0, 1)
# per branch, termination with probability 0.1 on every transition, no discounting,
# start state 0. The updates go to the pairs in turn (uniform) or along simulated
# epsilon-greedy episodes on the current Q (on-policy, epsilon = 0.1); every 200 updates
# (2,000 for the 10,000-state tasks: 100 points each) the greedy policy's value of the
# start state is computed within 1e-10 of exact (the reference code estimates it from
# 1000 simulated episodes). 200 sample tasks per setting, the book's count (the
# reference: 30); the 1,000-state tasks get 20,000 updates and the 10,000-state task
# 200,000 (the book's axes; the reference gives both 20,000). The two distributions are
# run on the same 200 tasks (run i draws task i), so their differences are paired.
# "Initially" is the first sweep's worth of updates, 2S (one update per pair on
# average: 2,000 or 20,000); the crossover is the first checkpoint from which uniform's
# mean stays at or above on-policy's.
#
# Found at full size: with b = 1 (both sizes) on-policy sampling is far ahead over the
# first sweep and uniform overtakes later, as the book says; with b = 3 and 10 on 1,000
# states on-policy is ahead only for the first 0.7 and 0.5 sweeps (1,400 and 1,000
# updates), so over the whole first sweep it is level (b = 3) or behind (b = 10): the
# "faster initially in all cases" verdict is NOT SUPPORTED with that window, while the
# shorter and weaker early advantage at larger b is the book's next claim.

# %%
TASKS = ((1000, 1), (1000, 3), (1000, 10), (10_000, 1))


def _crossover(on: np.ndarray, uni: np.ndarray, xs: np.ndarray) -> float:
    """The first x from which the uniform mean stays >= the on-policy mean (inf: never)."""
    behind = np.flatnonzero(uni < on)
    if not len(behind):
        return float(xs[0])
    return float(xs[behind[-1] + 1]) if behind[-1] + 1 < len(xs) else np.inf


@B.figure("8.8", 8, "trajectory sampling: uniform against on-policy expected updates",
          book_runs=200)
def figure_8_8(size: B.Size) -> B.Figure:
    runs = size.runs(200, quick=8)
    tasks = size.pick(TASKS, TASKS[::2])  # quick: two tasks, fewer compilations
    curves, values, total = B.Curves("8.8"), {}, 0
    for S, b in tasks:
        n_updates, every = size.pick(20 * S, 2 * S), S // 5
        for dist in ("uniform", "on_policy"):
            r = planning.trajectory.run(dist, n_states=S, branches=b, n_updates=n_updates,
                                        eval_every=every, n_runs=runs, seed=88)
            values[S, b, dist] = r["start_value"]
            xs = r["updates"]
            curves.runs("start_value", B.series_label(states=S, b=b, distribution=dist),
                        list(xs), r["start_value"])
            total += runs * n_updates
        values[S, b, "x"] = xs
    early, cross, late = {}, {}, {}
    for S, b in tasks:
        on, uni, xs = values[S, b, "on_policy"], values[S, b, "uniform"], values[S, b, "x"]
        first = xs <= 2 * S
        early[S, b] = stats.mean_ci((on[:, first] - uni[:, first]).mean(1))
        late[S, b] = stats.mean_ci(uni[:, -1] - on[:, -1])
        cross[S, b] = _crossover(on.mean(0), uni.mean(0), xs) / (2 * S)  # in sweeps

    def name(S: int, b: int) -> str:
        return f"{S} states, b = {b}"

    def ci(c: Any) -> str:
        return B.ci_text(c.estimate, c.lo, c.hi)

    small = [t for t in tasks if t[0] == 1000]
    big = (10_000, 1) if (10_000, 1) in tasks else small[0]
    verdicts = [
        B.verdict("in all cases sampling according to the on-policy distribution resulted "
                  "in faster planning initially (on-policy minus uniform over the first "
                  "sweep, paired by task: CI above 0)",
                  all(early[t].lo > 0 for t in tasks),
                  "; ".join(f"{name(*t)}: {ci(early[t])}" for t in tasks)),
        B.verdict("with b = 1 on 1,000 states the uniform distribution catches up and "
                  "overtakes (uniform minus on-policy after 20,000 updates: CI above 0)",
                  late[1000, 1].lo > 0, ci(late[1000, 1])),
        B.verdict("in all cases on-policy sampling retarded planning in the long run "
                  "(uniform ahead at the last point: CI above 0)",
                  all(late[t].lo > 0 for t in tasks),
                  "; ".join(f"{name(*t)}: {ci(late[t])}" for t in tasks)),
        B.verdict("the effect was stronger, and the initial period of faster planning "
                  "longer, at smaller branching factors (1,000 states: the first sweep's "
                  "advantage falls and the crossover comes no later as b grows)",
                  bool(np.all(np.diff([early[t].estimate for t in small]) < 0)
                       and np.all(np.diff([cross[t] for t in small]) <= 0)),
                  "advantage " + ", ".join(f"b={b}: {early[S, b].estimate:.2f}"
                                           for S, b in small)
                  + "; crossover (sweeps) " + ", ".join(f"b={b}: {cross[S, b]:.1f}"
                                                        for S, b in small)),
        B.verdict("these effects became stronger as the number of states increased (b = 1: "
                  "the first sweep's advantage larger, the crossover no earlier in sweeps, "
                  "at 10,000 states than at 1,000)",
                  early[big].estimate > early[1000, 1].estimate
                  and cross[big] >= cross[1000, 1],
                  f"advantage {early[big].estimate:.2f} against "
                  f"{early[1000, 1].estimate:.2f}; crossover {cross[big]:.1f} against "
                  f"{cross[1000, 1]:.1f} sweeps"),
    ]
    fig, axes = plt.subplots(2, 1, figsize=(6.5, 8), constrained_layout=True)
    for S, b in tasks:
        ax, color = axes[0 if S == 1000 else 1], {1: "C0", 3: "C1", 10: "C2"}[b]
        for dist, style in (("on_policy", "-"), ("uniform", "--")):
            curves.band(ax, "start_value", B.series_label(states=S, b=b, distribution=dist),
                        style, color=color, label=f"b={b}, {dist.replace('_', '-')}")
    for ax, S in zip(axes, (1000, 10_000), strict=True):
        ax.set_title(f"{S:,} states ({runs} tasks; 95% CI bands)")
        ax.set_ylabel("Value of start state under greedy policy")
        if ax.get_lines():  # the quick size runs no 10,000-state task
            ax.legend(fontsize=8)
    axes[1].set_xlabel("Computation time, in expected updates")
    return B.Figure(curves, verdicts, fig, runs=runs, steps=total,
                    units=2 * runs * len(tasks))


# %% tags=["parameters"]
QUICK = False

# %%
if __name__ == "__main__":
    for fid in ("8.2", "8.3", "8.4", "8.5", "8.4ex", "8.8"):
        B.run(B.REGISTRY[fid], B.Size(quick=QUICK), None)
