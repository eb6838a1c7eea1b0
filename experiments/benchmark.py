# %% [markdown]
# # Benchmark: jaxgrid vs a Numba native loop vs the tutorial's NumPy agent
#
# Each one-step learner of jaxgrid's step loop, run three ways on the same configuration,
# in the same process:
#
# * **jaxgrid**: `jaxgrid.train`, seeds sharded over the host's CPU devices;
# * **numba**: a hand-written `@njit(parallel=True)` loop, `prange` over seeds
#   (`experiments/_native.py`), using every core;
# * **numpy**: the tutorial's sequential agent, one seed after another (Q-learning only,
#   measured on a few seeds: it runs about 10^5 steps/s).
#
# Speed is environment steps per second (for Dyna-Q real steps, each with its planning
# updates). jaxgrid and Numba run in alternation, `--repeats` pairs per row, and the
# ratio is the median of the per-pair ratios, so that a burst of load on a shared machine
# hits both sides of a pair. Agreement is checked on the mean return of the last 100
# episodes and the mean length of the first 100: an implementation that is fast by being
# wrong would fail it. Run:
#
#     python experiments/benchmark.py          # every row; writes runs/benchmark/benchmark.json
#     python experiments/benchmark.py --quick  # small sizes, for a smoke test
#     python experiments/benchmark.py --readme README.md --from runs/benchmark/benchmark.json
#                                              # rewrite README's table from the JSON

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
from jaxgrid import host
from jaxgrid.engine import strategy

sys.path.insert(0, str(Path(__file__).resolve().parent))

_QL = dict(alpha=0.1, gamma=0.99, epsilon=0.2, n_episodes=1000, max_steps=100, p_success=1.0)

#: name -> (label, configuration). ``algo`` defaults to Q-learning.
CONFIGS: dict[str, tuple[str, dict]] = {
    "simple": ("4x4 grid, Q-learning, eps=0.2, 1000 ep", dict(env="simple", **_QL)),
    "windy": ("windy grid, Q-learning, eps=0.1, alpha=0.5, gamma=1, 500 ep", dict(
        env="windy", alpha=0.5, gamma=1.0, epsilon=0.1, n_episodes=500, max_steps=10_000,
        p_success=1.0)),
    "stochastic": ("stochastic grid p=0.8, Q-learning, eps=0.1, 1000 ep", dict(
        env="stochastic", alpha=0.1, gamma=0.99, epsilon=0.1, n_episodes=1000, max_steps=100,
        p_success=0.8)),
    "sarsa": ("4x4 grid, SARSA, eps=0.2, 1000 ep", dict(env="simple", algo="sarsa", **_QL)),
    "expected_sarsa": ("4x4 grid, Expected SARSA, eps=0.2, 1000 ep", dict(
        env="simple", algo="expected_sarsa", **_QL)),
    "double_q_learning": ("4x4 grid, Double Q-learning, eps=0.2, 1000 ep", dict(
        env="simple", algo="double_q_learning", **_QL)),
    "dyna": ("4x4 grid, Dyna-Q (5 planning updates per step), 300 ep", dict(
        env="simple", algo="dyna_q", planning_steps=5, alpha=0.5, gamma=0.99, epsilon=0.1,
        n_episodes=300, max_steps=100, p_success=1.0)),
}
_TAB = dict(algo="q_learning", alpha=0.1, gamma=0.99, epsilon=0.2, p_success=1.0,
            native="tabular")
