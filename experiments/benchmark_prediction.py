# %% [markdown]
# # Benchmark: prediction (value learners of a fixed policy) against a Numba loop
#
# TD(0) and TD(lambda) (accumulating traces) on the 19-state random walk of Figure 7.2
# (rewards -1/+1) and constant-alpha every-visit Monte Carlo on the 5-state walk of
# Example 6.2, each at 10^4 and 10^5 runs, run two ways in the same process:
#
# * **jaxgrid**: `jaxgrid.predict`, runs sharded over the host's CPU devices, the RMS
#   error against the exact v_pi recorded after every episode;
# * **numba**: a hand-written `@njit(parallel=True)` loop of the same algorithm, `prange`
#   over runs, float32 tables, a splitmix64 stream per run (as `experiments/_native.py`),
#   recording the same RMS error per episode.
#
# Speed is environment steps per second; the two run in alternation, `--repeats` pairs per
# row, and the ratio is the median of the per-pair ratios. Agreement is checked on the
# mean final RMS error (Welch z); *first call* is jaxgrid's first call of the row, its
# compilation and one run. A second table measures what recording the error after
# every episode costs jaxgrid (`record=True` against `record=False`, which records it
# before and after only). Run:
#
#     python experiments/benchmark_prediction.py           # every row
#     python experiments/benchmark_prediction.py --quick   # small sizes, a smoke test

# %%
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from numba import njit, prange

import jaxgrid
from jaxgrid.host import cpu_info

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _native import _GOLDEN, _seed_key, _splitmix64, _unit  # noqa: E402

#: name -> (label, walk size, left reward, learner, keyword arguments, episodes)
ROWS = {
    "td0": ("TD(0), 19-state walk, alpha=0.1", 19, -1.0, "td0", {"alpha": 0.1}, 100),
    "td_lambda": ("TD(lambda) accumulating, 19-state walk, alpha=0.1, lambda=0.8", 19, -1.0,
                  "td_lambda", {"alpha": 0.1, "lam": 0.8}, 100),
    "mc": ("constant-alpha MC, 5-state walk, alpha=0.02", 5, 0.0, "mc", {"alpha": 0.02},
           100),
}
KIND = {"td0": 0, "td_lambda": 1, "mc": 2}
#: Episodes end here at the latest: an episode of the 19-state walk is this long with
#: probability below 1e-5 (exp(-t pi^2 / (2 * 20^2)) tails), of the 5-state walk 1e-100.
MAX_STEPS = 1000


# %%
@njit(parallel=True)
def _walk_kernel(kind: int, n: int, n_episodes: int, max_steps: int, alpha: np.float32,
                 lam: np.float32, left: np.float32, v0: np.float32, key: np.uint64,
                 v_true: np.ndarray, w: np.ndarray, record: bool, rms: np.ndarray,
                 steps: np.ndarray) -> None:
    """TD(0) (``kind`` 0), TD(lambda) with accumulating traces (1) or constant-alpha
    every-visit MC in time order (2) on the ``n``-state walk, gamma = 1, uniform policy;
    ``rms[i, e]`` after episode ``e`` (0: before any) when ``record``."""
    n_runs = rms.shape[0]
    S = n + 2
    for i in prange(n_runs):
        _, rng = _splitmix64(key + np.uint64(i) * _GOLDEN)
        V = np.full(S, v0, np.float32)
        V[0] = 0.0
        V[S - 1] = 0.0  # terminal values stay 0: no branch on termination
        z = np.zeros(S, np.float32)
        states = np.empty(max_steps + 1, np.int32)
        rewards = np.empty(max_steps, np.float32)
        total = 0
        for e in range(n_episodes + 1):
            if e > 0:
                s = (n + 1) // 2
                t = 0
                if kind == 1:
                    z[:] = 0.0
                while t < max_steps:
                    rng, bits = _splitmix64(rng)
                    s2 = s + 1 if _unit(bits) >= 0.5 else s - 1
                    r = left if s2 == 0 else (np.float32(1.0) if s2 == S - 1
                                              else np.float32(0.0))
                    if kind == 0:
                        V[s] += alpha * (r + V[s2] - V[s])
                    elif kind == 1:
                        delta = r + V[s2] - V[s]
                        for j in range(S):
                            z[j] *= lam
                        z[s] += 1.0
                        for j in range(1, S - 1):
                            V[j] += alpha * delta * z[j]
                    else:
                        states[t] = s
                        rewards[t] = r
                    t += 1
                    s = s2
                    if s == 0 or s == S - 1:
                        break
                if kind == 2:
                    g = np.float32(0.0)
                    for k in range(t - 1, -1, -1):
                        g = rewards[k] + g
                        rewards[k] = g
                    for k in range(t):
                        V[states[k]] += alpha * (rewards[k] - V[states[k]])
                total += t
            if record or e == 0 or e == n_episodes:
                acc = np.float32(0.0)
                for j in range(S):
                    d = V[j] - v_true[j]
                    acc += w[j] * d * d
                rms[i, e if record else min(e, 1)] = np.sqrt(acc)
        steps[i] = total


