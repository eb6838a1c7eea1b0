"""Environments: the sampled step against the exact model, Gymnasium as an oracle, seed checks.

Statistical tests use fixed keys/seeds, so they are deterministic; the thresholds are
chosen so that a *correct* implementation would fail with the stated probability over
the choice of seed (the false-failure rate). Multiple (s, a) pairs inside one family of
checks are Bonferroni-corrected, so ALPHA is the rate of a family, not of a pair; each
test states how many families it has.
"""

from __future__ import annotations

from collections import deque

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

import jaxgrid
from jaxgrid.envs import (
    CliffWalking,
    ExplicitMDP,
    FrozenLake,
    RandomFrozenLake,
    RandomMDP,
    ShortCorridor,
    SimpleGridWorld,
    StochasticGridWorld,
    TabularMDP,
    WindyGridWorld,
)
from tests import budget

#: False-failure rate of each family of checks (Bonferroni over the pairs it checks).
ALPHA = budget.ALPHA
#: Draws per (s, a) pair for the sampled-vs-exact comparison.
N_DRAWS = 20_000


def random_tabular_mdp(seed: int = 7, S: int = 6, A: int = 3) -> TabularMDP:
    """Dirichlet rows with small entries zeroed, so rows have holes (zero-probability states).

    Every kept probability is >= ~0.08, so expected counts in the chi-square test are large.
    """
    rng = np.random.default_rng(seed)
    P = rng.dirichlet(np.ones(S), size=(S, A))
    P = np.where(P >= 0.08, P, 0.0)
    P /= P.sum(axis=-1, keepdims=True)
    R = rng.normal(size=(S, A))
    terminal = np.zeros(S, bool)
    terminal[[2, S - 1]] = True
    return TabularMDP(P, R, terminal=terminal, start=0)


def _cases() -> list:
    """(env, params, deterministic) for every environment configuration under test."""
    cases = [
        pytest.param(SimpleGridWorld(4), None, True, id="simple-4x4"),
        pytest.param(SimpleGridWorld(5), None, True, id="simple-5x5"),
        pytest.param(WindyGridWorld(), None, True, id="windy-default"),
    ]
    windy = WindyGridWorld()
    cases.append(
        pytest.param(
            windy, windy.make_params(wind=[3, 0, 2, 1, 0, 3, 1, 2, 0, 1]), True, id="windy-custom"
        )
    )
    for slip in ("different", "perpendicular"):
        env = StochasticGridWorld(4, slip=slip)
        for p in (1.0, 0.8, 0.5, 0.0):
            cases.append(
                pytest.param(env, env.make_params(p_success=p), p == 1.0, id=f"stoch-{slip}-{p}")
            )
    cases.append(pytest.param(ExplicitMDP(), None, False, id="explicit"))
    cases.append(pytest.param(ShortCorridor(), None, True, id="short-corridor"))
    cases.append(pytest.param(random_tabular_mdp(), None, False, id="tabular-random"))
    for map_name in ("4x4", "8x8"):
        for slippery in (True, False):
            env = FrozenLake(map_name, is_slippery=slippery)
            cases.append(
                pytest.param(env, None, not slippery, id=f"frozenlake-{map_name}-slip{slippery}")
            )
        env = FrozenLake(map_name, is_slippery=True)
        cases.append(
            pytest.param(
                env, env.make_params(success_rate=0.5), False, id=f"frozenlake-{map_name}-sr0.5"
            )
        )
    for slippery in (False, True):
        cases.append(
            pytest.param(
                CliffWalking(is_slippery=slippery), None, not slippery, id=f"cliff-slip{slippery}"
            )
        )
    for slippery in (True, False):  # one run's map of the random lake (the params a run gets)
        env = RandomFrozenLake(size=8, is_slippery=slippery)
        cases.append(pytest.param(env, env.instance(0, 3), not slippery,
                                  id=f"random-lake-run3-slip{slippery}"))
    env = RandomMDP(n_states=5, branches=3)  # one run's task (two branches may share s2)
    cases.append(pytest.param(env, env.instance(0, 2), False, id="random-mdp-run2"))
    return cases


