"""The Gymnasium bridges and random starts.

``from_gymnasium`` against Gymnasium's own tables (exact models, exact optimal values in
float64, sampled outcomes and start states), ``to_gymnasium`` against Gymnasium's
``check_env`` and jaxgrid's model, random starts in both training loops, Q-learning on
Taxi, and the validation of the new arguments. Statistical checks run at
``tests.budget.ALPHA`` per family (Bonferroni over the pairs of a family); their rates are
listed in tests/README.md.
"""

from __future__ import annotations

import re
import sys
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

import jaxgrid
from jaxgrid import solvers
from jaxgrid.engine import lanes
from jaxgrid.envs import Discrete, TabularMDP, TabularModel, from_gymnasium, to_gymnasium
from jaxgrid.rng import uniform24
from tests import budget

gym = pytest.importorskip("gymnasium")
from gymnasium.utils.env_checker import check_env  # noqa: E402

ALPHA = budget.ALPHA


def _newest(prefix: str) -> str:
    """The newest registered version of a Gymnasium environment, e.g. ``Taxi-v4``."""
    versions = [int(m.group(1)) for k in gym.registry
                if (m := re.fullmatch(rf"{prefix}-v(\d+)", k))]
    return f"{prefix}-v{max(versions)}"


TAXI = _newest("Taxi")
#: (id, kwargs) of every Gymnasium table under test; ids are the newest registered.
TABLES = {
    "taxi": (TAXI, {}),
    "taxi-rainy": (TAXI, {"is_rainy": True}),
    "frozenlake-4x4": (_newest("FrozenLake"), {"map_name": "4x4"}),
    "frozenlake-8x8": (_newest("FrozenLake"), {"map_name": "8x8"}),
    "frozenlake-4x4-dry": (_newest("FrozenLake"), {"map_name": "4x4", "is_slippery": False}),
    "cliff": (_newest("CliffWalking"), {}),
    "cliff-slippery": (_newest("CliffWalking"), {"is_slippery": True}),
}
_ENVS: dict[str, tuple] = {}


def _pair(key: str):
    """``(gymnasium env (unwrapped), from_gymnasium env)``, built once per table."""
    if key not in _ENVS:
        gid, kw = TABLES[key]
        try:
            genv = gym.make(gid, **kw)
        except TypeError:  # an older Gymnasium without this variant
            pytest.skip(f"this Gymnasium's {gid} does not take {kw}")
        _ENVS[key] = (genv.unwrapped, from_gymnasium(genv))
    return _ENVS[key]


def _episode_states(genv) -> tuple[list[int], np.ndarray]:
    """States an episode can be in (start states, then the next states of non-terminating
    transitions of positive probability) and the states terminating transitions from them
    enter; written here from Gymnasium's table alone."""
    S = genv.observation_space.n
    seen = set(np.flatnonzero(genv.initial_state_distrib > 0).tolist())
    stack = sorted(seen)
    ends = np.zeros(S, bool)
    while stack:
        s = stack.pop()
        for a in range(genv.action_space.n):
            for p, s2, _, term in genv.P[s][a]:
                if p > 0 and term:
                    ends[s2] = True
                elif p > 0 and s2 not in seen:
                    seen.add(int(s2))
                    stack.append(int(s2))
    return sorted(seen), ends


# --------------------------------------------------------------------------------------
# from_gymnasium: exact.
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("key", list(TABLES))
def test_model_equals_gymnasiums_table(key):
    """Every row an episode can use, the terminal states and the start distribution."""
    genv, env = _pair(key)
    m = env.model()
    S, A = genv.observation_space.n, genv.action_space.n
    assert (env.n_states, env.n_actions) == (S, A)
    assert repr(env).startswith(f"from_gymnasium({TABLES[key][0]}")
    live, ends = _episode_states(genv)
    np.testing.assert_array_equal(m.terminal, ends)
    np.testing.assert_array_equal(m.start_probs, genv.initial_state_distrib)
    for s in live:
        if ends[s]:
            continue
        for a in range(A):
            P = np.zeros(S)
            R = 0.0
            for p, s2, r, _ in genv.P[s][a]:
                P[s2] += p
                R += p * r
            np.testing.assert_allclose(m.P[s, a], P, rtol=0, atol=1e-15)
            assert m.R[s, a] == pytest.approx(R, rel=0, abs=1e-12)
    for s in np.flatnonzero(m.terminal):  # absorbing, reward 0
        np.testing.assert_array_equal(m.P[s, :, s], 1.0)
        np.testing.assert_array_equal(m.R[s], 0.0)
    if key.startswith("taxi"):
        # Gymnasium's documented 404 reachable states: 400 an episode acts in, 4 terminal
        assert len(live) == 400 and m.terminal.sum() == 4
        assert not m.fixed_start and np.count_nonzero(m.start_probs) == 300
        assert env.start_state is None and env.n_start_uniforms == 1
        with pytest.raises(ValueError, match="starts from a distribution over 300 states"):
            _ = m.start
    else:
        assert m.fixed_start and m.start == env.start_state


@pytest.mark.parametrize(("key", "builtin"), [
    ("frozenlake-4x4", jaxgrid.FrozenLake("4x4")),
    ("frozenlake-8x8", jaxgrid.FrozenLake("8x8")),
    ("frozenlake-4x4-dry", jaxgrid.FrozenLake("4x4", is_slippery=False)),
    ("cliff", jaxgrid.CliffWalking()),
    ("cliff-slippery", jaxgrid.CliffWalking(is_slippery=True)),
])
def test_model_equals_the_builtin_environments(key, builtin):
    """jaxgrid's own FrozenLake and CliffWalking (float32 success rate: 1e-7)."""
    _, env = _pair(key)
    a, b = env.model(), builtin.model()
    for name in ("P", "R"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=1e-7)
    np.testing.assert_array_equal(a.terminal, b.terminal)
    assert a.start == b.start
    assert env.grid_shape == builtin.grid_shape


