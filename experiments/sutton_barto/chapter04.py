# %% [markdown]
# # Sutton & Barto, chapter 4: dynamic programming
#
# Figures 4.1 (iterative policy evaluation on the 4x4 grid of Example 4.1), 4.2 (Jack's
# car rental, policy iteration) and 4.3 (the gambler's problem, value iteration), computed
# exactly in float64 by `jaxgrid.solvers` on each problem's model. Nothing here is
# sampled, so every curve has `n_runs = 1` and `lo = hi = mean`; the verdicts compare
# the solutions with the numbers the book prints.
#
# Run: `python experiments/sutton_barto/run_all.py --figures 4.1,4.2,4.3 --out DIR`, or
# this file as a script or a notebook (jupytext percent format).

# %%
from __future__ import annotations

import sys
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from scipy import stats as sst

HERE = Path(__file__).resolve().parent if "__file__" in globals() else Path.cwd()
sys.path.insert(0, str(HERE))

import _book as B  # noqa: E402

from jaxgrid import solvers  # noqa: E402

# %% [markdown]
# ## Figure 4.1: iterative policy evaluation, Example 4.1
#
# The 4x4 grid: states 0..15 row by row, 0 and 15 terminal (the book's shaded corners,
# one terminal state drawn twice), actions up, down, right, left, a move off the grid
# leaves the state unchanged, reward -1 on every transition, gamma = 1, the
# equiprobable random policy. `v_k` is `k` synchronous sweeps from `v_0 = 0` (the book's
# two-array version: `solvers.finite_horizon_evaluation`), `v_inf` the linear solve
# (`solvers.policy_evaluation`).

# %%
def grid_4x4() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(P, R, terminal)`` of Example 4.1's grid."""
    S, A = 16, 4
    P = np.zeros((S, A, S))
    moves = [(-1, 0), (1, 0), (0, 1), (0, -1)]  # up, down, right, left
    for s in range(S):
        r, c = divmod(s, 4)
        for a, (dr, dc) in enumerate(moves):
            r2, c2 = r + dr, c + dc
            P[s, a, r2 * 4 + c2 if 0 <= r2 < 4 and 0 <= c2 < 4 else s] = 1.0
    terminal = np.zeros(S, bool)
    terminal[[0, 15]] = True
    return P, -np.ones((S, A)), terminal


#: The book's Figure 4.1, as printed (one decimal; v_inf to integers).
BOOK_4_1 = {
    2: [0.0, -1.7, -2.0, -2.0, -1.7, -2.0, -2.0, -2.0, -2.0, -2.0, -2.0, -1.7, -2.0, -2.0,
        -1.7, 0.0],
    3: [0.0, -2.4, -2.9, -3.0, -2.4, -2.9, -3.0, -2.9, -2.9, -3.0, -2.9, -2.4, -3.0, -2.9,
        -2.4, 0.0],
    10: [0.0, -6.1, -8.4, -9.0, -6.1, -7.7, -8.4, -8.4, -8.4, -8.4, -7.7, -6.1, -9.0, -8.4,
         -6.1, 0.0],
    "inf": [0, -14, -20, -22, -14, -18, -20, -20, -20, -20, -18, -14, -22, -20, -14, 0],
}


