"""``jaxgrid.bandits.run``: every run of every setting of a bandit study in compiled calls.

Hyperparameters given as lists become sweep axes, in the learner's order (as in
:func:`jaxgrid.train`); a *setting* is one point of the grid (C order). Run ``i`` of
every setting uses the key ``fold_in(PRNGKey(seed), first_run + i)``, so its instance
and all its numbers depend only on ``(seed, setting, first_run + i)``: not on how many
runs or settings run beside it, on chunking or on the devices (tested bitwise).
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Iterator
from typing import Any

import jax
import numpy as np

from jaxgrid import config, memory, rng
from jaxgrid.bandits import learners as bl
from jaxgrid.bandits import loop
from jaxgrid.bandits.result import BanditResult
from jaxgrid.bandits.testbed import Testbed
from jaxgrid.grid import coordinate
from jaxgrid.training import resolve_devices
from jaxgrid.validation import (
    as_sweep_list,
    check_choice,
    check_int,
    check_run_range,
    plural,
    suggest,
)

#: ``records="auto"`` keeps per-run records up to this many run-steps (settings x runs x
#: steps; 13 bytes each), and per-step aggregates above it. A count, not a memory probe:
#: the kind of result never depends on the machine.
AUTO_FULL_LIMIT = 50_000_000
_FULL_STEP_BYTES = 13  # reward, regret (float32), action (int32), optimal (bool)


class Grid:
    """The sweep grid of a call: axes, their labels and each setting's per-run values."""

    def __init__(self, learner: bl.BanditLearner, given: dict[str, Any]) -> None:
        known = [p.name for p in learner.params]
        for key in given:
            if key not in known:
                raise TypeError(f"unexpected hyperparameter {key!r} for learner "
                                f"{learner.name!r}{suggest(key, known)}; it takes "
                                f"{', '.join(map(repr, known))}")
        self.axes: list[str] = []
        self.coords: dict[str, list[Any]] = {}
        self.values: dict[str, list[float]] = {}
        self.labels: dict[str, list[Any]] = {}
        for p in learner.params:
            raw, swept = as_sweep_list(p.name, given.get(p.name, p.default))
            labels = [p.check(f"{p.name}[{i}]" if swept else p.name, v)
                      for i, v in enumerate(raw)]
            self.labels[p.name] = labels
            self.values[p.name] = [p.encode(v) for v in labels]
            if swept:
                self.axes.append(p.name)
                self.coords[p.name] = [_label(v) for v in labels]
        self.shape = tuple(len(self.coords[a]) for a in self.axes)
        self.n_settings = int(np.prod(self.shape, dtype=np.int64))

    def setting_values(self) -> dict[str, np.ndarray]:
        """Per-setting float32 value of every hyperparameter (flattened grid, C order)."""
        names = list(self.values)
        ranges = [range(len(self.values[n])) for n in names]
        combos = np.asarray(list(itertools.product(*ranges)), np.int64).reshape(-1, len(names))
        return {n: np.asarray(self.values[n], np.float32)[combos[:, j]]
                for j, n in enumerate(names)}

    def record(self) -> dict[str, Any]:
        return {n: (self.coords[n] if n in self.axes else _label(v[0]))
                for n, v in self.labels.items()}


def _label(v: Any) -> Any:
    return v if isinstance(v, str) else coordinate(np.asarray(v, np.float32))


