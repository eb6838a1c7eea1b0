"""Table strategies and the autotune: the numbers never depend on the choice.

No test here times anything or depends on which strategy wins on this machine: they
force each strategy, or check what the autotune records (measured, cached, defaulted),
never its verdict.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import jaxgrid
from jaxgrid import host
from jaxgrid.engine import lanes, strategy
from jaxgrid.envs import TabularMDP
from jaxgrid.layout import tables
from tests.bitwise import assert_bitwise


def _forced(monkeypatch, chosen: strategy.Strategy) -> None:
    monkeypatch.setenv("JAXGRID_AUTOTUNE", "0")
    monkeypatch.setattr(strategy, "default_strategy", lambda: chosen)


def _random_start_grid() -> TabularMDP:
    """The 4x4 grid's model with episodes starting uniformly in any non-goal state."""
    m = jaxgrid.envs.make("stochastic").model()
    start = np.where(m.terminal, 0.0, 1.0)
    return TabularMDP(m.P, m.R, terminal=m.terminal, start=start / start.sum())


@pytest.mark.parametrize("algo,extra,env", [
    ("double_q_learning", {}, "stochastic"), ("dyna_q", {"planning_steps": 3}, "stochastic"),
    ("q_lambda", {}, "stochastic"), ("mc_control", {}, "stochastic"),
    ("q_learning", {}, "random start"), ("sarsa", {}, "random start"),
])
def test_every_strategy_gives_the_same_numbers(monkeypatch, algo, extra, env):
    """Small tables lane-minor with selects, or every table lane-first with gathers and
    scatters (and single entries gathered or selected): bitwise the same, in the step
    loop and the episode loop, on the stochastic grid (64-entry Q-table, 16-entry state
    tables) and on its model with a random start, with an epsilon schedule (so that the
    preloaded epsilons and starts differ from episode to episode)."""
    runs = []
    env = _random_start_grid() if env == "random start" else env
    for chosen, take_max in ((strategy.Strategy(128), 128), (strategy.LANE_FIRST, 1)):
        _forced(monkeypatch, chosen)
        monkeypatch.setattr(tables, "TAKE_SELECT_MAX_ENTRIES", take_max)
        monkeypatch.setattr(lanes, "_COMPILED", {})
        runs.append(jaxgrid.train(env, algo=algo, n_episodes=40, n_seeds=64,
                                  epsilon="linear:1.0:0.05:30", progress=False, **extra))
        spec = next(iter(lanes._COMPILED))[1]
        assert spec.strategy == chosen
    assert_bitwise(runs[0], runs[1])


def test_default_strategy_follows_the_vector_isa(monkeypatch):
    for isa, want in ((("avx2", "fma"), strategy.LANE_FIRST),
                      (("avx2", "avx512f"), strategy.SELECTS), ((), strategy.LANE_FIRST)):
        monkeypatch.setattr(host, "_CPU", [host.CpuInfo("some CPU", isa, {})])
        assert strategy.default_strategy() == want


def test_cpu_info_reads_this_machine():
    cpu = host.cpu_info()
    assert isinstance(cpu.model, str) and cpu.model
    assert set(cpu.isa) <= set(host.ISA_FLAGS)
    assert cpu.vector_bits in (128, 256, 512)
    d = host.describe()
    assert d["cpu"] == cpu.model and d["isa"] == list(cpu.isa)
    assert d["autotune"] in ("0", "1", "always")


def test_vector_width_option_only_where_the_cpu_has_avx512(monkeypatch):
    option = next(o for o in host.XLA_OPTIONS if "vector_width" in o.flag)
    assert option.isa == "avx512f"
    monkeypatch.setattr(host, "_CPU", [host.CpuInfo("no AVX-512", ("avx2",), {})])
    assert option not in host.tuning_options()


_KW = dict(alpha=0.1, gamma=0.99, epsilon=0.2, n_episodes=30, max_steps=50, n_seeds=130,
           progress=False)


