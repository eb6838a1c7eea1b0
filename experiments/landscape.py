# %% [markdown]
# # The learner landscape: eight tabular learners on three grid worlds
#
# Every learner jaxgrid has, each with one setting that works, on the 4x4 grid ("simple"),
# the stochastic grid (p_success=0.8) and the windy grid, many seeds each:
#
# * value-based TD: `q_learning`, `sarsa`, `expected_sarsa`, `double_q_learning`
#   (alpha=0.5, epsilon=0.1);
# * model-based: `dyna_q` (alpha=0.5, epsilon=0.1, 5 planning updates per real step);
# * Monte Carlo: `mc_control` (constant step 0.3, epsilon=0.1);
# * policy gradient: `reinforce` (with baseline; alpha=0.5) and `actor_critic`
#   (alpha=0.5, critic step 0.5), softmax policies at temperature 1.
#
# gamma=0.99 for every learner. Scores are **normalized returns**
# `(G - G_random) / (G* - G_random)`, with `G` a seed's undiscounted training return, `G*`
# the best expected return of an episode of at most `max_steps` steps (exact, backward
# induction on `env.model()`) and `G_random` the exact expected return of the uniform
# random policy over the same horizon. 1 = optimal, 0 = random. This handles the windy
# grid, whose returns are negative (-1 per step): "95% of optimal" means closing 95% of
# the random-to-optimal distance, not `0.95 * G*` (which would be better than optimal).
#
# Measured per seed:
#
# * learning curves (mean normalized return, 95% t band across seeds);
# * episodes to 95%: first episode at which the trailing 20-episode mean normalized
#   return reaches 0.95 (a seed that never does is censored at `n_episodes`);
# * final gap: `1 - ` mean normalized return over the last 50 episodes (online: includes
#   the exploration of epsilon-greedy learners), with a bootstrap CI of the mean; and the
#   greedy gap of the final greedy policy (its exact value from the start state);
# * wall time per learner (one `jaxgrid.train` call each, JAX compilation included, or
#   its loading from the compilation cache on a rerun; two calls run at once).
#
# Sizes: the TD learners, Dyna-Q and actor-critic 1024 seeds x 300 episodes (windy 256 x
# 150); Monte Carlo control and REINFORCE, which replay each episode at its end, 256 x 300
# (windy 128 x 150). 39-52 s on 2 cores (five cold runs), about 25 s on a rerun, which
# loads the compiled loops from jaxgrid's compilation cache (`JAXGRID_CACHE_DIR=0` turns
# it off).
#
# What to expect on the windy grid: Monte Carlo control and REINFORCE do not learn it in
# these 150 episodes (nor in 500; the NumPy reference in the tests agrees). Rewards are -1
# per step and a poor policy never terminates, so every truncated return looks alike --
# the reason Sutton & Barto (Example 6.5) give for not using Monte Carlo methods there.
#
# The 4x4 grid and the stochastic grid train in ONE call per learner: the stochastic grid
# with `p_success` in {1.0, 0.8} as a sweep axis (p_success=1.0 has exactly the model of
# "simple"; checked at run time), which halves the compilations.
#
# Run: `python experiments/landscape.py [--seeds N] [--episodes N] [--out DIR]
# [--learners A,B] [--envs E,F] [--quick]`, or open it as a notebook (see
# experiments/README.md).

# %%
from __future__ import annotations

import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent if "__file__" in globals() else Path.cwd()))

import _common as C  # noqa: E402

import jaxgrid  # noqa: E402
from jaxgrid import scores, stats  # noqa: E402
from jaxgrid.report import format_ci, format_rate, reference  # noqa: E402
from jaxgrid.report.figures import band  # noqa: E402

GAMMA, EPSILON = 0.99, 0.1
#: (learner, train() keywords, family). One setting per learner, known to learn the 4x4 grid.
LEARNERS: list[tuple[str, dict[str, Any], str]] = [
    ("q_learning", {"alpha": 0.5}, "value"),
    ("sarsa", {"alpha": 0.5}, "value"),
    ("expected_sarsa", {"alpha": 0.5}, "value"),
    ("double_q_learning", {"alpha": 0.5}, "value"),
    ("dyna_q", {"alpha": 0.5, "planning_steps": 5}, "value"),
    ("mc_control", {"alpha": 0.3}, "value"),
    ("reinforce", {"alpha": 0.5}, "policy"),
    ("actor_critic", {"alpha": 0.5, "alpha_critic": 0.5}, "policy"),
]
#: Learners whose lanes cost several times a TD step (they replay each episode at its
#: end); they get fewer seeds.
SLOW = ("mc_control", "reinforce")
SLOW_SEED_FACTOR = 4
#: Windy: fewer seeds and episodes (its first episodes are hundreds of steps long); the
#: slow learners keep half as many seeds as on the grids (a call pads to 128 lanes per
#: device anyway).
WINDY_SEED_FACTOR, WINDY_SLOW_SEED_FACTOR, WINDY_EPISODE_FACTOR = 4, 2, 2
MAX_STEPS = {"simple": 100, "stochastic": 100, "windy": 200}
ENVS = ("simple", "stochastic", "windy")
TARGET, WINDOW, LAST = 0.95, 20, 50


