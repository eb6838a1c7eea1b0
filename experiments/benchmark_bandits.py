"""Speed of jaxgrid.bandits against a Numba loop of the same algorithms, same process.

The 10-armed testbed (q* ~ N(0, 1) per run, rewards N(q*(a), 1)), 1000 steps, for
epsilon-greedy with sample averages (epsilon = 0.1), UCB (c = 2) and the gradient bandit
(alpha = 0.1, baseline including the current reward), at 2,000, 10^5 and 10^6 runs. Both
sides compute what a user gets at that size: jaxgrid with ``records="auto"`` (per-run
records at 2,000 runs, per-step aggregates above), the Numba loop per-step sums of the
reward, its square and the optimal actions. The Numba loop is as tight as the baselines of
``experiments/_native.py``: ``prange`` over chunks of runs (each chunk accumulates its own
per-step sums, so no thread writes another's), float32 estimates, one splitmix64 stream per
run, Box-Muller normals, random tie-breaking as jaxgrid's. It draws other random numbers,
so the two agree statistically (the per-step mean reward and % optimal action, Welch z
over the steps), not bitwise.

    python experiments/benchmark_bandits.py                      # every row (minutes)
    python experiments/benchmark_bandits.py --runs 2000,100000 --learners epsilon_greedy

Prints one line per row (steps/s of each, their ratio, compile time) and the Figure 2.2
time (3 settings x 2,000 runs x 1000 steps, after compilation).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from numba import njit, prange

from jaxgrid import bandits
from jaxgrid.bandits.experiment import records_mode
from jaxgrid.host import cpu_info

K, STEPS = 10, 1000
LEARNERS = ("epsilon_greedy", "ucb", "gradient")
HP = {"epsilon_greedy": {"epsilon": 0.1}, "ucb": {"c": 2.0},
      "gradient": {"alpha": 0.1, "baseline": "including"}}
CODE = {"epsilon_greedy": 0, "ucb": 1, "gradient": 2}
CHUNK = 64  # runs per prange task

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_INV_2_24 = np.float32(2.0**-24)
_TWO_PI = np.float32(2.0 * np.pi)


@njit(inline="always")
def _next(state: np.uint64) -> tuple[np.uint64, np.uint64]:
    state = state + _GOLDEN
    z = (state ^ (state >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    return state, z ^ (z >> np.uint64(31))


@njit(inline="always")
def _uniforms(z: np.uint64) -> tuple[np.float32, np.float32]:
    """Two float32 uniforms in [0, 1) from the two 24-bit fields of 64 random bits."""
    u0 = np.float32(z >> np.uint64(40)) * _INV_2_24
    u1 = np.float32((z >> np.uint64(8)) & np.uint64(0xFFFFFF)) * _INV_2_24
    return u0, u1


@njit(inline="always")
def _normal(state: np.uint64) -> tuple[np.uint64, np.float32]:
    state, z = _next(state)
    u0, u1 = _uniforms(z)
    radius = np.sqrt(np.float32(-2.0) * np.log(np.float32(1.0) - u0))
    return state, radius * np.cos(_TWO_PI * u1)


@njit(inline="always")
def _argmax_random(v: np.ndarray, u: np.float32, k: int) -> int:
    best = v[0]
    for j in range(1, k):
        if v[j] > best:
            best = v[j]
    count = 0
    for j in range(k):
        if v[j] == best:
            count += 1
    pick = min(int(u * np.float32(count)), count - 1)
    seen = 0
    for j in range(k):
        if v[j] == best:
            if seen == pick:
                return j
            seen += 1
    return 0


@njit(parallel=True, fastmath=False)
def numba_testbed(learner: int, n_runs: int, n_steps: int, k: int, param: np.float32,
                  seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per-step sums over runs of the reward, its square and the optimal actions, and the
    per-run mean reward; ``learner`` 0 (epsilon-greedy, sample averages), 1 (UCB), 2
    (gradient bandit with the baseline including the current reward)."""
    n_chunks = (n_runs + CHUNK - 1) // CHUNK
    r_sum = np.zeros((n_chunks, n_steps))
    r_sq = np.zeros((n_chunks, n_steps))
    hits = np.zeros((n_chunks, n_steps), np.int64)
    per_run = np.zeros(n_runs, np.float32)
    for c in prange(n_chunks):
        q_star = np.empty(k, np.float32)
        q = np.empty(k, np.float32)
        n = np.empty(k, np.float32)
        bound = np.empty(k, np.float32)
        pi = np.empty(k, np.float32)
        for i in range(c * CHUNK, min(n_runs, (c + 1) * CHUNK)):
            state = np.uint64(seed) * _GOLDEN + np.uint64(i) * _MIX1
            best = np.float32(-np.inf)
            for j in range(k):
                state, z = _normal(state)
                q_star[j] = z
                best = max(best, z)
                q[j] = 0.0
                n[j] = 0.0
                pi[j] = np.float32(1.0) / k
            rbar = np.float32(0.0)
            total = np.float32(0.0)
            for t in range(n_steps):
                state, z = _next(state)
                u0, u1 = _uniforms(z)
                if learner == 0:
                    if u0 < param:
                        a = min(int(u1 * np.float32(k)), k - 1)
                    else:
                        a = _argmax_random(q, u1, k)
                elif learner == 1:
                    log_t = np.log(np.float32(t + 1))
                    for j in range(k):
                        if n[j] == 0:
                            bound[j] = np.inf
                        else:
                            bound[j] = q[j] + param * np.sqrt(log_t / n[j])
                    a = _argmax_random(bound, u1, k)
                else:
                    a = k - 1
                    cdf = np.float32(0.0)
                    for j in range(k - 1):
                        cdf += pi[j]
                        if u0 < cdf:
                            a = j
                            break
                state, noise = _normal(state)
                r = q_star[a] + noise
                if learner == 2:
                    rbar += (r - rbar) / np.float32(t + 1)
                    g = param * (r - rbar)
                    m = np.float32(-np.inf)
                    for j in range(k):
                        q[j] += g * ((np.float32(1.0) if j == a else np.float32(0.0)) - pi[j])
                        m = max(m, q[j])
                    s = np.float32(0.0)
                    for j in range(k):
                        pi[j] = np.exp(q[j] - m)
                        s += pi[j]
                    for j in range(k):
                        pi[j] /= s
                else:
                    n[a] += 1
                    q[a] += (r - q[a]) / n[a]
                total += r
                r_sum[c, t] += r
                r_sq[c, t] += r * r
                if q_star[a] == best:
                    hits[c, t] += 1
            per_run[i] = total / n_steps
    return r_sum.sum(axis=0), r_sq.sum(axis=0), hits.sum(axis=0), per_run


