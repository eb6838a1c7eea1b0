# %% [markdown]
# # Exercise 3: stochastic grid world
#
# The 4x4 grid world with noisy actuators: the chosen action is executed with probability
# p_success, otherwise one of the three other actions is executed instead (each with
# probability (1 - p_success) / 3). Q-learning (epsilon=0.1, alpha=0.1, gamma=0.99, at most
# 100 steps per episode) on p_success = 1.0, 0.8 and 0.5 for 2000 episodes. The tutorial
# asks for (a) the learning curve per 200-episode block, (b) the final policy as arrows,
# (c) the Q-value spread, and claims: "the deterministic environment should converge
# fastest with the highest Q-value spread; stochastic environments should converge slower
# with compressed Q-values because the agent can't fully control its trajectory".
#
# Readings we have to choose (stated again where they are used):
#
# * **Q-value spread** "max(Q) minus min(Q) averaged across states": per state
#   max_a Q(s, a) - min_a Q(s, a), averaged over the 15 non-terminal states, per seed. The
#   other reading (one max minus one min over all entries) is printed too. The exact spread
#   of Q* (value iteration on `env.model(params)`) is shown beside the learned one.
# * **Convergence speed**: episodes until the mean learning curve (across seeds) first
#   reaches 95% of the way from its first block to its final level (mean of the last 10%
#   of episodes). Returns can be negative early on, so "95% of final" is measured from the
#   start level. CIs and tests come from a seed bootstrap, paired across p_success (seed i
#   of every setting shares its random key).
#
# A dense sweep then trains >= 21 values of p_success from 0.25 to 1.0 in ONE call and
# plots final return, Q spread and the regret of the learned greedy policy against the
# exact optimum as functions of p_success. p_success = 0.25 is a useful end point: every
# action is then executed with probability 1/4 whatever is chosen, so all policies are
# equally good (regret 0 and Q* spread 0 exactly).
#
# Run: `python experiments/stochastic.py [--seeds N] [--episodes N] [--out DIR]
# [--dense-points N] [--dense-episodes N] [--quick]`, or open it as a notebook (see
# experiments/README.md).

# %%
from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent if "__file__" in globals() else Path.cwd()))

import _common as C  # noqa: E402

import jaxgrid  # noqa: E402
from jaxgrid import solvers, stats  # noqa: E402
from jaxgrid.report import format_ci, grids, reference  # noqa: E402
from jaxgrid.report.figures import band, majority_policy, optimum_line  # noqa: E402

ALPHA, GAMMA, EPSILON, MAX_STEPS = 0.1, 0.99, 0.1, 100
P_MAIN = (1.0, 0.8, 0.5)
N_BOOT = 1000
REGRET_TOL = 1e-4  # float32 value solves: smaller regrets count as optimal
CONV_WINDOW = 10  # trailing moving average of the mean curve for the convergence time


def dense_options(parser) -> None:
    parser.add_argument("--dense-points", type=int, default=21,
                        help="p_success values in the dense sweep (default 21)")
    parser.add_argument("--dense-episodes", type=int, default=200,
                        help="episodes per seed in the dense sweep (default 200)")


# %% tags=["parameters"]
QUICK = False  # True (or JAXGRID_QUICK=1): 100 seeds x 400 episodes, 6 dense points, seconds

# %%
args = C.setup("stochastic", "Exercise 3: stochastic grid world", seeds=1000, episodes=2000,
               quick=QUICK, extra=dense_options,
               quick_size={"seeds": 100, "episodes": 400, "dense_points": 6,
                           "dense_episodes": 200})
env = jaxgrid.make("stochastic")
p_values = list(P_MAIN)


# %% [markdown]
# ## 1. Training the three environments and the exact optimum of each

# %%
def train(args, p_values, n_episodes) -> jaxgrid.Result:
    return jaxgrid.train(
        "stochastic", alpha=ALPHA, gamma=GAMMA, epsilon=EPSILON,
        env_params={"p_success": list(p_values)}, n_episodes=n_episodes, max_steps=MAX_STEPS,
        n_seeds=args.seeds, seed=0,
    )


