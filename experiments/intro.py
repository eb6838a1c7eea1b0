# %% [markdown]
# # The grid world, and why RL data is not like supervised data
#
# Three pieces of the tutorial's opening, measured:
#
# 1. **The quick test** of `SimpleGridWorld`: start, step right, step down, with rewards;
#    jaxgrid's environment against a line-by-line NumPy port of the tutorial's class, and
#    the text's arithmetic ("taking 6 steps earns 1.0 - 0.05 = 0.95").
# 2. **`rl_demo`'s three random episodes** (at most 20 steps each): the tutorial prints one
#    draw of three rewards; here the same experiment runs for `--seeds` independent seeds
#    (`jaxgrid.train` with learning off and epsilon = 1, i.e. the uniform random policy) so
#    the printed numbers can be placed in their distribution, next to the exact expected
#    20-step return (`solvers.finite_horizon_evaluation`).
# 3. **"Its actions affect what data it sees next"**: state-visitation heatmaps of a random
#    agent and of a trained agent (the tutorial's `QLearningDemo` setting: Q-learning,
#    epsilon = 0.2, alpha = 0.1, gamma = 0.99, 1000 episodes of at most 100 steps, trained by
#    `jaxgrid.train` for every seed). In supervised learning the inputs do not depend on the
#    model; here the distribution of states the agent observes is a function of its policy.
#    The test: the total-variation distance between a trained agent's and a random agent's
#    visitation, against the distance between two independent batches of the same random
#    agent (the sampling-noise floor), paired by seed.
#
# Run: `python experiments/intro.py [--seeds N] [--episodes N] [--out DIR] [--quick]`
# (`--episodes`: training episodes of the trained agent, default 1000), or open it as a
# notebook (see experiments/README.md).

# %%
from __future__ import annotations

import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np
from jax import lax
from scipy import stats as sst

sys.path.insert(0, str(Path(__file__).resolve().parent if "__file__" in globals() else Path.cwd()))

import _common as C  # noqa: E402

import jaxgrid  # noqa: E402
from jaxgrid import solvers, stats  # noqa: E402
from jaxgrid.report import format_ci, grids  # noqa: E402

C.set_plot_style()

DESCRIPTION = (
    "Grid-world quick test, rl_demo as a distribution, state visitation of "
    "random vs trained agents."
)
ENV = jaxgrid.make("simple")
PARAMS = ENV.default_params()
SIZE, S, A = ENV.size, ENV.n_states, ENV.n_actions
DEMO_EPISODES, DEMO_STEPS = 3, 20
TRAIN = {"epsilon": 0.2, "alpha": 0.1, "gamma": 0.99, "max_steps": 100}
ROLLOUT_EPISODES, ROLLOUT_STEPS = 20, 100

# %% tags=["parameters"]
QUICK = False  # True (or JAXGRID_QUICK=1): 64 seeds, trained agent 200 episodes, in seconds

# %%
args = C.setup("intro", DESCRIPTION, seeds=1000, episodes=1000, quick=QUICK,
               quick_size={"seeds": 64, "episodes": 200})
report = C.new_report()


# %% [markdown]
# ## 1. The quick test
# jaxgrid states are flat indices `row * 4 + col`; they are printed as (row, col) like the
# tutorial. The reference is the tutorial's class, ported line by line.


# %%
class TutorialGrid:
    """The tutorial's ``SimpleGridWorld``, verbatim in behaviour (reference for checks)."""

    def __init__(self, size: int = 4) -> None:
        self.size = size
        self.state = (0, 0)
        self.goal = (size - 1, size - 1)

    def reset(self):
        self.state = (0, 0)
        return self.state

    def step(self, action: int):
        row, col = self.state
        if action == 0:
            row = max(0, row - 1)
        elif action == 1:
            col = min(self.size - 1, col + 1)
        elif action == 2:
            row = min(self.size - 1, row + 1)
        elif action == 3:
            col = max(0, col - 1)
        self.state = (row, col)
        if self.state == self.goal:
            return self.state, 1.0, True
        return self.state, -0.01, False