@B.figure("4.1", 4, "iterative policy evaluation on the 4x4 grid", book_runs=1)
def figure_4_1(size: B.Size) -> B.Figure:
    P, R, terminal = grid_4x4()
    pi = np.full((16, 4), 0.25)
    curves = B.Curves("4.1")
    values = {}
    for k in (0, 1, 2, 3, 10):
        values[k] = np.asarray(solvers.finite_horizon_evaluation(P, R, terminal, pi, 1.0, k))
    values["inf"] = np.asarray(solvers.policy_evaluation(P, R, terminal, pi, 1.0))
    for k, v in values.items():
        curves.exact("value", B.series_label(k=k), range(16), v)
    V_star = np.asarray(solvers.value_iteration(P, R, terminal, 1.0)[0])
    verdicts = []
    # within half a unit of the printed last digit (the book truncates -1.75 to -1.7)
    worst = max(np.max(np.abs(values[k] - BOOK_4_1[k]) - (0.05 if k != "inf" else 0.5))
                for k in BOOK_4_1)
    verdicts.append(B.verdict(
        "Figure 4.1's printed values of v_2, v_3, v_10 and v_inf", worst <= 1e-9,
        "every value within half a unit of the book's last digit" if worst <= 1e-9
        else f"off by {worst:.3f} beyond the rounding"))
    # "all policies after the third iteration are optimal": greedy w.r.t. v_k, k >= 3
    optimal = {}
    for k in (1, 2, 3, 10, "inf"):
        Q = np.asarray(solvers.q_from_v(P, R, terminal, values[k], 1.0))
        ties = np.isclose(Q, Q.max(-1, keepdims=True), rtol=0, atol=1e-9)
        Qs = np.asarray(solvers.q_from_v(P, R, terminal, V_star, 1.0))
        best = np.isclose(Qs, Qs.max(-1, keepdims=True), rtol=0, atol=1e-9)
        # every action greedy for v_k is optimal (the book's arrows: all tied maximisers)
        optimal[k] = bool(np.all(~ties[~terminal] | best[~terminal]))
    verdicts.append(B.verdict(
        "the greedy policy w.r.t. v_k is optimal from k = 3 on, not before", optimal[3]
        and optimal[10] and optimal["inf"] and not optimal[2],
        "optimal: " + ", ".join(f"k={k}: {ok}" for k, ok in optimal.items())))
    fig, axes = plt.subplots(1, 6, figsize=(15, 2.8), constrained_layout=True)
    for ax, (k, v) in zip(axes, values.items(), strict=True):
        ax.imshow(v.reshape(4, 4), cmap="viridis")
        for s, val in enumerate(v):
            ax.text(s % 4, s // 4, f"{val:.1f}", ha="center", va="center", color="w",
                    fontsize=8)
        ax.set_title(f"$v_{{{k if k != 'inf' else chr(92) + 'infty'}}}$")
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle("Figure 4.1: v_k of the equiprobable random policy")
    return B.Figure(curves, verdicts, fig, runs=1)


# %% [markdown]
# ## Figure 4.2: Jack's car rental
#
# Two locations of at most 20 cars; overnight Jack moves up to 5 cars (net, location 1 to
# 2 positive) at $2 each; then requests at location 1 and 2 are Poisson(3) and Poisson(4),
# each rented car earns $10, and returns are Poisson(3) and Poisson(2), available the next
# day; gamma = 0.9. The tails are lumped exactly (requests of at least the cars present
# rent them all; returns that would overflow 20 leave 20) where the reference code cuts
# the Poisson distributions at 11. Moving more cars than a location holds is not allowed;
# cars beyond 20 after the move are lost (as the reference code). Policy iteration from
# the all-zero policy with exact policy evaluation (a linear solve of the 441 states) and
# greedy improvement with first-maximum ties over the actions ordered -5..5.

# %%
MAX_CARS, MAX_MOVE, RENT, MOVE_COST, GAMMA_CARS = 20, 5, 10.0, 2.0, 0.9
ACTIONS = np.arange(-MAX_MOVE, MAX_MOVE + 1)


def location(c_max: int, lam_req: float, lam_ret: float) -> tuple[np.ndarray, np.ndarray]:
    """``T[c, n']`` (cars in the morning -> cars at night) and ``E[c]`` (expected rentals)."""
    n = MAX_CARS + 1
    T, E = np.zeros((n, n)), np.zeros(n)
    for c in range(n):
        req = sst.poisson.pmf(np.arange(c), lam_req)
        p_rent = np.append(req, 1.0 - req.sum())  # rentals 0..c, the tail lumped at c
        E[c] = p_rent @ np.arange(c + 1)
        for rented, p in enumerate(p_rent):
            left = c - rented
            ret = sst.poisson.pmf(np.arange(MAX_CARS - left), lam_ret)
            T[c, left:MAX_CARS] += p * ret
            T[c, MAX_CARS] += p * (1.0 - ret.sum())
    return T, E


