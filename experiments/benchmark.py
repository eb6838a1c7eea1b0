# %% [markdown]
# # Benchmark: jaxgrid vs a Numba native loop vs the tutorial's NumPy agent
#
# The same algorithm — the tutorial's epsilon-greedy Q-learning with per-episode returns and
# lengths recorded — run three ways on the same configuration, in the same process:
#
# * **jaxgrid**: `jaxgrid.train`, seeds sharded over the host's CPU devices;
# * **numba**: a hand-written `@njit(parallel=True)` loop, `prange` over seeds
#   (`experiments/_native.py`), using every core;
# * **numpy**: the tutorial's sequential agent, one seed after another (measured on a
#   subset of seeds: it runs about 10^5 steps/s).
#
# A fourth configuration runs Dyna-Q (5 planning updates per real step) in jaxgrid and in
# a Numba Dyna-Q kernel (no NumPy agent: the tutorial has none).
#
# Speed is environment steps per second (median of repeated runs; for Dyna-Q real steps,
# each with its planning updates). Agreement is checked on
# the mean return of the last 100 episodes and the mean length of the first 100 episodes:
# an implementation that is fast by being wrong would fail it. Run:
#
#     python experiments/benchmark.py            # full table, writes runs/benchmark/benchmark.json
#     python experiments/benchmark.py --quick    # small sizes, for a smoke test

# %%
from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import sys
import time
from pathlib import Path

import numpy as np

import jaxgrid

sys.path.insert(0, str(Path(__file__).resolve().parent))


CONFIGS = {
    "simple": dict(
        env="simple",
        alpha=0.1,
        gamma=0.99,
        epsilon=0.2,
        n_episodes=1000,
        max_steps=100,
        p_success=1.0,
    ),
    "windy": dict(
        env="windy",
        alpha=0.5,
        gamma=1.0,
        epsilon=0.1,
        n_episodes=500,
        max_steps=10_000,
        p_success=1.0,
    ),
    "stochastic": dict(
        env="stochastic",
        alpha=0.1,
        gamma=0.99,
        epsilon=0.1,
        n_episodes=1000,
        max_steps=100,
        p_success=0.8,
    ),
    # Dyna-Q (5 planning updates per real step) on the 4x4 grid: jaxgrid vs Numba only.
    "dyna": dict(
        env="simple",
        algo="dyna_q",
        planning_steps=5,
        alpha=0.5,
        gamma=0.99,
        epsilon=0.1,
        n_episodes=300,
        max_steps=100,
        p_success=1.0,
    ),
}


def peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_jaxgrid(cfg: dict, n_seeds: int, repeats: int) -> dict:
    kwargs = dict(
        alpha=cfg["alpha"],
        gamma=cfg["gamma"],
        epsilon=cfg["epsilon"],
        n_episodes=cfg["n_episodes"],
        max_steps=cfg["max_steps"],
        n_seeds=n_seeds,
    )
    if cfg["env"] == "stochastic":
        kwargs["env_params"] = {"p_success": cfg["p_success"]}
    if "algo" in cfg:
        kwargs.update(algo=cfg["algo"], planning_steps=cfg["planning_steps"])
    t0 = time.perf_counter()
    result = jaxgrid.train(cfg["env"], **kwargs)
    first = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = jaxgrid.train(cfg["env"], **kwargs)
        times.append(time.perf_counter() - t0)
    median = float(np.median(times))
    return {
        "seconds": median,
        "first_call_seconds": first,
        "compile_seconds_estimate": max(first - median, 0.0),
        "steps": int(result.total_steps),
        "steps_per_s": result.total_steps / median,
        "returns": result.returns,
        "lengths": result.lengths,
    }


def run_native(cfg: dict, n_seeds: int, repeats: int) -> dict:
    import _native

    args = (
        cfg["env"],
        n_seeds,
        cfg["n_episodes"],
        cfg["max_steps"],
        cfg["alpha"],
        cfg["gamma"],
        cfg["epsilon"],
    )
    if cfg.get("algo") == "dyna_q":
        def train():
            return _native.train_native_dyna(*args, cfg["planning_steps"], seed=1)
    else:
        def train():
            return _native.train_native(*args, p_success=cfg["p_success"], seed=1)
    t0 = time.perf_counter()
    train()
    first = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        returns, lengths = train()
        times.append(time.perf_counter() - t0)
    median = float(np.median(times))
    steps = int(lengths.sum(dtype=np.int64))
    return {
        "seconds": median,
        "first_call_seconds": first,
        "steps": steps,
        "steps_per_s": steps / median,
        "returns": returns,
        "lengths": lengths,
    }


def run_numpy(cfg: dict, n_seeds: int) -> dict:
    import _native

    t0 = time.perf_counter()
    returns, lengths = _native.train_numpy_reference(
        cfg["env"],
        n_seeds,
        cfg["n_episodes"],
        cfg["max_steps"],
        cfg["alpha"],
        cfg["gamma"],
        cfg["epsilon"],
        p_success=cfg["p_success"],
        seed=2,
    )
    seconds = time.perf_counter() - t0
    steps = int(lengths.sum(dtype=np.int64))
    return {
        "seconds": seconds,
        "steps": steps,
        "steps_per_s": steps / seconds,
        "returns": returns,
        "lengths": lengths,
        "seeds_measured": n_seeds,
    }


