"""Speed of training on a new problem for every run, against a Numba loop, same process.

Q-learning (alpha = 0.1, epsilon = 0.1, gamma = 1, first-maximum ties, 100-step cap) on
:class:`jaxgrid.envs.RandomMDP` (Figure 8.8's tasks: 100 states, 3 branches, 2 actions,
termination 0.1), every run on its own task, 200 episodes, at 4,096 and 32,768 runs.
The Numba loop trains on the very same tasks (drawn by ``env.instance_params``, passed in
as per-run tables) as tightly as ``experiments/_native.py``'s baselines: ``prange`` over
runs, float32 tables, one splitmix64 stream per run, one uniform for the termination coin
and one for the branch, as jaxgrid's step. It draws other random numbers, so the two agree
statistically (Welch z of the mean return of the last 100 episodes), not bitwise. The
drawing of the tasks is timed apart (it is jaxgrid's, and Numba is given its output).

    python experiments/benchmark_instances.py                   # both sizes (a minute)
    python experiments/benchmark_instances.py --runs 4096 --repeats 3
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from numba import njit, prange

import jaxgrid
from jaxgrid.envs import RandomMDP
from jaxgrid.host import cpu_info

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _native import _seed_key, _splitmix64, _unit  # noqa: E402

ENV = RandomMDP(n_states=100, branches=3)
SETTINGS = dict(alpha=0.1, epsilon=0.1, gamma=1.0, n_episodes=200, max_steps=100)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


@njit(parallel=True)
def numba_random_mdp(nxt, rew, termination, n_live, n_actions, branches, n_episodes,
                     max_steps, alpha, gamma, epsilon, key, q_out, returns, lengths):
    """Q-learning on each run's own task ``nxt[i]``, ``rew[i]`` (``[S * A * b]``)."""
    for i in prange(q_out.shape[0]):
        _, rng = _splitmix64(key + np.uint64(i) * _GOLDEN)
        q = q_out[i]
        for ep in range(n_episodes):
            s, total, t = 0, np.float32(0.0), 0
            while t < max_steps:
                rng, z = _splitmix64(rng)
                if _unit(z) < epsilon:
                    rng, z = _splitmix64(rng)
                    a = int(_unit(z) * n_actions)
                else:
                    a = 0
                    for b in range(1, n_actions):
                        if q[s, b] > q[s, a]:
                            a = b
                rng, z = _splitmix64(rng)
                rng, z2 = _splitmix64(rng)
                end = _unit(z) < termination
                r = np.float32(0.0)
                s2 = n_live
                if not end:
                    k = (s * n_actions + a) * branches + int(_unit(z2) * branches)
                    s2, r = nxt[i, k], rew[i, k]
                m = np.float32(0.0)
                if not end:
                    m = q[s2, 0]
                    for b in range(1, n_actions):
                        m = max(m, q[s2, b])
                q[s, a] += alpha * (r + gamma * m - q[s, a])
                total += r
                t += 1
                s = s2
                if end:
                    break
            returns[i, ep] = total
            lengths[i, ep] = t


def run_numba(tasks: dict, n_runs: int, seed: int) -> np.ndarray:
    q = np.zeros((n_runs, ENV.n_states, ENV.n_actions), np.float32)
    returns = np.zeros((n_runs, SETTINGS["n_episodes"]), np.float32)
    lengths = np.zeros((n_runs, SETTINGS["n_episodes"]), np.int32)
    numba_random_mdp(tasks["next_states"], tasks["rewards"], np.float32(0.1), ENV.n_live,
                     ENV.n_actions, ENV.branches, SETTINGS["n_episodes"],
                     SETTINGS["max_steps"], np.float32(SETTINGS["alpha"]),
                     np.float32(SETTINGS["gamma"]), np.float32(SETTINGS["epsilon"]),
                     _seed_key(seed), q, returns, lengths)
    return returns


def run_jaxgrid(n_runs: int, seed: int) -> jaxgrid.Result:
    return jaxgrid.train(ENV, n_seeds=n_runs, seed=seed, progress=False, **SETTINGS)


def agreement(a: np.ndarray, b: np.ndarray) -> float:
    """Welch z of the mean return of the last 100 episodes (one number per run)."""
    x, y = a[:, -100:].mean(axis=1), b[:, -100:].mean(axis=1)
    return float((x.mean() - y.mean()) / np.sqrt(x.var(ddof=1) / len(x)
                                                 + y.var(ddof=1) / len(y)))


def row(n_runs: int, repeats: int) -> dict:
    t = time.perf_counter()
    tasks = ENV.instance_params(0, np.arange(n_runs))
    draw = time.perf_counter() - t
    t = time.perf_counter()
    run_jaxgrid(n_runs, 0)  # compile
    first = time.perf_counter() - t
    run_numba(tasks, min(n_runs, 64), 0)  # compile
    walls: dict[str, list[float]] = {"jaxgrid": [], "numba": []}
    ratios = []
    for _ in range(repeats):  # alternate, so a burst of load hits both of a pair
        t = time.perf_counter()
        jx = run_jaxgrid(n_runs, 0)
        walls["jaxgrid"].append(time.perf_counter() - t)
        t = time.perf_counter()
        nb = run_numba(tasks, n_runs, 0)
        walls["numba"].append(time.perf_counter() - t)
        ratios.append(walls["numba"][-1] / walls["jaxgrid"][-1])
    steps = float(jx.lengths.sum())
    return {"runs": n_runs, "jaxgrid_s": statistics.median(walls["jaxgrid"]),
            "numba_s": statistics.median(walls["numba"]), "ratio": statistics.median(ratios),
            "compile_s": first - statistics.median(walls["jaxgrid"]), "draw_s": draw,
            "steps": steps, "z": agreement(jx.returns, nb)}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", default="4096,32768")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", default=None, help="write the rows to this JSON file")
    args = parser.parse_args(argv)
    print(f"CPU: {cpu_info().model}")
    rows = []
    for n_runs in map(int, args.runs.split(",")):
        r = row(n_runs, args.repeats)
        rows.append(r)
        print(f"random MDP (100 states, b=3) {n_runs:>7,} runs x 200 ep: jaxgrid "
              f"{r['steps'] / r['jaxgrid_s']:.3g} steps/s, Numba {r['steps'] / r['numba_s']:.3g}"
              f" steps/s, ratio {r['ratio']:.2f}x (median of {args.repeats}), compile "
              f"{r['compile_s']:.1f} s, tasks drawn in {r['draw_s']:.2f} s, agreement z "
              f"{r['z']:+.1f}", flush=True)
    report = {"cpu": cpu_info().model, "rows": rows}
    if args.out:
        Path(args.out).write_text(json.dumps(report, indent=1))
    return report


if __name__ == "__main__":
    main()