def exact(env, p_values) -> dict[str, np.ndarray]:
    """P, R, terminal, V*, Q* for each p_success (value iteration, gamma=0.99), and ``best``:
    the best expected undiscounted return within MAX_STEPS from the start (finite-horizon
    DP, gamma=1), the exact optimum of the plotted reward per episode (what
    ``jaxgrid.report.exact_reference(result).optimum`` gives for a result)."""
    models = [env.model(env.make_params(p_success=p)) for p in p_values]
    P = np.stack([m.P for m in models])
    R = np.stack([m.R for m in models])
    T = np.stack([m.terminal for m in models])
    V, Q, _ = solvers.value_iteration(P, R, T, GAMMA)
    best = reference.optimal_returns(env, [env.make_params(p_success=p) for p in p_values],
                                     max_steps=MAX_STEPS)
    return {"P": P, "R": R, "T": T, "V": np.asarray(V), "Q": np.asarray(Q), "best": best}


def q_spread(q: np.ndarray, terminal: np.ndarray) -> np.ndarray:
    """Per-state max_a Q - min_a Q averaged over non-terminal states (last two axes S, A)."""
    per_state = q.max(-1) - q.min(-1)
    return per_state[..., ~terminal].mean(-1)



res = train(args, p_values, args.episodes)
print(f"trained {len(p_values)} x {res.n_seeds} seeds x {res.n_episodes} episodes in "
      f"{res.wall_time:.1f} s")
ex = exact(env, p_values)
print("exact optimum within", MAX_STEPS, "steps (undiscounted):",
      ", ".join(f"p_success={p}: {b:.4f}" for p, b in zip(p_values, ex["best"], strict=True)))

# %% [markdown]
# ## 2. (a) Learning curve per 200-episode block and convergence time