#: The research environments: Q-learning on each against the generic Numba loop over the
#: same outcome tables (``_native.train_native_tabular``), sized so that a row takes
#: seconds. ``env`` is ``grid:N`` (jaxgrid's N x N grid) or ``gym:ID[:key=value,...]``
#: (``jaxgrid.envs.from_gymnasium``).
TABLE_CONFIGS: dict[str, tuple[str, dict]] = {
    "grid8": ("8x8 grid (256 entries), 200 ep", dict(
        env="grid:8", n_episodes=200, max_steps=200, **_TAB)),
    "grid16": ("16x16 grid (1024 entries), 50 ep", dict(
        env="grid:16", n_episodes=50, max_steps=1000, **_TAB)),
    "grid32": ("32x32 grid (4096 entries), 10 ep", dict(
        env="grid:32", n_episodes=10, max_steps=4000, **_TAB)),
    "taxi": ("Taxi-v4 (3000 entries, random start), 50 ep", dict(
        env="gym:Taxi-v4", n_episodes=50, max_steps=200, **_TAB)),
    "frozenlake8": ("FrozenLake 8x8 slippery (256 entries, 3 outcomes), 100 ep", dict(
        env="gym:FrozenLake-v1:map_name=8x8,is_slippery=True", n_episodes=100,
        max_steps=200, **_TAB)),
    "cliffwalking": ("CliffWalking-v1 (192 entries), 100 ep", dict(
        env="gym:CliffWalking-v1", n_episodes=100, max_steps=200, **_TAB)),
}
CONFIGS.update(TABLE_CONFIGS)
_ENVS: dict[str, object] = {}


def make_env(spec: str):
    """The environment of a configuration's ``env`` (a name, ``grid:N`` or ``gym:...``)."""
    if spec in _ENVS:
        return _ENVS[spec]
    if spec.startswith("grid:"):
        env = jaxgrid.envs.make("simple", size=int(spec[5:]))
    elif spec.startswith("gym:"):
        import gymnasium as gym

        name, _, args = spec[4:].partition(":")
        kwargs = {}
        for item in filter(None, args.split(",")):
            k, v = item.split("=")
            kwargs[k] = {"True": True, "False": False}.get(v, v)
        env = jaxgrid.envs.from_gymnasium(gym.make(name, **kwargs))
    else:
        env = spec
    _ENVS[spec] = env
    return env


def table_entries(cfg: dict) -> int:
    """S x A of a configuration's environment."""
    env = jaxgrid.envs.make(cfg["env"]) if cfg["env"] in jaxgrid.envs.REGISTRY else make_env(
        cfg["env"])
    return env.n_states * env.n_actions


def peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def cpu_times() -> list[int] | None:
    """The host's CPU time counters (the ``cpu`` line of ``/proc/stat``; Linux only)."""
    try:
        with open("/proc/stat") as f:
            return [int(v) for v in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None


def steal_fraction(before: list[int] | None, after: list[int] | None) -> float | None:
    """The share of the CPU time between two :func:`cpu_times` that the hypervisor gave to
    other guests (``steal``, the eighth counter): on a shared virtual machine, the part of
    a row's time its timings did not get."""
    if not before or not after or len(before) < 8 or len(after) < 8:
        return None
    delta = [a - b for a, b in zip(after, before, strict=False)]
    total = sum(delta[:8])
    return delta[7] / total if total > 0 else None


def jaxgrid_runner(cfg: dict, n_seeds: int):
    kwargs = {k: cfg[k] for k in ("alpha", "gamma", "epsilon", "n_episodes", "max_steps")}
    kwargs["n_seeds"] = n_seeds
    kwargs["progress"] = False
    if cfg["env"] == "stochastic":
        kwargs["env_params"] = {"p_success": cfg["p_success"]}
    for key in ("algo", "planning_steps"):
        if key in cfg:
            kwargs[key] = cfg[key]
    env = make_env(cfg["env"])
    return lambda: jaxgrid.train(env, **kwargs)


def native_runner(cfg: dict, n_seeds: int):
    import _native

    if cfg.get("native") == "tabular":
        env = make_env(cfg["env"])
        tables = _native.outcome_tables(env)
        return lambda: _native.train_native_tabular(
            env, n_seeds, cfg["n_episodes"], cfg["max_steps"], cfg["alpha"], cfg["gamma"],
            cfg["epsilon"], seed=1, tables=tables)
    args = (cfg["env"], n_seeds, cfg["n_episodes"], cfg["max_steps"], cfg["alpha"],
            cfg["gamma"], cfg["epsilon"])
    algo = cfg.get("algo", "q_learning")
    if algo == "dyna_q":
        return lambda: _native.train_native_dyna(*args, cfg["planning_steps"], seed=1)
    return lambda: _native.train_native_td(algo, *args, p_success=cfg["p_success"], seed=1)


_COMPILE_SECONDS: list[float] = []


def _on_duration(event: str, seconds: float, **kwargs) -> None:
    if event == "/jax/core/compile/backend_compile_duration":  # XLA compilation proper
        _COMPILE_SECONDS.append(seconds)


def run_pair(cfg: dict, n_seeds: int, repeats: int, native: bool) -> dict:
    """jaxgrid (first call, then ``repeats`` timed calls), each followed by a Numba call."""
    train = jaxgrid_runner(cfg, n_seeds)
    _COMPILE_SECONDS.clear()
    tuned_before = set(host.TUNED)
    t0 = time.perf_counter()
    result = train()
    first = time.perf_counter() - t0
    compile_seconds = sum(_COMPILE_SECONDS)
    steps = int(result.total_steps)
    row: dict = {"table_entries": table_entries(cfg)}
    row["autotune"] = _tuning(cfg, n_seeds, tuned_before)
    nat = native_runner(cfg, n_seeds) if native else None
    if nat is not None:
        n_returns, n_lengths = nat()  # compiles the kernel
        n_steps = int(n_lengths.sum(dtype=np.int64))
        row["agreement_jaxgrid_numba"] = agreement(
            {"returns": result.returns, "lengths": result.lengths},
            {"returns": n_returns, "lengths": n_lengths})
    jx, nb = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        train()
        jx.append(time.perf_counter() - t0)
        if nat is not None:
            t0 = time.perf_counter()
            nat()
            nb.append(time.perf_counter() - t0)
    median = float(np.median(jx))
    row["jaxgrid"] = {
        "seconds": median, "first_call_seconds": first, "compile_seconds": compile_seconds,
        "steps": steps, "steps_per_s": steps / median, "times": jx,
    }
    if nat is not None:
        row["numba"] = {"seconds": float(np.median(nb)), "steps": n_steps,
                        "steps_per_s": n_steps / float(np.median(nb)), "times": nb}
        pair = [(steps / a) / (n_steps / b) for a, b in zip(jx, nb, strict=True)]
        row["ratio_jaxgrid_vs_numba"] = float(np.median(pair))
        row["ratio_jaxgrid_vs_numba_range"] = [float(min(pair)), float(max(pair))]
    row["_result"] = result
    return row


def _tuning(cfg: dict, n_seeds: int, before: set) -> dict:
    """What the autotune chose for a configuration (measured in this row, earlier, or the
    CPU's default where it did not run)."""
    from jaxgrid.training import Plan

    kwargs = {k: cfg[k] for k in ("alpha", "gamma", "epsilon", "n_episodes", "max_steps")
              if k in cfg}
    kwargs.update({k: cfg[k] for k in ("algo", "planning_steps") if k in cfg})
    plan = Plan(make_env(cfg["env"]), n_seeds=n_seeds, **kwargs)
    entry = host.TUNED.get(strategy.config_key(plan.spec, len(plan.devices)))
    if entry is None:
        return {"strategy": strategy.default_strategy().name, "source": "default"}
    entry = dict(entry)
    if entry["source"] == "measured" and strategy.config_key(
            plan.spec, len(plan.devices)) in before:
        entry["source"] = "measured in an earlier row"
    return entry


def run_numpy(cfg: dict, n_seeds: int) -> dict:
    import _native

    t0 = time.perf_counter()
    returns, lengths = _native.train_numpy_reference(
        cfg["env"], n_seeds, cfg["n_episodes"], cfg["max_steps"], cfg["alpha"], cfg["gamma"],
        cfg["epsilon"], p_success=cfg["p_success"], seed=2)
    seconds = time.perf_counter() - t0
    steps = int(lengths.sum(dtype=np.int64))
    return {"seconds": seconds, "steps": steps, "steps_per_s": steps / seconds,
            "returns": returns, "lengths": lengths, "seeds_measured": n_seeds}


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
    parser = argparse.ArgumentParser(description="jaxgrid vs Numba vs NumPy, side by side")
    parser.add_argument("--seeds", default="1000,10000,100000",
                        help="comma-separated seed counts; every configuration runs each")
    parser.add_argument("--configs", default=",".join(CONFIGS),
                        help=f"comma-separated subset of {', '.join(CONFIGS)}")
    parser.add_argument("--numpy-seeds", type=int, default=20,
                        help="seeds the sequential NumPy agent runs (it is slow; 0: skip it)")
    parser.add_argument("--repeats", type=int, default=5, help="timed jaxgrid/Numba pairs")
    parser.add_argument("--quick", action="store_true", help="tiny sizes for a smoke test")
    parser.add_argument("--no-native", action="store_true", help="skip the Numba loop")
    parser.add_argument("--out", default="runs/benchmark")
    parser.add_argument("--readme", help="rewrite the performance table of this README")
    parser.add_argument("--from", dest="from_json",
                        help="with --readme: take the rows from this benchmark.json, run nothing")
    parser.add_argument("--isa", choices=("native", "avx2"), default="native",
                        help="avx2: limit XLA and Numba to AVX2 (--xla_cpu_max_isa=AVX2, "
                        "NUMBA_CPU_NAME=haswell), in a child process")
    parser.add_argument("--no-avx2-pass", action="store_true",
                        help="on an AVX-512 CPU, skip the second run limited to AVX2")
    args = parser.parse_args(argv)
    if args.isa == "avx2" and host.max_isa_bits() > 256:
        return _avx2_child(argv or sys.argv[1:], Path(args.out))
    if args.readme and args.from_json:
        report = json.loads(Path(args.from_json).read_text())
        update_readme(Path(args.readme), report)
        return report
    names = [n.strip() for n in args.configs.split(",") if n.strip()]
    for n in names:
        if n not in CONFIGS:
            parser.error(f"unknown configuration {n!r}; known: {', '.join(CONFIGS)}")
    if args.quick:
        args.seeds, args.numpy_seeds, args.repeats = "512", 2, 1

    __import__("jax").monitoring.register_event_duration_secs_listener(_on_duration)
    rows = []
    numpy_cache: dict[str, dict] = {}
    for name in names:
        label, base = CONFIGS[name]
        for n in (int(s) for s in args.seeds.split(",")):
            cfg = dict(base, n_episodes=200) if args.quick else dict(base)
            row = {"config": name, "label": label, "n_seeds": n, **cfg}
            before = cpu_times()
            row.update(run_pair(cfg, n, args.repeats, not args.no_native))
            row["steal"] = steal_fraction(before, cpu_times())
            result = row.pop("_result")
            if "algo" not in cfg and args.numpy_seeds > 0:  # the tutorial's agent: Q-learning
                if name not in numpy_cache:
                    numpy_cache[name] = run_numpy(cfg, args.numpy_seeds)
                npy = numpy_cache[name]
                row["numpy"] = {k: v for k, v in npy.items() if k not in ("returns", "lengths")}
                row["ratio_jaxgrid_vs_numpy"] = row["jaxgrid"]["steps_per_s"] / npy["steps_per_s"]
                row["agreement_jaxgrid_numpy"] = agreement(
                    {"returns": result.returns, "lengths": result.lengths}, npy)
            row["peak_rss_mib"] = peak_rss_mib()
            rows.append(row)
            print(_format_row(row), flush=True)

    cpu = host.cpu_info()
    report = {
        "machine": {
            "platform": platform.platform(),
            "processor": _cpu_name(),
            "isa": list(cpu.isa), "vector_bits": cpu.vector_bits, "caches": cpu.caches,
            "numba_cpu": os.environ.get("NUMBA_CPU_NAME", "host"),
            "autotune": host.autotune_mode(),
            "cpu_count": os.cpu_count(),
            "python": platform.python_version(),
            "jax": __import__("jax").__version__,
            "devices": [str(d) for d in __import__("jax").devices()],
            "xla_flags": os.environ.get("XLA_FLAGS", ""),
            "xla_tuning": [o.flag for o in host.tuning_options()]
            if os.environ.get("JAXGRID_XLA_TUNING", "1") != "0" else [],
        },
        "repeats": args.repeats,
        "rows": rows,
    }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "benchmark.json").write_text(json.dumps(report, indent=2))  # kept if the next fails
    if "avx512f" in cpu.isa and cpu.vector_bits > 256 and not args.no_avx2_pass:
        # Every run measures both CPU families: here, XLA and Numba limited to AVX2 too.
        report["avx2"] = _avx2_child(argv or sys.argv[1:], out / "avx2")
        (out / "benchmark.json").write_text(json.dumps(report, indent=2))
    if any(r["config"] in TABLE_CONFIGS for r in rows):
        try:
            figure(report, out / "throughput.png")
            print(f"wrote {out / 'throughput.png'}")
        except ImportError:
            pass  # matplotlib is optional here
    print(f"\nwrote {out / 'benchmark.json'}")
    ok = all(v["ok"] for r in rows for k in r if k.startswith("agreement") for v in r[k].values())
    print("agreement:", "all implementations agree" if ok else "DISAGREEMENT (see JSON)")
    if args.readme:
        update_readme(Path(args.readme), report)
    return report