def car_rental() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(P [441, 11, 441], R [441, 11], valid [441, 11])``; state ``21 * n1 + n2``."""
    T1, E1 = location(MAX_CARS, 3.0, 3.0)
    T2, E2 = location(MAX_CARS, 4.0, 2.0)
    n = MAX_CARS + 1
    n1, n2 = (g.ravel()[:, None] for g in np.meshgrid(np.arange(n), np.arange(n),
                                                       indexing="ij"))
    a = ACTIONS[None, :]
    valid = (-n2 <= a) & (a <= n1)  # [441, 11]
    c1 = np.where(valid, np.minimum(n1 - a, MAX_CARS), n1)  # cars after the move
    c2 = np.where(valid, np.minimum(n2 + a, MAX_CARS), n2)
    P = (T1[c1][..., :, None] * T2[c2][..., None, :]).reshape(n * n, len(ACTIONS), n * n)
    R = RENT * (E1[c1] + E2[c2]) - MOVE_COST * np.abs(a)
    R[~valid] = -1e6  # never chosen: Jack cannot move cars he does not have
    return P, R, valid


def policy_iteration_history(P, R, gamma, start, max_iter=50):
    """The policies pi_0, pi_1, ... of policy iteration from ``start`` until stable, and
    the value of the last (exact evaluation, first-maximum improvement)."""
    S, A = R.shape
    terminal = np.zeros(S, bool)
    policies = [np.asarray(start)]
    for _ in range(max_iter):
        pi = np.eye(A)[policies[-1]]
        V = np.asarray(solvers.policy_evaluation(P, R, terminal, pi, gamma))
        Q = np.asarray(solvers.q_from_v(P, R, terminal, V, gamma))
        new = np.asarray(solvers.greedy_policy(Q))
        if np.array_equal(new, policies[-1]):
            return policies, V
        policies.append(new)
    raise RuntimeError("policy iteration did not stabilise")


@B.figure("4.2", 4, "Jack's car rental: policy iteration", book_runs=1)
def figure_4_2(size: B.Size) -> B.Figure:
    P, R, valid = car_rental()
    zero = np.full(R.shape[0], int(np.flatnonzero(ACTIONS == 0)[0]))
    policies, V = policy_iteration_history(P, R, GAMMA_CARS, zero)
    final = ACTIONS[policies[-1]]
    curves = B.Curves("4.2")
    xs = range(R.shape[0])
    curves.exact("policy", "poisson=exact", xs, final)
    curves.exact("value", "poisson=exact", xs, V)
    for k, pol in enumerate(policies[:-1]):  # the intermediate policies, for the plot
        curves.exact("policy", f"poisson=exact,iteration={k}", xs, ACTIONS[pol])
    v = V.reshape(21, 21)
    V_star = np.asarray(solvers.value_iteration(P, R, np.zeros(len(V), bool), GAMMA_CARS,
                                                tol=1e-10)[0])
    vi_ok, vi_gap = B.isclose_all(V, V_star, 1e-6)
    verdicts = [
        B.verdict("policy iteration from the all-zero policy is stable after pi_4 "
                  "(Figure 4.2 shows pi_0 .. pi_4)", len(policies) == 5,
                  f"{len(policies)} policies, pi_0 .. pi_{len(policies) - 1}"),
        B.verdict("pi_4 is optimal: v_pi4 equals v* of value iteration",
                  vi_ok, f"largest |v_pi4 - v*| = {vi_gap:.1e}; v_pi4 from {v.min():.1f} "
                  f"(no cars) to {v.max():.1f} (20 and 20)"),
        B.verdict("the final policy never moves more than 5 cars nor cars Jack lacks",
                  bool(np.all(valid[np.arange(len(final)), policies[-1]])),
                  f"moves range {final.min()}..{final.max()}"),
    ]
    n = len(policies)
    fig, axes = plt.subplots(1, n + 1, figsize=(3.1 * (n + 1), 3), constrained_layout=True)
    for k, (ax, pol) in enumerate(zip(axes[:n], policies, strict=True)):
        im = ax.contourf(ACTIONS[pol].reshape(21, 21), levels=np.arange(-5.5, 6), cmap="RdBu")
        ax.set_title(f"$\\pi_{k}$")
        ax.set_xlabel("cars at second location")
        ax.set_ylabel("cars at first location")
    fig.colorbar(im, ax=axes[n - 1], ticks=ACTIONS)
    axes[n].imshow(v, origin="lower", cmap="viridis")
    axes[n].set_title("$v_{\\pi_4}$")
    return B.Figure(curves, verdicts, fig, runs=1,
                    notes=["Poisson tails lumped exactly (the reference code truncates at "
                           "11 cars), so v differs from it in the decimals"])


# %% [markdown]
# ## Figure 4.3: the gambler's problem
#
# Capital 1..99, stakes 1..min(s, 100 - s), heads with p_h = 0.4 doubles the stake,
# +1 on reaching 100, gamma = 1. Value iteration (`solvers.value_iteration`) to 1e-12;
# the sweeps of the upper panel are the book's in-place sweeps from 0. Many stakes tie for
# the maximum (the book's remark: "there are many optimal policies"); the policy shown is
# the smallest stake within 1e-9 of the best, where the reference code takes the first
# maximum of values rounded to 5 decimals.

# %%
P_H, GOAL = 0.4, 100


def gambler(p_h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(P [101, 50, 101], R, terminal, stakes [101, 50])``: action ``i`` stakes
    ``min(i + 1, s, 100 - s)`` (stakes above the limit repeat the largest allowed one,
    which changes no value)."""
    S, A = GOAL + 1, GOAL // 2
    stakes = np.zeros((S, A), int)
    P, R = np.zeros((S, A, S)), np.zeros((S, A))
    for s in range(1, GOAL):
        for i in range(A):
            a = min(i + 1, s, GOAL - s)
            stakes[s, i] = a
            P[s, i, s + a] += p_h
            P[s, i, s - a] += 1 - p_h
            R[s, i] = p_h * (s + a == GOAL)
    terminal = np.zeros(S, bool)
    terminal[[0, GOAL]] = True
    return P, R, terminal, stakes


