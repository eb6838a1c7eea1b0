# %% [markdown]
# # The tutorial's 3-state MDP: safe vs risky, and where gamma flips the optimal policy
#
# `ExplicitMDP`: state 0 start, 1 intermediate, 2 goal (terminal). Action 0 "safe" moves
# 0 -> 1 (reward 1) and 1 -> 2 (reward 2). Action 1 "risky" pays more (5 from state 0, 10
# from state 1) but reaches the goal only with probability 0.7 (from 0) or 0.5 (from 1) and
# otherwise sends the agent back to the start.
#
# The tutorial simulates four fixed policies for 1000 episodes (at most 20 steps,
# gamma = 0.9) and prints the average discounted return of one run. Here:
#
# 1. each policy's Monte Carlo return is measured for `--seeds` independent repetitions of
#    the tutorial's 1000-episode run (`jaxgrid.train` with `learn=False`, a one-hot
#    `q_init` encoding the policy, epsilon = 0, `discounted=True`, `max_steps=20`), at the
#    tutorial's gamma = 0.9 and at a low gamma = 0.3;
# 2. beside the exact values from `jaxgrid.solvers`: the 20-step finite-horizon value (what
#    the simulation estimates) and the infinite-horizon value;
# 3. the gamma at which the optimal policy switches is located on a dense gamma grid
#    (`solvers.value_iteration` batched over gamma), refined by bisection and checked
#    against the closed form;
# 4. verdict on "with high gamma (patient agent), the risky approach is worth it ... With
#    low gamma (impatient agent), the safe path wins".
#
# Run: `python experiments/mdp.py [--seeds N] [--episodes N] [--out DIR] [--quick]`, or open
# it as a notebook (see experiments/README.md).

# %%
from __future__ import annotations

import math
import sys
import warnings
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from scipy.stats import ttest_1samp

sys.path.insert(0, str(Path(__file__).resolve().parent if "__file__" in globals() else Path.cwd()))

import _common as C  # noqa: E402

import jaxgrid  # noqa: E402
from jaxgrid import solvers, stats  # noqa: E402
from jaxgrid.report import format_ci  # noqa: E402

C.set_plot_style()

DESCRIPTION = (
    "ExplicitMDP: Monte Carlo vs exact policy values and the gamma where "
    "the optimal policy switches."
)
ENV = jaxgrid.make("explicit")
MODEL = ENV.model()
SAFE, RISKY = 0, 1
POLICIES = {  # action in states 0, 1, 2 (the goal's entry is never used)
    "Always safe": (SAFE, SAFE, SAFE),
    "Always risky": (RISKY, RISKY, SAFE),
    "Safe then risky": (SAFE, RISKY, SAFE),
    "Risky then safe": (RISKY, SAFE, SAFE),
}
NAMES = list(POLICIES)
ONE_HOT = np.eye(2)[np.array(list(POLICIES.values()))]  # (policy, S, A)
GAMMA_TUTORIAL, GAMMA_LOW, HORIZON = 0.9, 0.3, 20
GRID = np.linspace(0.0, 0.999, 2001)

# %% tags=["parameters"]
QUICK = False  # True (or JAXGRID_QUICK=1): 64 seeds x 1000 episodes, in seconds

# %%
args = C.setup("mdp", DESCRIPTION, seeds=1000, episodes=1000, quick=QUICK,
               quick_size={"seeds": 64})
report = C.new_report()


# %% [markdown]
# ## Exact values of the four policies
# `solvers.policy_evaluation` (infinite horizon) and `solvers.finite_horizon_evaluation`
# (the 20 steps the simulation plays), batched over gamma.


# %%
def exact_values(gamma, horizon: int | None = None) -> np.ndarray:
    """Exact V^pi(start) of the four policies: [..., policy] for gamma [...]."""
    g = np.asarray(gamma, dtype=float)
    pi = ONE_HOT.reshape((1,) * g.ndim + ONE_HOT.shape)
    gb = g[..., None]
    if horizon is None:
        V = solvers.policy_evaluation(MODEL.P, MODEL.R, MODEL.terminal, pi, gb)
    else:
        V = solvers.finite_horizon_evaluation(MODEL.P, MODEL.R, MODEL.terminal, pi, gb, horizon)
    return MODEL.start_value(np.asarray(V))