CASES = _cases()


# --------------------------------------------------------------------------------------
# Exact model: structure.
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(("env", "params", "deterministic"), CASES)
def test_model_is_a_valid_mdp(env, params, deterministic):
    m = env.model(params)
    S, A = env.n_states, env.n_actions
    assert m.P.shape == (S, A, S) and m.R.shape == (S, A) and m.terminal.shape == (S,)
    assert m.start == env.start_state and not m.terminal[m.start]
    assert np.all(m.P >= 0)
    np.testing.assert_allclose(m.P.sum(axis=-1), 1.0, rtol=0, atol=1e-12)
    assert np.all(np.isfinite(m.R))
    # Terminal rows are absorbing with reward 0.
    for s in np.flatnonzero(m.terminal):
        np.testing.assert_array_equal(m.P[s, :, s], 1.0)
        np.testing.assert_array_equal(m.R[s], 0.0)
    # is_terminal agrees with the model's terminal flags on every state.
    p = env.default_params() if params is None else params
    term = np.asarray(env.is_terminal(jnp.arange(S, dtype=jnp.int32), p))
    np.testing.assert_array_equal(term, m.terminal)
    if deterministic:
        assert set(np.unique(m.P)) <= {0.0, 1.0}
    else:
        assert not set(np.unique(m.P)) <= {0.0, 1.0}


# --------------------------------------------------------------------------------------
# Sampled step reproduces the exact model.
# --------------------------------------------------------------------------------------


def _check_sampled_against_model(sample_step, env, params, s, a, n, key):
    """Sample ``n`` steps from every pair ``(s[i], a[i])`` and test them against ``model``.

    * never a next state of probability 0 (exact);
    * next-state frequencies: Pearson chi-square per pair over the support, at level
      ``ALPHA / n_pairs`` (Bonferroni: false-failure rate <= ALPHA over all pairs), which
      catches a bias in a few pairs; and the chi-square statistics summed over all pairs
      (independent draws, so chi-square with the summed degrees of freedom) at level
      ``ALPHA``, which catches a small bias common to many pairs;
    * mean reward: a z-bound per pair at two-sided level ``ALPHA / n_pairs`` using the sample
      standard deviation (n >= 10^4 so the normal approximation is accurate), plus float32
      round-off; pairs whose sampled reward is constant must equal ``R`` exactly (to
      float32 precision).

    False-failure rate of one call: <= 3 * ALPHA (three families at ALPHA each).
    """
    m = env.model(params)
    S = env.n_states
    n_pairs = len(s)
    s2, _, r, _ = sample_step(env, params, np.repeat(s, n), np.repeat(a, n), key)
    s2 = s2.reshape(n_pairs, n)
    r = r.astype(np.float64).reshape(n_pairs, n)
    assert np.all((s2 >= 0) & (s2 < S))
    chi_crit = {}
    total_chi2, total_df = 0.0, 0
    z = stats.norm.isf(ALPHA / (2 * n_pairs))
    for i in range(n_pairs):
        row = m.P[s[i], a[i]]
        counts = np.bincount(s2[i], minlength=S)
        support = row > 0
        bad = np.flatnonzero(counts[~support])
        assert not bad.size, (
            f"(s={s[i]}, a={a[i]}) sampled zero-probability states "
            f"{np.flatnonzero(~support)[bad].tolist()}"
        )
        df = int(support.sum()) - 1
        if df > 0:
            expected = n * row[support]
            chi2 = float(np.sum((counts[support] - expected) ** 2 / expected))
            total_chi2 += chi2
            total_df += df
            if df not in chi_crit:
                chi_crit[df] = stats.chi2.isf(ALPHA / n_pairs, df)
            assert chi2 < chi_crit[df], (
                f"(s={s[i]}, a={a[i]}) chi2={chi2:.1f} >= {chi_crit[df]:.1f} (df={df}); "
                f"freq={counts[support] / n}, P={row[support]}"
            )
        mean, sd = r[i].mean(), (r[i].std(ddof=1) if n > 1 else 0.0)
        tol = 1e-6 * (1.0 + abs(m.R[s[i], a[i]]))
        bound = z * sd / np.sqrt(n) + tol
        assert abs(mean - m.R[s[i], a[i]]) <= bound, (
            f"(s={s[i]}, a={a[i]}) mean reward {mean:.6f} vs R={m.R[s[i], a[i]]:.6f} "
            f"(bound {bound:.2g})"
        )
    if total_df:
        crit = stats.chi2.isf(ALPHA, total_df)
        assert total_chi2 < crit, f"pooled chi2={total_chi2:.1f} >= {crit:.1f} (df={total_df})"


