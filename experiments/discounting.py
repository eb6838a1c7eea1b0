# %% [markdown]
# # Discounting: what a delayed reward is worth, and the patience test
#
# The tutorial's `DiscountExplorer` prints (1) the discounted value at time 0 of a reward of
# 1 that arrives after N steps, for gamma in {0.5, 0.9, 0.95, 0.99, 1.0} and N in
# {1, 5, 10, 50, 100}, and (2) a "patience test": option A = rewards [0, 0, 1, 0, 0] (small,
# soon) against option B = [0, 0, 0, 0, 5] (big, later) at gamma in {0.5, 0.9, 0.99}. The text
# says the test "shows exactly where the crossover happens: impatient agents (low gamma)
# prefer the small-soon reward, patient agents (high gamma) prefer the large-later reward".
#
# Everything here is deterministic, so there are no confidence intervals to compute: the
# numbers are checked three independent ways instead.
#
# 1. the tutorial's own backward recursion `G = r + gamma G`;
# 2. the closed forms gamma^N, G_A = gamma^2, G_B = 5 gamma^4;
# 3. the patience test as a small MDP (a start state whose two actions enter an A chain or a
#    B chain): `jaxgrid.train` with learning off replays both options for `--seeds` lanes and
#    records their discounted returns, and `solvers.value_iteration` batched over a dense
#    gamma grid finds where the optimal first action flips.
#
# The preference flips where gamma^2 = 5 gamma^4, i.e. gamma* = 5^(-1/2) ~ 0.4472.
#
# Run: `python experiments/discounting.py [--seeds N] [--episodes N] [--out DIR] [--quick]`,
# or open it as a notebook (see experiments/README.md).

# %%
from __future__ import annotations

import sys
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent if "__file__" in globals() else Path.cwd()))

import _common as C  # noqa: E402

import jaxgrid  # noqa: E402
from jaxgrid import solvers  # noqa: E402

C.set_plot_style()

DESCRIPTION = "Discounted value of delayed rewards and the patience test's crossover gamma."
TABLE_GAMMAS = [0.5, 0.9, 0.95, 0.99, 1.0]
DELAYS = [1, 5, 10, 50, 100]
PATIENCE_GAMMAS = [0.5, 0.9, 0.99]
OPTION_A = [0, 0, 1, 0, 0]
OPTION_B = [0, 0, 0, 0, 5]
GAMMA_STAR = 5.0**-0.5


def compute_return(rewards, gamma: float) -> list[float]:
    """The tutorial's ``DiscountExplorer.compute_return``: returns G_t for every t."""
    G = 0.0
    returns = []
    for r in reversed(rewards):
        G = r + gamma * G
        returns.insert(0, G)
    return returns


# %% tags=["parameters"]
QUICK = False  # True (or JAXGRID_QUICK=1): 64 lanes x 1 episode, in seconds

# %%
args = C.setup("discounting", DESCRIPTION, seeds=1000, episodes=1, quick=QUICK,
               quick_size={"seeds": 64})
report = C.new_report()


# %% [markdown]
# ## The tutorial's table: value of a reward of 1 after N steps
# `rewards = [0] * N + [1]`, so the value is gamma^N; the printout compares the recursion
# with the closed form.


# %%
def delay_table() -> np.ndarray:
    values = np.array([[compute_return([0.0] * d + [1.0], g)[0] for d in DELAYS]
                       for g in TABLE_GAMMAS])
    closed = np.array(TABLE_GAMMAS)[:, None] ** np.array(DELAYS)[None, :]
    print("=== Discount Factor Effects ===")
    print(f"{'gamma':<8}" + "".join(f"{f'{d} step' + ('s' if d > 1 else ''):>10}" for d in DELAYS))
    for g, row in zip(TABLE_GAMMAS, values, strict=True):
        print(f"{g:<8}" + "".join(f"{v:>10.4f}" for v in row))
    err = np.abs(values - closed).max()
    print(f"max |recursion - gamma^N| = {err:.1e}")
    half = {g: np.log(0.5) / np.log(g) if g < 1 else np.inf for g in TABLE_GAMMAS}
    print("steps until a reward is worth half: "
          + ", ".join(f"gamma={g}: {h:.1f}" for g, h in half.items()))
    return values


values = delay_table()


# %% [markdown]
# ## The patience test, three ways
# The MDP: state 0 is the start; action 0 enters chain A (states 1-4), action 1 chain B
# (states 5-8); each chain pays its option's rewards on its five transitions and ends in the
# terminal state 9. A one-hot `q_init` makes the greedy policy pick A or B; with learning off
# and epsilon = 0 the trainer's `discounted_returns` are the options' discounted returns.