def time_jaxgrid(learner: str, n_runs: int) -> tuple[float, float, float, dict]:
    """(compile and a first call, a timed run's wall and CPU time, per-step means): the
    first run is one call of the timed run's calls (at most 10^5 runs each), so the timed
    run reuses its compilation."""
    chunk = min(n_runs, 100_000)
    records = records_mode("auto", 1, n_runs, STEPS)
    settings = dict(n_steps=STEPS, chunk_runs=chunk, records=records, **HP[learner])
    t = time.perf_counter()
    bandits.run(learner, n_runs=chunk, seed=1, **settings)
    first = time.perf_counter() - t
    t, c = time.perf_counter(), time.process_time()
    res = bandits.run(learner, n_runs=n_runs, seed=2, **settings)
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    means = {q: res.curve(q).mean for q in ("reward", "optimal")}
    return first - wall * chunk / n_runs, wall, cpu, means


def time_numba(learner: str, n_runs: int) -> tuple[float, float, dict]:
    """(wall, CPU time, per-step means) of the Numba loop, after compiling it."""
    param = np.float32(list(HP[learner].values())[0])
    numba_testbed(CODE[learner], min(n_runs, 256), 10, K, param, 1)  # compiled once
    t, c = time.perf_counter(), time.process_time()
    r_sum, r_sq, hits, _ = numba_testbed(CODE[learner], n_runs, STEPS, K, param, 2)
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    mean = r_sum / n_runs
    return wall, cpu, {"reward": mean, "optimal": hits / n_runs,
                       "reward_var": (r_sq - n_runs * mean**2) / (n_runs - 1)}


def agreement(jx: dict, nb: dict, n_runs: int) -> float:
    """Largest |z| over steps 100..1000 of the difference of the per-step mean rewards,
    averaged over blocks of 100 steps (Welch, equal run counts)."""
    se = np.sqrt(2 * nb["reward_var"] / n_runs)
    blocks = [slice(s, s + 100) for s in range(100, STEPS, 100)]
    zs = [(jx["reward"][b].mean() - nb["reward"][b].mean()) / (se[b].mean() / 10**0.5)
          for b in blocks]
    return float(np.max(np.abs(zs)))


def figure_2_2_time() -> float:
    settings = dict(epsilon=[0.0, 0.01, 0.1], n_runs=2000, n_steps=STEPS)
    bandits.run("epsilon_greedy", **settings)
    t = time.perf_counter()
    bandits.run("epsilon_greedy", **settings)
    return time.perf_counter() - t


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", default="2000,100000,1000000")
    parser.add_argument("--learners", default=",".join(LEARNERS))
    parser.add_argument("--out", default=None, help="write the rows to this JSON file")
    args = parser.parse_args(argv)
    rows = []
    print(f"CPU: {cpu_info().model}")
    print(f"Figure 2.2 (3 x 2,000 runs x {STEPS} steps, full records): "
          f"{figure_2_2_time():.3f} s after compilation")
    for learner in args.learners.split(","):
        for n_runs in map(int, args.runs.split(",")):
            first, jx_wall, jx_cpu, jx = time_jaxgrid(learner, n_runs)
            nb_wall, nb_cpu, nb = time_numba(learner, n_runs)
            steps = n_runs * STEPS
            row = {"learner": learner, "runs": n_runs, "jaxgrid_steps_s": steps / jx_wall,
                   "numba_steps_s": steps / nb_wall, "ratio": nb_wall / jx_wall,
                   "cpu_ratio": nb_cpu / jx_cpu, "compile_s": first,
                   "max_abs_z": agreement(jx, nb, n_runs)}
            rows.append(row)
            # On a shared machine the CPU-time ratio (steps per CPU second) is the steadier
            # of the two: the wall time includes what other processes took.
            print(f"{learner:15s} {n_runs:>9,} runs  jaxgrid {row['jaxgrid_steps_s']:.3g} "
                  f"steps/s  Numba {row['numba_steps_s']:.3g} steps/s  "
                  f"ratio {row['ratio']:.2f}x (CPU time {row['cpu_ratio']:.2f}x)  "
                  f"compile {row['compile_s']:.1f} s  agreement max|z| "
                  f"{row['max_abs_z']:.1f}", flush=True)
    report = {"cpu": cpu_info().model, "rows": rows}
    if args.out:
        Path(args.out).write_text(json.dumps(report, indent=1))
    return report


if __name__ == "__main__":
    main()