def _gym_value_iteration(genv, gamma: float) -> np.ndarray:
    """V* by value iteration on Gymnasium's table itself, termination on transitions:
    ``V(s) = max_a sum p (r + gamma (1 - terminated) V(s'))``, to a change below 1e-15."""
    S, A = genv.observation_space.n, genv.action_space.n
    rows = [(s * A + a, p, s2, r, t) for s in range(S) for a in range(A)
            for p, s2, r, t in genv.P[s][a]]
    i, p, s2, r, t = (np.array(c) for c in zip(*rows, strict=True))
    p, r, cont = p.astype(float), r.astype(float), 1.0 - t.astype(float)
    V = np.zeros(S)
    for _ in range(100_000):
        Q = np.zeros(S * A)
        np.add.at(Q, i, p * (r + gamma * cont * V[s2]))
        new = Q.reshape(S, A).max(1)
        if np.max(np.abs(new - V)) < 1e-15:
            return new
        V = new
    raise AssertionError("value iteration did not converge")


@pytest.mark.parametrize("key", ["taxi", "taxi-rainy", "frozenlake-8x8", "cliff-slippery"])
@pytest.mark.parametrize("gamma", [0.9, 0.99])
def test_optimal_values_equal_value_iteration_on_gymnasiums_table(key, gamma):
    """jaxgrid's value iteration on the converted model, float64 (x64 switched on for this
    test only; the solvers compute in float32 otherwise), equals value iteration on
    Gymnasium's table to 1e-10 at every state an episode can be in and from the start."""
    genv, env = _pair(key)
    m = env.model()
    V_gym = _gym_value_iteration(genv, gamma)
    with jax.enable_x64(True):
        V, _, _ = solvers.value_iteration(m.P, m.R, m.terminal, gamma, tol=1e-14)
        V = np.asarray(V)
    assert V.dtype == np.float64
    live, ends = _episode_states(genv)
    live = [s for s in live if not ends[s]]
    np.testing.assert_allclose(V[live], V_gym[live], rtol=0, atol=1e-10)
    assert m.start_value(V) == pytest.approx(genv.initial_state_distrib @ V_gym, abs=1e-10)


def test_equal_tables_compare_equal_and_share_compiled_code():
    a = from_gymnasium(gym.make(TAXI))
    b = from_gymnasium(gym.make(TAXI))
    assert a == b and hash(a) == hash(b) and a is not b
    assert a != _pair("taxi-rainy")[1]
    assert repr(a) == f"from_gymnasium({TAXI})"
    assert repr(_pair("taxi-rainy")[1]) == f"from_gymnasium({TAXI}, is_rainy=True)"
    kw = dict(n_seeds=8, n_episodes=3, max_steps=20, progress=False)
    jaxgrid.train(a, **kw)
    compiled = len(lanes._COMPILED)
    jaxgrid.train(b, **kw)
    assert len(lanes._COMPILED) == compiled


def test_fixed_start_tabular_mdp_keeps_its_structure_key():
    """The arrays-and-start key of the original form is unchanged (sweep digests, caches)."""
    P = np.zeros((2, 1, 2))
    P[:, 0, 1] = 1.0
    R = np.array([[1.0], [0.0]])
    env = TabularMDP(P, R, terminal=[False, True], start=0)
    key = (TabularMDP, P.shape, (P.tobytes(), R.tobytes(), np.array([False, True]).tobytes()), 0)
    assert env.structure_key() == key
    assert TabularMDP(P, R, terminal=[False, True], start=[1.0, 0.0]) == env


# --------------------------------------------------------------------------------------
# Sampling: the inverse CDF of the outcomes, exactly; then frequencies against Gymnasium.
# --------------------------------------------------------------------------------------


def _event_mdp(n_extra: int = 0) -> TabularMDP:
    """A small MDP with duplicate outcomes, one next state carrying three rewards, and a
    start distribution; ``n_extra`` unreachable states make its tables large (gathers)."""
    S = 4 + n_extra
    out = [[[(1.0, s, 0.0)] for _ in range(4)] for s in range(S)]
    out[0][0] = [(0.2, 1, -1.0), (0.1, 1, 5.0), (0.3, 1, -1.0), (0.25, 2, 0.5), (0.15, 1, 2.0)]
    out[0][1] = [(0.5, 3, 1.0), (0.5, 0, 0.0)]
    out[1][2] = [(1 / 3, 2, 1.0), (1 / 3, 2, 1.0), (1 / 3, 0, -2.0)]
    out[2][3] = [(0.7, 3, 10.0), (0.3, 2, -10.0)]
    start = np.zeros(S)
    start[:3] = [0.5, 0.25, 0.25]
    terminal = np.zeros(S, bool)
    terminal[3] = True
    return TabularMDP.from_outcomes(out, terminal=terminal, start=start)