#: Options that take a value, which the AVX2 child process gets from its parent or not.
_CHILD_DROPS = ("--readme", "--out", "--isa", "--from")


def avx2_child_argv(argv: list[str], out: Path) -> list[str]:
    """The child's arguments: the parent's, without the README (the parent writes it), its
    output folder and ISA choice, then ``out`` and one pass at the ISA it is started at."""
    kept, skip = [], False
    for a in argv:
        if skip:
            skip = False
        elif a in _CHILD_DROPS:
            skip = True  # and its value
        elif a != "--no-avx2-pass" and not a.startswith(tuple(f"{d}=" for d in _CHILD_DROPS)):
            kept.append(a)
    return [*kept, "--isa", "native", "--no-avx2-pass", "--out", str(out)]


def avx2_child_env(environ: dict[str, str], user_flags: str) -> dict[str, str]:
    """The child's environment: XLA limited to AVX2 and Numba to Haswell's features.

    ``XLA_FLAGS`` are the user's own (``user_flags``) and the limit, not the parent's, so
    that the child's jaxgrid adds the options of an AVX2 CPU, as it would on one:
    inherited, the parent's ``--xla_cpu_prefer_vector_width=512`` stayed set."""
    env = dict(environ, NUMBA_CPU_NAME="haswell", NUMBA_CPU_FEATURES="")
    env["XLA_FLAGS"] = f"{user_flags} --xla_cpu_max_isa=AVX2".strip()
    return env