def test_autotune_measures_caches_and_changes_no_number(monkeypatch, tmp_path):
    """``JAXGRID_AUTOTUNE=always``: the first call measures both candidates and records
    its choice in memory and in the cache file; a fresh process state reads it from the
    file instead of measuring; the result is bitwise that of the fixed default."""
    cache = tmp_path / strategy.CACHE_FILE
    monkeypatch.setattr(strategy, "_cache_path", lambda: str(cache))
    monkeypatch.setattr(host, "TUNED", {})
    monkeypatch.setattr(lanes, "_COMPILED", {})
    monkeypatch.setenv("JAXGRID_AUTOTUNE", "0")
    fixed = jaxgrid.train("simple", **_KW)
    assert host.TUNED == {} and not cache.exists()

    monkeypatch.setenv("JAXGRID_AUTOTUNE", "always")
    tuned = jaxgrid.train("simple", **_KW)
    assert_bitwise(tuned, fixed)
    (key, entry), = host.TUNED.items()
    assert entry["source"] == "measured"
    assert set(entry["seconds"]) == {"selects", "lane-first"}
    assert all(s > 0 for s in entry["seconds"].values())
    assert entry["strategy"] in entry["seconds"] and entry["autotune_seconds"] > 0
    assert "q_learning" in key and host.cpu_info().model in key
    on_disk = json.loads(cache.read_text())
    assert on_disk[key]["select_max"] == entry["select_max"]
    assert "source" not in on_disk[key]
    assert host.describe()["tuned"][key]["strategy"] == entry["strategy"]

    monkeypatch.setattr(host, "TUNED", {})  # as a new process: the file answers
    monkeypatch.setattr(strategy, "measure", _no_measuring)
    again = jaxgrid.train("simple", **_KW)
    assert host.TUNED[key]["source"] == "cache"
    assert_bitwise(again, fixed)


def _no_measuring(*args, **kwargs):
    raise AssertionError("measured although the cache had the choice")


def test_autotune_skips_small_runs_and_a_damaged_cache_is_measured_again(monkeypatch, tmp_path):
    cache = tmp_path / strategy.CACHE_FILE
    cache.write_text("{not json")
    monkeypatch.setattr(strategy, "_cache_path", lambda: str(cache))
    monkeypatch.setattr(host, "TUNED", {})
    monkeypatch.setenv("JAXGRID_AUTOTUNE", "1")  # small run: the default, nothing measured
    monkeypatch.setattr(strategy, "measure", _no_measuring)
    jaxgrid.train("simple", **_KW)
    assert host.TUNED == {}
    monkeypatch.undo()
    monkeypatch.setattr(strategy, "_cache_path", lambda: str(cache))
    monkeypatch.setattr(host, "TUNED", {})
    monkeypatch.setenv("JAXGRID_AUTOTUNE", "always")
    jaxgrid.train("simple", **_KW)
    assert [e["source"] for e in host.TUNED.values()] == ["measured"]
    assert len(json.loads(cache.read_text())) == 1


def test_bad_autotune_setting_names_the_variable(monkeypatch):
    monkeypatch.setenv("JAXGRID_AUTOTUNE", "yes")
    with pytest.raises(ValueError, match="JAXGRID_AUTOTUNE must be 0, 1 or always, got 'yes'"):
        jaxgrid.train("simple", **_KW)


def test_random_starts_are_drawn_per_episode():
    """The start of a lane's episode ``e`` is drawn from counter ``(e, START)`` whatever the
    episodes' lengths: two MDPs with the same start distribution but episodes of
    different lengths start their episodes in the same states."""
    def chain(length: int) -> TabularMDP:
        # states 0..3 start (prob 0.25 each), then `length` steps to the terminal state
        S = 4 + length + 1
        P = np.zeros((S, 1, S))
        for s in range(4):
            P[s, 0, 4 if length else S - 1] = 1.0
        for s in range(4, S - 1):
            P[s, 0, s + 1] = 1.0
        P[S - 1, 0, S - 1] = 1.0
        R = np.zeros((S, 1))
        R[:4, 0] = np.arange(4)  # the first reward names the start
        start = np.zeros(S)
        start[:4] = 0.25
        return TabularMDP(P, R, terminal=np.arange(S) == S - 1, start=start)

    kw = dict(n_seeds=64, n_episodes=50, max_steps=20, progress=False, epsilon=0.0)
    short, long = jaxgrid.train(chain(0), **kw), jaxgrid.train(chain(5), **kw)
    assert np.all(short.lengths == 1) and np.all(long.lengths == 6)
    np.testing.assert_array_equal(short.returns, long.returns)
    assert len(np.unique(short.returns)) == 4
