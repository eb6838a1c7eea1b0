"""Property tests over environment parameters and random tabular MDPs.

Environment *structure* (grid, slip model, map, MDP arrays) is fixed per compiled
function, so the grid environments below are built once and only their *params* (traced
values) are drawn; random ``TabularMDP`` s (new structure each time) are stepped
eagerly, which needs no compilation.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

import jaxgrid
from jaxgrid.envs import FrozenLake, StochasticGridWorld, TabularMDP, WindyGridWorld
from jaxgrid.rng import uniform24

# derandomize: the same examples on every run (the suite is repeatable); deadline=None: no
# wall-clock limit per example (the suite must not depend on the speed of the machine).
SETTINGS = settings(max_examples=12, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])
#: Sampled steps per (s, a) pair in the support checks.
DRAWS = 128

STOCHASTIC = {slip: StochasticGridWorld(4, slip=slip) for slip in ("different", "perpendicular")}
WINDY = WindyGridWorld()
FROZEN = {
    (m, slip): FrozenLake(m, is_slippery=slip) for m in ("4x4", "8x8") for slip in (True, False)
}

unit = st.floats(0.0, 1.0, allow_nan=False)
winds = st.lists(st.integers(0, 3), min_size=10, max_size=10)


def check_model(m, S: int, A: int) -> None:
    assert m.P.shape == (S, A, S)
    assert np.all(m.P >= 0)
    np.testing.assert_allclose(m.P.sum(-1), 1.0, rtol=0, atol=1e-9)
    assert np.all(np.isfinite(m.R))
    for s in np.flatnonzero(m.terminal):
        assert np.all(m.P[s, :, s] == 1.0)


def check_sampled_support(sample_step, env, params, seed: int = 0) -> None:
    """Every state (terminal ones included for the range check), every action, DRAWS draws."""
    m = env.model(params)
    S, A = env.n_states, env.n_actions
    check_model(m, S, A)
    s = np.repeat(np.arange(S), A * DRAWS)
    a = np.tile(np.repeat(np.arange(A), DRAWS), S)
    s2, event, r, term = sample_step(env, params, s, a, jax.random.PRNGKey(seed))
    assert np.all((s2 >= 0) & (s2 < S))
    assert np.all((event >= 0) & (event < env.n_events))
    assert np.all(np.isfinite(r))
    np.testing.assert_array_equal(term, m.terminal[s2])
    live = ~m.terminal[s]
    prob = m.P[s[live], a[live], s2[live]]
    bad = prob == 0
    triples = np.stack([s[live][bad], a[live][bad], s2[live][bad]], axis=-1)
    assert not bad.any(), f"sampled zero-probability (s, a, s2): {np.unique(triples, axis=0)[:5]}"


@SETTINGS
@given(p_success=unit, slip=st.sampled_from(sorted(STOCHASTIC)), seed=st.integers(0, 2**16))
@example(p_success=0.0, slip="different", seed=0)
@example(p_success=1.0, slip="perpendicular", seed=0)
def test_stochastic_support(sample_step, p_success, slip, seed):
    env = STOCHASTIC[slip]
    check_sampled_support(sample_step, env, env.make_params(p_success=p_success), seed)


@SETTINGS
@given(wind=winds, seed=st.integers(0, 2**16))
@example(wind=[3] * 10, seed=0)
@example(wind=[0] * 10, seed=0)
def test_windy_support(sample_step, wind, seed):
    params = WINDY.make_params(wind=wind)
    check_sampled_support(sample_step, WINDY, params, seed)
    m = WINDY.model(params)
    assert set(np.unique(m.P)) <= {0.0, 1.0}


@SETTINGS
@given(
    success_rate=unit,
    key=st.sampled_from(sorted(FROZEN)),
    seed=st.integers(0, 2**16),
)
@example(success_rate=0.0, key=("4x4", True), seed=0)
@example(success_rate=1.0, key=("8x8", True), seed=0)
def test_frozenlake_support(sample_step, success_rate, key, seed):
    env = FROZEN[key]
    check_sampled_support(sample_step, env, env.make_params(success_rate=success_rate), seed)


@st.composite
def tabular_mdps(draw):
    """Small MDPs with Dirichlet rows, some entries zeroed, random terminals and rewards."""
    S = draw(st.integers(2, 5))
    A = draw(st.integers(1, 3))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    conc = draw(st.sampled_from([0.1, 0.5, 1.0, 5.0]))
    P = rng.dirichlet(np.full(S, conc), size=(S, A))
    keep = rng.random((S, A, S)) < draw(st.floats(0.2, 1.0))
    keep[np.arange(S)[:, None], np.arange(A)[None], P.argmax(-1)] = True  # rows stay non-empty
    P = np.where(keep, P, 0.0)
    P /= P.sum(-1, keepdims=True)
    R = rng.normal(scale=draw(st.sampled_from([0.0, 1.0, 100.0])), size=(S, A))
    terminal = rng.random(S) < 0.3
    start = draw(st.integers(0, S - 1))
    terminal[start] = False
    return TabularMDP(P, R, terminal=terminal, start=start)


N_TABULAR = 4096


@SETTINGS
@given(env=tabular_mdps(), seed=st.integers(0, 2**16))
def test_tabular_mdp_support(env, seed):
    """Eager (uncompiled) sampling: each drawn MDP is a new structure."""
    m = env.model()
    S, A = env.n_states, env.n_actions
    check_model(m, S, A)
    # A fixed number of draws (every pair, cyclically), so that the eager primitives are
    # compiled once for all drawn MDPs.
    pair = np.arange(N_TABULAR) % (S * A)
    s, a = pair // A, pair % A
    u = uniform24(jax.random.bits(jax.random.PRNGKey(seed), s.shape, dtype=jnp.uint32))
    s2, event = env.transition(jnp.asarray(s), jnp.asarray(a), (u,), None)
    r = np.asarray(env.reward(jnp.asarray(s), jnp.asarray(a), s2, event, None))
    s2 = np.asarray(s2)
    assert np.all((s2 >= 0) & (s2 < S))
    assert np.all(np.isfinite(r))
    assert np.all(m.P[s, a, s2] > 0), "sampled a zero-probability next state"
    # Deterministic rewards: R[s, a] (float32) off terminal states, 0 on them.
    np.testing.assert_allclose(r, m.R[s, a].astype(np.float32), rtol=0, atol=0)
    terminal = m.terminal[s]
    np.testing.assert_array_equal(s2[terminal], s[terminal])


# --------------------------------------------------------------------------------------
# Short training runs over drawn params (one compile per environment, reused).
# --------------------------------------------------------------------------------------

N_SEEDS, N_EPISODES, MAX_STEPS = 4, 5, 20
TRAIN_ENVS = {
    "stochastic": STOCHASTIC["different"],
    "windy": WINDY,
    "frozenlake": FROZEN[("4x4", True)],
}


@st.composite
def train_setups(draw):
    name = draw(st.sampled_from(sorted(TRAIN_ENVS)))
    if name == "stochastic":
        env_params = {"p_success": draw(unit)}
    elif name == "windy":
        env_params = {"wind": draw(winds)}
    else:
        env_params = {"success_rate": draw(unit)}
    hyper = {
        "alpha": draw(st.floats(0.01, 1.0)),
        "gamma": draw(unit),
        "epsilon": draw(unit),
    }
    return name, env_params, hyper


@settings(max_examples=8, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(setup=train_setups(), seed=st.integers(0, 1000))
def test_short_training_run_is_well_formed(setup, seed):
    name, env_params, hyper = setup
    env = TRAIN_ENVS[name]
    res = jaxgrid.train(
        env,
        n_seeds=N_SEEDS,
        n_episodes=N_EPISODES,
        max_steps=MAX_STEPS,
        seed=seed,
        env_params=env_params,
        progress=False,
        devices=1,  # 256 lanes in one block; the sharded path is tested elsewhere
        **hyper,
    )
    S, A = env.n_states, env.n_actions
    assert res.returns.shape == (N_SEEDS, N_EPISODES)
    assert res.lengths.shape == (N_SEEDS, N_EPISODES)
    assert res.q.shape == (N_SEEDS, S, A)
    assert np.all(np.isfinite(res.returns)) and np.all(np.isfinite(res.q))
    assert np.all((res.lengths >= 1) & (res.lengths <= MAX_STEPS))
    params = env.make_params(**env_params)
    m = env.model(params)
    # Largest |reward| of a single transition (the model's R is only its expectation).
    r_max = max(abs(float(getattr(params, f))) for f in env.param_names() if f.endswith("_reward"))
    assert np.all(np.abs(res.returns) <= MAX_STEPS * r_max * (1 + 1e-6) + 1e-6)
    # Each update is a convex combination of Q and r + gamma * max Q' (alpha <= 1, Q0 = 0),
    # so |Q| <= r_max * min(#updates, 1 / (1 - gamma)).
    n_updates = N_EPISODES * MAX_STEPS
    gamma = hyper["gamma"]
    q_bound = r_max * (n_updates if gamma >= 1 else min(n_updates, 1 / (1 - gamma)))
    assert np.all(np.abs(res.q) <= q_bound * (1 + 1e-5) + 1e-6)
    assert np.all((res.states_visited >= 1) & (res.states_visited <= S))
    np.testing.assert_array_equal(res.q[:, np.flatnonzero(m.terminal)], 0.0)