_TABLE_GAMMAS = np.array([GAMMA_TUTORIAL, GAMMA_LOW])
_EXACT: dict[str, np.ndarray] = {}


def exact_at(gamma: float, horizon: int | None = None) -> np.ndarray:
    """Exact V^pi(start) of the four policies at the tutorial's or the low gamma.

    One batched solve per kind (the infinite-horizon one shares its call with the gamma
    grid of the switch-point figure), so nothing is compiled per scalar gamma."""
    if not _EXACT:
        both = exact_values(np.concatenate([_TABLE_GAMMAS, GRID]))
        _EXACT["inf"], _EXACT["grid"] = both[:2], both[2:]
        _EXACT["fh"] = exact_values(_TABLE_GAMMAS, HORIZON)
    i = int(np.flatnonzero(np.isclose(_TABLE_GAMMAS, gamma))[0])
    return _EXACT["inf" if horizon is None else "fh"][i]


# %% [markdown]
# ## Monte Carlo: the tutorial's simulation, repeated for many seeds
# One `jaxgrid.train` call per policy (the compiled loop is shared) with `gamma` as a sweep
# list [0.9, 0.3]: learning is off, so gamma only sets how each episode's return is
# discounted. Each seed plays `--episodes` (1000) episodes; its average return is one
# draw of the number the tutorial prints.


# %%
def simulate(args, report) -> dict[str, np.ndarray]:
    per_seed, wall = {}, 0.0
    for name, q in zip(NAMES, ONE_HOT, strict=True):
        res = jaxgrid.train(
            ENV, epsilon=0.0, gamma=[GAMMA_TUTORIAL, GAMMA_LOW], q_init=q, learn=False,
            discounted=True, max_steps=HORIZON, n_episodes=args.episodes, n_seeds=args.seeds,
        )
        assert res.explore_counts.max() == 0  # epsilon = 0: the fixed policy only
        per_seed[name] = res.discounted_returns.mean(axis=-1)  # (gamma, seed)
        report["data"] += C.save_results(args.out, f"mc_{name.lower().replace(' ', '_')}", res)
        wall += res.wall_time
    print(f"simulated {len(NAMES)} policies x 2 gammas x {args.seeds} seeds x {args.episodes} "
          f"episodes in {wall:.1f} s")
    return per_seed


per_seed = simulate(args, report)


# %% [markdown]
# Each policy's average return per seed beside the exact values; the p-value tests the
# Monte Carlo mean against the exact 20-step value.


# %%


def mc_table(per_seed: dict, args) -> None:
    for gi, gamma in enumerate((GAMMA_TUTORIAL, GAMMA_LOW)):
        ex20 = exact_at(gamma, HORIZON)
        exinf = exact_at(gamma)
        rows = []
        for k, name in enumerate(NAMES):
            x = per_seed[name][gi]
            m, lo, hi = stats.mean_ci(x)
            q025, q975 = np.quantile(x, [0.025, 0.975])
            if np.ptp(x) < 1e-4:  # deterministic return: no sampling error to test
                p_text = f"deterministic (|diff| {abs(m - ex20[k]):.0e})"
            else:
                p_text = f"{ttest_1samp(x, ex20[k]).pvalue:.3f}"
            rows.append([name, format_ci(m, lo, hi, 4), f"[{q025:.2f}, {q975:.2f}]",
                         f"{ex20[k]:.4f}", f"{exinf[k]:.4f}", p_text])
        C.print_table(f"MDP Policy Comparison (gamma={gamma}; {args.seeds} seeds x "
                    f"{args.episodes} episodes of <= {HORIZON} steps)",
                    ["policy", "avg return, mean [95% CI]", "one run (95% range)",
                     f"exact {HORIZON}-step", "exact infinite", "p (MC = exact)"], rows)
    print("('one run' is the spread of the single number the tutorial prints; "
          "p tests the MC mean against the exact 20-step value.)")


mc_table(per_seed, args)


