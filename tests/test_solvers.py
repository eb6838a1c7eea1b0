"""Tests of jaxgrid.solvers against independent NumPy references and closed forms."""

from __future__ import annotations

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jaxgrid import envs as jaxgrid_envs
from jaxgrid import solvers

# float32 compute (x64 off): values are O(10), condition numbers O(1 / (1 - gamma)).
RTOL, ATOL = 2e-5, 2e-5
# One shape for the random MDPs: XLA compiles once per shape (~2 s for all solvers on CPU).
N_S, N_A = 6, 3


# --------------------------------------------------------------------------------------
# Independent NumPy references (float64).
# --------------------------------------------------------------------------------------


def random_mdp(rng, S, A, batch=(), n_terminal=1, sparse=True):
    P = rng.random(batch + (S, A, S))
    if sparse:  # zero out some transitions so that structure matters
        P = P * (rng.random(P.shape) < 0.6)
        P[..., 0] += 1e-3  # keep every row non-empty
    P /= P.sum(-1, keepdims=True)
    R = rng.normal(size=batch + (S, A))
    terminal = np.zeros(batch + (S,), bool)
    terminal[..., S - n_terminal :] = True
    return P, R, terminal


def np_policy_matrices(P, R, terminal, pi):
    P_pi = np.einsum("sa,sat->st", pi, P)
    R_pi = (pi * R).sum(-1)
    live = ~terminal
    P_pi = P_pi * live[:, None] * live[None, :]
    R_pi = R_pi * live
    return P_pi, R_pi


def np_solve_value(P, R, terminal, pi, gamma):
    """(I - gamma P_pi) V = R_pi on the non-terminal states, np.linalg.solve."""
    P_pi, R_pi = np_policy_matrices(P, R, terminal, pi)
    live = ~terminal
    V = np.zeros(len(terminal))
    idx = np.flatnonzero(live)
    A = np.eye(len(idx)) - gamma * P_pi[np.ix_(idx, idx)]
    V[idx] = np.linalg.solve(A, R_pi[idx])
    return V


def np_iterate_value(P, R, terminal, pi, gamma, n):
    """n sweeps of the Bellman expectation backup from V = 0."""
    P_pi, R_pi = np_policy_matrices(P, R, terminal, pi)
    V = np.zeros(len(terminal))
    for _ in range(n):
        V = R_pi + gamma * P_pi @ V
    return V


def np_q(P, R, terminal, V, gamma):
    V = np.where(terminal, 0.0, V)
    return np.where(terminal[:, None], 0.0, R + gamma * P @ V)


def one_hot(pol, A):
    return np.eye(A)[np.asarray(pol)]


# --------------------------------------------------------------------------------------
# The tutorial's models.
# --------------------------------------------------------------------------------------


def explicit_mdp(p_risky0=0.7, p_risky1=0.5):
    """ExplicitMDP: 0 start, 1 intermediate, 2 terminal goal; action 0 safe, 1 risky."""
    P = np.zeros((3, 2, 3))
    P[0, 0, 1] = 1.0  # safe: 0 -> 1
    P[0, 1, 2], P[0, 1, 0] = p_risky0, 1 - p_risky0  # risky: 0 -> goal or back to 0
    P[1, 0, 2] = 1.0  # safe: 1 -> goal
    P[1, 1, 2], P[1, 1, 0] = p_risky1, 1 - p_risky1  # risky: 1 -> goal or back to 0
    P[2, :, 2] = 1.0
    R = np.array([[1.0, 5.0], [2.0, 10.0], [0.0, 0.0]])
    terminal = np.array([False, False, True])
    return P, R, terminal


def grid_world(size=4):
    """4x4 grid, actions 0=up 1=right 2=down 3=left, clipped moves; entering the
    bottom-right goal (terminal) pays +1, every other step -0.01."""
    S, goal = size * size, size * size - 1
    P = np.zeros((S, 4, S))
    R = np.zeros((S, 4))
    for s in range(S):
        r, c = divmod(s, size)
        for a, (dr, dc) in enumerate([(-1, 0), (0, 1), (1, 0), (0, -1)]):
            nr = min(max(r + dr, 0), size - 1)
            nc = min(max(c + dc, 0), size - 1)
            ns = nr * size + nc
            P[s, a, ns] = 1.0
            R[s, a] = 1.0 if ns == goal else -0.01
    terminal = np.zeros(S, bool)
    terminal[goal] = True
    return P, R, terminal