def quick_test(report) -> None:
    key = jax.random.PRNGKey(0)
    obs, state = ENV.reset(key, PARAMS)
    ours = [(divmod(int(obs), SIZE), None)]
    for a in (1, 2):  # right, down
        obs, state, r, term, _, _ = ENV.step(key, state, a, PARAMS)
        ours.append((divmod(int(obs), SIZE), round(float(r), 6)))
    ref_env = TutorialGrid()
    ref = [(ref_env.reset(), None)]
    for a in (1, 2):
        s, r, _ = ref_env.step(a)
        ref.append((s, r))
    print(f"Start: {ours[0][0]}")
    print(f"After right: {ours[1][0]}, reward={ours[1][1]}")
    print(f"After down: {ours[2][0]}, reward={ours[2][1]}")
    same = all(tuple(o[0]) == tuple(t[0]) and (o[1] is None or abs(o[1] - t[1]) < 1e-6)
               for o, t in zip(ours, ref, strict=True))
    report["verdicts"].append(C.verdict(
        "jaxgrid's SimpleGridWorld reproduces the tutorial's quick test "
        "(start, right, down, rewards)", same, "exact (deterministic)",
        f"jaxgrid {[o[0] for o in ours]} vs tutorial {[t[0] for t in ref]}"))

    model = ENV.model()
    V, _, _ = solvers.value_iteration(model.P, model.R, model.terminal, 1.0)
    best = float(model.start_value(np.asarray(V)))
    path_return = {k: 1.0 - 0.01 * (k - 1) for k in (6, 100)}
    print(f"Optimal undiscounted return from the start (value iteration, gamma=1): {best:.4f}; "
          f"a k-step path earns 1 - 0.01 (k - 1): k=6 -> {path_return[6]:.2f}, "
          f"k=100 -> {path_return[100]:.2f}")
    report["verdicts"].append(C.verdict(
        "the shortest path takes 6 steps and earns 1.0 - 0.05 = 0.95",
        bool(abs(best - 0.95) < 1e-5), "exact (value iteration)",
        f"V*(start) = {best:.4f}"))


quick_test(report)


# %% [markdown]
# ## 2. `rl_demo`: three random episodes, as a distribution
# The tutorial's own draw comes from `np.random.RandomState(42)` after `supervised_demo`
# has used 200 normal draws; the port below replays it exactly. The seeds' version runs
# the same three episodes for every seed: one `jaxgrid.train` call with learning off and
# epsilon = 1.


# %%
def tutorial_rl_demo() -> tuple[list[float], int]:
    rng = np.random.RandomState(42)
    rng.randn(100, 2)  # supervised_demo's data, drawn from the same generator first
    env = TutorialGrid()
    rewards, total = [], 0
    for _ in range(DEMO_EPISODES):
        env.reset()
        ep_reward, steps, done = 0.0, 0, False
        while not done and steps < DEMO_STEPS:
            _, r, done = env.step(rng.randint(4))
            ep_reward += r
            steps += 1
            total += 1
        rewards.append(ep_reward)
    return rewards, total


demo = jaxgrid.train(ENV, epsilon=1.0, learn=False, n_episodes=DEMO_EPISODES,
                     max_steps=DEMO_STEPS, n_seeds=args.seeds, seed=0)
print(f"ran {args.seeds} seeds x {DEMO_EPISODES} random episodes in {demo.wall_time:.1f} s")
report["data"] += C.save_results(args.out, "rl_demo_random", demo)


# %% [markdown]
# The tutorial's printout for every seed, with 95% CIs, beside the exact expected 20-step
# return of the uniform random policy (`solvers.finite_horizon_evaluation`); the verdict
# tests the seeds' mean return against it.