def in_place_sweeps(P, R, terminal, n: int) -> list[np.ndarray]:
    """The value estimates after each of ``n`` in-place sweeps of value iteration."""
    V, out = np.zeros(P.shape[0]), []
    for _ in range(n):
        for s in np.flatnonzero(~terminal):
            V[s] = np.max(R[s] + P[s] @ V)
        out.append(V.copy())
    return out


@B.figure("4.3", 4, "the gambler's problem: value iteration", book_runs=1)
def figure_4_3(size: B.Size) -> B.Figure:
    P, R, terminal, stakes = gambler(P_H)
    V, Q, _ = solvers.value_iteration(P, R, terminal, 1.0, tol=1e-12)
    V, Q = np.asarray(V), np.asarray(Q)
    caps = np.arange(1, GOAL)
    best = np.isclose(Q, Q.max(-1, keepdims=True), rtol=0, atol=1e-9)
    allowed = (np.arange(GOAL // 2)[None] + 1) <= np.minimum(np.arange(GOAL + 1),
                                                              GOAL - np.arange(GOAL + 1))[:, None]
    best &= allowed
    policy = np.array([stakes[s][best[s]].min() for s in caps])
    n_optimal = np.array([best[s].sum() for s in caps])
    curves = B.Curves("4.3")
    curves.exact("value", B.series_label(p_h=P_H), caps, V[caps])
    curves.exact("policy", B.series_label(p_h=P_H), caps, policy)
    sweeps = in_place_sweeps(P, R, terminal, 32)
    for k in (1, 2, 3, 32):
        curves.exact("value", B.series_label(p_h=P_H, sweep=k), caps, sweeps[k - 1][caps])
    exact_ok, gap = B.isclose_all(sweeps[-1][caps], V[caps], 1e-3)
    verdicts = [
        B.verdict("with p_h < 0.5 betting everything at capital 50 is optimal, and the "
                  "stake at 25 and 75 is 25 (the policy's peaks)",
                  policy[49] == 50 and policy[24] == 25 and policy[74] == 25,
                  f"stakes at 25, 50, 75: {policy[24]}, {policy[49]}, {policy[74]}"),
        B.verdict("several stakes are optimal in some states (\"many optimal policies\")",
                  int((n_optimal > 1).sum()) > 0,
                  f"{int((n_optimal > 1).sum())} of 99 capitals have tied optimal stakes"),
        B.verdict("v*(50) = p_h = 0.4 and 32 in-place sweeps are within 1e-3 of v*",
                  abs(V[50] - P_H) < 1e-12 and exact_ok,
                  f"v*(50) = {V[50]:.12f}; sweep 32 is {gap:.1e} from v*"),
    ]
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(6, 7), constrained_layout=True)
    for k in (1, 2, 3, 32):
        top.plot(caps, sweeps[k - 1][caps], label=f"sweep {k}")
    top.plot(caps, V[caps], "k", lw=1, label="final value function")
    top.set_xlabel("Capital")
    top.set_ylabel("Value estimates")
    top.legend()
    bottom.step(caps, policy, where="mid")
    bottom.set_xlabel("Capital")
    bottom.set_ylabel("Final policy (stake)")
    fig.suptitle(f"Figure 4.3: the gambler's problem, p_h = {P_H}")
    return B.Figure(curves, verdicts, fig, runs=1)


# %% tags=["parameters"]
QUICK = False

# %%
if __name__ == "__main__":
    for fid in ("4.1", "4.2", "4.3"):
        B.run(B.REGISTRY[fid], B.Size(quick=QUICK), None)