# %%
def plot_mc(per_seed: dict, out: Path, report) -> None:
    fig, axes = plt.subplots(2, 4, figsize=(16, 6.5), gridspec_kw={"hspace": 0.55})
    for gi, gamma in enumerate((GAMMA_TUTORIAL, GAMMA_LOW)):
        ex20, exinf = exact_at(gamma, HORIZON), exact_at(gamma)
        for k, name in enumerate(NAMES):
            ax = axes[gi, k]
            x = per_seed[name][gi]
            if np.ptp(x) < 1e-4:
                ax.bar([x.mean()], [len(x)], width=0.02, color=f"C{k}")
                ax.set_xlim(x.mean() - 0.1, x.mean() + 0.1)
                ax.text(0.78, 0.45, "deterministic:\nevery run gives\n"
                        f"{x.mean():.3f}", transform=ax.transAxes, ha="center")
            else:
                ax.hist(x, bins=40, color=f"C{k}", alpha=0.7)
            ax.axvline(ex20[k], color="k", ls="--", lw=1.2,
                       label=f"exact 20-step {ex20[k]:.3f}")
            ax.axvline(exinf[k], color="0.5", ls=":", lw=1.5,
                       label=f"exact infinite {exinf[k]:.3f}")
            ax.set_title(f"{name}, gamma = {gamma}")
            ax.set_xlabel("average return of one run")
            ax.set_ylabel("seeds")
            ax.legend(fontsize=7, loc="upper left")
    fig.suptitle(f"The tutorial's simulation ({args.episodes} episodes, <= {HORIZON} steps) "
                 "repeated for "
                 f"{len(x)} seeds: spread of the printed number", y=0.99)
    report["figures"].append(C.save_figure(fig, out, "mc_returns"))


plot_mc(per_seed, args.out, report)


# %% [markdown]
# ## The switch point
# Closed forms from the start state (a policy's action in a state it never reaches does not
# matter, so "Always risky" and "Risky then safe" coincide there):
#
# * always safe: V = 1 + 2 gamma;
# * risky first: V = 5 + 0.3 gamma V, so V = 5 / (1 - 0.3 gamma);
# * safe then risky: V = 1 + gamma (10 + 0.5 gamma V), so V = (1 + 10 gamma) / (1 - 0.5 gamma^2).
#
# In state 1 risky (10 + 0.5 gamma V(0)) beats safe (2) for every gamma, so "always safe" is
# never optimal. Risky-first and safe-then-risky are equal where
# 5 (1 - 0.5 g^2) = (1 + 10 g)(1 - 0.3 g), i.e. 0.5 g^2 - 9.7 g + 4 = 0, whose root in [0, 1]
# is g* = 9.7 - sqrt(86.09) ~ 0.4215.
#
# The script does not rely on this algebra: value iteration on a dense gamma grid finds
# where the optimal action at the start changes; zooming in on the sign change of
# Q*(start, safe) - Q*(start, risky) (two rounds of a 2001-point grid inside the bracket,
# an n-ary bisection) refines it, and the closed form is only the cross-check. The 20-step
# finite-horizon problem (what the simulation plays) gets its own switch point from
# backward induction.


# %%
def _zoom(gap_fn, lo: float, hi: float, n: int, rounds: int = 2) -> tuple[float, float]:
    """Refine a sign change of ``gap_fn`` in [lo, hi] by repeated n-point grids (an n-ary
    bisection; every round reuses the compiled solver because the grid shape is fixed)."""
    for _ in range(rounds):
        grid = np.linspace(lo, hi, n)
        gap = gap_fn(grid)
        i = np.flatnonzero(np.diff(np.sign(gap)) != 0)
        if not len(i):
            break
        lo, hi = grid[i[0]], grid[i[0] + 1]
    return 0.5 * (lo + hi), hi - lo