# %%
def rl_demo_summary(res, args, report) -> dict:
    model = ENV.model()
    uniform = np.full((S, A), 1.0 / A)
    exact = float(model.start_value(np.asarray(solvers.finite_horizon_evaluation(
        model.P, model.R, model.terminal, uniform, 1.0, DEMO_STEPS))))
    r = res.returns  # (seed, 3)
    total = res.lengths.sum(axis=1).astype(float)
    reached = r > -0.2 + 1e-4  # -0.20 = 20 steps without the goal
    tut_rewards, tut_total = tutorial_rl_demo()

    print("\n=== Supervised Learning ===")
    print("Dataset: 100 samples; labels known: 100; data changes during training: No")
    print(f"\n=== Reinforcement Learning (random agent, {args.seeds} seeds x "
          f"{DEMO_EPISODES} episodes of <= {DEMO_STEPS} steps) ===")
    print(f"Episodes run: {DEMO_EPISODES} per seed")
    print(f"Total steps: {format_ci(*stats.mean_ci(total), 2)} (tutorial's draw: {tut_total})")
    print(f"Episode reward: {format_ci(*stats.mean_ci(r.reshape(-1)), 4)} (exact expectation "
          f"{exact:.4f}); median {np.median(r):.2f}")
    print(f"P(reach the goal within {DEMO_STEPS} steps): "
          f"{format_ci(*stats.mean_ci(reached.reshape(-1).astype(float)), 3)}")
    print(f"Rewards (tutorial's draw): {[f'{x:.2f}' for x in tut_rewards]}; percentiles of "
          "those rewards among all seeds' episodes: "
          f"{[f'{sst.percentileofscore(r.reshape(-1), x):.0f}%' for x in tut_rewards]}")
    t = sst.ttest_1samp(r.mean(axis=1), exact)
    report["verdicts"].append(C.verdict(
        "jaxgrid's random-agent episodes match the exact expected 20-step return",
        bool(t.pvalue >= 0.05), float(t.pvalue),
        f"MC {r.mean():.4f} vs exact {exact:.4f}"))
    return {"returns": r, "total": total, "exact": exact, "tutorial": tut_rewards,
            "tutorial_total": tut_total}


d = rl_demo_summary(demo, args, report)


# %%
def plot_rl_demo(d: dict, out: Path, report) -> None:
    r = d["returns"].reshape(-1)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    ax = axes[0]
    bins = np.arange(-0.205, 1.02, 0.01)
    ax.hist(r, bins=bins, color="C0")
    ax.set_yscale("log")
    for k, x in enumerate(d["tutorial"]):
        ax.axvline(x, color="C3", ls="--", lw=1.2,
                   label="tutorial's three draws" if k == 0 else None)
    ax.axvline(d["exact"], color="k", lw=1.5, label=f"exact mean {d['exact']:.3f}")
    ax.set_xlabel("episode reward (undiscounted)")
    ax.set_ylabel("episodes (log scale)")
    ax.set_title(f"Random agent, <= {DEMO_STEPS} steps: reward of one episode\n"
                 f"(-0.20 = goal not reached; {len(r)} episodes)")
    ax.legend()
    ax = axes[1]
    tot = d["total"]
    ax.hist(tot, bins=np.arange(tot.min() - 0.5, tot.max() + 1.5, 1), color="C2")
    ax.axvline(d["tutorial_total"], color="C3", ls="--", label="tutorial's draw")
    ax.set_xlabel("total steps over the 3 episodes")
    ax.set_ylabel("seeds")
    ax.set_title("rl_demo's 'Total steps' across seeds")
    ax.legend()
    report["figures"].append(C.save_figure(fig, out, "rl_demo_distribution"))


plot_rl_demo(d, args.out, report)


# %% [markdown]
# ## 3. Whose data? State visitation of a random vs a trained agent
# First the trained agents: the tutorial's `QLearningDemo` setting for every seed, in one
# `jaxgrid.train` call.

