"""The benchmark script's AVX2 pass: what its child process is started with.

The timings themselves are not tested (they depend on the machine); the child's arguments
and environment decide what it measures, and a wrong one measured the wrong thing or
failed after the parent's whole run.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _benchmark():
    spec = importlib.util.spec_from_file_location("benchmark_script",
                                                  ROOT / "experiments" / "benchmark.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_child_gets_the_run_without_the_parents_readme_output_and_isa():
    bm = _benchmark()
    argv = ["--seeds", "10000", "--readme", "README.md", "--out", "runs/x", "--isa=avx2",
            "--configs", "simple,taxi", "--out=runs/y"]
    child = bm.avx2_child_argv(argv, Path("runs/x/avx2"))
    assert child == ["--seeds", "10000", "--configs", "simple,taxi", "--isa", "native",
                     "--no-avx2-pass", "--out", "runs/x/avx2"]
    assert bm.avx2_child_argv([], Path("o"))[-2:] == ["--out", "o"]
    parsed = bm.avx2_child_argv(["--readme", "R.md", "--no-avx2-pass"], Path("o"))
    assert "R.md" not in parsed and parsed.count("--no-avx2-pass") == 1


def test_the_child_starts_from_the_users_flags_limited_to_avx2():
    bm = _benchmark()
    parent = {"XLA_FLAGS": "--mine --xla_cpu_prefer_vector_width=512", "HOME": "/h"}
    env = bm.avx2_child_env(parent, "--mine")
    assert env["XLA_FLAGS"] == "--mine --xla_cpu_max_isa=AVX2"
    assert env["NUMBA_CPU_NAME"] == "haswell" and env["HOME"] == "/h"
    assert bm.avx2_child_env({}, "")["XLA_FLAGS"] == "--xla_cpu_max_isa=AVX2"


def test_steal_is_the_eighth_counter_s_share_of_the_interval():
    bm = _benchmark()
    before = [100, 0, 50, 800, 0, 0, 10, 40, 0, 0]
    after = [400, 0, 90, 900, 0, 0, 10, 140, 0, 0]  # 300 user, 40 system, 100 idle, 100 steal
    assert bm.steal_fraction(before, after) == 100 / 540
    assert bm.steal_fraction(None, after) is None and bm.steal_fraction(before, before) is None
    now = bm.cpu_times()
    assert now is None or (len(now) >= 8 and all(v >= 0 for v in now))