# %%
def patience_mdp() -> jaxgrid.TabularMDP:
    S, T = 10, 9
    P = np.zeros((S, 2, S))
    R = np.zeros((S, 2))
    for a, (first, rewards) in enumerate(((1, OPTION_A), (5, OPTION_B))):
        chain = [0, first, first + 1, first + 2, first + 3, T]
        for t, (s, s2) in enumerate(zip(chain[:-1], chain[1:], strict=True)):
            acts = [a] if s == 0 else [0, 1]
            for b in acts:
                P[s, b, s2] = 1.0
                R[s, b] = rewards[t]
    P[T, :, T] = 1.0
    terminal = np.zeros(S, bool)
    terminal[T] = True
    return jaxgrid.TabularMDP(P, R, terminal, start=0, action_glyphs=("A", "B"))


def patience_tests(args, report) -> dict:
    env = patience_mdp()
    model = env.model()
    rec = np.array([[compute_return(o, g)[0] for o in (OPTION_A, OPTION_B)]
                    for g in PATIENCE_GAMMAS])
    closed = np.array([[g**2, 5 * g**4] for g in PATIENCE_GAMMAS])
    sim = np.empty_like(rec)
    wall = 0.0
    for a in (0, 1):
        q0 = np.zeros((env.n_states, 2), np.float32)
        q0[:, a] = 1.0
        res = jaxgrid.train(env, epsilon=0.0, gamma=PATIENCE_GAMMAS, q_init=q0, learn=False,
                            discounted=True, max_steps=10, n_episodes=args.episodes,
                            n_seeds=args.seeds)
        d = res.discounted_returns  # (gamma, seed, episode)
        assert np.ptp(d, axis=(1, 2)).max() < 1e-6, "deterministic chain must not vary"
        sim[:, a] = d.mean(axis=(1, 2))
        report["data"] += C.save_results(args.out, f"patience_option_{'AB'[a]}", res)
        wall += res.wall_time
    print(f"replayed options A and B at {len(PATIENCE_GAMMAS)} gammas x {args.seeds} lanes x "
          f"{args.episodes} episode(s) in {wall:.1f} s")
    Q = np.asarray(solvers.value_iteration(model.P, model.R, model.terminal,
                                           np.array(PATIENCE_GAMMAS))[1])[:, 0]
    print("\n=== Patience Test ===")
    for i, g in enumerate(PATIENCE_GAMMAS):
        ga, gb = rec[i]
        winner = "A (soon)" if ga > gb else "B (later)"
        print(f"  gamma={g}: A={ga:.3f}, B={gb:.3f} -> {winner}")
    print("cross-checks (max abs difference to the tutorial's recursion): closed form "
          f"{np.abs(rec - closed).max():.1e}, jaxgrid.train {np.abs(rec - sim).max():.1e}, "
          f"value iteration Q(start, .) {np.abs(rec - Q).max():.1e}")
    return {"rec": rec, "closed": closed, "sim": sim, "Q": Q, "model": model}


pt = patience_tests(args, report)


# %% [markdown]
# ## Where the preference flips
# Value iteration on 4001 gammas in [0, 1]; the optimal first action changes between two
# neighbouring grid points, and bisection on Q(start, B) - Q(start, A) = 5 gamma^4 - gamma^2
# (evaluated by the solver on a zoomed grid of the same size, so no recompilation) pins it
# down; the closed form is 5^(-1/2).


# %%
def flip_point(model, n: int = 4001) -> dict:
    def gap(g):
        Q = np.asarray(solvers.value_iteration(model.P, model.R, model.terminal, g)[1])[:, 0]
        return Q[:, 1] - Q[:, 0]

    grid = np.linspace(0.0, 1.0, n)
    pol = np.asarray(solvers.value_iteration(model.P, model.R, model.terminal, grid)[2])[:, 0]
    g_start = gap(grid)
    # Below gamma* A is strictly better except at gamma = 0 (both worth 0: a tie).
    flips = np.flatnonzero(np.diff(pol[1:]) != 0) + 1
    lo, hi = grid[flips[0]], grid[flips[0] + 1]
    for _ in range(2):
        z = np.linspace(lo, hi, n)
        i = np.flatnonzero(np.diff(np.sign(gap(z))) != 0)[0]
        lo, hi = z[i], z[i + 1]
    found = 0.5 * (lo + hi)
    print(f"\nflip: grid bracket [{grid[flips[0]]:.5f}, {grid[flips[0] + 1]:.5f}] -> "
          f"{found:.7f} (width {hi - lo:.1e}); closed form 5^(-1/2) = {GAMMA_STAR:.7f} "
          f"(|diff| {abs(found - GAMMA_STAR):.1e})")
    return {"grid": grid, "policy": pol, "gap": g_start, "flip": found, "flips_on_grid": flips}


flip = flip_point(pt["model"])


# %% [markdown]
# Left: gamma^N against the delay, with the tutorial's table as dots. Right: the two
# options' returns against gamma and the crossover.


