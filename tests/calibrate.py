"""Measure the per-seed rates behind the suite's statistical thresholds (not a test).

The "at least a fraction f of n seeds" checks of the suite fail falsely with probability
``P(Binomial(n, p) < ceil(f n))``, where ``p`` is the per-seed success rate of a correct
implementation; the agreement checks' power checks fail falsely with probability about
``Phi(Z_MAX - z)``, where ``z`` is the expected statistic of the changed setting. This script
measures ``p`` (and ``z``) on many more seeds, and on seeds other than the tests', and
prints the false-failure rates that tests/README.md lists. Run it after changing a
learner, an environment or a threshold:

    python -m tests.calibrate            # a few minutes on 2 cores
    python -m tests.calibrate taxi       # one part: core (test_core, test_landscape), taxi
                                         # or reference (test_reference)
"""

from __future__ import annotations

import math
import sys

import numpy as np
from scipy import stats

import jaxgrid
from tests import budget

N = 4000  # seeds per measured rate
SEED = 1234  # not a seed any test uses


def binom_rate(p_hat: float, n_meas: int, n_test: int, need: float) -> tuple[float, float]:
    """(rate at the measured p, rate at the lower end of p's 99.9% Clopper-Pearson bound)."""
    k = math.ceil(need * n_test - 1e-9)  # the test passes with >= k successes
    lo = stats.beta.ppf(0.0005, p_hat * n_meas, n_meas - p_hat * n_meas + 1) if p_hat > 0 else 0
    return float(stats.binom.cdf(k - 1, n_test, p_hat)), float(stats.binom.cdf(k - 1, n_test, lo))


def greedy_path(env, q: np.ndarray, limit: int = 200) -> np.ndarray:
    m = env.model()
    out = []
    for table in q.reshape(-1, env.n_states, env.n_actions):
        s, n = env.start_state, 0
        while not m.terminal[s] and n < limit:
            s, n = int(np.argmax(m.P[s, int(np.argmax(table[s]))])), n + 1
        out.append(n if m.terminal[s] else -1)
    return np.asarray(out)


def report(name: str, ok: np.ndarray, n_test: int, need: float) -> None:
    p = float(np.mean(ok))
    at_p, at_lo = binom_rate(p, ok.size, n_test, need)
    print(f"{name}: p={p:.4f} over {ok.size} seeds; needs >= {need} of {n_test}: "
          f"false-failure {at_p:.2g} (at the 99.9% lower bound of p: {at_lo:.2g})", flush=True)


def power(name: str, base: dict, changed: dict, n_ours: int, n_ref: int) -> None:
    """Expected |z| per summary of the agreement check against a changed setting; the power
    check (some |z| > Z_MAX) fails falsely at most as often as for its largest z."""
    zs = {}
    for key in base:
        b, c = base[key], changed[key]
        if b.var() == 0:
            continue
        se = math.sqrt(c.var(ddof=1) / n_ours + b.var(ddof=1) / n_ref)
        zs[key] = abs(c.mean() - b.mean()) / se
    key = max(zs, key=zs.get)
    print(f"{name}: expected |z| {', '.join(f'{k} {z:.1f}' for k, z in zs.items())}; "
          f"power check false failure <= {stats.norm.cdf(budget.Z_MAX - zs[key]):.2g}",
          flush=True)


def taxi() -> None:
    """tests/test_gymnasium.py::test_q_learning_learns_taxi (needs Gymnasium)."""
    import gymnasium

    from tests import test_gymnasium as tg

    env = jaxgrid.envs.from_gymnasium(gymnasium.make(tg.TAXI))
    r = jaxgrid.train(env, n_seeds=N, seed=SEED, progress=False, **tg.TAXI_SETTINGS)
    gaps = tg.taxi_value_gaps(env, r.q, tg.TAXI_SETTINGS["gamma"])
    print(f"taxi greedy value gaps: median {np.median(gaps):.2g}, max {gaps.max():.2g}",
          flush=True)
    report("taxi Q-learning within 1% of V*", gaps <= 0.01, tg.TAXI_SEEDS, tg.TAXI_WITHIN_1PCT)


def reference() -> None:
    """tests/test_reference.py::test_q_learning_greedy_gap_is_zero_and_online_gap_positive."""
    from jaxgrid.report.reference import exact_reference
    from tests import test_reference as tr

    r = jaxgrid.train("simple", n_seeds=N, seed=SEED, progress=False, **tr.QL_SETTINGS)
    ref = exact_reference(r)
    online = ref.online_gap(r, last=100)
    print(f"reference online gaps: min {online.min():.3g}, mean {online.mean():.3g}", flush=True)
    report("reference Q-learning greedy gap 0", np.abs(ref.greedy_gap()) < 1e-12, tr.QL_SEEDS,
           tr.QL_GREEDY_OPTIMAL)


PARTS = ("core", "taxi", "reference")


def main(parts: list[str] | None = None) -> None:
    parts = parts or list(PARTS)
    unknown = set(parts) - set(PARTS)
    if unknown:
        raise SystemExit(f"unknown part(s) {sorted(unknown)}; known: {', '.join(PARTS)}")
    if "core" in parts:
        core()
    if "taxi" in parts:
        taxi()
    if "reference" in parts:
        reference()