def run(learner: str | bl.BanditLearner, *, testbed: Testbed | None = None,
        n_runs: int = 2000, n_steps: int = 1000, seed: int = 0, first_run: int = 0,
        records: str = "auto", tail: int = 0, devices: Any = None,
        chunk_runs: int | None = None,
        memory_budget: int = config.DEFAULT_MEMORY_BUDGET, **hyperparams: Any) -> BanditResult:
    """Run ``learner`` on ``n_runs`` fresh instances of ``testbed`` for every setting.

    ``learner`` is ``"epsilon_greedy"`` (``epsilon``, ``alpha``, ``q0``), ``"ucb"``
    (``c``, ``alpha``, ``q0``) or ``"gradient"`` (``alpha``, ``baseline``); see
    :mod:`jaxgrid.bandits.learners` for each rule and its defaults. A list of values is a
    sweep axis. ``records`` is ``"full"`` (per-run, per-step records ``[*sweep, run,
    step]``), ``"aggregate"`` (per-step mean and variance across runs, merged chunk by
    chunk, plus per-run means: for 10^5-10^6 runs) or ``"auto"`` (full up to
    :data:`AUTO_FULL_LIMIT` run-steps). ``tail`` (0 to ``n_steps``) also keeps each run's
    means over its last ``tail`` steps, in any records mode (``BanditResult.tail_mean``,
    ``study(last=tail)``): Exercise 2.11's measure, the mean reward over the last 100,000
    of 200,000 steps, without per-step records. ``chunk_runs`` runs per compiled call (default:
    as many as ``memory_budget`` bytes allow); ``devices`` as in :func:`jaxgrid.train`.
    Every argument is checked before anything is compiled.
    """
    t_start = time.perf_counter()
    learner = bl.get(learner)
    testbed = Testbed() if testbed is None else testbed
    if not isinstance(testbed, Testbed):
        raise TypeError(f"testbed must be a jaxgrid.bandits.Testbed, got {testbed!r}")
    n_runs, first_run = check_run_range(n_runs, first_run, min_runs=2)
    n_steps = check_int("n_steps", n_steps, minimum=1)
    seed = check_int("seed", seed, minimum=0)
    if n_steps >= 2**24:
        raise ValueError(f"n_steps must be below 2**24 (counts are exact float32), got "
                         f"{n_steps}")
    check_choice("records", records, ("auto", loop.FULL, loop.AGGREGATE))
    tail = check_int("tail", tail, minimum=0)
    if tail > n_steps:
        raise ValueError(f"tail must be at most n_steps ({n_steps}: the steps it averages "
                         f"are the last of the run), got {tail}")
    memory_budget = check_int("memory_budget", memory_budget, minimum=1)
    if chunk_runs is not None:
        chunk_runs = check_int("chunk_runs", chunk_runs, minimum=1)
    grid = Grid(learner, hyperparams)
    devs = resolve_devices(devices)
    mode = records_mode(records, grid.n_settings, n_runs, n_steps)
    spec = loop.Spec(testbed, learner, n_steps, mode, tail=tail)
    k = testbed.k
    if mode == loop.FULL:
        host = grid.n_settings * n_runs * (n_steps * _FULL_STEP_BYTES + 8 * k + 12)
        per_run = n_steps * _FULL_STEP_BYTES * 2 + 16 * k + 64
    else:
        host = grid.n_settings * (n_runs * 12 + n_steps * 48)
        per_run = 16 * k + 64 + n_steps * 24 // spec.block
    unit = spec.block * len(devs)
    chunk = chunk_runs if chunk_runs is not None else max(
        unit, memory_budget // per_run // unit * unit)
    memory.require(host + chunk * per_run,
                   f"bandits.run() of {plural(grid.n_settings, 'setting')} x "
                   f"{plural(n_runs, 'run')} x {plural(n_steps, 'step')} ({mode} records)",
                   "run fewer runs or steps, or use records='aggregate'")
    cfg = {"learner": learner.name, "testbed": _testbed_record(testbed), "n_runs": n_runs,
           "n_steps": n_steps, "seed": seed, "first_run": first_run, "records": mode,
           "tail": tail, **grid.record()}
    runner = _Runner(spec, devs, seed, grid.setting_values())
    if mode == loop.FULL:
        arrays = runner.full(grid.n_settings, n_runs, first_run, chunk)
    else:
        arrays = runner.aggregate(grid.n_settings, n_runs, first_run, chunk)
    return BanditResult.from_arrays(arrays, grid.axes, grid.coords, grid.shape, cfg, testbed,
                                    time.perf_counter() - t_start)


def records_mode(records: str, n_settings: int, n_runs: int, n_steps: int) -> str:
    """``records`` itself, or for ``"auto"``: ``"full"`` up to :data:`AUTO_FULL_LIMIT`
    run-steps (settings x runs x steps), ``"aggregate"`` above."""
    if records != "auto":
        return records
    return loop.FULL if n_settings * n_runs * n_steps <= AUTO_FULL_LIMIT else loop.AGGREGATE


def _testbed_record(t: Testbed) -> dict[str, Any]:
    return {"k": t.k, "mean": t.mean, "sd": t.sd, "reward_sd": t.reward_sd,
            "walk_sd": t.walk_sd, "start": t.start}


class _Runner:
    """Launches the calls of a run (the next before collecting the last: the copy to the
    host overlaps the compute) and gathers their outputs."""

    def __init__(self, spec: loop.Spec, devices: tuple[jax.Device, ...], seed: int,
                 settings: dict[str, np.ndarray]) -> None:
        self.spec, self.devices, self.seed, self.settings = spec, devices, seed, settings
        self.fn = loop.compiled(spec, devices)

    def _launch(self, setting: np.ndarray, run: np.ndarray, size: int) -> Any:
        n = len(run)
        pad = np.concatenate([np.arange(n), np.full(size - n, n - 1)])
        keys = rng.lane_keys(self.seed, run[pad])
        hp = {name: v[setting[pad]] for name, v in self.settings.items()}
        x = loop.Inputs(keys[:, 0], keys[:, 1], hp, np.arange(size) < n)
        return self.fn(x, np.int32(1))

    def _calls(self, lanes: np.ndarray, n_runs: int, first_run: int,
               chunk: int) -> Iterator[tuple[int, int, dict[str, np.ndarray]]]:
        # the fewest calls of at most `chunk` runs, of equal size (one compilation, and the
        # last call not mostly padding)
        n_calls = -(-len(lanes) // chunk)
        size = loop.call_size(-(-len(lanes) // n_calls), self.spec.block, len(self.devices))
        starts = range(0, len(lanes), size)
        pending = None
        for start in [*starts, None]:
            launched = None
            if start is not None:
                part = lanes[start:start + size]
                launched = (start, len(part),
                            self._launch(part // n_runs, first_run + part % n_runs, size))
            if pending is not None:
                yield pending[0], pending[1], jax.device_get(pending[2])
            pending = launched

    def full(self, n_settings: int, n_runs: int, first_run: int,
             chunk: int) -> dict[str, np.ndarray]:
        lanes = np.arange(n_settings * n_runs, dtype=np.int64)
        out: dict[str, np.ndarray] = {}
        for start, n, got in self._calls(lanes, n_runs, first_run, chunk):
            if n == len(lanes):  # one call: its host arrays are the result (no copy)
                out = {name: v[:n] for name, v in got.items()}
                break
            for name, v in got.items():
                if name not in out:
                    out[name] = np.empty((len(lanes), *v.shape[1:]), v.dtype)
                out[name][start:start + n] = v[:n]
        for v in out.values():  # read-only either way (one call's are the device buffers)
            v.flags.writeable = False
        _check_finite(out["reward_total"])
        return out

    def aggregate(self, n_settings: int, n_runs: int, first_run: int,
                  chunk: int) -> dict[str, np.ndarray]:
        T = self.spec.n_steps
        names = [("reward_total", np.float32), ("optimal_count", np.int32),
                 ("regret_total", np.float32)]
        if self.spec.tail:
            names += [("reward_tail", np.float32), ("optimal_tail", np.int32),
                      ("regret_tail", np.float32)]
        per_run = {n: np.empty(n_settings * n_runs, d) for n, d in names}
        moments = {n: np.zeros((n_settings, T)) for n in
                   ("reward_mean", "reward_m2", "regret_mean", "regret_m2", "optimal_mean")}
        for s in range(n_settings):
            lanes = s * n_runs + np.arange(n_runs, dtype=np.int64)
            blocks = []
            for start, n, got in self._calls(lanes, n_runs, first_run, chunk):
                for name in per_run:
                    per_run[name][s * n_runs + start:s * n_runs + start + n] = got[name][:n]
                blocks.append(got)
            merged = _merge_blocks(blocks)
            for name in moments:
                moments[name][s] = merged[name]
        _check_finite(per_run["reward_total"])
        return per_run | moments


def _merge_blocks(blocks: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    r"""Per-step mean and sum of squared deviations over all runs from the blocks' sums and
    deviations (float64): :math:`M_2 = \sum_b M_{2,b} + \sum_b n_b(\bar x_b - \bar x)^2`
    (Chan et al.'s pairwise formula, over every block at once)."""
    n_b = np.concatenate([b["count"] for b in blocks]).astype(np.float64)[:, None]
    keep = n_b[:, 0] > 0
    n_b, total = n_b[keep], n_b.sum()
    out = {}
    for q in ("reward", "regret"):
        sums = np.concatenate([b[f"{q}_sum"] for b in blocks]).astype(np.float64)[keep]
        m2 = np.concatenate([b[f"{q}_m2"] for b in blocks]).astype(np.float64)[keep]
        mean = sums.sum(axis=0) / total
        out[f"{q}_mean"] = mean
        out[f"{q}_m2"] = m2.sum(axis=0) + (n_b * (sums / n_b - mean) ** 2).sum(axis=0)
    hits = np.concatenate([b["optimal_count_step"] for b in blocks]).astype(np.int64)
    out["optimal_mean"] = hits.sum(axis=0) / total
    return out


def _check_finite(reward_total: np.ndarray) -> None:
    if not np.all(np.isfinite(reward_total)):
        raise FloatingPointError("non-finite rewards; check the testbed's mean, sd and "
                                 "walk_sd")