# %%
def convergence(returns: np.ndarray, n_boot: int = N_BOOT, rng: int = 0):
    """Episodes for the mean curve to cover 95% of its rise; point value and bootstrap draws.

    ``returns`` is ``(settings, seeds, episodes)``. The mean curve across seeds is smoothed
    with a trailing ``CONV_WINDOW``-episode moving average (the same lag for every setting);
    start level = its first value, final level = mean of the last 10% of episodes. The
    bootstrap resamples seeds with the same weights for every setting (paired).
    """
    k, n, E = returns.shape
    win = min(CONV_WINDOW, max(1, E // 20))
    tail = max(1, E // 10)

    def t95(curves):  # (..., E) mean curves
        c = np.cumsum(curves, -1, dtype=np.float64)
        c[..., win:] = c[..., win:] - c[..., :-win]
        smooth = c[..., win - 1:] / win
        start = smooth[..., :1]
        final = curves[..., -tail:].mean(-1, keepdims=True)
        hit = smooth >= start + 0.95 * (final - start)
        return np.argmax(hit, -1) + win  # episodes played when first reached

    point = t95(returns.mean(1))
    gen = np.random.default_rng(rng)
    w = (gen.multinomial(n, np.full(n, 1.0 / n), size=n_boot) / n).astype(np.float32)
    boot = np.stack([t95(w @ returns[j].astype(np.float32)) for j in range(k)])  # (k, B)
    return point, boot


def curve_table(res, p_values) -> None:
    E = res.n_episodes
    block = 200 if E >= 400 else max(1, E // 5)
    rows = []
    for b in range(0, E - block + 1, block):
        rows.append([f"{b}-{b + block - 1}"]
                    + [format_ci(*stats.mean_ci(res.returns[j, :, b:b + block].mean(-1))) for j in
                       range(len(p_values))])
    C.print_table(f"(a) Average reward per {block}-episode block ({res.n_seeds} seeds, mean "
                  "[95% CI])", ["episodes", *(f"p_success={p}" for p in p_values)], rows)


def plot_curves(res, p_values, ex, conv_point, conv_boot, out: Path) -> Path:
    E = res.n_episodes
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.2), layout="constrained")
    window = 20 if E >= 400 else max(1, E // 20)
    for j, p in enumerate(p_values):
        lc = stats.learning_curve(res.returns[j], axis_seed=0, window=window)
        for ax in axes:
            band(ax, lc.episodes + 1, lc.mean, lc.lo, lc.hi, f"p_success={p}", color=f"C{j}")
            optimum_line(ax, ex["best"][j], color=f"C{j}", lw=0.8)
        lo, hi = np.percentile(conv_boot[j], [2.5, 97.5])
        axes[1].axvspan(lo, hi + 1e-9, color=f"C{j}", alpha=0.15)
        axes[1].axvline(conv_point[j], color=f"C{j}", ls="--", lw=1)
    axes[0].set_title(f"learning curve ({window}-episode blocks, 95% CI; dashed: exact "
                      f"optimum within {MAX_STEPS} steps)", fontsize=9)
    axes[1].set_xscale("log")
    axes[1].set_title("log x; dashed: episodes to 95% of the rise (shaded: bootstrap 95% CI)",
                      fontsize=9)
    for ax in axes:
        ax.set_xlabel("episode")
        ax.set_ylabel("reward per episode")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
    return C.save_figure(fig, out, "learning_curves")


curve_table(res, p_values)
conv_point, conv_boot = convergence(res.returns)
figs = {"curves": plot_curves(res, p_values, ex, conv_point, conv_boot, args.out)}


# %% [markdown]
# ## 3. (b) Final policies and (c) Q-value spread
#
# Majority greedy action per cell across seeds (shade: fraction agreeing; red: not optimal
# under that environment's Q*).

# %%
def plot_policies(env, res, p_values, ex, out: Path) -> Path:
    pol = res.greedy_policy()
    fig, axes = plt.subplots(1, len(p_values), figsize=(5 * len(p_values), 4.2),
                             layout="constrained")
    for j, p in enumerate(p_values):
        Q = ex["Q"][j]
        optimal = np.isclose(Q, Q.max(-1, keepdims=True), rtol=0.0, atol=1e-6)
        good = optimal[np.arange(env.n_states), pol[j]][:, :-1].mean()
        grids.policy_arrows(axes[j], env, pol[j], f"p_success={p}: greedy action optimal in "
                      f"{good:.0%} of cells", optimal=optimal)
    fig.suptitle(f"(b) Final policies, majority across {res.n_seeds} seeds")
    return C.save_figure(fig, out, "policies")


def plot_spread(env, res, p_values, ex, out: Path) -> Path:
    T = ex["T"][0]
    spread = q_spread(res.q, T)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4), layout="constrained")
    parts = axes[0].violinplot([spread[j] for j in range(len(p_values))], showmedians=True)
    for j, body in enumerate(parts["bodies"]):
        body.set_color(f"C{j}")
    exact_spread = q_spread(ex["Q"], T)
    axes[0].plot(np.arange(1, len(p_values) + 1), exact_spread, "k*", ms=10,
                 label="Q* (exact)")
    axes[0].set_xticks(np.arange(1, len(p_values) + 1), [f"p={p}" for p in p_values])
    axes[0].set_ylabel("mean over states of max_a Q - min_a Q")
    axes[0].set_title("(c) Q-value spread per seed (learned) and of Q*")
    axes[0].legend(fontsize=8)
    per_state = res.q.max(-1) - res.q.min(-1)
    for j, p in enumerate(p_values):
        axes[1].plot(np.arange(env.n_states - 1), per_state[j].mean(0)[:-1], "o-",
                     color=f"C{j}", label=f"learned, p={p}")
        axes[1].plot(np.arange(env.n_states - 1), (ex["Q"][j].max(-1) - ex["Q"][j].min(-1))[:-1],
                     "x:", color=f"C{j}", label=f"Q*, p={p}")
    axes[1].set_xlabel("state (row * 4 + col; 15 = goal, omitted)")
    axes[1].set_ylabel("max_a Q - min_a Q")
    axes[1].set_title("per-state spread, mean over seeds")
    axes[1].legend(fontsize=7, ncol=2)
    for ax in axes:
        ax.grid(alpha=0.3)
    return C.save_figure(fig, out, "q_spread")



T = ex["T"][0]
spread = q_spread(res.q, T)
whole = res.q.max((-1, -2)) - res.q.min((-1, -2))
tail = max(1, res.n_episodes // 10)
C.print_table(
    "Per environment (mean [95% CI] across seeds; convergence: bootstrap CI)",
    ["quantity", *(f"p_success={p}" for p in p_values)],
    [["episodes to 95% of rise", *(f"{t} [{np.percentile(b, 2.5):.0f}, "
                                   f"{np.percentile(b, 97.5):.0f}]"
                                   for t, b in zip(conv_point, conv_boot, strict=True))],
     ["final reward (last 10%)", *(format_ci(*stats.mean_ci(res.returns[j, :, -tail:].mean(-1)))
                                   for j in range(3))],
     ["exact optimum", *(f"{b:.4f}" for b in ex["best"])],
     ["(c) Q spread, per state", *(format_ci(*stats.mean_ci(spread[j])) for j in range(3))],
     ["Q* spread, per state", *(f"{s:.4f}" for s in q_spread(ex["Q"], T))],
     ["max(Q) - min(Q), all", *(format_ci(*stats.mean_ci(whole[j])) for j in range(3))],
     ["V*(start)", *(f"{v:.4f}" for v in ex["V"][:, env.start_state])],
     ["learned max_a Q(start)", *(format_ci(*stats.mean_ci(res.q[j, :, env.start_state].max(-1)))
                                  for j in range(3))]])
for j, p in enumerate(p_values):
    major, frac = majority_policy(res.greedy_policy()[j], env.n_actions)
    print(f"\n(b) p_success={p}: majority greedy policy (% of seeds agreeing)")
    for r in range(4):
        print("  " + " ".join("   G   " if r * 4 + c == 15 else
                              f"{env.action_glyphs[major[r * 4 + c]]} {frac[r * 4 + c]:4.0%}"
                              for c in range(4)))
figs["policies"] = plot_policies(env, res, p_values, ex, args.out)
figs["spread"] = plot_spread(env, res, p_values, ex, args.out)

# %% [markdown]
# ## 4. Verdicts on the tutorial's two claims
#
# Convergence: bootstrap p-value (paired seed resampling) for "deterministic is not
# faster", Holm-corrected over the two comparisons. Spread: one-sided paired t-tests by
# seed, Holm-corrected, with Welch/Mann-Whitney and effect sizes. SUPPORTED when both
# comparisons of a claim are significant at 5%.

# %%
def verdicts(res, p_values, ex, conv_point, conv_boot, figs) -> list[dict[str, Any]]:
    out = []
    det = p_values.index(1.0)
    others = [j for j in range(len(p_values)) if j != det]
    pb = []
    eff = []
    for j in others:
        diff = conv_boot[j] - conv_boot[det]  # > 0: deterministic faster
        pb.append((np.sum(diff <= 0) + 1) / (len(diff) + 1))
        lo, hi = np.percentile(diff, [2.5, 97.5])
        eff.append(f"T95(p={p_values[j]}) - T95(p=1.0) = {conv_point[j] - conv_point[det]:+d} "
                   f"episodes [{lo:+.0f}, {hi:+.0f}]")
    adj = stats.holm(pb)
    ok = all(a < C.ALPHA for a in adj) and all(conv_point[j] > conv_point[det] for j in others)
    out.append(C.verdict(
        "the deterministic environment converges fastest", ok, max(adj), "; ".join(eff),
        why="episodes to 95% of the rise of the mean curve: "
            + ", ".join(f"p={p}: {t}" for p, t in zip(p_values, conv_point, strict=True)),
        figure=figs["curves"]))

    T = ex["T"][0]
    spread = q_spread(res.q, T)
    exact_spread = q_spread(ex["Q"], T)
    comps = [stats.compare_paired(spread[det], spread[j]) for j in others]
    adj = stats.holm([c["p_paired"] for c in comps])
    rows = [[f"p=1.0 vs p={p_values[j]}", f"{c['diff']:+.4f} [{c['lo']:+.4f}, {c['hi']:+.4f}]",
             C.fmt_p(a), C.fmt_p(c["p_welch"]), C.fmt_p(c["p_mw"]), f"{c['dz']:+.2f}",
             f"{exact_spread[det] - exact_spread[j]:+.4f}"]
            for j, c, a in zip(others, comps, adj, strict=True)]
    C.print_table("Q-value spread: deterministic - stochastic (paired by seed)",
                  ["comparison", "learned diff [95% CI]", "p paired (Holm)", "p Welch",
                   "p Mann-Whitney", "d_z", "Q* diff"], rows)
    ok = all(a < C.ALPHA and c["diff"] > 0 for c, a in zip(comps, adj, strict=True))
    exact_ok = all(exact_spread[det] > exact_spread[j] for j in others)
    nt = ~T
    gap_min = (ex["Q"].min(-1)[:, None] - res.q.min(-1))[..., nt].mean((-1, -2))
    gap_max = (ex["Q"].max(-1)[:, None] - res.q.max(-1))[..., nt].mean((-1, -2))
    out.append(C.verdict(
        "the deterministic environment has the highest Q-value spread (stochastic compressed)",
        ok, max(adj), "; ".join(f"spread(1.0) - spread({p_values[j]}) = {c['diff']:+.3f}, "
                                f"d_z={c['dz']:+.2f}" for j, c in zip(others, comps, strict=True)),
        why=f"exact Q* spreads {', '.join(f'{s:.4f}' for s in exact_spread)} "
            f"({'same order' if exact_ok else 'different order'}); learned spreads "
            f"{', '.join(f'{s:.3f}' for s in spread.mean(-1))} are mostly under-learning: "
            f"learned min_a Q lies {', '.join(f'{g:.3f}' for g in gap_min)} below Q*'s, "
            f"learned max_a Q only {', '.join(f'{g:.3f}' for g in gap_max)} below",
        figure=figs["spread"]))
    return out



verdict_list = verdicts(res, p_values, ex, conv_point, conv_boot, figs)
C.save_results(args.out, "stochastic", res, convergence_episodes=conv_point,
               convergence_bootstrap=conv_boot)

# %% [markdown]
# ## 5. Dense sweep over p_success (one call)
#
# >= 21 values from 0.25 to 1.0, the same seeds, fewer episodes than above (default 200)
# to fit the time budget; final return is the mean of the last 10% of episodes. Regret:
# V*(start) from value iteration minus the exact discounted value of each seed's greedy
# policy (`solvers.policy_evaluation` on `env.model(params)`), both with gamma=0.99.

# %%
def dense(env, args) -> dict[str, Any]:
    p_values = np.round(np.linspace(0.25, 1.0, max(2, args.dense_points)), 4).tolist()
    res = train(args, p_values, args.dense_episodes)
    ex = exact(env, p_values)
    pol = res.greedy_policy()  # (k, n, S)
    pi = np.eye(env.n_actions)[pol]  # one-hot (k, n, S, A)
    Vpi = np.asarray(solvers.policy_evaluation(ex["P"][:, None], ex["R"][:, None],
                                               ex["T"][:, None], pi, GAMMA))
    s0 = env.start_state
    regret = ex["V"][:, None, s0] - Vpi[..., s0]
    tail = max(1, res.n_episodes // 10)
    T = ex["T"][0]
    return {"res": res, "p": np.asarray(p_values), "final": res.returns[..., -tail:].mean(-1),
            "spread": q_spread(res.q, T), "spread_star": q_spread(ex["Q"], T),
            "regret": regret, "v_star": ex["V"][:, s0], "tail": tail}


def plot_dense(d, out: Path) -> Path:
    p = d["p"]
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.2), layout="constrained")
    m, lo, hi = stats.mean_ci(d["final"], axis=-1)
    band(axes[0], p, m, lo, hi, "learned (mean, 95% CI)", marker=".")
    axes[0].set_ylabel(f"reward per episode, last {d['tail']} episodes")
    axes[0].set_title("final training return (epsilon=0.1)")
    m, lo, hi = stats.mean_ci(d["spread"], axis=-1)
    band(axes[1], p, m, lo, hi, "learned (mean, 95% CI)", marker=".")
    axes[1].plot(p, d["spread_star"], "k*-", ms=6, lw=1, label="Q* (exact)")
    axes[1].set_ylabel("mean over states of max_a Q - min_a Q")
    axes[1].set_title("Q-value spread")
    m, lo, hi = stats.mean_ci(d["regret"], axis=-1)
    band(axes[2], p, m, lo, hi, "mean regret, 95% CI", marker=".")
    ax2 = axes[2].twinx()
    ax2.plot(p, (d["regret"] > REGRET_TOL).mean(-1), "C3.:", lw=1)
    ax2.set_ylabel(f"fraction of seeds with regret > {REGRET_TOL:g} (red dotted)", color="C3")
    ax2.set_ylim(0, 1.02)
    axes[2].set_ylabel("V*(start) - V^greedy(start)  (gamma=0.99)")
    axes[2].set_title("regret of the learned greedy policy (exact)")
    for ax, loc in zip(axes, ("upper left", "upper left", "center right"), strict=True):
        ax.set_xlabel("p_success")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc=loc)
    n = d["res"]
    fig.suptitle(f"Dense sweep: {len(p)} values of p_success x {n.n_seeds} seeds x "
                 f"{n.n_episodes} episodes, one jaxgrid.train call")
    return C.save_figure(fig, out, "dense_sweep")