# %%
trained = jaxgrid.train(ENV, algo="q_learning", n_episodes=args.episodes,
                        n_seeds=args.seeds, seed=0, **TRAIN)
print(f"\ntrained {args.seeds} agents ({args.episodes} episodes, epsilon=0.2) in "
      f"{trained.wall_time:.1f} s; mean return of the last 100 episodes "
      f"{format_ci(*stats.mean_ci(trained.final_return(min(100, args.episodes))), 4)}")
report["data"] += C.save_results(args.out, "trained_agents", trained)


# %% [markdown]
# A small jitted rollout (`vmap` over seeds and episodes, `lax.scan` over steps, the
# environment's `transition` / `is_terminal`) counts every state the agent observes: the
# start and each next state, i.e. the inputs its learning rule receives. Each seed's
# trained agent follows its own epsilon-greedy policy (epsilon = 0.2, as during training)
# from its final Q-table; the random agent acts uniformly. Each seed plays 20 episodes of at
# most 100 steps per agent, and the random agent is played twice with independent keys to
# measure how far two samples of the *same* policy differ.


# %%
def _rollout_counts(greedy: jax.Array, eps: jax.Array, key: jax.Array) -> jax.Array:
    """Visit counts [S] of one episode: epsilon-greedy w.r.t. ``greedy`` [S] actions."""
    ku, ka = jax.random.split(key)
    explore = jax.random.uniform(ku, (ROLLOUT_STEPS,)) < eps
    rand_a = jax.random.randint(ka, (ROLLOUT_STEPS,), 0, A)

    def step(carry, x):
        s, done, counts = carry
        ex, ra = x
        a = jnp.where(ex, ra, greedy[s])
        s2, _ = ENV.transition(s, a, (), PARAMS)
        alive = ~done
        counts = counts + jnp.where(alive, jax.nn.one_hot(s2, S), 0.0)
        done = done | ENV.is_terminal(s2, PARAMS)
        return (jnp.where(alive, s2, s), done, counts), None

    counts0 = jax.nn.one_hot(ENV.start_state, S)
    init = (jnp.int32(ENV.start_state), jnp.bool_(False), counts0)
    (_, _, counts), _ = lax.scan(step, init, (explore, rand_a))
    return counts


@jax.jit
def visitation(greedy: jax.Array, eps: jax.Array, keys: jax.Array) -> jax.Array:
    """Per-seed visit counts [seeds, S]: greedy [seeds, S], keys [seeds, episodes, 2]."""
    per_episode = jax.vmap(jax.vmap(_rollout_counts, (None, None, 0)), (0, None, 0))
    return per_episode(greedy, eps, keys).sum(axis=1)


def visitation_study(trained, args, report) -> dict:
    greedy = jnp.asarray(trained.greedy_policy(), jnp.int32)  # [seeds, S], first-max ties
    keys = jax.random.split(jax.random.PRNGKey(1), 3 * args.seeds * ROLLOUT_EPISODES)
    keys = keys.reshape(3, args.seeds, ROLLOUT_EPISODES, -1)
    c_trained = np.asarray(visitation(greedy, jnp.float32(TRAIN["epsilon"]), keys[0]))
    c_random = np.asarray(visitation(greedy, jnp.float32(1.0), keys[1]))
    c_random2 = np.asarray(visitation(greedy, jnp.float32(1.0), keys[2]))
    c_greedy = np.asarray(visitation(greedy, jnp.float32(0.0), keys[0]))
    report["data"] += C.save_results(args.out, "visitation", trained=c_trained,
                                     random=c_random, random_repeat=c_random2,
                                     greedy=c_greedy)
    return {"trained": c_trained, "random": c_random, "random2": c_random2, "greedy": c_greedy}


v = visitation_study(trained, args, report)


# %% [markdown]
# Shares of observed states per cell, and the test: the total-variation distance between
# the trained and the random agent's visitation against the distance between the two
# random samples, paired by seed (one-sided).