@pytest.mark.parametrize("case", ["small-events", "large-events", "taxi-rainy"])
def test_rewards_paid_by_code_are_those_read_by_outcome(case, monkeypatch):
    """With few distinct rewards the sampled step reads next state and reward code from one
    table (``event`` is the code); with more, or with the codes off, ``event`` is the
    outcome's index and the reward another read. Both pay bitwise the same rewards."""
    import copy

    import jaxgrid.envs.tabular as tabular

    make = {"small-events": _event_mdp, "large-events": lambda: _event_mdp(30)}.get(
        case, lambda: _pair(case)[1])
    coded = make()
    indexed = copy.copy(coded)
    monkeypatch.setattr(tabular, "MAX_REWARD_CODES", 0)
    indexed._setup_events(coded.n_states, coded.n_actions)
    assert coded._reward_values is not None and indexed._reward_values is None
    assert coded.n_events == len(np.unique(coded._rew))
    S, A = coded.n_states, coded.n_actions
    s = np.repeat(np.arange(S, dtype=np.int32), A * 64)
    a = np.tile(np.repeat(np.arange(A, dtype=np.int32), 64), S)
    u = np.asarray(jax.random.uniform(jax.random.PRNGKey(3), s.shape), np.float32)
    out = []
    for env in (coded, indexed):
        s2, event = env.transition(jnp.asarray(s), jnp.asarray(a), (jnp.asarray(u),), None)
        assert int(np.min(event)) >= 0 and int(np.max(event)) < env.n_events
        out.append((np.asarray(s2), np.asarray(env.reward(s, a, s2, event, None))))
    np.testing.assert_array_equal(out[0][0], out[1][0])
    np.testing.assert_array_equal(out[0][1].view(np.uint32), out[1][1].view(np.uint32))


@pytest.mark.parametrize("case", ["small-events", "large-events", "cliff-slippery",
                                  "taxi-rainy"])
def test_sampler_is_the_inverse_cdf_of_the_outcomes(case):
    """For uniforms at and between the float32 cumulative probabilities of every pair, the
    sampled step draws outcome ``j`` exactly when ``cdf[j-1] <= u < cdf[j]`` and pays its
    reward (exact; the select path of small tables and the gathers of large ones)."""
    env = {"small-events": _event_mdp, "large-events": lambda: _event_mdp(30)}.get(
        case, lambda: _pair(case)[1])()
    S, A = env.n_states, env.n_actions
    terminal = env.terminal_mask()
    ss, aa, uu, want_s, want_r = [], [], [], [], []
    for s in range(S):
        if terminal[s]:
            continue
        for a in range(A):
            outs = sorted((s2, r, p) for p, s2, r in env.outcomes(s, a, None))
            cdf = np.cumsum([p for _, _, p in outs]).astype(np.float32)
            cdf[-1] = 1.0
            us = np.unique(np.concatenate([[0.0], cdf[:-1], np.nextafter(cdf[:-1], 0),
                                           (np.concatenate([[0.0], cdf[:-1]]) + cdf) / 2,
                                           [np.float32(1 - 2**-24)]]).astype(np.float32))
            for u in us:
                j = int(np.sum(u >= cdf[:-1]))
                ss.append(s)
                aa.append(a)
                uu.append(u)
                want_s.append(outs[j][0])
                want_r.append(np.float32(outs[j][1]))
    s, a, u = jnp.asarray(ss, jnp.int32), jnp.asarray(aa, jnp.int32), jnp.asarray(uu)
    s2, event = env.transition(s, a, (u,), None)
    r = env.reward(s, a, s2, event, None)
    np.testing.assert_array_equal(np.asarray(s2), want_s)
    np.testing.assert_array_equal(np.asarray(r), np.asarray(want_r, np.float32))
    assert np.asarray(event).max() < env.n_events
    # The model: P sums the outcomes, R their expected rewards.
    m = env.model()
    for si, ai in {(int(x), int(y)) for x, y in zip(ss, aa, strict=True)}:
        outs = env.outcomes(si, ai, None)
        assert m.R[si, ai] == pytest.approx(sum(p * r for p, _, r in outs), abs=1e-12)