def core() -> None:
    """tests/test_core.py and tests/learners/test_landscape.py."""
    from tests import test_core
    from tests.learners import test_landscape

    simple = jaxgrid.make("simple")
    # tests/test_core.py
    r = jaxgrid.train(simple, alpha=0.1, gamma=0.99, epsilon=0.2, n_episodes=1000,
                      max_steps=100, n_seeds=N, seed=SEED)
    report("core 4x4 greedy optimal", greedy_path(simple, r.q) == 6, 256, test_core.OPTIMAL_4X4)
    m = simple.model()
    v_star = float(np.asarray(jaxgrid.solvers.value_iteration(m.P, m.R, m.terminal, 0.99)[0])[0])
    start_max = r.q[:, 0].max(-1)
    sd256 = start_max.std(ddof=1) / 16
    gap = abs(start_max.mean() - v_star)
    print(f"core max Q(start): mean {start_max.mean():.5f} vs V* {v_star:.5f}; a 256-seed mean "
          f"has sd {sd256:.2g}; |mean - V*| < 0.01 fails falsely with "
          f"{stats.norm.sf((0.01 - gap) / sd256):.2g}", flush=True)
    windy = jaxgrid.make("windy")
    r = jaxgrid.train(windy, alpha=0.5, gamma=1.0, epsilon=0.1, n_episodes=500,
                      max_steps=10_000, n_seeds=N, seed=SEED)
    report("core windy 15 steps", greedy_path(windy, r.q) == 15, 128, test_core.OPTIMAL_WINDY)
    for algo in ("sarsa", "expected_sarsa", "double_q_learning"):
        r = jaxgrid.train(simple, algo=algo, alpha=0.2, gamma=0.99, epsilon=0.1, n_episodes=600,
                          max_steps=100, n_seeds=N, seed=SEED)
        report(f"core {algo} greedy optimal", greedy_path(simple, r.q) == 6, 128,
               test_core.OPTIMAL_TD)
    # tests/learners/test_landscape.py: greedy optimal on the 4x4 grid
    learners = test_landscape.LEARNERS
    for algo, kw in learners:
        r = jaxgrid.train(simple, algo=algo, n_seeds=N, n_episodes=300, seed=SEED, **kw)
        report(f"landscape {algo} greedy optimal", greedy_path(simple, r.q, 30) == 6, 100,
               test_landscape.OPTIMAL_FRACTION[algo])
    # tests/learners/test_landscape.py: stochastic and windy grids, greedy gap
    STOCHASTIC_MIN, _greedy_gap = test_landscape.STOCHASTIC_MIN, test_landscape._greedy_gap

    stoch = jaxgrid.make("stochastic")
    params = stoch.make_params(p_success=0.8)
    for algo, kw in learners:
        r = jaxgrid.train(stoch, algo=algo, env_params={"p_success": 0.8}, n_seeds=N,
                          n_episodes=300, seed=SEED, **kw)
        gap = _greedy_gap(stoch, params, r.greedy_policy(), 100)
        report(f"landscape stochastic {algo}", gap <= 0.05, 200, STOCHASTIC_MIN[algo])
    for algo, kw, tol in (("dyna_q", {"alpha": 0.5, "planning_steps": 5}, 1e-6),
                          ("actor_critic", {"alpha": 0.5, "alpha_critic": 0.5}, 0.05)):
        need = test_landscape.WINDY_MIN[algo]
        r = jaxgrid.train(windy, algo=algo, n_seeds=N, n_episodes=150, max_steps=200,
                          seed=SEED, **kw)
        gap = _greedy_gap(windy, None, r.greedy_policy(), 200)
        report(f"landscape windy {algo}", gap <= tol, 200, need)
    # tests/learners/test_landscape.py::test_dyna_planning_is_more_sample_efficient on fresh seeds
    opt = 0.95
    for seed in (SEED, SEED + 1, SEED + 2):
        r = jaxgrid.train("simple", algo="dyna_q", n_seeds=120, n_episodes=60,
                          planning_steps=[0, 10], seed=seed)
        e = jaxgrid.stats.episodes_to_threshold(r.returns, 0.95 * opt, window=5)
        e = np.where(e < 0, 60, e)
        p = jaxgrid.stats.mann_whitney(e[1], e[0], alternative="less").pvalue
        print(f"landscape Dyna-Q(10) vs (0), seed {seed}: medians {np.median(e[1])} vs "
              f"{np.median(e[0])}, Mann-Whitney p = {p:.2g} (the test needs < 1e-6)", flush=True)
    # Power of the agreement checks against their changed settings
    # (tests/learners/test_landscape.py)
    for algo, (_, kw, n_ref, changed) in test_landscape.AGREEMENT.items():
        _curve_metrics = test_landscape._curve_metrics
        common = dict(algo=algo, gamma=0.99, epsilon=0.1, n_episodes=test_landscape.REF_EPISODES,
                      max_steps=100, n_seeds=N, seed=SEED)
        base = _curve_metrics(jaxgrid.train("simple", **{**common, **kw}).lengths)
        other = _curve_metrics(jaxgrid.train("simple", **{**common, **kw, **changed}).lengths)
        power(f"landscape power {algo} {changed}", base, other, 20 * n_ref, n_ref)
    # ... and of tests/test_core.py's, against the sequential reference's own spread
    N_REF_SEEDS, _metrics = test_core.N_REF_SEEDS, test_core._metrics
    common = dict(alpha=0.1, gamma=0.99, epsilon=0.2, n_episodes=test_core.REF_EPISODES,
                  max_steps=100, n_seeds=N, seed=SEED)
    base = _metrics(jaxgrid.train("simple", **common))
    base.pop("explore")
    for changed in (dict(tie_break="random"), dict(epsilon=0.15)):
        other = _metrics(jaxgrid.train("simple", **{**common, **changed}))
        other.pop("explore")
        power(f"core power {changed}", base, other, 10 * N_REF_SEEDS, N_REF_SEEDS)



if __name__ == "__main__":
    main(sys.argv[1:])