def _avx2_child(argv: list[str], out: Path) -> dict:
    """This benchmark in a child process with XLA and Numba limited to AVX2 (their ISA
    is fixed when they start); returns its report (also in ``out/benchmark.json``)."""
    import subprocess

    print("\n--- the same, XLA and Numba limited to AVX2 ---", flush=True)
    subprocess.run([sys.executable, __file__, *avx2_child_argv(argv, out)],
                   env=avx2_child_env(dict(os.environ), host.user_xla_flags()), check=True)
    return json.loads((out / "benchmark.json").read_text())


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def _format_row(row: dict) -> str:
    jx = row["jaxgrid"]
    parts = [
        f"{row['config']:>17} {row['n_seeds']:>7} seeds",
        f"jaxgrid {jx['steps_per_s']:.3g} steps/s (compile {_compile(jx):.1f} s)",
    ]
    if "numba" in row:
        lo, hi = row["ratio_jaxgrid_vs_numba_range"]
        parts += [f"numba {row['numba']['steps_per_s']:.3g}",
                  f"x{row['ratio_jaxgrid_vs_numba']:.2f} vs numba [{lo:.2f}-{hi:.2f}]"]
    if "numpy" in row:
        parts += [f"x{row['ratio_jaxgrid_vs_numpy']:.0f} vs numpy"]
    parts.append(f"peak RSS {row['peak_rss_mib']:.0f} MiB")
    if row.get("steal") is not None:
        parts.append(f"steal {100 * row['steal']:.0f}%")
    return " | ".join(parts)


def _compile(jx: dict) -> float:
    """Seconds of XLA compilation in the first call (older JSON: first call minus median)."""
    if "compile_seconds" in jx:
        return jx["compile_seconds"]
    return jx.get("compile_seconds_estimate", 0.0)


TABLE_START = "<!-- benchmark table: generated by experiments/benchmark.py --readme -->"
TABLE_END = "<!-- end of benchmark table -->"


def _machine(report: dict) -> str:
    m = report["machine"]
    isa = m.get("isa")
    widest = ("AVX-512" if "avx512f" in isa else "AVX2" if "avx2" in isa else "SSE") if isa \
        else "ISA not recorded"
    limit = " limited to AVX2 (XLA --xla_cpu_max_isa=AVX2, Numba haswell)" if (
        isa and "avx512f" in isa and m.get("vector_bits") == 256) else ""
    return (f"{m.get('processor') or m['platform']} ({widest}){limit}, {m['cpu_count']} cores, "
            f"JAX {m['jax']}, {len(m['devices'])} CPU devices")