# --------------------------------------------------------------------------------------
# (1) Random MDPs against np.linalg.solve and iterative references.
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_policy_evaluation_matches_numpy_solve_and_iteration(seed):
    rng = np.random.default_rng(seed)
    S, A, gamma = N_S, N_A, 0.9
    P, R, terminal = random_mdp(rng, S, A, n_terminal=2)
    pi = rng.dirichlet(np.ones(A), size=S)
    V = np.asarray(solvers.policy_evaluation(P, R, terminal, pi, gamma))
    np.testing.assert_allclose(V, np_solve_value(P, R, terminal, pi, gamma), RTOL, ATOL)
    # 0.9**600 ~ 1e-28: the iteration has converged far below float32 precision.
    np.testing.assert_allclose(V, np_iterate_value(P, R, terminal, pi, gamma, 600), RTOL, ATOL)
    assert np.all(V[terminal] == 0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_q_from_v_matches_numpy(seed):
    rng = np.random.default_rng(seed)
    P, R, terminal = random_mdp(rng, N_S, N_A)
    V = rng.normal(size=N_S)
    V[terminal] = np.nan  # terminal entries must be ignored
    Q = np.asarray(solvers.q_from_v(P, R, terminal, V, 0.8))
    np.testing.assert_allclose(Q, np_q(P, R, terminal, np.nan_to_num(V), 0.8), RTOL, ATOL)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("gamma", [0.0, 0.5, 0.95])
def test_value_iteration_agrees_with_policy_iteration(seed, gamma):
    rng = np.random.default_rng(seed)
    P, R, terminal = random_mdp(rng, N_S, N_A, n_terminal=2)
    V_vi, Q_vi, pol_vi = solvers.value_iteration(P, R, terminal, gamma)
    V_pi, Q_pi, pol_pi = solvers.policy_iteration(P, R, terminal, gamma)
    tol = dict(rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(V_vi, V_pi, **tol)
    np.testing.assert_allclose(Q_vi, Q_pi, **tol)
    # Both V are the value of the returned greedy policies (independent numpy solve).
    np.testing.assert_allclose(
        V_vi, np_solve_value(P, R, terminal, one_hot(pol_vi, N_A), gamma), **tol
    )
    np.testing.assert_allclose(
        V_pi, np_solve_value(P, R, terminal, one_hot(pol_pi, N_A), gamma), **tol
    )
    # Bellman optimality: V = max_a Q and the greedy action attains it.
    np.testing.assert_allclose(np.asarray(Q_vi).max(-1), V_vi, **tol)
    Qn = np.asarray(Q_pi)
    np.testing.assert_allclose(Qn[np.arange(N_S), np.asarray(pol_pi)], Qn.max(-1), **tol)
    # No deterministic policy does better (brute force over all 3**4 policies).
    live = np.flatnonzero(~terminal)
    grids = np.stack(np.meshgrid(*[np.arange(N_A)] * len(live), indexing="ij"), -1)
    best = np.full(N_S, -np.inf)
    for choice in grids.reshape(-1, len(live)):
        pol = np.zeros(N_S, int)
        pol[live] = choice
        best = np.maximum(best, np_solve_value(P, R, terminal, one_hot(pol, N_A), gamma))
    np.testing.assert_allclose(V_pi, best, **tol)


@settings(
    max_examples=6, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
@given(
    SA=st.sampled_from([(1, 1), (N_S, N_A)]),
    batch=st.sampled_from([(), (2,)]),
    gamma_batched=st.booleans(),
    seed=st.integers(0, 2**16),
)
def test_shapes_and_values_hypothesis(SA, batch, gamma_batched, seed):
    # Few distinct shapes on purpose (each new shape is an XLA compile); hypothesis
    # varies values, terminal patterns and which inputs carry the batch axes.
    S, A = SA
    rng = np.random.default_rng(seed)
    P, R, _ = random_mdp(rng, S, A, batch=batch, n_terminal=0, sparse=False)
    terminal = rng.random((S,)) < 0.3  # unbatched: broadcasts against P's batch
    pi = rng.dirichlet(np.ones(A), size=batch + (S,))
    # gamma is a scalar or carries the batch axes; same compiled shapes either way.
    g = rng.uniform(0.0, 0.95, size=batch) if gamma_batched else np.full(batch, 0.9)
    gamma = g if gamma_batched or batch else 0.9
    V = np.asarray(solvers.policy_evaluation(P, R, terminal, pi, gamma))
    Q = np.asarray(solvers.q_from_v(P, R, terminal, V, gamma))
    Vv, Qv, pol = solvers.value_iteration(P, R, terminal, gamma)
    assert V.shape == batch + (S,) and Q.shape == batch + (S, A)
    assert Vv.shape == batch + (S,) and Qv.shape == batch + (S, A)
    assert pol.shape == batch + (S,) and pol.dtype == jnp.int32
    for idx in np.ndindex(*batch):
        args = (P[idx], R[idx], terminal)
        np.testing.assert_allclose(V[idx], np_solve_value(*args, pi[idx], g[idx]), RTOL, ATOL)
        np.testing.assert_allclose(Q[idx], np_q(*args, V[idx], g[idx]), RTOL, ATOL)
        Vg = np_solve_value(*args, one_hot(np.asarray(pol)[idx], A), g[idx])
        np.testing.assert_allclose(Vv[idx], Vg, 1e-4, 1e-4)
        assert np.all(Vv[idx] >= V[idx] - 1e-4)  # optimal dominates any policy


def test_finite_horizon_evaluation_matches_truncated_sum():
    rng = np.random.default_rng(5)
    P, R, terminal = random_mdp(rng, N_S, N_A)
    pi = rng.dirichlet(np.ones(N_A), size=N_S)
    for gamma in (0.9, 1.0):
        for H in (0, 1, 2, 7):
            V = solvers.finite_horizon_evaluation(P, R, terminal, pi, gamma, H)
            ref = np_iterate_value(P, R, terminal, pi, gamma, H)
            np.testing.assert_allclose(V, ref, RTOL, ATOL)
    # Long horizons converge to the infinite-horizon value when gamma < 1.
    np.testing.assert_allclose(
        solvers.finite_horizon_evaluation(P, R, terminal, pi, 0.9, 400),
        solvers.policy_evaluation(P, R, terminal, pi, 0.9),
        RTOL,
        ATOL,
    )


def test_finite_horizon_value_is_best_truncated_return():
    rng = np.random.default_rng(6)
    P, R, terminal = random_mdp(rng, 3, 2)  # same shape as ExplicitMDP: shared compiles
    gamma, H = 0.95, 3
    V, Q, pol = solvers.finite_horizon_value(P, R, terminal, gamma, H)
    # Brute force over non-stationary deterministic policies (one per remaining step).
    best = np.full(3, -np.inf)
    for code in range(2 ** (3 * H)):
        bits = [(code >> i) & 1 for i in range(3 * H)]
        pols = np.array(bits).reshape(H, 3)  # pols[h] used with h+1 steps to go
        Vh = np.zeros(3)
        for h in range(H):
            Vh = np_q(P, R, terminal, Vh, gamma)[np.arange(3), pols[h]]
            Vh = np.where(terminal, 0.0, Vh)
        best = np.maximum(best, Vh)
    np.testing.assert_allclose(V, best, RTOL, ATOL)
    np.testing.assert_allclose(np.asarray(Q).max(-1), V, RTOL, ATOL)
    assert pol.shape == (3,)
    V0, Q0, _ = solvers.finite_horizon_value(P, R, terminal, gamma, 0)
    assert np.all(np.asarray(V0) == 0) and np.all(np.asarray(Q0) == 0)


# --------------------------------------------------------------------------------------
# (2) ExplicitMDP: closed-form values of its four deterministic policies.
# --------------------------------------------------------------------------------------


def explicit_closed_forms(g):
    """Bellman equations of ExplicitMDP solved by hand (V(2) = 0).

    safe/safe:   V1 = 2;                    V0 = 1 + g V1 = 1 + 2g.
    safe/risky:  V1 = 10 + g (0.5 V0);      V0 = 1 + g V1 = 1 + 10g + 0.5 g^2 V0
                 => V0 = (1 + 10g) / (1 - 0.5 g^2),  V1 = 10 + 0.5 g V0.
    risky/safe:  V0 = 5 + g (0.3 V0) => V0 = 5 / (1 - 0.3 g);  V1 = 2.
    risky/risky: V0 = 5 / (1 - 0.3 g);      V1 = 10 + g (0.5 V0).
    At g = 0.9: safe/risky V0 = 10 / 0.595 = 16.8067..., the optimum.
    """
    v0_sr = (1 + 10 * g) / (1 - 0.5 * g**2)
    v0_r = 5 / (1 - 0.3 * g)
    return {
        (0, 0): [1 + 2 * g, 2.0, 0.0],
        (0, 1): [v0_sr, 10 + 0.5 * g * v0_sr, 0.0],
        (1, 0): [v0_r, 2.0, 0.0],
        (1, 1): [v0_r, 10 + 0.5 * g * v0_r, 0.0],
    }


@pytest.mark.parametrize("gamma", [0.9, 1.0])
def test_explicit_mdp_closed_forms(gamma):
    P, R, terminal = explicit_mdp()
    forms = explicit_closed_forms(gamma)
    if gamma == 0.9:
        np.testing.assert_allclose(forms[(0, 1)][0], 10 / 0.595, rtol=1e-12)
        np.testing.assert_allclose(forms[(1, 0)][0], 5 / 0.73, rtol=1e-12)
    for (a0, a1), expected in forms.items():
        pi = one_hot([a0, a1, 0], 2)
        V = solvers.policy_evaluation(P, R, terminal, pi, gamma)
        np.testing.assert_allclose(V, expected, RTOL, ATOL)
    best = forms[(0, 1)]
    for solve in (solvers.value_iteration, solvers.policy_iteration):
        V, _, pol = solve(P, R, terminal, gamma)
        np.testing.assert_allclose(V, best, 1e-4, 1e-4)
        assert list(np.asarray(pol)[:2]) == [0, 1]


# --------------------------------------------------------------------------------------
# (3) The 4x4 grid world.
# --------------------------------------------------------------------------------------


def rollout(P, policy, start, goal, max_steps=50):
    s, steps = start, 0
    while s != goal and steps < max_steps:
        s = int(np.argmax(P[s, policy[s]]))  # deterministic moves
        steps += 1
    return steps


@pytest.mark.parametrize("solve", [solvers.value_iteration, solvers.policy_iteration])
def test_grid_world_optimum(solve):
    P, R, terminal = grid_world()
    g = 0.99
    # Shortest path: 6 moves; rewards -0.01 on moves 1..5 (discounts g^0..g^4) and +1 on
    # the 6th (discount g^5): V*(0) = -0.01 (1 + g + g^2 + g^3 + g^4) + g^5.
    expected = -0.01 * sum(g**k for k in range(5)) + g**5
    np.testing.assert_allclose(expected, -0.01 * (1 - g**5) / (1 - g) + g**5, rtol=1e-12)
    V, Q, pol = solve(P, R, terminal, g)
    np.testing.assert_allclose(V[0], expected, rtol=1e-5)
    # Every cell's optimal value is the closed form for its Manhattan distance d.
    d = np.array([6 - r - c for r in range(4) for c in range(4)])
    closed = np.where(d > 0, -0.01 * (1 - g ** (d - 1.0)) / (1 - g) + g ** (d - 1.0), 0.0)
    np.testing.assert_allclose(V, closed, rtol=1e-5, atol=1e-6)
    pol = np.asarray(pol)
    assert rollout(P, pol, 0, 15) == 6
    assert all(rollout(P, pol, s, 15) == d[s] for s in range(16))
    # Right (1) and down (2) are exactly tied at the start: first maximum wins.
    assert pol[0] == 1


def test_grid_world_undiscounted_and_truncated():
    P, R, terminal = grid_world()
    # gamma = 1: 1 - 5 * 0.01 = 0.95. PI starts from the myopic policy ("up" everywhere,
    # which never terminates), exercising the improper-policy handling.
    for solve in (solvers.value_iteration, solvers.policy_iteration):
        V, _, pol = solve(P, R, terminal, 1.0)
        np.testing.assert_allclose(V[0], 0.95, rtol=1e-5)
        assert rollout(P, np.asarray(pol), 0, 15) == 6
    # Backward induction: 6 steps suffice from the start, 5 do not.
    g = 0.99
    V6, _, pol6 = solvers.finite_horizon_value(P, R, terminal, g, 6)
    V5, _, _ = solvers.finite_horizon_value(P, R, terminal, g, 5)
    np.testing.assert_allclose(V6[0], -0.01 * (1 - g**5) / (1 - g) + g**5, rtol=1e-5)
    np.testing.assert_allclose(V5[0], -0.01 * (1 - g**5) / (1 - g), rtol=1e-5)
    assert int(pol6[0]) == 1
    # "Always up" never terminates: exact evaluation at gamma = 1 is undefined ...
    up = one_hot(np.zeros(16, int), 4)
    with pytest.raises(ValueError, match="never reach a terminal"):
        solvers.policy_evaluation(P, R, terminal, up, 1.0)
    # ... but its H-step truncated return is -0.01 H everywhere except the goal ...
    VH = solvers.finite_horizon_evaluation(P, R, terminal, up, 1.0, 20)
    np.testing.assert_allclose(VH, np.where(terminal, 0.0, -0.2), RTOL, ATOL)
    # ... and with gamma < 1 it is the geometric series.
    V = solvers.policy_evaluation(P, R, terminal, up, g)
    np.testing.assert_allclose(V, np.where(terminal, 0.0, -0.01 / (1 - g)), 1e-4, 1e-6)


def test_gamma_one_partially_defined_and_under_jit():
    # 0 -> 1 -> terminal 2 is fine; 3 <-> 4 loop forever; 5 -> 3 may never terminate.
    # (Shape [N_S, N_A] with identical actions, to reuse compiled code.)
    S = N_S
    P = np.zeros((S, N_A, S))
    P[0, :, 1] = P[1, :, 2] = P[2, :, 2] = 1
    P[3, :, 4] = P[4, :, 3] = 1
    P[5, :, 3] = P[5, :, 2] = 0.5
    R = np.ones((S, N_A))
    terminal = np.array([0, 0, 1, 0, 0, 0], bool)
    pi = one_hot(np.zeros(S, int), N_A)
    with pytest.raises(ValueError, match=r"\(3,\), \(4,\), \(5,\)"):
        solvers.policy_evaluation(P, R, terminal, pi, 1.0)
    V = jax.jit(solvers.policy_evaluation)(P, R, terminal, pi, 1.0)
    np.testing.assert_allclose(np.asarray(V)[:3], [2.0, 1.0, 0.0])
    assert np.all(np.isnan(np.asarray(V)[3:]))
    np.testing.assert_allclose(
        solvers.policy_evaluation(P, R, terminal, pi, 0.5), [1.5, 1.0, 0.0, 2.0, 2.0, 1.5]
    )


# --------------------------------------------------------------------------------------
# (4) Batching.
# --------------------------------------------------------------------------------------


def test_batched_stack_equals_separate_solves():
    models = [explicit_mdp(p, q) for p, q in [(0.7, 0.5), (0.2, 0.9), (0.95, 0.1)]]
    P = np.stack([m[0] for m in models])
    R = np.stack([m[1] for m in models])
    terminal = np.stack([m[2] for m in models])
    gamma = np.array([0.9, 0.5, 0.99])
    pi = np.full((3, 3, 2), 0.5)
    batched = {
        "pe": solvers.policy_evaluation(P, R, terminal, pi, gamma),
        "vi": solvers.value_iteration(P, R, terminal, gamma),
        "pi": solvers.policy_iteration(P, R, terminal, gamma),
        "fh": solvers.finite_horizon_value(P, R, terminal, gamma, 4),
        "fe": solvers.finite_horizon_evaluation(P, R, terminal, pi, gamma, 4),
        "fe_scalar_gamma": solvers.finite_horizon_evaluation(P, R, terminal, pi, 0.9, 4),
    }
    for i in range(3):
        a = (P[i], R[i], terminal[i])
        single = {
            "pe": solvers.policy_evaluation(*a, pi[i], gamma[i]),
            "vi": solvers.value_iteration(*a, gamma[i]),
            "pi": solvers.policy_iteration(*a, gamma[i]),
            "fh": solvers.finite_horizon_value(*a, gamma[i], 4),
            "fe": solvers.finite_horizon_evaluation(*a, pi[i], gamma[i], 4),
            "fe_scalar_gamma": solvers.finite_horizon_evaluation(*a, pi[i], 0.9, 4),
        }
        for k, v in single.items():
            for b, s in zip(jax.tree.leaves(batched[k]), jax.tree.leaves(v), strict=True):
                np.testing.assert_allclose(np.asarray(b)[i], s, rtol=1e-6, atol=1e-6)
    # Broadcasting: one model, a stack of discounts.
    V, _, _ = solvers.value_iteration(*models[0], np.array([0.5, 0.9]))
    np.testing.assert_allclose(V[1], solvers.value_iteration(*models[0], 0.9)[0], 1e-6, 1e-6)
    assert V.shape == (2, 3)


def test_jit_and_vmap_compose():
    P, R, terminal = explicit_mdp()
    f = jax.jit(lambda g: solvers.value_iteration(P, R, terminal, g)[0])
    Vs = jax.vmap(f)(jnp.array([0.9, 1.0]))
    np.testing.assert_allclose(Vs[0], explicit_closed_forms(0.9)[(0, 1)], 1e-4, 1e-4)
    np.testing.assert_allclose(Vs[1], explicit_closed_forms(1.0)[(0, 1)], 1e-4, 1e-4)


def test_float64_when_x64_enabled():
    rng = np.random.default_rng(9)
    P, R, terminal = random_mdp(rng, N_S, N_A)
    pi = rng.dirichlet(np.ones(N_A), size=N_S)
    with jax.enable_x64(True):
        V = solvers.policy_evaluation(P, R, terminal, pi, 0.99)
        Vv, _, pol = solvers.value_iteration(P, R, terminal, 0.99)
        assert V.dtype == jnp.float64 and Vv.dtype == jnp.float64
        np.testing.assert_allclose(V, np_solve_value(P, R, terminal, pi, 0.99), rtol=1e-11)
        Vp = np_solve_value(P, R, terminal, one_hot(pol, N_A), 0.99)
        np.testing.assert_allclose(Vv, Vp, rtol=1e-7, atol=1e-7)  # gamma tol / (1 - gamma)
    assert not jax.config.jax_enable_x64


# --------------------------------------------------------------------------------------
# (5) Validation.
# --------------------------------------------------------------------------------------


def test_validation_errors():
    P, R, terminal = explicit_mdp()
    pi = np.full((3, 2), 0.5)
    vi = solvers.value_iteration

    bad = P.copy()
    bad[0, 1, 0], bad[0, 1, 1] = -0.1, 0.1
    with pytest.raises(ValueError, match="P has negative entries"):
        vi(bad, R, terminal, 0.9)
    bad = P.copy()
    bad[1, 0, 2] = 0.9
    with pytest.raises(ValueError, match=r"P rows .* sum to 1.*0\.9"):
        vi(bad, R, terminal, 0.9)
    bad = P.copy()
    bad[2] = 0.0  # rows of terminal states are ignored
    vi(bad, R, terminal, 0.9)
    with pytest.raises(ValueError, match="P must have shape"):
        vi(P[:, :, :2], R, terminal, 0.9)
    with pytest.raises(ValueError, match="R must have shape"):
        vi(P, R[:, :1], terminal, 0.9)
    with pytest.raises(ValueError, match="terminal must have shape"):
        vi(P, R, terminal[:2], 0.9)
    with pytest.raises(ValueError, match="batch"):
        vi(np.stack([P, P]), np.stack([R, R, R]), terminal, 0.9)
    with pytest.raises(ValueError, match="terminal must be a bool"):
        vi(P, R, terminal.astype(float), 0.9)
    for value in (np.nan, np.inf):
        bad = R.copy()
        bad[1, 1] = value
        with pytest.raises(ValueError, match="R has NaN/inf"):
            vi(P, bad, terminal, 0.9)
    for g in (-0.1, 1.5, np.nan, np.array([0.9, 1.01])):
        with pytest.raises(ValueError, match="gamma must lie in"):
            vi(P, R, terminal, g)
    with pytest.raises(ValueError, match="pi rows"):
        solvers.policy_evaluation(P, R, terminal, np.full((3, 2), 0.4), 0.9)
    with pytest.raises(ValueError, match="pi must have shape"):
        solvers.policy_evaluation(P, R, terminal, np.full((3, 3), 0.5), 0.9)
    with pytest.raises(ValueError, match="horizon must be >= 0"):
        solvers.finite_horizon_value(P, R, terminal, 0.9, -1)
    with pytest.raises(ValueError, match="horizon must be an integer"):
        solvers.finite_horizon_evaluation(P, R, terminal, pi, 0.9, 2.5)
    with pytest.raises(ValueError, match="tol must be"):
        vi(P, R, terminal, 0.9, tol=0.0)
    with pytest.raises(ValueError, match="max_iter must be >= 1"):
        solvers.policy_iteration(P, R, terminal, 0.9, max_iter=0)
    with pytest.raises(ValueError, match="V has non-finite"):
        solvers.q_from_v(P, R, terminal, np.array([np.nan, 0.0, 0.0]), 0.9)
    terminal_int = terminal.astype(int)  # 0/1 integers are accepted
    np.testing.assert_allclose(vi(P, R, terminal_int, 0.9)[0], vi(P, R, terminal, 0.9)[0])


def test_value_iteration_warns_when_not_converged():
    P, R, terminal = explicit_mdp()
    with pytest.warns(RuntimeWarning, match="did not converge"):
        solvers.value_iteration(P, R, terminal, 0.9, max_iter=3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        solvers.value_iteration(P, R, terminal, 0.9)


# --------------------------------------------------------------------------------------
# (6) float64 ground truth: the host path, whatever jax_enable_x64 says.
# --------------------------------------------------------------------------------------


def gymnasium_model(genv):
    """``P``, ``R``, ``terminal`` in float64 from Gymnasium's own transition table."""
    S, A = genv.observation_space.n, genv.action_space.n
    P, R, terminal = np.zeros((S, A, S)), np.zeros((S, A)), np.zeros(S, bool)
    for s in range(S):
        for a in range(A):
            for prob, s2, reward, term in genv.P[s][a]:
                P[s, a, s2] += prob
                R[s, a] += prob * reward
                terminal[s2] |= bool(term)
    return P, R, terminal


def test_value_iteration_on_gymnasium_frozenlake_8x8_to_1e_10():
    gym = pytest.importorskip("gymnasium")
    genv = gym.make("FrozenLake-v1", map_name="8x8", is_slippery=True).unwrapped
    P, R, terminal = gymnasium_model(genv)  # slip probabilities 1/3 as float64
    gamma = 0.99
    # Reference: value iteration in float64 NumPy, run to its fixed point (no change).
    V = np.zeros(len(terminal))
    for _ in range(100_000):
        V_next = np.where(terminal, 0.0, (R + gamma * P @ V).max(-1))
        if np.array_equal(V_next, V):
            break
        V = V_next
    # Stopping at a sup-norm change below tol leaves V within gamma tol / (1 - gamma)
    # = 9.9e-11 of the fixed point (Puterman thm. 6.3.1). Float32 was 1.4e-5 off.
    assert not jax.config.jax_enable_x64
    Vj, Qj, pol = solvers.value_iteration(P, R, terminal, gamma, tol=1e-12)
    assert isinstance(Vj, np.ndarray) and Vj.dtype == np.float64 and Qj.dtype == np.float64
    np.testing.assert_allclose(Vj, V, rtol=0, atol=1e-10)
    np.testing.assert_allclose(Qj.max(-1), V, rtol=0, atol=1e-10)
    Vp = np_solve_value(P, R, terminal, one_hot(pol, 4), gamma)  # the greedy policy's value
    np.testing.assert_allclose(Vp, V, rtol=0, atol=1e-10)
    Vi, _, pol_i = solvers.policy_iteration(P, R, terminal, gamma)
    np.testing.assert_allclose(Vi, V, rtol=0, atol=1e-10)


def test_every_solver_returns_float64_numpy_arrays():
    rng = np.random.default_rng(11)
    P, R, terminal = random_mdp(rng, N_S, N_A, batch=(2,))
    pi = rng.dirichlet(np.ones(N_A), size=(2, N_S))
    gamma = np.array([0.9, 0.99])
    outs = {
        "policy_evaluation": solvers.policy_evaluation(P, R, terminal, pi, gamma),
        "finite_horizon_evaluation": solvers.finite_horizon_evaluation(
            P, R, terminal, pi, gamma, np.array([3, 5])),
        "q_from_v": solvers.q_from_v(P, R, terminal, np.ones((2, N_S)), gamma),
        "value_iteration": solvers.value_iteration(P, R, terminal, gamma),
        "policy_iteration": solvers.policy_iteration(P, R, terminal, gamma),
        "finite_horizon_value": solvers.finite_horizon_value(P, R, terminal, gamma, 4),
        "greedy_policy": solvers.greedy_policy(rng.normal(size=(2, N_S, N_A))),
    }
    for name, out in outs.items():
        for x in jax.tree.leaves(out):
            assert isinstance(x, np.ndarray), name
            assert x.dtype in (np.float64, np.int32), (name, x.dtype)
            assert x.shape[0] == 2, name
    # A batched horizon stops each model at its own: the second after 5 sweeps.
    np.testing.assert_allclose(
        outs["finite_horizon_evaluation"][1],
        np_iterate_value(P[1], R[1], terminal[1], pi[1], 0.99, 5), rtol=1e-13, atol=1e-13)


def test_host_and_traced_paths_agree_in_float64():
    rng = np.random.default_rng(12)
    P, R, terminal = random_mdp(rng, N_S, N_A, n_terminal=2)
    pi = rng.dirichlet(np.ones(N_A), size=N_S)
    calls = {
        "pe": lambda *m: solvers.policy_evaluation(*m, pi, 0.95),
        "fe": lambda *m: solvers.finite_horizon_evaluation(*m, pi, 1.0, 7),
        "vi": lambda *m: solvers.value_iteration(*m, 0.95),
        "pi": lambda *m: solvers.policy_iteration(*m, 0.95),
        "fh": lambda *m: solvers.finite_horizon_value(*m, 1.0, 7),
        "q": lambda *m: solvers.q_from_v(*m, np.linspace(0, 1, N_S), 0.95),
    }
    with jax.enable_x64(True):
        for name, call in calls.items():
            host = jax.tree.leaves(call(P, R, terminal))
            traced = jax.tree.leaves(jax.jit(call)(P, R, terminal))
            for h, t in zip(host, traced, strict=True):
                assert np.asarray(t).dtype == h.dtype, name
                np.testing.assert_allclose(h, np.asarray(t), rtol=1e-12, atol=1e-12,
                                           err_msg=name)


def test_greedy_ties_follow_the_precision_of_q():
    # Q-tables of trained agents are float32: a 1-ulp difference is still a tie there ...
    q32 = np.array([[1.0, np.nextafter(np.float32(1.0), np.float32(2.0))]], np.float32)
    assert solvers.greedy_policy(q32).tolist() == [0]
    # ... while float64 values resolve differences far below float32's round-off.
    q64 = np.array([[1.0, 1.0 + 1e-9]])
    assert solvers.greedy_policy(q64).tolist() == [1]
    assert solvers.greedy_policy(np.array([[1.0, 1.0 + 1e-15]])).tolist() == [0]


@pytest.mark.parametrize("env", [jaxgrid_envs.SimpleGridWorld(size=4),
                                 jaxgrid_envs.StochasticGridWorld()], ids=["4x4", "stochastic"])
def test_value_iteration_is_the_linear_solve_of_the_optimal_policy(env):
    """The default answer is within 1e-12 of the fixed point at gamma = 0.99 (the last
    change alone would only bound it by gamma tol / (1 - gamma))."""
    m = env.model()
    P, R = np.asarray(m.P, np.float64), np.asarray(m.R, np.float64)
    terminal = np.asarray(m.terminal, bool)
    gamma = 0.99
    V, Q, pol = solvers.value_iteration(P, R, terminal, gamma)
    live = ~terminal
    S = P.shape[0]
    P_pi = P[np.arange(S), pol][np.ix_(live, live)]
    r_pi = R[np.arange(S), pol][live]
    exact = np.zeros(S)
    exact[live] = np.linalg.solve(np.eye(live.sum()) - gamma * P_pi, r_pi)
    assert np.max(np.abs(V - exact)) <= 1e-12
    backup = (R + gamma * P @ np.where(live, exact, 0.0)).max(-1)
    assert np.max(np.abs(np.where(live, backup, 0.0) - exact)) <= 1e-12  # v_*: optimal


def _built_in_models():
    """Every registered environment with its default construction and parameters, and the
    variants whose ties differ: slippery FrozenLake 8x8 and its other slip rates, slippery
    CliffWalking, the perpendicular slip of the stochastic grid. ``maze`` needs its map: the
    book's mazes (``dyna_maze``, ``blocking_maze``, ``shortcut_maze``) stand for it, and the
    blocking and shortcut mazes' other phase is added. ``changing`` needs its phases (each
    a model here) and has no model of its own."""
    models = {name: jaxgrid_envs.make(name).model() for name in jaxgrid_envs.REGISTRY
              if name not in ("maze", "changing")}
    models["blocking_maze-after"] = jaxgrid_envs.make("blocking_maze", phase="after").model()
    models["shortcut_maze-after"] = jaxgrid_envs.make("shortcut_maze", phase="after").model()
    fl8 = jaxgrid_envs.FrozenLake(map_name="8x8")
    models["frozenlake-8x8"] = fl8.model()
    models["frozenlake-8x8-0.8"] = fl8.model(fl8.make_params(success_rate=0.8))
    fl4 = jaxgrid_envs.FrozenLake()
    models["frozenlake-0.5"] = fl4.model(fl4.make_params(success_rate=0.5))
    models["cliffwalking-slippery"] = jaxgrid_envs.CliffWalking(is_slippery=True).model()
    lake = jaxgrid_envs.RandomFrozenLake(size=8)
    models["random_frozenlake-run0"] = lake.model(lake.instance(0, 0))
    tasks = jaxgrid_envs.RandomMDP(n_states=50, branches=3)
    models["random_mdp-run0"] = tasks.model(tasks.instance(0, 0))
    models["stochastic-perpendicular"] = jaxgrid_envs.StochasticGridWorld(
        slip="perpendicular").model()
    return models


BUILT_IN = _built_in_models()


@pytest.mark.parametrize("gamma", [0.9, 0.99, 1.0])
@pytest.mark.parametrize("name", sorted(BUILT_IN))
def test_value_iteration_is_exact_on_every_built_in_model(name, gamma):
    """Within 1e-12 of the exact solve, ties included: the greedy policy's values by a
    float64 linear solve (independent of the solvers), which satisfy the Bellman optimality
    equation to 1e-12 (so the policy is optimal). At gamma = 1 on slippery FrozenLake the
    first tied action may never terminate (its corners) and the first greedy actions of
    value iteration's values and of the exact values differ: both used to leave 4e-9 to
    2e-8 (the last change of value iteration) instead."""
    m = BUILT_IN[name]
    P, R = np.asarray(m.P, np.float64), np.asarray(m.R, np.float64)
    terminal = np.asarray(m.terminal, bool)
    V, Q, pol = solvers.value_iteration(P, R, terminal, gamma)
    live = ~terminal
    S = P.shape[0]
    P_pi = P[np.arange(S), pol][np.ix_(live, live)]
    r_pi = R[np.arange(S), pol][live]
    exact = np.zeros(S)
    exact[live] = np.linalg.solve(np.eye(live.sum()) - gamma * P_pi, r_pi)
    assert np.max(np.abs(V - exact)) <= 1e-12
    backup = (R + gamma * P @ np.where(live, exact, 0.0)).max(-1)
    assert np.max(np.abs(np.where(live, backup, 0.0) - exact)) <= 1e-12
    # the policy's actions are tied with the maximum of Q: below 1, the first of the ties
    # on these models; at 1 not where that one would never terminate
    assert np.all(Q[np.arange(S), pol] >= Q.max(-1) - 1e-12)
    if gamma < 1.0:
        assert np.array_equal(pol, solvers.greedy_policy(Q))


def test_value_iterations_exact_finish_is_the_same_when_traced():
    """The JAX backend finishes as the NumPy one (float64 under jit): slippery FrozenLake
    8x8 at gamma = 1, where the first tied action never terminates, and at 0.99."""
    m = BUILT_IN["frozenlake-8x8"]
    P, R = np.asarray(m.P, np.float64), np.asarray(m.R, np.float64)
    terminal = np.asarray(m.terminal, bool)
    gammas = np.array([0.99, 1.0])
    V, Q, pol = solvers.value_iteration(P, R, terminal, gammas)
    with jax.enable_x64(True):
        Vj, Qj, polj = jax.jit(solvers.value_iteration)(P, R, terminal, gammas)
    np.testing.assert_allclose(np.asarray(Vj), V, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(Qj), Q, rtol=0, atol=1e-12)
    assert np.array_equal(np.asarray(polj), pol)