def numba_run(name: str, n_runs: int, seed: int, record: bool = True):
    _, n, left, _, kw, E = ROWS[name]
    v_true = np.zeros(n + 2, np.float32)
    i = np.arange(1, n + 1)
    v_true[1:-1] = i / (n + 1) if left == 0 else 2 * i / (n + 1) - 1
    w = np.r_[0.0, np.ones(n), 0.0].astype(np.float32) / n
    rms = np.zeros((n_runs, E + 1 if record else 2), np.float32)
    steps = np.zeros(n_runs, np.int64)
    _walk_kernel(KIND[name], n, E, MAX_STEPS, np.float32(kw["alpha"]),
                 np.float32(kw.get("lam", 0.0)), np.float32(left), np.float32(0.0),
                 _seed_key(seed), v_true, w, record, rms, steps)
    return rms, steps


def jaxgrid_run(name: str, n_runs: int, seed: int, record: bool = True):
    _, n, left, learner, kw, E = ROWS[name]
    r = jaxgrid.predict(jaxgrid.make("random_walk", n=n), learner, n_runs=n_runs,
                        n_episodes=E, seed=seed, max_steps=MAX_STEPS, record=record,
                        env_params={"left_reward": left}, **kw)
    return r.rms, r.steps


def timed(fn, *args, **kw):
    t0 = time.perf_counter()
    rms, steps = fn(*args, **kw)
    return time.perf_counter() - t0, rms, steps


# %%
def row(name: str, n_runs: int, repeats: int) -> dict:
    t_compile, _, _ = timed(jaxgrid_run, name, n_runs, 0)  # compiles
    numba_run(name, 64, 0)  # compiles
    pairs = []
    for k in range(repeats):
        tj, rj, sj = timed(jaxgrid_run, name, n_runs, k + 1)
        tn, rn, sn = timed(numba_run, name, n_runs, k + 1)
        pairs.append((sj.sum() / tj, sn.sum() / tn))
    a, b = rj[:, -1].astype(np.float64), rn[:, -1].astype(np.float64)
    z = (a.mean() - b.mean()) / np.sqrt(a.var(ddof=1) / len(a) + b.var(ddof=1) / len(b))
    jx, nb = np.median([p[0] for p in pairs]), np.median([p[1] for p in pairs])
    ratio = float(np.median([p[0] / p[1] for p in pairs]))
    return dict(name=name, runs=n_runs, jaxgrid=jx, numba=nb, ratio=ratio, z=z,
                compile=t_compile)


def record_cost(name: str, n_runs: int, repeats: int) -> float:
    """Time with ``record=True`` over time with ``record=False``, median of pairs."""
    jaxgrid_run(name, n_runs, 0, record=False)
    jaxgrid_run(name, n_runs, 0, record=True)
    ratios = []
    for k in range(repeats):
        t_on = timed(jaxgrid_run, name, n_runs, k + 1, record=True)[0]
        t_off = timed(jaxgrid_run, name, n_runs, k + 1, record=False)[0]
        ratios.append(t_on / t_off)
    return float(np.median(ratios))


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--runs", default="10000,100000", help="run counts (comma-separated)")
    p.add_argument("--repeats", type=int, default=3, help="jaxgrid/Numba pairs per row")
    p.add_argument("--rows", default=",".join(ROWS), help="rows to run")
    p.add_argument("--quick", action="store_true", help="1000 runs, one pair")
    args = p.parse_args(argv)
    runs = [1000] if args.quick else [int(x) for x in args.runs.split(",")]
    repeats = 1 if args.quick else args.repeats
    names = args.rows.split(",")
    print(f"{cpu_info().model}, JAX devices: {len(jaxgrid.devices())}")
    print("| configuration | runs | jaxgrid steps/s | Numba steps/s | jaxgrid / Numba | "
          "z (final RMS) | first call |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    for name in names:
        for n_runs in runs:
            r = row(name, n_runs, repeats)
            print(f"| {ROWS[name][0]} | {n_runs:,} | {r['jaxgrid']:.3g} | {r['numba']:.3g} | "
                  f"{r['ratio']:.2f}x | {r['z']:+.1f} | {r['compile']:.1f} s |", flush=True)
    print("\n| configuration | runs | time with the error per episode / without |")
    print("| --- | ---: | ---: |")
    for name in names:
        n_runs = runs[0]
        print(f"| {ROWS[name][0]} | {n_runs:,} | {record_cost(name, n_runs, repeats):.3f} |",
              flush=True)


if __name__ == "__main__":
    main()