def switch_points() -> dict:
    gammas, n_grid = GRID, len(GRID)

    def gap_inf(g):  # Q*(start, safe) - Q*(start, risky), infinite horizon
        _, Q, _ = solvers.value_iteration(MODEL.P, MODEL.R, MODEL.terminal, g)
        q = np.asarray(Q)[:, MODEL.start]
        return q[:, SAFE] - q[:, RISKY]

    def gap_fh(g):  # the same for the first decision of the 20-step problem
        _, Q, _ = solvers.finite_horizon_value(MODEL.P, MODEL.R, MODEL.terminal, g, HORIZON)
        q = np.asarray(Q)[:, MODEL.start]
        return q[:, SAFE] - q[:, RISKY]

    V, _, pol = solvers.value_iteration(MODEL.P, MODEL.R, MODEL.terminal, gammas)
    V, pol = np.asarray(V), np.asarray(pol)
    _, _, pol_fh = solvers.finite_horizon_value(MODEL.P, MODEL.R, MODEL.terminal, gammas, HORIZON)
    pol_fh = np.asarray(pol_fh)

    def bracket(start_action: np.ndarray) -> list[tuple[float, float]]:
        idx = np.flatnonzero(np.diff(start_action) != 0)
        return [(gammas[i], gammas[i + 1]) for i in idx]

    br_inf, br_fh = bracket(pol[:, 0]), bracket(pol_fh[:, 0])
    refined_inf = [_zoom(gap_inf, lo, hi, n_grid) for lo, hi in br_inf]
    refined_fh = [_zoom(gap_fh, lo, hi, n_grid) for lo, hi in br_fh]
    closed = 9.7 - math.sqrt(9.7**2 - 4 * 0.5 * 4.0)
    return {
        "gammas": gammas, "V_star": MODEL.start_value(V), "policy": pol, "policy_fh": pol_fh,
        "per_policy": (exact_at(GAMMA_TUTORIAL), _EXACT["grid"])[1], "brackets": br_inf,
        "switch": [r[0] for r in refined_inf], "switch_width": [r[1] for r in refined_inf],
        "brackets_fh": br_fh, "switch_fh": [r[0] for r in refined_fh], "closed_form": closed,
    }


def print_switch(sw: dict) -> None:
    g, pol = sw["gammas"], sw["policy"]
    print(f"\n=== Optimal policy vs gamma (value iteration on {len(g)} gammas in "
          f"[0, {g[-1]}]) ===")
    labels = {(RISKY, RISKY): "risky, risky", (SAFE, RISKY): "safe, risky",
              (RISKY, SAFE): "risky, safe", (SAFE, SAFE): "safe, safe"}
    change = np.flatnonzero(np.any(np.diff(pol[:, :2], axis=0) != 0, axis=1))
    bounds = [0, *(change + 1), len(g)]
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        act = tuple(int(v) for v in pol[a, :2])
        print(f"  gamma in [{g[a]:.4f}, {g[b - 1]:.4f}]: actions (state 0, state 1) = "
              f"({labels[act]})")
    for (lo, hi), s in zip(sw["brackets"], sw["switch"], strict=True):
        print(f"  switch (infinite horizon): grid bracket [{lo:.4f}, {hi:.4f}] -> refined "
              f"{s:.7f}; closed form 9.7 - sqrt(86.09) = {sw['closed_form']:.6f} "
              f"(|diff| = {abs(s - sw['closed_form']):.1e})")
    for (lo, hi), s in zip(sw["brackets_fh"], sw["switch_fh"], strict=True):
        print(f"  switch (20-step horizon, first decision): bracket [{lo:.4f}, {hi:.4f}] -> "
              f"refined {s:.7f}")
    ever_safe = np.any((pol[:, 0] == SAFE) & (pol[:, 1] == SAFE))
    print(f"  'Always safe' optimal for any gamma on the grid: {bool(ever_safe)}")


sw = switch_points()
print_switch(sw)


# %%
def plot_switch(sw: dict, out: Path, report) -> None:
    g = sw["gammas"]
    fig, ax = plt.subplots(figsize=(9, 5.5))
    styles = {"Always safe": "-", "Always risky": "-", "Safe then risky": "-",
              "Risky then safe": (0, (4, 4))}
    for k, name in enumerate(NAMES):
        label = name + (" (= Always risky from the start)" if name == "Risky then safe" else "")
        ax.plot(g, sw["per_policy"][:, k], color=f"C{k}", ls=styles[name], lw=2, label=label)
    ax.plot(g, sw["V_star"], color="k", ls=":", lw=2.5, label="V* (value iteration)")
    for s in sw["switch"]:
        ax.axvline(s, color="crimson", lw=1.5, label=f"infinite-horizon switch = {s:.4f}")
        ax.text(s + 0.01, 0.05, f"switch at gamma = {s:.4f}:\nbelow, risky first is optimal;\n"
                "above, safe then risky", transform=ax.get_xaxis_transform(), color="crimson")
    for s in sw["switch_fh"]:
        ax.axvline(s, color="k", lw=1, ls=(0, (2, 3)), label=f"20-step switch = {s:.4f}")
    ax.axvline(GAMMA_TUTORIAL, color="0.4", lw=1, ls="-.", label="tutorial's gamma = 0.9")
    ax.set_yscale("log")
    ax.set_xlabel("discount factor gamma")
    ax.set_ylabel("V(start), exact, infinite horizon (log scale)")
    ax.set_title("ExplicitMDP: value of each policy from the start vs gamma")
    ax.legend(loc="upper left", fontsize=8)
    report["figures"].append(C.save_figure(fig, out, "value_vs_gamma"))