def agreement(a: dict, b: dict) -> dict:
    """Welch z of the two per-seed metrics; |z| < 4 passes (false-alarm rate ~6e-5)."""
    out = {}
    for name, fa in (
        ("last100_return", lambda r: r["returns"][..., -100:].mean(-1)),
        ("first100_length", lambda r: r["lengths"][..., :100].mean(-1)),
    ):
        x, y = np.ravel(fa(a)).astype(float), np.ravel(fa(b)).astype(float)
        se = np.sqrt(x.var(ddof=1) / x.size + y.var(ddof=1) / y.size)
        z = float((x.mean() - y.mean()) / se) if se > 0 else 0.0
        out[name] = {"a": float(x.mean()), "b": float(y.mean()), "z": z, "ok": abs(z) < 4}
    return out


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument(
        "--seeds", default="1000,10000,100000", help="comma-separated seed counts for the 4x4 grid"
    )
    parser.add_argument(
        "--other-seeds",
        type=int,
        default=10000,
        help="seeds for the windy and stochastic configurations",
    )
    parser.add_argument(
        "--numpy-seeds",
        type=int,
        default=20,
        help="seeds the sequential NumPy agent runs (it is slow)",
    )
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--quick", action="store_true", help="tiny sizes for a smoke test")
    parser.add_argument("--no-native", action="store_true", help="skip the Numba loop")
    parser.add_argument("--out", default="runs/benchmark")
    args = parser.parse_args(argv)
    if args.quick:
        args.seeds, args.other_seeds, args.numpy_seeds, args.repeats = "512", 512, 2, 1

    rows = []
    cases = [("simple", int(s)) for s in args.seeds.split(",")]
    cases += [("windy", args.other_seeds), ("stochastic", args.other_seeds),
              ("dyna", args.other_seeds)]
    numpy_cache: dict[str, dict] = {}
    for name, n in cases:
        cfg = dict(CONFIGS[name])
        if args.quick:
            cfg["n_episodes"] = 200
        row: dict = {"config": name, "n_seeds": n, **{k: v for k, v in cfg.items()}}
        jx = run_jaxgrid(cfg, n, args.repeats)
        row["jaxgrid"] = {k: v for k, v in jx.items() if k not in ("returns", "lengths")}
        npy = None
        if "algo" not in cfg:  # the tutorial's NumPy agent is Q-learning
            if name not in numpy_cache:
                numpy_cache[name] = run_numpy(cfg, args.numpy_seeds)
            npy = numpy_cache[name]
            row["numpy"] = {k: v for k, v in npy.items() if k not in ("returns", "lengths")}
            row["ratio_jaxgrid_vs_numpy"] = jx["steps_per_s"] / npy["steps_per_s"]
        if not args.no_native:
            nb = run_native(cfg, n, args.repeats)
            row["numba"] = {k: v for k, v in nb.items() if k not in ("returns", "lengths")}
            row["ratio_jaxgrid_vs_numba"] = jx["steps_per_s"] / nb["steps_per_s"]
            row["agreement_jaxgrid_numba"] = agreement(jx, nb)
        if npy is not None:
            row["agreement_jaxgrid_numpy"] = agreement(jx, npy)
        row["peak_rss_mib"] = peak_rss_mib()
        rows.append(row)
        print(_format_row(row), flush=True)

    report = {
        "machine": {
            "platform": platform.platform(),
            "cpu_count": os.cpu_count(),
            "python": platform.python_version(),
            "jax": __import__("jax").__version__,
            "devices": [str(d) for d in __import__("jax").devices()],
        },
        "rows": rows,
    }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "benchmark.json").write_text(json.dumps(report, indent=2))
    print(f"\nwrote {out / 'benchmark.json'}")
    ok = all(v["ok"] for r in rows for k in r if k.startswith("agreement") for v in r[k].values())
    print("agreement:", "all implementations agree" if ok else "DISAGREEMENT (see JSON)")
    return report


def _format_row(row: dict) -> str:
    jx = row["jaxgrid"]
    parts = [
        f"{row['config']:>10} {row['n_seeds']:>7} seeds",
        f"jaxgrid {jx['steps_per_s']:.3g} steps/s (compile ~{jx['compile_seconds_estimate']:.1f}s)",
    ]
    if "numpy" in row:
        parts += [f"numpy {row['numpy']['steps_per_s']:.3g}",
                  f"x{row['ratio_jaxgrid_vs_numpy']:.0f} vs numpy"]
    if "numba" in row:
        parts += [
            f"numba {row['numba']['steps_per_s']:.3g}",
            f"x{row['ratio_jaxgrid_vs_numba']:.2f} vs numba",
        ]
    parts.append(f"peak RSS {row['peak_rss_mib']:.0f} MiB")
    return " | ".join(parts)


if __name__ == "__main__":
    main()