# %%
def plot_discounting(values: np.ndarray, flip: dict, pt: dict, out: Path, report) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8))
    ax = axes[0]
    n = np.arange(0, 101)
    for k, g in enumerate(TABLE_GAMMAS):
        ax.plot(n, g**n, color=f"C{k}", label=f"gamma = {g}")
        ax.plot(DELAYS, values[k], "o", color=f"C{k}")
    ax.set_yscale("log")
    ax.set_ylim(1e-6, 2)
    ax.set_xlabel("delay N (steps until the reward of 1)")
    ax.set_ylabel("discounted value gamma^N (log scale)")
    ax.set_title("Value now of a reward of 1 after N steps (dots: tutorial's table)")
    ax.legend(loc="lower left")

    ax = axes[1]
    g = np.linspace(0, 1, 401)
    ax.plot(g, g**2, color="C0", lw=2, label="A = [0, 0, 1, 0, 0]: G = gamma^2")
    ax.plot(g, 5 * g**4, color="C3", lw=2, label="B = [0, 0, 0, 0, 5]: G = 5 gamma^4")
    ax.axvline(flip["flip"], color="k", ls="--", lw=1,
               label=f"crossover gamma* = 1/sqrt(5) = {flip['flip']:.4f}")
    for i, gt in enumerate(PATIENCE_GAMMAS):
        winner = "A" if pt["rec"][i, 0] > pt["rec"][i, 1] else "B"
        ax.plot([gt, gt], pt["rec"][i], "s", color="0.3", ms=5)
        ax.annotate(f"gamma={gt}: {winner} wins", (gt, pt["rec"][i].max()),
                    xytext=(6, 6) if i == 0 else (-75, 4),
                    textcoords="offset points", fontsize=8)
    ins = ax.inset_axes([0.1, 0.3, 0.38, 0.34])
    gz = np.linspace(0.3, 0.6, 200)
    ins.plot(gz, gz**2, color="C0", lw=2)
    ins.plot(gz, 5 * gz**4, color="C3", lw=2)
    ins.axvline(flip["flip"], color="k", ls="--", lw=1)
    ins.plot([0.5, 0.5], pt["rec"][0], "s", color="0.3", ms=4)
    ins.set_title("zoom: A above B only for gamma < 0.4472", fontsize=8)
    ins.tick_params(labelsize=7)
    ax.set_xlabel("discount factor gamma")
    ax.set_ylabel("discounted return at t = 0")
    ax.set_title("Patience test (squares: tutorial's gammas, with the winner)")
    ax.legend(loc="upper left", fontsize=8)
    report["figures"].append(C.save_figure(fig, out, "discounting"))


plot_discounting(values, flip, pt, args.out, report)
report["data"] += C.save_results(
    args.out, "discounting", delay_table=values, table_gammas=TABLE_GAMMAS, delays=DELAYS,
    patience_gammas=PATIENCE_GAMMAS, patience_recursion=pt["rec"], patience_sim=pt["sim"],
    gamma_grid=flip["grid"], policy=flip["policy"], flip=flip["flip"])


# %% [markdown]
# ## Verdicts
# * Do the winners the tutorial's code prints at gamma in {0.5, 0.9, 0.99} agree with every
#   independent computation? (a consistency check of the code itself)
# * Does the printed test "show exactly where the crossover happens", i.e. does the winner
#   change within {0.5, 0.9, 0.99}, with A at the impatient end?
# * Is the general statement right: low gamma prefers A, high gamma prefers B?


# %%
def verdicts(pt: dict, flip: dict, report) -> None:
    winners = ["A" if a > b else "B" for a, b in pt["rec"]]
    others = [["A" if a > b else "B" for a, b in pt[k]] for k in ("closed", "sim", "Q")]
    agree = all(w == winners for w in others)
    margin = np.abs(pt["rec"][:, 0] - pt["rec"][:, 1])
    report["verdicts"].append(C.verdict(
        "the tutorial's patience-test winners at gamma 0.5/0.9/0.99 "
        f"({'/'.join(winners)}) match closed form, simulation and value iteration",
        agree, "exact (deterministic)",
        f"smallest |G_A - G_B| = {margin.min():.4f} at "
        f"gamma={PATIENCE_GAMMAS[int(np.argmin(margin))]}"))
    shows = len(set(winners)) > 1 and winners[0] == "A"
    report["verdicts"].append(C.verdict(
        "the printed patience test shows the crossover (A at low gamma 0.5, B at "
        "high gamma)", shows, "exact (deterministic)",
        f"winners {'/'.join(winners)}; crossover at gamma*={flip['flip']:.4f} < 0.5, "
        f"so gamma=0.5 already prefers B (A={pt['rec'][0, 0]:.4f} < B={pt['rec'][0, 1]:.4f})"))
    grid, pol = flip["grid"], flip["policy"]
    inner = (grid > 0) & (np.abs(grid - flip["flip"]) > 1e-3)
    ok = bool(np.all(pol[inner & (grid < flip["flip"])] == 0)
              and np.all(pol[inner & (grid > flip["flip"])] == 1))
    report["verdicts"].append(C.verdict(
        "impatient agents (low gamma) prefer the small-soon reward, patient ones "
        "(high gamma) the large-later one", ok, "exact (value iteration on 4001 gammas)",
        f"A optimal for 0 < gamma < {flip['flip']:.4f}, B above"))


verdicts(pt, flip, report)

# %%
report = C.finish(args, report)