# %%
def frac(c: np.ndarray) -> np.ndarray:
    return c / c.sum(axis=-1, keepdims=True)


def tv(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    return 0.5 * np.abs(p - q).sum(axis=-1)


def visitation_report(v: dict, report) -> None:
    f_tr, f_r, f_r2 = frac(v["trained"]), frac(v["random"]), frac(v["random2"])
    m_tr, lo_tr, hi_tr = stats.mean_ci(f_tr, axis=0)
    m_r, lo_r, hi_r = stats.mean_ci(f_r, axis=0)
    print("\n=== Share of observed states, mean [95% CI] across seeds ===")
    print("random agent (epsilon = 1):")
    for row in range(SIZE):
        print("  " + "  ".join(f"{m_r[s]:.3f} [{lo_r[s]:.3f},{hi_r[s]:.3f}]"
                               for s in range(row * SIZE, (row + 1) * SIZE)))
    print("trained agent (epsilon = 0.2):")
    for row in range(SIZE):
        print("  " + "  ".join(f"{m_tr[s]:.3f} [{lo_tr[s]:.3f},{hi_tr[s]:.3f}]"
                               for s in range(row * SIZE, (row + 1) * SIZE)))
    steps_r = v["random"].sum(1) / ROLLOUT_EPISODES
    steps_tr = v["trained"].sum(1) / ROLLOUT_EPISODES
    print(f"states observed per episode: random {format_ci(*stats.mean_ci(steps_r), 1)}, "
          f"trained {format_ci(*stats.mean_ci(steps_tr), 1)}")
    d_tr = tv(f_tr, f_r)
    d_noise = tv(f_r2, f_r)
    t = stats.paired_difference(d_tr, d_noise, alternative="greater")
    print(f"total-variation distance to the random agent's visitation: trained "
          f"{format_ci(*stats.mean_ci(d_tr), 3)}, second random sample (noise floor) "
          f"{format_ci(*stats.mean_ci(d_noise), 3)}")
    report["verdicts"].append(C.verdict(
        "the data an RL agent sees depends on its actions (a trained agent's "
        "state distribution differs from a random agent's beyond sampling noise)",
        bool(C.sig(t.pvalue) and t.mean_diff > 0), float(t.pvalue),
        f"TV(trained, random) - TV(random, random') = {t.mean_diff:+.3f} "
        f"[{t.lo:+.3f}, {t.hi:+.3f}], d_z = {t.cohens_dz:.2f}"))


visitation_report(v, report)


# %%
def plot_visitation(v: dict, out: Path, report) -> None:
    panels = [
        (frac(v["random"]), "Random agent (epsilon = 1)"),
        (frac(v["trained"]), "Trained agent (epsilon-greedy, epsilon = 0.2)"),
        (frac(v["greedy"]), "Trained agent, greedy (epsilon = 0)"),
    ]
    vmax = max(p.mean(0).max() for p, _ in panels)
    fig, axes = plt.subplots(1, 3, figsize=(17, 5), gridspec_kw={"wspace": 0.35})
    for ax, (p, title) in zip(axes, panels, strict=True):
        grids.heatmap(ax, p.mean(0).reshape(SIZE, SIZE), f"{title}\nmean over "
                      f"{len(p)} seeds x {ROLLOUT_EPISODES} episodes", vmin=0, vmax=vmax,
                      cmap="Blues", label="share of observed states")
        ax.text(0, 0, "\n\nstart", ha="center", va="top", fontsize=7, color="C3")
        ax.text(SIZE - 1, SIZE - 1, "\n\ngoal", ha="center", va="top", fontsize=7, color="C3")
    fig.suptitle("Which states does the agent see? The data distribution depends on the "
                 "policy", fontsize=12)
    report["figures"].append(C.save_figure(fig, out, "state_visitation"))


plot_visitation(v, args.out, report)

# %%
report = C.finish(args, report)