plot_switch(sw, args.out, report)
report["data"] += C.save_results(args.out, "switch", **{k: np.asarray(v) for k, v in sw.items()})


# %% [markdown]
# ## Verdict
# The claim has two halves, tested separately with the Monte Carlo data (Welch t-tests on
# per-seed averages; the policies were simulated independently) and stated exactly:
#
# * high gamma (0.9): the best policy that uses the risky action beats "always safe";
# * low gamma (0.3, below the switch): "always safe" beats every policy that uses the risky
#   action.


# %%
def verdicts(per_seed: dict, sw: dict, report) -> None:
    safe = NAMES.index("Always safe")
    uses_risky = [k for k in range(len(NAMES)) if k != safe]
    results = {}
    for gi, gamma in enumerate((GAMMA_TUTORIAL, GAMMA_LOW)):
        means = {k: per_seed[NAMES[k]][gi].mean() for k in uses_risky}
        best = max(means, key=means.get)
        with warnings.catch_warnings():  # "Always safe" is deterministic: zero variance
            warnings.simplefilter("ignore", RuntimeWarning)
            t = stats.welch_t(per_seed[NAMES[best]][gi], per_seed["Always safe"][gi])
        results[gamma] = (best, t)
        ex = exact_at(gamma, HORIZON)
        print(f"\ngamma={gamma}: best risky-using policy = {NAMES[best]} "
              f"(MC {means[best]:.3f}, exact {ex[best]:.3f}) vs Always safe "
              f"(MC {per_seed['Always safe'][gi].mean():.3f}, exact {ex[safe]:.3f}): "
              f"Welch t = {t.statistic:.1f}, p = {t.pvalue:.3g}, Hedges g = {t.hedges_g:.1f}")
    best, t = results[GAMMA_TUTORIAL]
    report["verdicts"].append(C.verdict(
        "high gamma (0.9): the risky approach is worth it",
        bool(t.mean_diff > 0 and t.pvalue < 0.05), float(t.pvalue),
        f"{NAMES[best]} - Always safe = {t.mean_diff:+.3f}"))
    best, t = results[GAMMA_LOW]
    report["verdicts"].append(C.verdict(
        "low gamma (0.3): the safe path wins",
        bool(t.mean_diff < 0 and t.pvalue < 0.05), float(t.pvalue),
        f"Always safe - {NAMES[best]} = {-t.mean_diff:+.3f}"))
    pol = sw["policy"]
    low = sw["gammas"] < sw["switch"][0] if sw["switch"] else np.ones(len(pol), bool)
    risky_start_low = bool(np.all(pol[low, 0] == RISKY))
    safe_start_high = bool(np.all(pol[~low, 0] == SAFE))
    print(f"Exact: for gamma < {sw['switch'][0] if sw['switch'] else float('nan'):.4f} the "
          f"optimal first action is {'risky' if risky_start_low else 'mixed'}; above it, "
          f"{'safe' if safe_start_high else 'mixed'} (then risky in state 1). The direction "
          "is the reverse of the claim: the impatient agent grabs the risky +5 now.")
    report["verdicts"].append(C.verdict(
        "the optimal policy switches from safe (low gamma) to risky (high gamma)",
        bool(not risky_start_low), "exact (value iteration over the gamma grid)",
        f"risky first action for all gamma < {sw['switch'][0]:.4f}, safe first above; "
        "'always safe' never optimal"))


verdicts(per_seed, sw, report)

# %%
report = C.finish(args, report)