def dense_verdict(d, figure: Path) -> dict[str, Any]:
    """Is the learned Q spread highest at p_success=1.0 across the dense sweep?"""
    m = d["spread"].mean(-1)
    top = int(np.argmax(m[:-1]))
    c = stats.compare_paired(d["spread"][-1], d["spread"][top])
    star_mono = bool(np.all(np.diff(d["spread_star"]) > 0))
    return C.verdict(
        f"dense sweep ({d['res'].n_episodes} episodes): Q-value spread is highest at "
        "p_success=1.0", c["diff"] > 0 and c["p_paired"] < C.ALPHA, c["p_paired"],
        f"spread(1.0) - spread({d['p'][top]:.4f}, the largest below 1.0) = {c['diff']:+.4f} "
        f"[{c['lo']:+.4f}, {c['hi']:+.4f}], d_z={c['dz']:+.2f}",
        why=f"learned spread peaks at p_success={d['p'][int(np.argmax(m))]:.4f}; Q* spread "
            f"{'rises monotonically' if star_mono else 'is not monotone'} in p_success "
            f"({d['spread_star'][0]:.4f} -> {d['spread_star'][-1]:.4f})", figure=figure)


def dense_table(d) -> None:
    rows = []
    for j, p in enumerate(d["p"]):
        rows.append([f"{p:.4f}", format_ci(*stats.mean_ci(d["final"][j])),
                     format_ci(*stats.mean_ci(d["spread"][j])), f"{d['spread_star'][j]:.4f}",
                     f"{d['v_star'][j]:.4f}", format_ci(*stats.mean_ci(d["regret"][j]), 4),
                     f"{(d['regret'][j] <= REGRET_TOL).mean():.3f}"])
    C.print_table(f"Dense sweep ({d['res'].n_seeds} seeds x {d['res'].n_episodes} episodes)",
                  ["p_success", f"final return (last {d['tail']})", "Q spread (learned)",
                   "Q* spread", "V*(start)", "regret", "frac optimal"], rows)



d = dense(env, args)
print(f"\ndense sweep: {len(d['p'])} p_success values x {d['res'].n_seeds} seeds x "
      f"{d['res'].n_episodes} episodes in {d['res'].wall_time:.1f} s (one call)")
dense_table(d)
figs["dense"] = plot_dense(d, args.out)
verdict_list.append(dense_verdict(d, figs["dense"]))

# %% [markdown]
# ## 6. Saved data

# %%
C.save_results(args.out, "stochastic_dense", d["res"], regret=d["regret"],
               q_spread_star=d["spread_star"], v_star=d["v_star"])
report = C.finish(args, {"result": res, "dense": d, "verdicts": verdict_list,
                         "figures": figs})