def options(parser) -> None:
    names = ",".join(a for a, _, _ in LEARNERS)
    parser.add_argument("--learners", type=lambda t: t.split(","), default=names.split(","),
                        help=f"comma list (default all: {names})")
    parser.add_argument("--envs", type=lambda t: t.split(","), default=list(ENVS),
                        help=f"comma list (default {','.join(ENVS)})")
    parser.add_argument("--jobs", type=int, default=2,
                        help="train calls run at once, overlapping JAX compilations (default 2)")


# %% tags=["parameters"]
QUICK = False  # True (or JAXGRID_QUICK=1): 128 seeds x 100 episodes, in seconds + compiling

# %%
args = C.setup("landscape", "eight tabular learners on three grid worlds", seeds=1024,
               episodes=300, quick=QUICK, extra=options,
               quick_size={"seeds": 128, "episodes": 100})


# %% [markdown]
# ## 1. Exact reference returns
#
# `G*` by backward induction over `max_steps` steps (gamma=1, the undiscounted return that
# training records) and `G_random` by finite-horizon evaluation of the uniform policy.

# %%
def references(env: Any, params: Any, max_steps: int) -> tuple[float, float, Any]:
    """``(G*, G_random, model)`` from the start state over a ``max_steps`` horizon."""
    g_opt, g_rand = scores.reference_returns(env, params, max_steps=max_steps)
    return float(g_opt), float(g_rand), env.model(params)


def greedy_scores(model: Any, policies: np.ndarray, max_steps: int, g_opt: float,
                  g_rand: float) -> np.ndarray:
    """Normalized exact return of each greedy policy in ``policies [n, S]``; each distinct
    policy is evaluated once (most seeds end with the same few)."""
    unique, inverse = np.unique(policies, axis=0, return_inverse=True)
    values = reference.policy_returns(model, unique, 1.0, max_steps)
    return ((values - g_rand) / (g_opt - g_rand))[inverse.reshape(-1)]


# %% [markdown]
# ## 2. Training
#
# One `jaxgrid.train` call per learner for simple + stochastic (a `p_success` sweep) and
# one per learner for windy. Every learner of an environment plays the same number of
# episodes, so episode counts compare directly; the slow learners get fewer seeds.

# %%
def active(m: dict[str, dict[str, Any]]) -> list[tuple[str, dict[str, Any], str]]:
    """The learners present in the metrics ``m`` (``{env: {learner: ...}}``)."""
    first = next(iter(m.values()))
    return [entry for entry in LEARNERS if entry[0] in first]


def learners(args) -> list[tuple[str, dict[str, Any], str]]:
    return [entry for entry in LEARNERS if entry[0] in args.learners]


