"""Speed of jaxgrid.planning against a Numba loop of the same algorithm, same process.

Dyna-Q+ on the blocking maze (Figure 8.4: 3000 time steps, the wall moves after step 1000,
n = 10, alpha = 1.0, epsilon = 0.1, gamma = 0.95, kappa = 1e-4, the footnote's untried
actions), 10^4 runs by default. The Numba loop is as tight as the baselines of
``experiments/_native.py``: ``prange`` over runs, float32 values, one splitmix64 stream
per run, the same tables (:meth:`jaxgrid.planning.World.tables`), random tie-breaking and
planning draws as jaxgrid's (:mod:`jaxgrid.planning.dyna`). It draws other random
numbers, so the two agree statistically (Welch's t on the cumulative reward after 1000
and 3000 steps), not bitwise. Both sides return what a user reads: the cumulative reward
of every run at the recorded steps.

    python experiments/benchmark_planning.py                 # 10^4 runs
    python experiments/benchmark_planning.py --runs 2000
    python experiments/benchmark_planning.py --n 0,10    # the cost of a planning update

Prints the CPU, the steps/s of each (time steps of all runs per second, after
compilation), their ratio, jaxgrid's compile time and the agreement.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np
from numba import njit, prange

from jaxgrid import planning, stats
from jaxgrid.host import cpu_info

STEPS, SWITCH, N, ALPHA, EPSILON, GAMMA, KAPPA = 3000, 1000, 10, 1.0, 0.1, 0.95, 1e-4
RECORD = 1000

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_INV_2_24 = np.float32(2.0**-24)


@njit(inline="always")
def _next(state):
    state = state + _GOLDEN
    z = (state ^ (state >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    return state, z ^ (z >> np.uint64(31))


@njit(inline="always")
def _u(z, shift):
    """A float32 uniform in [0, 1) from 24 bits of ``z`` starting at ``shift``."""
    return np.float32((z >> np.uint64(shift)) & np.uint64(0xFFFFFF)) * _INV_2_24


@njit(parallel=True)
def dyna_q_plus_native(nxt, rew, goal, switch, start, n_steps, n, alpha, gamma, epsilon,
                       kappa, record, key, out):
    """Dyna-Q+ for ``out.shape[0]`` runs, ``prange`` over runs; ``out[i, j]`` the
    cumulative reward after ``(j + 1) * record`` steps."""
    n_runs = out.shape[0]
    n_states, n_actions = nxt.shape[1], nxt.shape[2]
    for i in prange(n_runs):
        _, rng = _next(key + np.uint64(i) * _GOLDEN)  # the output: runs never share a stream
        q = np.zeros((n_states, n_actions), np.float32)
        m_r = np.zeros((n_states, n_actions), np.float32)
        m_next = np.empty((n_states, n_actions), np.int64)
        for s in range(n_states):
            for a in range(n_actions):
                m_next[s, a] = s
        m_goal = np.zeros((n_states, n_actions), np.bool_)
        last = np.ones((n_states, n_actions), np.int64)
        seen = np.zeros(n_states, np.bool_)
        order = np.zeros(n_states, np.int64)
        count = 0
        s = start
        total = np.float32(0.0)
        for t in range(n_steps):
            p = 0
            for k in range(switch.shape[0]):
                if t >= switch[k]:
                    p = k + 1
            rng, z = _next(rng)
            u0, u1 = _u(z, 40), _u(z, 8)
            if u0 < epsilon:
                a = min(int(u1 * np.float32(n_actions)), n_actions - 1)
            else:
                best = q[s, 0]
                for b in range(1, n_actions):
                    best = max(best, q[s, b])
                ties = 0
                for b in range(n_actions):
                    ties += q[s, b] == best
                pick = min(int(u1 * np.float32(ties)), ties - 1)
                a = 0
                for b in range(n_actions):
                    if q[s, b] == best:
                        if pick == 0:
                            a = b
                            break
                        pick -= 1
            r, s2, g = rew[p, s, a], nxt[p, s, a], goal[p, s, a]
            m = q[s2, 0]
            for b in range(1, n_actions):
                m = max(m, q[s2, b])
            q[s, a] += alpha * (r + (np.float32(0.0) if g else gamma * m) - q[s, a])
            if not seen[s]:
                seen[s] = True
                order[count] = s
                count += 1
            m_r[s, a], m_next[s, a], m_goal[s, a], last[s, a] = r, s2, g, t + 1
            for _ in range(n):
                rng, z = _next(rng)
                ps = order[min(int(_u(z, 40) * np.float32(count)), count - 1)]
                pa = min(int(_u(z, 8) * np.float32(n_actions)), n_actions - 1)
                pn = m_next[ps, pa]
                m = q[pn, 0]
                for b in range(1, n_actions):
                    m = max(m, q[pn, b])
                pr = m_r[ps, pa] + kappa * np.sqrt(np.float32(t + 1 - last[ps, pa]))
                target = pr + (np.float32(0.0) if m_goal[ps, pa] else gamma * m)
                q[ps, pa] += alpha * (target - q[ps, pa])
            total += r
            s = start if g else s2
            if (t + 1) % record == 0:
                out[i, (t + 1) // record - 1] = total


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=10_000)
    parser.add_argument("--repeats", type=int, default=3,
                        help="alternating pairs timed (the ratio is their median)")
    parser.add_argument("--n", default=str(N),
                        help="planning updates per step; a list (e.g. 0,10) times each and "
                             "the cost of one planning update, the difference per update")
    args = parser.parse_args()
    cpu = cpu_info()
    print(f"CPU: {cpu.model or platform.processor()}, ISA {', '.join(cpu.isa)}")
    times = {n: measure(args.runs, args.repeats, n) for n in map(int, args.n.split(","))}
    if len(times) > 1:
        (n0, t0), (n1, t1) = min(times.items()), max(times.items())
        per = [1e9 * (b - a) / (args.runs * STEPS * (n1 - n0)) for a, b in zip(t0, t1, strict=True)]
        print(f"one planning update (n = {n0} to {n1}), wall ns per run: jaxgrid {per[0]:.1f}, "
              f"numba {per[1]:.1f}; a real step with n = {n0}: jaxgrid "
              f"{1e9 * t0[0] / (args.runs * STEPS):.1f}, numba "
              f"{1e9 * t0[1] / (args.runs * STEPS):.1f}")


def measure(n_runs: int, repeats: int, n: int) -> tuple[float, float]:
    """Time jaxgrid and Numba at ``n`` planning updates per step; print the row; return
    the median wall times ``(jaxgrid, numba)``."""
    world = planning.World.blocking(switch_at=SWITCH)
    nxt, rew, goal = world.tables()
    switch = np.asarray(world.switch_at, np.int64)
    f32 = np.float32
    hp = dict(n=n, alpha=ALPHA, epsilon=EPSILON, gamma=GAMMA, kappa=KAPPA)

    def native(n_runs: int, seed: int) -> np.ndarray:
        out = np.zeros((n_runs, STEPS // RECORD), np.float32)
        dyna_q_plus_native(nxt, rew, goal, switch, world.start_state, STEPS, n, f32(ALPHA),
                           f32(GAMMA), f32(EPSILON), f32(KAPPA), RECORD,
                           np.uint64(seed * 7919 + 1), out)
        return out

    def jax_run(n_runs: int, seed: int) -> np.ndarray:
        res = planning.run("dyna_q_plus", world, n_steps=STEPS, n_runs=n_runs, seed=seed,
                           record_every=RECORD, **hp)
        return res.cum_reward

    t = time.perf_counter()
    jax_run(n_runs, 1)  # compiles (the same call shapes as the timed call)
    compile_s = time.perf_counter() - t
    native(64, 1)  # compiles the Numba kernel
    pairs = []
    for _ in range(repeats):  # alternating, so that load hits both alike
        t = time.perf_counter()
        ours = jax_run(n_runs, 0)
        t_jax = time.perf_counter() - t
        t = time.perf_counter()
        theirs = native(n_runs, 0)
        pairs.append((t_jax, time.perf_counter() - t))
    t_jax, t_native = (float(np.median([p[i] for p in pairs])) for i in (0, 1))
    ratio = float(np.median([n / j for j, n in pairs]))
    steps = n_runs * STEPS
    print(f"Dyna-Q+ blocking maze, {n_runs} runs x {STEPS} steps, n = {n}; medians of "
          f"{repeats} alternating pairs")
    print(f"  jaxgrid: {steps / t_jax:,.0f} steps/s ({t_jax:.2f} s; first call with "
          f"compilation {compile_s:.2f} s)")
    print(f"  numba:   {steps / t_native:,.0f} steps/s ({t_native:.2f} s)")
    print(f"  ratio jaxgrid / numba: {ratio:.2f} (per pair: "
          f"{', '.join(f'{n / j:.2f}' for j, n in pairs)})")
    for j in range(STEPS // RECORD):
        w = stats.welch_t(ours[:, j].astype(np.float64), theirs[:, j].astype(np.float64))
        print(f"  cumulative reward after {(j + 1) * RECORD} steps: jaxgrid "
              f"{ours[:, j].mean():.2f}, numba {theirs[:, j].mean():.2f}, Welch "
              f"t = {w.statistic:.2f}, p = {w.pvalue:.3f}")
    return t_jax, t_native


if __name__ == "__main__":
    main()