def markdown_table(report: dict) -> str:
    """The README's performance table (one row per configuration and seed count), and the
    same for the AVX2-limited run where the benchmark made one."""
    steal = any(row.get("steal") is not None for row in report["rows"])
    lines = [
        "| configuration | seeds | S×A | jaxgrid steps/s | Numba steps/s | jaxgrid / Numba "
        "| jaxgrid / NumPy | compile | tables |" + (" steal |" if steal else ""),
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |"
        + (" ---: |" if steal else ""),
    ]
    for row in report["rows"]:
        jx = row["jaxgrid"]
        numba = f"{row['numba']['steps_per_s']:.3g}" if "numba" in row else "—"
        ratio = f"{row['ratio_jaxgrid_vs_numba']:.2f}×" if "numba" in row else "—"
        numpy = f"{row['ratio_jaxgrid_vs_numpy']:.0f}×" if "numpy" in row else "—"
        tuned = row.get("autotune", {})
        chosen = f"{tuned.get('strategy', '?')} ({tuned.get('source', '?')})" if tuned else "—"
        lines.append(
            f"| {row['label']} | {row['n_seeds']:,} | {row.get('table_entries', '—')} "
            f"| {jx['steps_per_s']:.3g} | {numba} | {ratio} | {numpy} "
            f"| {_compile(jx):.1f} s | {chosen} |"
            + (f" {100 * row['steal']:.0f}% |" if row.get("steal") is not None else
               (" — |" if steal else "")))
    lines.append("")
    lines.append(f"Measured on {_machine(report)}; median of {report.get('repeats', '?')} "
                 "alternating jaxgrid/Numba pairs; *compile*: XLA compilation in the first "
                 "call, with the autotune's candidates where it measured; *tables*: the table "
                 "strategy the run used (`jaxgrid.engine.strategy`) and how it was chosen"
                 + ("; *steal*: the share of the host's CPU time the hypervisor gave to "
                    "other guests during the row" if steal else "") + ".")
    if "avx2" in report:
        lines += ["", "The same run with XLA and Numba limited to AVX2:", "",
                  markdown_table(report["avx2"])]
    return "\n".join(lines)


def figure(report: dict, path: Path) -> None:
    """Steps/s against table size (S×A), jaxgrid and Numba, one line per seed count."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4))
    rows = [r for r in report["rows"] if "numba" in r and r["config"] in TABLE_CONFIGS
            or r["config"] == "simple"]
    for n in sorted({r["n_seeds"] for r in rows}):
        sel = sorted((r for r in rows if r["n_seeds"] == n), key=lambda r: r["table_entries"])
        x = [r["table_entries"] for r in sel]
        ax.plot(x, [r["jaxgrid"]["steps_per_s"] for r in sel], "o",
                label=f"jaxgrid, {n:,} seeds")
        if all("numba" in r for r in sel):
            ax.plot(x, [r["numba"]["steps_per_s"] for r in sel], "s", mfc="none",
                    label=f"Numba, {n:,} seeds")
        for r in sel:
            ax.annotate(r["config"], (r["table_entries"], r["jaxgrid"]["steps_per_s"]),
                        fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax.set(xscale="log", yscale="log", xlabel="table entries S×A", ylabel="steps/s",
           title=f"Q-learning steps/s against table size\n{_machine(report)}")
    ax.title.set_fontsize(8)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def update_readme(path: Path, report: dict) -> None:
    text = path.read_text()
    if TABLE_START not in text or TABLE_END not in text:
        raise SystemExit(f"{path} has no benchmark table markers ({TABLE_START!r} ... "
                         f"{TABLE_END!r})")
    head, rest = text.split(TABLE_START, 1)
    _, tail = rest.split(TABLE_END, 1)
    path.write_text(f"{head}{TABLE_START}\n{markdown_table(report)}\n{TABLE_END}{tail}")
    print(f"rewrote the performance table of {path}")


if __name__ == "__main__":
    main()