def sizes(args) -> dict[str, dict[str, tuple[int, int]]]:
    """``{group: {learner: (seeds, episodes)}}``."""
    out: dict[str, dict[str, tuple[int, int]]] = {"grid": {}, "windy": {}}
    for algo, _, _ in learners(args):
        slow = algo in SLOW
        s = args.seeds // (SLOW_SEED_FACTOR if slow else 1)
        out["grid"][algo] = (max(2, s), args.episodes)
        out["windy"][algo] = (max(2, s // (WINDY_SLOW_SEED_FACTOR if slow else WINDY_SEED_FACTOR)),
                              max(1, args.episodes // WINDY_EPISODE_FACTOR))
    return out


def train_all(args) -> tuple[dict[str, dict[str, Any]], dict[str, dict[str, float]],
                             dict[str, dict[str, tuple[int, int]]]]:
    """``runs[env][algo] = (returns [seed, ep], greedy policies [seed, S])``, wall times."""
    size = sizes(args)
    sto = jaxgrid.make("stochastic")
    simple = jaxgrid.make("simple")
    a, b = simple.model(), sto.model(sto.make_params(p_success=1.0))
    same = all(np.allclose(np.asarray(getattr(a, k)), np.asarray(getattr(b, k)))
               for k in ("P", "R", "terminal", "start_probs"))
    if not same:
        raise RuntimeError("stochastic(p_success=1) no longer matches simple; train apart")
    grid = [e for e in args.envs if e != "windy"]
    p_success = [1.0 if e == "simple" else 0.8 for e in grid]

    def one(group: str, algo: str, kw: dict[str, Any]) -> tuple[str, str, Any, float]:
        n, ep = size[group][algo]
        t = time.perf_counter()
        if group == "grid":
            res = jaxgrid.train(sto, algo=algo, gamma=GAMMA, epsilon=EPSILON, n_episodes=ep,
                                max_steps=MAX_STEPS["simple"], n_seeds=n, seed=0,
                                env_params={"p_success": p_success}, progress=False, **kw)
        else:
            res = jaxgrid.train("windy", algo=algo, gamma=GAMMA, epsilon=EPSILON,
                                n_episodes=ep, max_steps=MAX_STEPS["windy"], n_seeds=n,
                                seed=0, progress=False, **kw)
        dt = time.perf_counter() - t
        print(f"  {algo:18s} {group:5s} {n:5d} seeds x {ep:4d} episodes  {dt:5.1f} s",
              flush=True)
        return group, algo, res, dt

    jobs = [(g, a, kw) for a, kw, _ in learners(args)
            for g in (("grid",) if grid else ()) + (("windy",) if "windy" in args.envs else ())]
    # Longest first, so that the two workers finish together.
    jobs.sort(key=lambda j: not jaxgrid.learners.get(j[1]).episodic)
    runs: dict[str, dict[str, Any]] = {e: {} for e in args.envs}
    wall: dict[str, dict[str, float]] = {"grid": {}, "windy": {}}
    with ThreadPoolExecutor(max(1, args.jobs)) as pool:
        done = list(pool.map(lambda j: one(*j), jobs))
    for group, algo, res, dt in done:
        wall[group][algo] = dt
        pol = res.greedy_policy()
        if group == "windy":
            runs["windy"][algo] = (res.returns, pol)
        else:
            for i, e in enumerate(grid):
                # p_success is a sweep axis (a list), even with a single grid.
                runs[e][algo] = (res.returns[i], pol[i])
    return runs, wall, size



size = sizes(args)
print("Sizes (seeds x episodes): simple and stochastic "
      + ", ".join(f"{a} {n}x{e}" for a, (n, e) in size["grid"].items())
      + "; windy " + ", ".join(f"{a} {n}x{e}" for a, (n, e) in size["windy"].items()))
print("training (one call per learner and group, compilation included):")
runs, wall, size = train_all(args)

# %% [markdown]
# ## 3. Metrics per learner and environment

# %%
def metrics(runs, args) -> dict[str, dict[str, dict[str, Any]]]:
    sto = jaxgrid.make("stochastic")
    envs = {"simple": (sto, sto.make_params(p_success=1.0)),
            "stochastic": (sto, sto.make_params(p_success=0.8)),
            "windy": (jaxgrid.make("windy"), None)}
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for name in args.envs:
        env, params = envs[name]
        g_opt, g_rand, model = references(env, params, MAX_STEPS[name])
        out[name] = {"_ref": {"opt": g_opt, "rand": g_rand}}
        algos = [a for a, _, _ in learners(args)]
        # All learners' greedy policies of this environment in one exact evaluation.
        pols = [runs[name][a][1] for a in algos]
        normalized = greedy_scores(model, np.concatenate(pols), MAX_STEPS[name], g_opt, g_rand)
        ggaps = np.split(1.0 - normalized, np.cumsum([len(p) for p in pols])[:-1])
        for algo, ggap in zip(algos, ggaps, strict=True):
            returns, _ = runs[name][algo]
            score = (np.asarray(returns, float) - g_rand) / (g_opt - g_rand)
            n_ep = score.shape[-1]
            w = min(WINDOW, n_ep)
            reach = np.asarray(stats.episodes_to_threshold(score, TARGET, window=w))
            censored = np.where(reach < 0, n_ep, reach)
            last = min(LAST, n_ep)
            gap = 1.0 - score[:, -last:].mean(-1)
            out[name][algo] = {"score": score, "reach": reach, "episodes": censored,
                               "gap": gap, "greedy_gap": ggap,
                               "gap_ci": tuple(
                                   float(v) for v in stats.bootstrap_ci(gap, n_resamples=1000))}
    return out


def ranking(m: dict[str, dict[str, Any]]) -> list[tuple[int, str, list[str]]]:
    """Learners ranked by final gap: a learner's rank is 1 + the number of learners whose
    bootstrap CI lies entirely below its own (so learners with overlapping CIs can share a
    rank, and a wide CI keeps a rank high). Rows are ordered by rank, then mean gap."""
    order = sorted((a for a in m if a != "_ref"), key=lambda a: m[a]["gap_ci"][0])
    rows = []
    for a in order:
        lo, hi = m[a]["gap_ci"][1], m[a]["gap_ci"][2]
        ties = [b for b in order if b != a
                and m[b]["gap_ci"][1] <= hi and lo <= m[b]["gap_ci"][2]]
        better = sum(1 for b in order if m[b]["gap_ci"][2] < lo)
        rows.append((better + 1, a, ties))
    return sorted(rows, key=lambda row: row[0])  # stable: equal ranks stay in mean order


def print_tables(m, wall, size) -> None:
    for name in list(m):
        group = "windy" if name == "windy" else "grid"
        ref = m[name]["_ref"]
        rows = []
        for rank, a, ties in ranking(m[name]):
            d = m[name][a]
            n, ep = size[group][a]
            g, lo, hi = d["gap_ci"]
            k = int((d["reach"] >= 0).sum())
            rows.append([rank, a, f"{n}x{ep}", f"{g:.3f} [{lo:.3f}, {hi:.3f}]",
                         format_ci(*stats.mean_ci(d["greedy_gap"])),
                         format_rate(k, len(d["reach"])), f"{np.median(d['episodes']):.0f}",
                         format_ci(*stats.mean_ci(d["episodes"]), 1),
                         f"{wall[group][a]:.1f}", ", ".join(ties) or "-"])
        C.print_table(
            f"{name}: ranking by final gap (G*={ref['opt']:.3f}, G_random={ref['rand']:.3f}, "
            f"max_steps={MAX_STEPS[name]}; [95% CI])",
            ["rank", "learner", "seeds x episodes", f"final gap (last {LAST}) [boot CI]",
             "greedy gap", "reached 95%", "median ep", "episodes to 95% (censored)",
             "wall s" + (" (both grids)" if group == "grid" else ""), "tied (CI overlap)"],
            rows)



m = metrics(runs, args)
print_tables(m, wall, size)
print(f"\nfinal gap = 1 - normalized return over the last {LAST} episodes (online, "
      f"epsilon={EPSILON} exploration included for epsilon-greedy learners); greedy gap = "
      "exact, of the final greedy policy; episodes to 95% = first episode whose trailing "
      f"{WINDOW}-episode mean normalized return >= {TARGET} (never: n_episodes).")

# %% [markdown]
# ## 4. Figures

# %%
def plot_curves(m, name: str, out: Path) -> Path:
    fig, ax = plt.subplots(figsize=(8, 4.8))
    for algo, _, fam in active(m):
        score = m[name][algo]["score"]
        w = max(1, min(10, score.shape[-1] // 10))
        lc = stats.learning_curve(score, window=w)
        band(ax, lc.episodes, lc.mean, lc.lo, lc.hi, label=algo,
               ls="-" if fam == "value" else "--")
    ax.axhline(1.0, color="k", lw=1, ls="--", label="exact optimum")
    ax.axhline(TARGET, color="k", lw=0.8, ls=":", label=f"{TARGET:.0%} of optimum")
    ax.set_ylim(min(-0.05, ax.get_ylim()[0]), 1.05)
    ax.set_xlabel("episode")
    ax.set_ylabel("normalized return (0 random, 1 optimal)")
    ax.set_title(f"{name}: learning curves, mean and 95% CI band across seeds")
    ax.legend(fontsize=8, ncol=2, loc="lower right")
    return C.save_figure(fig, out, f"curves_{name}")


def plot_gaps(m, out: Path) -> Path:
    fig, axes = plt.subplots(1, len(m), figsize=(4.5 * len(m) + 1, 4), sharey=True,
                             squeeze=False)
    names = [a for a, _, _ in active(m)]
    for ax, name in zip(axes[0], list(m), strict=True):
        for i, (algo, _, fam) in enumerate(active(m)):
            g, lo, hi = m[name][algo]["gap_ci"]
            ax.errorbar(g, i, xerr=[[g - lo], [hi - g]], fmt="o",
                        color="C0" if fam == "value" else "C3", capsize=3)
        ax.set_yticks(range(len(names)), names)
        ax.invert_yaxis()
        # Gaps span two decades on the windy grid (0.01 to 1): a log axis keeps them apart.
        lows = [m[name][a]["gap_ci"][1] for a in names]
        if min(lows) > 0 and max(lows) / min(lows) > 20:
            ax.set_xscale("log")
        ax.set_xlabel(f"final gap, last {LAST} episodes (lower is better)")
        ax.set_title(name)
    fig.suptitle("Final optimality gap with 95% bootstrap CI (blue value-based, red policy "
                 "gradient)")
    return C.save_figure(fig, out, "final_gaps")


figs = {f"curves_{n}": plot_curves(m, n, args.out) for n in m}
figs["final_gaps"] = plot_gaps(m, args.out)


# %% [markdown]
# ## 5. Verdicts
#
# * Dyna-Q vs Q-learning: episodes to 95% (censored), one-sided Mann-Whitney (Dyna-Q
#   fewer) per environment, Holm over the three; SUPPORTED when significant in all three.
# * Value-based vs policy gradient: final gap of every value-based learner against every
#   policy-gradient learner in every environment (6 x 2 x 3 one-sided Mann-Whitney tests,
#   value-based smaller, Holm); SUPPORTED when all are significant. If not, the `why:`
#   line gives the share of significant pairs in each direction.

# %%
def verdicts(m, figs) -> list[dict[str, Any]]:
    out = []
    ps, effects = [], []
    for name in list(m):
        d, q = m[name]["dyna_q"]["episodes"], m[name]["q_learning"]["episodes"]
        mw = stats.mann_whitney(q, d, alternative="greater")
        ps.append(float(mw.pvalue))
        effects.append(f"{name}: median {np.median(d):.0f} vs {np.median(q):.0f} episodes, "
                       f"P(Q slower)={mw.cles:.2f}")
    adj = stats.holm(ps)
    out.append(C.verdict(
        "model-based Dyna-Q is more sample-efficient than Q-learning (episodes to 95%)",
        all(p < C.ALPHA for p in adj), max(adj), "; ".join(effects),
        why="Holm-adjusted p per env: " + ", ".join(
            f"{n} {C.fmt_p(p)}" for n, p in zip(list(m), adj, strict=True)),
        figure=figs["curves_simple"]))

    value = [a for a, _, f in active(m) if f == "value"]
    policy = [a for a, _, f in active(m) if f == "policy"]
    pairs, p_better, p_worse = [], [], []
    for name in list(m):
        for v in value:
            for g in policy:
                x, y = m[name][v]["gap"], m[name][g]["gap"]
                pairs.append((name, v, g))
                p_better.append(float(stats.mann_whitney(x, y, alternative="less").pvalue))
                p_worse.append(float(stats.mann_whitney(x, y, alternative="greater").pvalue))
    adj_b, adj_w = stats.holm(p_better), stats.holm(p_worse)
    n_b = sum(p < C.ALPHA for p in adj_b)
    n_w = sum(p < C.ALPHA for p in adj_w)
    per_env = []
    for name in list(m):
        idx = [i for i, pr in enumerate(pairs) if pr[0] == name]
        vb = sum(adj_b[i] < C.ALPHA for i in idx)
        pb = sum(adj_w[i] < C.ALPHA for i in idx)
        best_v = min(value, key=lambda a: m[name][a]["gap_ci"][0])
        best_p = min(policy, key=lambda a: m[name][a]["gap_ci"][0])
        per_env.append(f"{name}: value better in {vb}/{len(idx)}, policy better in {pb}/"
                       f"{len(idx)} (best value {best_v} {m[name][best_v]['gap_ci'][0]:.3f}, "
                       f"best PG {best_p} {m[name][best_p]['gap_ci'][0]:.3f})")
    out.append(C.verdict(
        "value-based methods beat policy-gradient methods on these small discrete tasks "
        "(final gap)",
        n_b == len(pairs), max(adj_b), f"{n_b}/{len(pairs)} value-vs-PG pairs significant "
        f"(value lower gap), {n_w}/{len(pairs)} the other way",
        why="; ".join(per_env), figure=figs["final_gaps"]))
    return out


verdict_list = verdicts(m, figs)

# %% [markdown]
# ## 6. Saved data

# %%
C.save_results(args.out, "landscape", None, **{
    f"{n}_{a}_{k}": m[n][a][k] for n in list(m) for a, _, _ in active(m)
    for k in ("episodes", "gap", "greedy_gap")})
report = C.finish(args, {"metrics": m, "verdicts": verdict_list, "figures": figs,
                         "wall": wall, "sizes": size})