def test_per_outcome_rewards_of_the_array_form(sample_step):
    """``TabularMDP(P, R[s, a, s'])``: each draw pays the reward of its outcome (exact);
    the model's ``R[s, a]`` is the expectation."""
    rng = np.random.default_rng(5)
    S, A = 5, 3
    P = rng.dirichlet(np.ones(S), size=(S, A))
    R3 = rng.normal(size=(S, A, S))
    env = TabularMDP(P, R3, terminal=[False, False, False, False, True], start=[0.5, 0.5, 0, 0, 0])
    m = env.model()
    np.testing.assert_allclose(m.R[:4], np.einsum("sat,sat->sa", P, R3)[:4], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(m.start_probs, [0.5, 0.5, 0, 0, 0])
    s, a = np.repeat(np.arange(4), A * 50), np.tile(np.repeat(np.arange(A), 50), 4)
    s2, _, r, term = sample_step(env, None, s, a, jax.random.PRNGKey(0))
    np.testing.assert_array_equal(r, R3[s, a, s2].astype(np.float32))
    np.testing.assert_array_equal(term, s2 == 4)


def _gym_outcomes(genv, s: int, a: int) -> dict[tuple[int, np.float32], tuple[float, bool]]:
    """Gymnasium's outcomes of ``(s, a)`` keyed by (next state, float32 reward)."""
    out: dict = {}
    for p, s2, r, t in genv.P[s][a]:
        if p > 0:
            k = (int(s2), np.float32(r))
            prob, term = out.get(k, (0.0, bool(t)))
            assert term == bool(t)
            out[k] = (prob + p, bool(t))
    return out


#: Draws per pair of the frequency test.
N_OUTCOME_DRAWS = 10_000


@pytest.mark.parametrize("key", ["frozenlake-4x4", "cliff-slippery", "taxi-rainy", "cliff",
                                 "taxi"])
def test_sampled_steps_reproduce_gymnasiums_outcomes(sample_step, key):
    """Every pair an episode can use, ``N_OUTCOME_DRAWS`` draws each: every draw is one of
    Gymnasium's outcomes, next state and reward together, with Gymnasium's ``terminated``
    (exact); the outcome frequencies pass a chi-square test per pair at ``ALPHA / pairs``
    (Bonferroni) and pooled over the pairs at ``ALPHA``. Two families per stochastic
    table (FrozenLake 4x4, slippery CliffWalking, rainy Taxi): 6e-6; the others are
    deterministic (one outcome per pair, exact)."""
    genv, env = _pair(key)
    live, ends = _episode_states(genv)
    pairs = [(s, a) for s in live if not ends[s] for a in range(env.n_actions)]
    table = {pa: _gym_outcomes(genv, *pa) for pa in pairs}
    stochastic = [pa for pa in pairs if len(table[pa]) > 1]
    n = N_OUTCOME_DRAWS if stochastic else 1
    s = np.repeat([p[0] for p in pairs], n)
    a = np.repeat([p[1] for p in pairs], n)
    s2, _, r, term = sample_step(env, None, s, a, jax.random.PRNGKey(17))
    s2, r, term = (x.reshape(len(pairs), n) for x in (s2, r, term))
    total_chi2, total_df = 0.0, 0
    for i, pa in enumerate(pairs):
        outs = table[pa]
        keys = list(outs)
        counts = np.zeros(len(keys), np.int64)
        for j, (k_s2, k_r) in enumerate(keys):
            hit = (s2[i] == k_s2) & (r[i] == k_r)
            counts[j] = hit.sum()
            assert np.all(term[i][hit] == outs[(k_s2, k_r)][1]), (pa, k_s2, k_r)
        assert counts.sum() == n, f"{pa}: drew an outcome Gymnasium does not list"
        if len(keys) == 1:
            continue
        expected = n * np.array([outs[k][0] for k in keys])
        chi2 = float(np.sum((counts - expected) ** 2 / expected))
        crit = stats.chi2.isf(ALPHA / len(stochastic), len(keys) - 1)
        assert chi2 < crit, f"{pa}: chi2 {chi2:.1f} >= {crit:.1f}, counts {counts}, {expected}"
        total_chi2 += chi2
        total_df += len(keys) - 1
    if total_df:
        assert total_chi2 < stats.chi2.isf(ALPHA, total_df), (total_chi2, total_df)
    if key in ("cliff-slippery", "taxi-rainy", "frozenlake-4x4"):
        assert stochastic
    if key == "cliff-slippery":  # the start's two outcomes into itself keep their rewards
        assert {(36, np.float32(-100.0)), (36, np.float32(-1.0))} <= set(table[(36, 1)])


# --------------------------------------------------------------------------------------
# Random starts.
# --------------------------------------------------------------------------------------


def test_initial_state_is_the_inverse_cdf_of_the_start_distribution():
    """At and between the float32 cumulative start probabilities, exactly (Taxi's 300
    starts use the search path, the small MDP the comparison chain)."""
    for env in (_pair("taxi")[1], _event_mdp()):
        probs = env.start_distribution()
        support = np.flatnonzero(probs > 0)
        cdf = np.cumsum(probs[support]).astype(np.float32)
        cdf[-1] = 1.0
        u = np.unique(np.concatenate([[0.0], cdf[:-1], np.nextafter(cdf[:-1], 0),
                                      [np.float32(1 - 2**-24)]]).astype(np.float32))
        got = np.asarray(env.initial_state((jnp.asarray(u),), None))
        np.testing.assert_array_equal(got, support[np.sum(u[:, None] >= cdf[None, :-1], 1)])


N_RESETS = 300_000
N_GYM_RESETS = 15_000


def test_reset_draws_taxis_start_distribution():
    """``reset`` (jax keys) and ``to_gymnasium(...).reset()`` (``np_random``) draw Taxi's
    300 start states with Gymnasium's ``initial_state_distrib``: never outside it (exact)
    and a chi-square over the 300 states at ALPHA each (2e-6)."""
    genv, env = _pair("taxi")
    probs = genv.initial_state_distrib
    keys = jax.random.split(jax.random.PRNGKey(8), N_RESETS)
    obs, state = jax.jit(jax.vmap(env.reset))(keys)
    np.testing.assert_array_equal(np.asarray(obs), np.asarray(state.s))
    bridge = to_gymnasium(env)
    bridge.reset(seed=8)
    gym_obs = [bridge.reset()[0] for _ in range(N_GYM_RESETS)]
    for draws in (np.asarray(obs), np.asarray(gym_obs)):
        counts = np.bincount(draws, minlength=env.n_states)
        assert counts[probs == 0].sum() == 0
        expected = draws.size * probs[probs > 0]
        chi2 = np.sum((counts[probs > 0] - expected) ** 2 / expected)
        assert chi2 < stats.chi2.isf(ALPHA, np.count_nonzero(probs) - 1), chi2


def _start_revealing_mdp(probs) -> TabularMDP:
    """One step to the terminal state 4 from each start 0..3; action ``s % 2`` pays
    ``10 s + 1``, the other ``10 s``: a return names its episode's start and action."""
    P = np.zeros((5, 2, 5))
    P[:, :, 4] = 1.0
    R = 10.0 * np.arange(5)[:, None] + (np.arange(2)[None, :] == np.arange(5)[:, None] % 2)
    R[4] = 0.0
    return TabularMDP(P, R, terminal=[False] * 4 + [True], start=list(probs) + [0.0])


START_PROBS = (0.1, 0.2, 0.3, 0.4)


def test_random_starts_in_both_training_loops():
    """Every learner of both loops starts its episodes at states drawn from the start
    distribution, from the same stream: on an MDP whose one-step episodes reveal their
    start, all eight learners give bitwise the same returns (episode ``e`` of a lane starts
    at global step ``e`` in both loops), and each episode's first action is greedy in the
    drawn start's Q-row (``q_init`` favours action ``s % 2``; exact). The starts' frequencies
    pass a chi-square test at ALPHA (1e-6)."""
    env = _start_revealing_mdp(START_PROBS)
    q_init = np.zeros((5, 2))
    q_init[np.arange(4), np.arange(4) % 2] = 1000.0
    common = dict(n_seeds=64, n_episodes=500, max_steps=5, gamma=0.9, alpha=0.5, epsilon=0.0,
                  q_init=q_init, seed=4, progress=False)
    runs = {}
    for algo, kw in [("q_learning", {}), ("sarsa", {}), ("expected_sarsa", {}),
                     ("double_q_learning", {}), ("dyna_q", {"planning_steps": 2}),
                     ("mc_control", {"alpha": 0.001}), ("reinforce", {"alpha": 0.001}),
                     ("actor_critic", {"alpha": 0.001})]:
        r = jaxgrid.train(env, algo=algo, **{**common, **kw})
        np.testing.assert_array_equal(r.lengths, 1)
        runs[algo] = r
    first = runs["q_learning"].returns
    for algo, r in runs.items():
        np.testing.assert_array_equal(r.returns, first, err_msg=algo)
    assert np.all((first - 1) % 10 == 0), "an episode's first action was not greedy at its start"
    starts = ((first - 1) // 10).astype(int)
    for algo, r in runs.items():  # distinct starts seen, and the terminal state
        want = [len(np.unique(row)) + 1 for row in starts]
        np.testing.assert_array_equal(r.states_visited, want, err_msg=algo)
    assert not np.array_equal(starts[0], starts[1])
    counts = np.bincount(starts.ravel(), minlength=4)
    expected = starts.size * np.asarray(START_PROBS)
    chi2 = np.sum((counts - expected) ** 2 / expected)
    assert chi2 < stats.chi2.isf(ALPHA, 3), (counts, expected)
    # A seed alone is bitwise that seed of the batch.
    alone = jaxgrid.train(env, algo="q_learning", **{**common, "n_seeds": 1, "first_seed": 9})
    np.testing.assert_array_equal(alone.returns[0], first[9])


def test_fixed_starts_draw_nothing():
    """A one-hot start is the fixed start: no start uniforms, the same key and the same
    numbers as the index form."""
    env = _start_revealing_mdp((0.0, 0.0, 1.0, 0.0))
    assert env.n_start_uniforms == 0 and env.start_state == 2
    P, R = env.P, env.R
    same = TabularMDP(P, R, terminal=env.terminal, start=2)
    assert env == same and env.structure_key() == same.structure_key()
    r = jaxgrid.train(env, n_seeds=3, n_episodes=4, max_steps=3, progress=False)
    np.testing.assert_array_equal(r.lengths, 1)
    assert set(np.unique(r.returns)) <= {20.0, 21.0}  # every episode starts in state 2


#: Q-learning on Taxi (see tests/README.md and tests/calibrate.py).
TAXI_SETTINGS = dict(alpha=1.0, gamma=0.99, epsilon=0.8, n_episodes=1500, max_steps=200)
TAXI_SEEDS = 128
#: Fraction of seeds whose greedy policy's value from the start distribution must be
#: within 1% of V*; the measured per-seed rate is 1.0 (tests/calibrate.py).
TAXI_WITHIN_1PCT = 0.9


def taxi_value_gaps(env, q: np.ndarray, gamma: float) -> np.ndarray:
    """``(V* - V^pi) / |V*|`` from the start distribution of the greedy policy of each
    Q-table ``q [..., S, A]`` (exact policy evaluation on the model, float64)."""
    m = env.model()
    policies = np.argmax(q.reshape(-1, env.n_states, env.n_actions), axis=-1)
    unique, inverse = np.unique(policies, axis=0, return_inverse=True)
    with jax.enable_x64(True):
        V_star, _, _ = solvers.value_iteration(m.P, m.R, m.terminal, gamma, tol=1e-12)
        V_pi = solvers.policy_evaluation(m.P, m.R, m.terminal,
                                         np.eye(env.n_actions)[unique], gamma)
    v_star = m.start_value(np.asarray(V_star))
    v_pi = m.start_value(np.asarray(V_pi))[inverse.reshape(-1)]
    return (v_star - v_pi) / abs(v_star)


def test_q_learning_learns_taxi():
    """Q-learning through ``jaxgrid.train`` on ``from_gymnasium(Taxi)``: after 1500
    episodes (alpha 1, epsilon 0.8, gamma 0.99, at most 200 steps), the greedy policy's
    exact value from Taxi's start distribution is within 1% of V* for at least 90% of 128
    seeds. The per-seed rate, measured on 4000 other seeds by tests/calibrate.py, is 1.0."""
    env = _pair("taxi")[1]
    r = jaxgrid.train(env, n_seeds=TAXI_SEEDS, seed=21, progress=False, **TAXI_SETTINGS)
    gaps = taxi_value_gaps(env, r.q, TAXI_SETTINGS["gamma"])
    assert np.all(gaps >= -1e-9)  # nothing beats V*
    assert np.mean(gaps <= 0.01) >= TAXI_WITHIN_1PCT, np.sort(gaps)[-20:]


# --------------------------------------------------------------------------------------
# to_gymnasium.
# --------------------------------------------------------------------------------------

BRIDGED = {
    "simple": lambda: jaxgrid.SimpleGridWorld(),
    "windy": lambda: jaxgrid.WindyGridWorld(),
    "stochastic": lambda: jaxgrid.StochasticGridWorld(),
    "frozenlake": lambda: jaxgrid.FrozenLake(),
    "cliffwalking": lambda: jaxgrid.CliffWalking(is_slippery=True),
    "taxi": lambda: _pair("taxi")[1],
}


@pytest.mark.parametrize("name", list(BRIDGED))
def test_to_gymnasium_passes_check_env(name):
    """Gymnasium's checker, with every warning an error except the one it gives every
    environment not made by ``gym.make`` (no spec to remake other render modes from)."""
    genv = to_gymnasium(BRIDGED[name](), max_steps=50, render_mode="ansi")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(genv)
    messages = [str(w.message) for w in caught if "not having a spec" not in str(w.message)]
    assert not messages, messages
    assert isinstance(genv, gym.Env)
    assert genv.observation_space == gym.spaces.Discrete(genv.env.n_states)
    assert genv.action_space == gym.spaces.Discrete(genv.env.n_actions)


#: (environment, params) whose first step the frequency test samples through the bridge.
BRIDGE_DYNAMICS = [
    (jaxgrid.StochasticGridWorld(), {"p_success": 0.5}),
    (jaxgrid.FrozenLake(), {"success_rate": 0.5}),
    (jaxgrid.CliffWalking(is_slippery=True), {}),
]
N_BRIDGE_STEPS = 2000


def test_to_gymnasium_dynamics_equal_the_model():
    """From the start state, every action, ``N_BRIDGE_STEPS`` seeded reset-and-step draws
    through the bridge: ``terminated`` is the model's terminal flag and ``truncated`` is
    False (exact); next-state frequencies pass a chi-square test and the mean reward a z
    test against the model, Bonferroni over the 12 pairs: two families at ALPHA (2e-6)."""
    n_pairs = sum(env.n_actions for env, _ in BRIDGE_DYNAMICS)
    z_max = stats.norm.isf(ALPHA / (2 * n_pairs))
    for env, kw in BRIDGE_DYNAMICS:
        params = env.make_params(**kw)
        m = env.model(params)
        genv = to_gymnasium(env, params=kw)
        genv.reset(seed=3)
        s0 = env.start_state
        for a in range(env.n_actions):
            s2, r = np.zeros(N_BRIDGE_STEPS, int), np.zeros(N_BRIDGE_STEPS)
            for i in range(N_BRIDGE_STEPS):
                obs, _ = genv.reset()
                assert obs == s0
                s2[i], r[i], term, trunc, info = genv.step(a)
                assert term == bool(m.terminal[s2[i]]) and trunc is False and info == {}
            counts = np.bincount(s2, minlength=env.n_states)
            row = m.P[s0, a]
            assert counts[row == 0].sum() == 0
            sup = row > 0
            if sup.sum() > 1:
                expected = N_BRIDGE_STEPS * row[sup]
                chi2 = np.sum((counts[sup] - expected) ** 2 / expected)
                assert chi2 < stats.chi2.isf(ALPHA / n_pairs, sup.sum() - 1), (env, a, chi2)
            if r.std() > 0:
                z = (r.mean() - m.R[s0, a]) / (r.std(ddof=1) / np.sqrt(N_BRIDGE_STEPS))
                assert abs(z) < z_max, (env, a, z)
            else:
                assert r[0] == pytest.approx(m.R[s0, a], abs=1e-6)


def test_to_gymnasium_truncates_renders_and_reproduces_seeds():
    genv = to_gymnasium("simple", max_steps=3, render_mode="ansi")
    obs, info = genv.reset(seed=0)
    assert (obs, info) == (0, {})
    assert genv.render() == "xooo\noooo\noooo\noooT\n"
    flags = [genv.step(3)[2:4] for _ in range(4)]  # left at the left edge: never terminates
    assert flags == [(False, False), (False, False), (False, True), (False, True)]
    genv.step(1)
    assert genv.render() == "  (>)\nSxoo\noooo\noooo\noooT\n"
    genv.reset()
    assert genv.step(3)[3] is False  # reset restarts the count
    # FrozenLake draws its map; non-grid environments their state.
    lake = to_gymnasium("frozenlake", render_mode="ansi")
    lake.reset(seed=1)
    assert lake.render() == "xFFF\nFHFH\nFFFH\nHFFG\n"
    mdp = to_gymnasium(jaxgrid.ExplicitMDP(), render_mode="ansi")
    mdp.reset(seed=0)
    assert mdp.render() == "state 0 of 3\n"
    quiet = to_gymnasium("simple")
    quiet.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode='ansi'"):
        assert quiet.render() is None
    # The same seed gives the same episode.
    runs = []
    for _ in range(2):
        genv = to_gymnasium(jaxgrid.StochasticGridWorld(), params={"p_success": 0.3})
        obs, _ = genv.reset(seed=42)
        path = [obs]
        for a in (1, 2, 1, 2, 1, 2, 1, 2):
            path.append(genv.step(a)[0])
        runs.append(path)
    assert runs[0] == runs[1] and len(set(runs[0])) > 1
    with pytest.raises(gym.error.ResetNeeded):
        to_gymnasium("simple").step(0)
    with pytest.raises(ValueError, match="action must be in Discrete"):
        g = to_gymnasium("simple")
        g.reset(seed=0)
        g.step(4)


def test_to_gymnasium_needs_gymnasium(monkeypatch):
    monkeypatch.setitem(sys.modules, "gymnasium", None)
    with pytest.raises(ImportError, match="pip install gymnasium"):
        to_gymnasium("simple")


@pytest.mark.parametrize(("kw", "exc", "fragment"), [
    ({"max_steps": 0}, ValueError, "max_steps must be a positive integer, got 0"),
    ({"max_steps": 2.5}, TypeError, "max_steps must be an integer, got 2.5"),
    ({"render_mode": "human"}, ValueError, "render_mode must be None or 'ansi', got 'human'"),
    ({"params": {"p_succes": 0.5}}, ValueError, "did you mean 'p_success'"),
    ({"params": {"p_success": 1.5}}, ValueError, "p_success must be in [0, 1], got 1.5"),
    ({"params": 0.5}, TypeError, "params must be a StochasticParams"),
])
def test_to_gymnasium_validates_its_arguments(kw, exc, fragment):
    with pytest.raises(exc) as info:
        to_gymnasium("stochastic", **kw)
    assert fragment in str(info.value), str(info.value)


def test_gymnax_style_spaces():
    env = jaxgrid.CliffWalking()
    space = env.action_space(env.default_params())
    assert space == Discrete(4) and env.observation_space() == Discrete(48)
    assert repr(space) == "Discrete(4)" and space.shape == ()
    draws = jax.vmap(space.sample)(jax.random.split(jax.random.PRNGKey(0), 4000))
    assert draws.dtype == jnp.int32 and set(np.asarray(draws).tolist()) == {0, 1, 2, 3}
    assert bool(space.contains(3)) and bool(space.contains(np.int64(0)))
    assert bool(space.contains(2.0))
    for x in (4, -1, 1.5, np.array([1, 2])):
        assert not bool(space.contains(x)), x
    assert bool(jax.jit(space.contains)(jnp.int32(2)))
    with pytest.raises(ValueError, match="n must be a positive integer"):
        Discrete(0)


# --------------------------------------------------------------------------------------
# Validation: bad input fails before anything compiles.
# --------------------------------------------------------------------------------------

P2 = np.array([[[0.0, 1.0]], [[0.0, 1.0]]])  # 2 states, 1 action, both go to state 1
R2 = np.zeros((2, 1))


class _Table:
    """A stand-in for a Gymnasium toy-text environment."""

    def __init__(self, P, isd=(1.0, 0.0, 0.0), **extra):
        self.P = P
        if isd is not None:
            self.initial_state_distrib = np.asarray(isd)
        self.__dict__.update(extra)


def _chain():
    """0 -> 1; from 1, the terminal state 2 (reward 1) or stay; 2 absorbing."""
    return {0: {0: [(1.0, 1, 0.0, False)]},
            1: {0: [(0.5, 2, 1.0, True), (0.5, 1, 0.0, False)]},
            2: {0: [(1.0, 2, 0.0, True)]}}


def _ends_in_a_start():
    return {0: {0: [(1.0, 1, 0.0, True)]}, 1: {0: [(1.0, 2, 0.0, True)]},
            2: {0: [(1.0, 2, 0.0, True)]}}


BAD = [
    # TabularMDP: rewards, terminal flags, start distributions, glyphs
    (lambda: TabularMDP(P2, np.zeros((2, 1, 3))), ValueError,
     "R must have shape [S, A] = (2, 1) (expected rewards) or [S, A, S] = (2, 1, 2)"),
    (lambda: TabularMDP(P2, np.array([[[0, 0]], [[0, np.inf]]])), ValueError,
     "R must be finite, got R[1, 0, 1] = inf"),
    (lambda: TabularMDP(P2, R2, terminal=[0, 2]), ValueError,
     "terminal must hold booleans (or 0/1), got terminal[1] = 2"),
    (lambda: TabularMDP(P2, R2, terminal=["a", "b"]), TypeError, "terminal must hold booleans"),
    (lambda: TabularMDP(P2, R2, start=[0.5, 0.25, 0.25]), ValueError,
     "start must be a state index or a probability vector of shape [S] = (2,), got shape (3,)"),
    (lambda: TabularMDP(P2, R2, start=[1.5, -0.5]), ValueError,
     "start probabilities must be non-negative, got start[1] = -0.5"),
    (lambda: TabularMDP(P2, R2, start=[0.5, 0.4]), ValueError,
     "start probabilities must sum to 1, got sum 0.9"),
    (lambda: TabularMDP(P2, R2, start=[np.nan, 1.0]), ValueError,
     "start probabilities must be finite, got start[0] = nan"),
    (lambda: TabularMDP(P2, R2, terminal=[False, True], start=[0.5, 0.5]), ValueError,
     "start gives probability 0.5 to terminal state 1; episodes starting there would be empty"),
    (lambda: TabularMDP(P2, R2, start=1.5), TypeError, "start must be an integer, got 1.5"),
    (lambda: TabularMDP(P2, R2, start=[[1.0, 0.0]]), ValueError, "start must be a state index"),
    (lambda: TabularMDP(P2, R2, action_glyphs=("a", "b")), ValueError,
     "action_glyphs must have one glyph per action (1), got ('a', 'b')"),
    # TabularMDP.from_outcomes
    (lambda: TabularMDP.from_outcomes([[[(0.5, 0, 0.0)]]]), ValueError,
     "the probabilities of outcomes[0][0] must sum to 1, got sum 0.5"),
    (lambda: TabularMDP.from_outcomes([[[(1.0, 3, 0.0)]]]), ValueError,
     "outcomes[0][0][0] next state must be an integer in [0, 0], got 3"),
    (lambda: TabularMDP.from_outcomes([[[(1.0, 0, np.inf)]]]), ValueError,
     "outcomes[0][0][0] reward must be a finite number, got inf"),
    (lambda: TabularMDP.from_outcomes([[[(0.2, 0, float(k)) for k in range(5)]]]), ValueError,
     "outcomes[0][0] gives next state 0 more than 4 different rewards"),
    (lambda: TabularMDP.from_outcomes([[[(1.0, 0, 0.0)]], [[(1.0, 0, 0.0)], []]]), ValueError,
     "every state must list the same actions: outcomes[0] has 1, outcomes[1] has 2"),
    (lambda: TabularMDP.from_outcomes("table"), TypeError, "outcomes must be a list"),
    # from_gymnasium
    (lambda: from_gymnasium(object()), TypeError,
     "from_gymnasium needs an environment with a transition table env.unwrapped.P"),
    (lambda: from_gymnasium(_Table(_ends_in_a_start(), isd=(0.5, 0.5, 0.0))), ValueError,
     "start state 1 is entered with terminated=True (from s=0, a=0)"),
    (lambda: from_gymnasium(_Table({**_chain(), 0: {0: [(0.5, 1, 0.0, False),
                                                        (0.5, 2, 0.0, False)]}})), ValueError,
     "state 2 is entered with terminated=True (from s=1, a=0) and with terminated=False "
     "(from s=0, a=0)"),
    (lambda: from_gymnasium(_Table(_chain(), isd=None)), ValueError,
     "needs the start state of _Table: an initial_state_distrib array"),
    (lambda: from_gymnasium(_Table(_chain(), isd=(0.5, 0.0, 0.0))), ValueError,
     "_Table.initial_state_distrib must sum to 1, got sum 0.5"),
    (lambda: from_gymnasium(_Table(_chain(), isd=None, start_state_index=7)), ValueError,
     "_Table.start_state_index must be a state in [0, 2], got 7"),
    (lambda: from_gymnasium(_Table({**_chain(), 1: {0: [(0.5, 2, 1.0, True)]}})), ValueError,
     "the probabilities of _Table.P[1][0] must sum to 1, got sum 0.5"),
    (lambda: from_gymnasium(_Table({**_chain(), 1: {0: [(1.0, 5, 1.0, True)]}})), ValueError,
     "_Table.P[1][0][0]: the next state must be an integer in [0, 2], got 5"),
    (lambda: from_gymnasium(_Table({**_chain(), 1: {0: [(1.0, 2, 1.0)]}})), ValueError,
     "_Table.P[1][0][0] must be (prob, next_state, reward, terminated)"),
    (lambda: from_gymnasium(_Table({0: _chain()[0], 2: _chain()[2]})), ValueError,
     "_Table.P must have the states 0..1 as keys, got 2 keys ([0, 2])"),
    (lambda: from_gymnasium(_Table(7)), TypeError, "_Table.P must be a dict s -> a -> list"),
    (lambda: from_gymnasium(_Table(_chain(), fickle_passenger=True)), ValueError,
     "fickle_passenger=True changes the destination inside step()"),
    (lambda: from_gymnasium(gym.make(TAXI, fickle_passenger=True)), ValueError,
     f"{TAXI}, fickle_passenger=True: fickle_passenger=True changes the destination"),
]


@pytest.mark.parametrize(("fn", "exc", "fragment"), BAD, ids=[b[2][:40] for b in BAD])
def test_bad_input_is_rejected_before_compiling(fn, exc, fragment):
    compiled = len(lanes._COMPILED)
    with pytest.raises(exc) as info:
        fn()
    assert fragment in str(info.value), str(info.value)
    assert len(lanes._COMPILED) == compiled


def test_a_consistent_table_converts():
    """The stand-in table of the validation cases, when consistent: state 2 is terminal
    (entered only by terminating transitions), rewards per outcome, the fixed start."""
    env = from_gymnasium(_Table(_chain()))
    assert repr(env) == "from_gymnasium(_Table)"
    m = env.model()
    np.testing.assert_array_equal(m.terminal, [False, False, True])
    assert m.start == 0 and env.start_state == 0 and env.n_start_uniforms == 0
    np.testing.assert_allclose(m.R, [[0.0], [0.5], [0.0]])
    # The start as start_state_index, as CliffWalking has it
    alt = from_gymnasium(_Table(_chain(), isd=None, start_state_index=np.int64(0)))
    assert alt == env


def test_tabular_model_start_forms():
    P = np.zeros((3, 1, 3))
    P[:, 0, 2] = 1.0
    m = TabularModel(P=P, R=np.zeros((3, 1)), terminal=np.array([False, False, True]), start=1)
    assert m.fixed_start and m.start == 1
    np.testing.assert_array_equal(m.start_probs, [0, 1, 0])
    V = np.array([[1.0, 2.0, 0.0], [3.0, 4.0, 0.0]])
    np.testing.assert_array_equal(m.start_value(V), [2.0, 4.0])
    d = TabularModel(P=P, R=np.zeros((3, 1)), terminal=m.terminal, start_probs=[0.25, 0.75, 0])
    assert not d.fixed_start
    np.testing.assert_allclose(d.start_value(V), [1.75, 3.75])
    with pytest.raises(ValueError, match="use model.start_probs"):
        _ = d.start
    with pytest.raises(TypeError, match="exactly one of start= and start_probs="):
        TabularModel(P=P, R=np.zeros((3, 1)), terminal=m.terminal)


def test_reset_uses_the_start_uniforms():
    env = _event_mdp()
    obs, state = env.reset(jax.random.PRNGKey(3))
    u = uniform24(jax.random.bits(jax.random.split(jax.random.PRNGKey(3), 1)[0],
                                  dtype=jnp.uint32))
    assert int(obs) == int(env.initial_state((u,), None)) == int(state.s)
    fixed = jaxgrid.SimpleGridWorld()
    assert fixed.n_start_uniforms == 0 and int(fixed.initial_state((), None)) == 0
    np.testing.assert_array_equal(fixed.start_distribution(), np.eye(16)[0])