def _non_terminal_pairs(env, params):
    m = env.model(params)
    s, a = np.meshgrid(np.flatnonzero(~m.terminal), np.arange(env.n_actions), indexing="ij")
    return s.ravel(), a.ravel()


@pytest.mark.parametrize(("env", "params", "deterministic"), CASES)
def test_sampled_transition_matches_model(sample_step, env, params, deterministic):
    """All non-terminal (s, a) pairs; N_DRAWS draws each (one draw when there is no noise)."""
    s, a = _non_terminal_pairs(env, params)
    n = 1 if env.n_uniforms == 0 else N_DRAWS
    _check_sampled_against_model(sample_step, env, params, s, a, n, jax.random.PRNGKey(2024))
    if deterministic:  # every draw lands on the single successor, with reward R exactly
        m = env.model(params)
        s2, _, r, _ = sample_step(env, params, s, a, jax.random.PRNGKey(1))
        np.testing.assert_array_equal(m.P[s, a, s2], 1.0)
        np.testing.assert_allclose(r, m.R[s, a], rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize(
    "env",
    [
        pytest.param(FrozenLake("4x4"), id="frozenlake-4x4"),
        pytest.param(FrozenLake("8x8", is_slippery=False), id="frozenlake-8x8"),
        pytest.param(ExplicitMDP(), id="explicit"),
        pytest.param(random_tabular_mdp(), id="tabular-random"),
    ],
)
def test_sampled_step_from_terminal_is_absorbing(sample_step, env):
    """Environments documented as absorbing in the sampler: stay put, reward 0."""
    m = env.model()
    s, a = np.meshgrid(np.flatnonzero(m.terminal), np.arange(env.n_actions), indexing="ij")
    s, a = np.repeat(s.ravel(), 64), np.repeat(a.ravel(), 64)
    s2, _, r, term = sample_step(env, None, s, a, jax.random.PRNGKey(3))
    np.testing.assert_array_equal(s2, s)
    np.testing.assert_array_equal(r, 0.0)
    assert term.all()


_STEPPERS: dict = {}
#: Batch size of every batched ``step`` call (one compile per environment structure).
STEP_BATCH = 16_384


def _batched_step(env):
    """``jit(vmap(env.step))`` over keys, states and actions (params shared), per structure."""
    if env not in _STEPPERS:
        _STEPPERS[env] = jax.jit(jax.vmap(env.step, in_axes=(0, 0, 0, None)))
    return _STEPPERS[env]


def _states(s: np.ndarray):
    from jaxgrid.envs import EnvState

    return EnvState(s=jnp.asarray(s, jnp.int32), time=jnp.zeros(len(s), jnp.int32))


def test_gymnax_step_matches_model():
    """``step`` with jax keys (its own uniform construction) reproduces the model too.

    Environments with one and with two uniforms per step; the structures are those of
    the Gymnasium rollouts below, so the compiled batched steps are shared.
    """
    cases = [
        (StochasticGridWorld(4, "different"), {"p_success": 0.5}, [(0, 1), (5, 2), (10, 3)]),
        (FrozenLake("4x4"), {"success_rate": 0.5}, [(0, 2), (9, 1), (14, 2)]),
        (FrozenLake("8x8"), {}, [(0, 1)]),
        (CliffWalking(is_slippery=True), {}, [(36, 0), (25, 2)]),
    ]
    n = STEP_BATCH
    n_pairs = sum(len(c[2]) for c in cases)
    # Bonferroni over all pairs of this test: false-failure rate <= ALPHA for each of the
    # two families (next-state chi-square, reward z).
    z = stats.norm.isf(ALPHA / (2 * n_pairs))
    for env, kw, pairs in cases:
        params = env.make_params(**kw)
        m = env.model(params)
        for si, ai in pairs:
            keys = jax.random.split(jax.random.PRNGKey(si * 4 + ai), n)
            s, a = np.full(n, si), jnp.full(n, ai, jnp.int32)
            obs, state, r, term, trunc, info = _batched_step(env)(keys, _states(s), a, params)
            obs, r = np.asarray(obs), np.asarray(r, np.float64)
            assert info == {}
            np.testing.assert_array_equal(np.asarray(state.s), obs)
            np.testing.assert_array_equal(np.asarray(state.time), 1)
            assert not np.asarray(trunc).any()
            np.testing.assert_array_equal(np.asarray(term), m.terminal[obs])
            counts = np.bincount(obs, minlength=env.n_states)
            row = m.P[si, ai]
            assert counts[row == 0].sum() == 0, (env, si, ai)
            sup = row > 0
            chi2 = np.sum((counts[sup] - n * row[sup]) ** 2 / (n * row[sup]))
            assert chi2 < stats.chi2.isf(ALPHA / n_pairs, sup.sum() - 1), (env, si, ai, chi2)
            assert abs(r.mean() - m.R[si, ai]) <= z * r.std(ddof=1) / np.sqrt(n) + 1e-6


def test_reset():
    for env in (SimpleGridWorld(), WindyGridWorld(), CliffWalking(), ExplicitMDP()):
        obs, state = env.reset(jax.random.PRNGKey(0), env.default_params())
        assert int(obs) == env.start_state == int(state.s)
        assert int(state.time) == 0


# --------------------------------------------------------------------------------------
# Seed (tutorial) checks.
# --------------------------------------------------------------------------------------


def test_simple_gridworld_quick_test():
    """The tutorial's quick test: right then down from the start."""
    env = jaxgrid.make("simple")
    key = jax.random.PRNGKey(0)
    obs, state = env.reset(key)
    assert divmod(int(obs), 4) == (0, 0)
    out = env.step(key, state, 1)  # right
    assert len(out) == 6
    obs, state, reward, terminated, truncated, info = out
    assert divmod(int(obs), 4) == (0, 1)
    assert float(reward) == pytest.approx(-0.01)
    assert not bool(terminated) and not bool(truncated) and info == {}
    obs, state, reward, terminated, truncated, _ = env.step(key, state, 2)  # down
    assert divmod(int(obs), 4) == (1, 1)
    assert float(reward) == pytest.approx(-0.01)
    assert not bool(terminated) and not bool(truncated)
    assert int(state.time) == 2
    # Down, right, down, right reaches the goal (3, 3): +1 and terminated.
    rewards = []
    for a in (2, 1, 2, 1):
        obs, state, reward, terminated, truncated, _ = env.step(key, state, a)
        rewards.append(float(reward))
        assert not bool(truncated)
    assert divmod(int(obs), 4) == (3, 3)
    assert bool(terminated)
    assert rewards[-1] == pytest.approx(1.0)
    assert rewards[:-1] == pytest.approx([-0.01] * 3)


def test_simple_gridworld_walls_clip():
    env = SimpleGridWorld(4)
    s = jnp.array([0, 0, 3, 12], jnp.int32)
    a = jnp.array([0, 3, 1, 2], jnp.int32)  # up/left at (0,0), right at (0,3), down at (3,0)
    s2, _ = env.transition(s, a, (), env.default_params())
    np.testing.assert_array_equal(np.asarray(s2), [0, 0, 3, 12])


def test_explicit_mdp_matches_tutorial():
    m = ExplicitMDP().model()
    assert m.P[0, 0, 1] == 1.0 and m.P[1, 0, 2] == 1.0
    assert (m.P[0, 1, 2], m.P[0, 1, 0]) == (0.7, 0.3)
    assert (m.P[1, 1, 2], m.P[1, 1, 0]) == (0.5, 0.5)
    np.testing.assert_array_equal(m.R, [[1.0, 5.0], [2.0, 10.0], [0.0, 0.0]])
    np.testing.assert_array_equal(m.terminal, [False, False, True])


# --------------------------------------------------------------------------------------
# Windy grid world.
# --------------------------------------------------------------------------------------

U, RT, D, LT = 0, 1, 2, 3
# Sutton & Barto, Example 6.5: nine rights along the top, four downs in column 9, two lefts.
SB_OPTIMAL = [RT] * 9 + [D] * 4 + [LT] * 2


def _bfs_shortest(m) -> int:
    """Shortest number of steps from start to a terminal state in a deterministic model."""
    dist = {m.start: 0}
    queue = deque([m.start])
    while queue:
        s = queue.popleft()
        if m.terminal[s]:
            return dist[s]
        for a in range(m.n_actions):
            s2 = int(np.argmax(m.P[s, a]))
            if s2 not in dist:
                dist[s2] = dist[s] + 1
                queue.append(s2)
    raise AssertionError("goal unreachable")


def test_windy_optimal_path_is_15_steps():
    env = WindyGridWorld()
    assert _bfs_shortest(env.model()) == 15
    key = jax.random.PRNGKey(0)
    obs, state = env.reset(key)
    assert divmod(int(obs), 10) == (3, 0)
    total = 0.0
    for i, a in enumerate(SB_OPTIMAL):
        obs, state, r, term, trunc, _ = env.step(key, state, a)
        total += float(r)
        assert bool(term) == (i == len(SB_OPTIMAL) - 1)
        assert not bool(trunc)
    assert divmod(int(obs), 10) == (3, 7)
    assert total == -14.0  # 14 steps of -1, then 0 on entering the goal


def test_windy_value_iteration_agrees():
    """Undiscounted optimal value of the start: -14 (15 steps, the last one rewarded 0)."""
    from jaxgrid import solvers

    m = WindyGridWorld().model()
    V, _, policy = solvers.value_iteration(m.P, m.R, m.terminal, 1.0)
    assert float(V[m.start]) == pytest.approx(-14.0, abs=1e-4)
    # Following the greedy policy from the start reaches the goal in 15 steps.
    s, n = m.start, 0
    while not m.terminal[s]:
        s = int(np.argmax(m.P[s, int(policy[s])]))
        n += 1
        assert n <= 15
    assert n == 15


def test_windy_uses_wind_of_column_before_the_move():
    env = WindyGridWorld()
    p = env.default_params()  # wind 0 0 0 1 1 1 2 2 1 0

    def step(row, col, a):
        s2, _ = env.transition(jnp.int32(row * 10 + col), jnp.int32(a), (), p)
        return divmod(int(s2), 10)

    # Right from column 2 (wind 0) into column 3 (wind 1): no push.
    assert step(3, 2, RT) == (3, 3)
    # Right from column 5 (wind 1) into column 6 (wind 2): push 1, not 2.
    assert step(3, 5, RT) == (2, 6)
    # Left from column 6 (wind 2) into column 5 (wind 1): push 2, not 1.
    assert step(3, 6, LT) == (1, 5)
    # Right from column 9 is clipped; wind of column 9 is 0.
    assert step(3, 9, RT) == (3, 9)
    # Down in a wind-2 column from the bottom row ends two rows up (move, then push).
    assert step(6, 7, D) == (4, 7)
    # Push clipped at the top row.
    assert step(1, 6, U) == (0, 6)


def test_windy_custom_wind_is_a_param():
    env = WindyGridWorld()
    p = env.make_params(wind=[0, 3, 0, 0, 0, 0, 0, 0, 0, 0])
    s2, _ = env.transition(jnp.int32(5 * 10 + 1), jnp.int32(D), (), p)
    assert divmod(int(s2), 10) == (3, 1)  # down to row 6, then pushed up 3
    with pytest.raises(ValueError):
        env.make_params(wind=[0, -1, 0, 0, 0, 0, 0, 0, 0, 0])


# --------------------------------------------------------------------------------------
# Gymnasium oracle.
# --------------------------------------------------------------------------------------


def _gym_model(genv, n_states: int, n_actions: int):
    """P, R, terminal from Gymnasium's ``P[s][a]`` lists; terminal rows made absorbing.

    A state is terminal when some transition enters it with ``terminated=True``. Gymnasium's
    FrozenLake already lists terminal rows as absorbing; CliffWalking lists ordinary moves
    out of the goal (never used, since the episode has ended), which jaxgrid's model
    replaces by an absorbing row with reward 0, as here.
    """
    P = np.zeros((n_states, n_actions, n_states))
    R = np.zeros((n_states, n_actions))
    terminal = np.zeros(n_states, bool)
    flags = []
    for s in range(n_states):
        for a in range(n_actions):
            for prob, s2, rew, term in genv.P[s][a]:
                P[s, a, s2] += prob
                R[s, a] += prob * rew
                flags.append((int(s2), bool(term)))
                terminal[s2] |= bool(term)
    # terminated is a function of the next state alone.
    for s2, term in flags:
        assert term == terminal[s2], (s2, term)
    for s in np.flatnonzero(terminal):
        P[s] = 0.0
        P[s, :, s] = 1.0
        R[s] = 0.0
    start = int(np.argmax(genv.initial_state_distrib))
    return P, R, terminal, start


def _gym_frozenlake_cases():
    sr32 = float(np.float32(1.0 / 3.0))  # jaxgrid params are float32
    out = []
    for map_name in ("4x4", "8x8"):
        out.append((map_name, False, sr32))
        out.append((map_name, True, sr32))
        out.append((map_name, True, 0.5))
        out.append((map_name, True, 0.0))
    return out


@pytest.mark.parametrize(("map_name", "slippery", "success_rate"), _gym_frozenlake_cases())
def test_frozenlake_model_equals_gymnasium(map_name, slippery, success_rate):
    gym = pytest.importorskip("gymnasium")
    genv = gym.make(
        "FrozenLake-v1", map_name=map_name, is_slippery=slippery, success_rate=success_rate
    ).unwrapped
    env = FrozenLake(map_name, is_slippery=slippery)
    m = env.model(env.make_params(success_rate=success_rate))
    P, R, terminal, start = _gym_model(genv, env.n_states, env.n_actions)
    np.testing.assert_array_equal(m.terminal, terminal)
    assert m.start == start == env.start_state
    np.testing.assert_allclose(m.P, P, rtol=0, atol=1e-12)
    np.testing.assert_allclose(m.R, R, rtol=0, atol=1e-12)


def test_frozenlake_default_success_rate_is_float32_third():
    """Gymnasium's default 1/3 is stored as float32: the models agree to float32 precision."""
    gym = pytest.importorskip("gymnasium")
    genv = gym.make("FrozenLake-v1", map_name="4x4").unwrapped
    env = FrozenLake("4x4")
    m = env.model()
    P, R, _, _ = _gym_model(genv, env.n_states, env.n_actions)
    np.testing.assert_allclose(m.P, P, rtol=0, atol=1e-7)
    np.testing.assert_allclose(m.R, R, rtol=0, atol=1e-7)


@pytest.mark.parametrize("slippery", [False, True])
def test_cliffwalking_model_equals_gymnasium(slippery):
    gym = pytest.importorskip("gymnasium")
    genv = gym.make("CliffWalking-v1", is_slippery=slippery).unwrapped
    env = CliffWalking(is_slippery=slippery)
    m = env.model()
    P, R, terminal, start = _gym_model(genv, env.n_states, env.n_actions)
    np.testing.assert_array_equal(m.terminal, terminal)
    assert m.start == start == env.start_state
    np.testing.assert_allclose(m.P, P, rtol=0, atol=1e-12)
    np.testing.assert_allclose(m.R, R, rtol=0, atol=1e-12)


#: The rollouts' policy: the same action probabilities in every state, skewed so that the
#: slip model matters (under a uniform policy every slip model gives the same walk).
ROLLOUT_POLICY = np.array([0.1, 0.4, 0.4, 0.1])


def _jax_rollouts(env, params, n: int, horizon: int, seed: int):
    """Returns and lengths of ``n`` episodes of ROLLOUT_POLICY through ``reset``/``step``.

    Episodes are truncated after ``horizon`` steps, like Gymnasium's ``TimeLimit``.
    """
    key = jax.random.PRNGKey(seed)
    _, state0 = env.reset(key, params)
    state = _states(np.full(n, int(state0.s)))
    done = np.zeros(n, bool)
    ret = np.zeros(n)
    length = np.zeros(n, np.int64)
    step = _batched_step(env)
    logits = jnp.log(jnp.asarray(ROLLOUT_POLICY))
    for _ in range(horizon):
        key, ka, ke = jax.random.split(key, 3)
        a = jax.random.categorical(ka, logits, shape=(n,)).astype(jnp.int32)
        _, state, r, term, _, _ = step(jax.random.split(ke, n), state, a, params)
        live = ~done
        ret += np.where(live, np.asarray(r, np.float64), 0.0)
        length += live
        done |= np.asarray(term)
        if done.all():
            break
    return ret, length.astype(np.float64)


def _gym_rollouts(genv, n: int, seed: int):
    rng = np.random.default_rng(seed)
    genv.reset(seed=seed)
    rets, lens = [], []
    for _ in range(n):
        genv.reset()
        done, ret, length = False, 0.0, 0
        while not done:
            _, r, term, trunc, _ = genv.step(int(rng.choice(4, p=ROLLOUT_POLICY)))
            ret += r
            length += 1
            done = term or trunc
        rets.append(ret)
        lens.append(length)
    return np.asarray(rets, np.float64), np.asarray(lens, np.float64)


def _exact_expectations(env, params, horizon: int) -> tuple[float, float, float]:
    """Expected return, expected length and probability of terminating before the horizon
    (within ``horizon - 1`` steps, i.e. length < horizon) of ROLLOUT_POLICY episodes, from
    the exact model."""
    m = env.model(params)
    pi = np.tile(ROLLOUT_POLICY, (env.n_states, 1))

    def value(reward: np.ndarray, steps: int) -> float:
        v = jaxgrid.solvers.finite_horizon_evaluation(m.P, reward, m.terminal, pi, 1.0, steps)
        return float(np.asarray(v)[m.start])

    live = ~m.terminal[:, None]
    into_terminal = np.where(live, m.P[:, :, m.terminal].sum(-1), 0.0)
    one_per_step = np.where(live, 1.0, 0.0) * np.ones_like(m.R)
    return (value(m.R, horizon), value(one_per_step, horizon),
            value(into_terminal, horizon - 1))


def _assert_count_is(k: int, n: int, p: float, what: str) -> None:
    """``k`` successes of ``n`` against Binomial(n, p), exactly, at two-sided level ALPHA."""
    pvalue = stats.binomtest(k, n, min(max(p, 0.0), 1.0)).pvalue
    assert pvalue > ALPHA, f"{what}: {k / n:.5f} vs exact {p:.5f} (binomial p={pvalue:.2g})"


def _assert_mean_is(x: np.ndarray, mu: float, what: str) -> None:
    """The sample mean of ``x`` is ``mu``, at two-sided level ALPHA (1e-6 per call).

    Returns that are 0/1 (reaching FrozenLake's goal) are tested exactly, their successes
    against Binomial(n, mu); anything else with the sample's z (n >= 4000, bounded values).
    """
    if np.all((x == 0) | (x == 1)):
        _assert_count_is(int(x.sum()), x.size, mu, what)
        return
    z = (x.mean() - mu) / (x.std(ddof=1) / np.sqrt(x.size))
    assert abs(z) < stats.norm.isf(ALPHA / 2), (
        f"{what}: {x.mean():.4f} vs exact {mu:.4f}, z={z:.2f}")


@pytest.mark.parametrize(
    ("gym_id", "kwargs", "horizon"),
    [
        ("FrozenLake-v1", {"map_name": "4x4", "is_slippery": True}, 100),
        ("FrozenLake-v1", {"map_name": "4x4", "is_slippery": True, "success_rate": 0.5}, 100),
        ("FrozenLake-v1", {"map_name": "8x8", "is_slippery": True}, 60),
        ("CliffWalking-v1", {"is_slippery": False}, 30),
        ("CliffWalking-v1", {"is_slippery": True}, 30),
    ],
)
def test_policy_episodes_match_gymnasium_and_the_exact_model(gym_id, kwargs, horizon):
    """Episodes of a fixed stochastic policy, truncated at ``horizon``, through jaxgrid's
    ``reset``/``step`` and through Gymnasium's environment: both mean returns and both
    mean lengths equal the exact expectations from jaxgrid's model (whose tables equal
    Gymnasium's, tested above), and so do both counts of episodes that end before the
    horizon (exact binomial tests; the mean length is left to them where so few episodes
    end early that the normal approximation would not hold). At most six checks at
    ALPHA: false-failure rate 6e-6 per case.
    """
    gym = pytest.importorskip("gymnasium")
    genv = gym.make(gym_id, max_episode_steps=horizon, **kwargs)
    if gym_id.startswith("FrozenLake"):
        env = FrozenLake(kwargs["map_name"], is_slippery=kwargs["is_slippery"])
        params = env.make_params(success_rate=kwargs.get("success_rate", 1.0 / 3.0))
    else:
        env = CliffWalking(is_slippery=kwargs["is_slippery"])
        params = env.default_params()
    exact_ret, exact_len, p_end = _exact_expectations(env, params, horizon)
    g_ret, g_len = _gym_rollouts(genv, 4000, seed=11)
    j_ret, j_len = _jax_rollouts(env, params, STEP_BATCH, horizon, seed=11)
    assert j_len.max() <= horizon and j_len.min() >= 1
    for who, ret, length in (("jaxgrid", j_ret, j_len), ("Gymnasium", g_ret, g_len)):
        what = f"{who} {gym_id} {kwargs}"
        _assert_mean_is(ret, exact_ret, f"{what} return")
        _assert_count_is(int(np.sum(length < horizon)), length.size, p_end,
                         f"{what} episodes ending before the horizon")
        if length.size * p_end * (1 - p_end) >= 100:  # else the count above says it all
            _assert_mean_is(length, exact_len, f"{what} length")


@pytest.mark.parametrize(
    "env",
    [
        jaxgrid.SimpleGridWorld(4),
        jaxgrid.WindyGridWorld(),
        jaxgrid.StochasticGridWorld(slip="perpendicular"),
        jaxgrid.CliffWalking(is_slippery=True),
        jaxgrid.FrozenLake(),
        jaxgrid.ExplicitMDP(),
    ],
    ids=repr,
)
def test_terminal_states_are_absorbing_in_the_sampler(env):
    params = env.default_params()
    model = env.model(params)
    terminal = np.flatnonzero(model.terminal)
    s = jnp.repeat(jnp.asarray(terminal, jnp.int32), env.n_actions)
    a = jnp.tile(jnp.arange(env.n_actions, dtype=jnp.int32), len(terminal))
    u = tuple(jnp.full(s.shape, 0.3, jnp.float32) for _ in range(env.n_uniforms))
    s2, event = env.transition(s, a, u, params)
    np.testing.assert_array_equal(np.asarray(s2), np.asarray(s))
    np.testing.assert_array_equal(np.asarray(env.reward(s, a, s2, event, params)), 0.0)
