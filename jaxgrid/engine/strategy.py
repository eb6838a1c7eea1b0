"""How a block's tables are stored on this CPU: a fixed default per ISA, or measured.

A :class:`Strategy` is part of a compiled loop's static structure. Every strategy gives
bitwise the same numbers (tested): it changes only how fast they come. Which is fastest
depends on the CPU, not on the numbers (performance guide: "Table layouts"; by 2x, in
either direction, on the CPUs measured):

* tables of at most 64 entries (the 4x4 grid's Q-table) stored lane-minor ``[n, B]`` and
  accessed with selects over all entries: fast with AVX-512, slow where the selects
  compile to masked moves (``vpmaskmovd``) that the CPU executes slowly (AMD, AVX2);
* every table lane-first ``[B, n]`` with gathers and scatters.

The default (``JAXGRID_AUTOTUNE=0``) follows the ISA: selects with AVX-512, lane-first
otherwise. By default (``JAXGRID_AUTOTUNE=1``) the first call of a large configuration
(:data:`AUTOTUNE_MIN_WORK` lane-episodes or more) also measures: it compiles each
candidate for one block per device (in parallel threads), runs them in alternation on
the call's first lanes, and keeps the fastest (the default unless another is
:data:`MARGIN` faster). Environments of more than 64 states are not measured (every
``[S]`` and ``[S * A]`` table is lane-first under both candidates) unless
``JAXGRID_AUTOTUNE=always``. The choice is kept for the process and, where the compilation
cache is on (:func:`jaxgrid.host.enable_compilation_cache`), in ``jaxgrid-autotune.json``
beside it, keyed by CPU model and ISA, jaxlib version, ``XLA_FLAGS``, device count and the
configuration's shape. :func:`jaxgrid.host.describe` lists the choices.

Lanes per block are not tuned: they set the padding unit of every call (and of the
shares across processes), and other counts gained nothing measurable (performance guide:
"Lanes per block").
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import jax
import numpy as np

from jaxgrid import host
from jaxgrid.layout.tables import SELECT_MAX_ENTRIES


@dataclasses.dataclass(frozen=True)
class Strategy:
    """How tables are stored: those of at most ``select_max`` entries lane-minor with
    selects, the others lane-first (``select_max=0``: every table lane-first)."""

    select_max: int

    @property
    def name(self) -> str:
        return "selects" if self.select_max else "lane-first"


SELECTS = Strategy(SELECT_MAX_ENTRIES)
LANE_FIRST = Strategy(0)
CANDIDATES = (SELECTS, LANE_FIRST)
#: Runs smaller than this many lane-episodes use the default: the autotune's cost (one
#: compilation of each candidate, about 1-2 s on 2 cores) would not pay for itself.
AUTOTUNE_MIN_WORK = 2_000_000
#: Another candidate replaces the default only when it is at least this much faster.
MARGIN = 1.05
#: Timed runs stop after this many seconds in all (at least one run of each candidate),
#: or after :data:`ROUNDS` runs of each.
TIME_BUDGET = 3.0
#: Alternating runs of each candidate at most: a block's run is short (milliseconds on
#: the 4x4 grid), and the median of fewer runs chose the slower candidate in some
#: processes (performance guide, "Appendix: measurements").
ROUNDS = 15
CACHE_FILE = "jaxgrid-autotune.json"


def default_strategy() -> Strategy:
    """The fixed choice for this CPU: selects with AVX-512, lane-first otherwise."""
    return SELECTS if host.cpu_info().vector_bits >= 512 else LANE_FIRST


def _jaxlib() -> str:
    try:
        from importlib.metadata import version

        return version("jaxlib")
    except Exception:  # noqa: BLE001 - an unusual install: the key only gets coarser
        return "?"


def config_key(spec: Any, n_devices: int) -> str:
    """The cache key of a loop's structure on this host (not its episode count or sizes
    of the run: they do not change which strategy is faster)."""
    cpu, env = host.cpu_info(), spec.env
    shape = (f"{type(spec).__name__}:{spec.learner.name}:{type(env).__name__}:"
             f"{env.n_states}x{env.n_actions}:u{env.n_uniforms}:s{env.n_start_uniforms}:"
             f"{spec.tie_break}:{int(spec.learn)}:{int(spec.discounted)}")
    return (f"{cpu.model}|{','.join(cpu.isa)}|jaxlib {_jaxlib()}|"
            f"{os.environ.get('XLA_FLAGS', '')}|{n_devices} devices|{shape}")


# --------------------------------------------------------------------------- the cache
def _cache_path() -> str | None:
    folder = jax.config.jax_compilation_cache_dir
    return os.path.join(folder, CACHE_FILE) if folder else None


def _read_cache(path: str | None) -> dict:
    if path is None:
        return {}
    try:
        with open(path) as f:
            data = json.load(f)
        return data if isinstance(data, dict) else {}
    except (OSError, ValueError):
        return {}  # missing or damaged: measured again, then rewritten


def _write_cache(path: str | None, key: str, entry: dict) -> None:
    if path is None:
        return
    data = _read_cache(path)
    data[key] = entry
    tmp = f"{path}.{os.getpid()}.tmp"
    try:
        with open(tmp, "w") as f:
            json.dump(data, f, indent=1, sort_keys=True)
        os.replace(tmp, path)
    except OSError:
        pass  # an unwritable cache only costs a measurement next time


# --------------------------------------------------------------------------- choosing
def _first_lanes(x: Any, m: int) -> Any:
    return jax.tree.map(lambda v: v[:m], x)


def measure(make_runner: Callable[[Strategy], Callable], x: Any, shared: tuple,
            candidates: tuple[Strategy, ...] = CANDIDATES) -> dict[Strategy, float]:
    """Seconds of each candidate's runner on the inputs ``x`` (already small), compiled in
    parallel threads and run in alternation within :data:`TIME_BUDGET`: the fastest run
    of each, because on a shared host the noise (other tenants, the other device's
    thread) only ever adds time."""
    runners = {c: make_runner(c) for c in candidates}

    def first(c: Strategy) -> None:  # compiles
        jax.block_until_ready(runners[c](x, *shared))

    with ThreadPoolExecutor(len(candidates)) as pool:
        list(pool.map(first, candidates))
    times: dict[Strategy, list[float]] = {c: [] for c in candidates}
    start = time.perf_counter()
    for _ in range(ROUNDS):
        for c in candidates:
            t0 = time.perf_counter()
            jax.block_until_ready(runners[c](x, *shared))
            times[c].append(time.perf_counter() - t0)
        if time.perf_counter() - start > TIME_BUDGET:
            break
    return {c: float(np.min(v)) for c, v in times.items()}


def choose(spec: Any, devices: tuple, block_lanes: int, work: int,
           make_runner: Callable[[Strategy], Callable], x: Any, shared: tuple) -> Strategy:
    """The strategy for ``spec`` on ``devices`` (see the module docstring).

    ``make_runner(strategy)`` gives the compiled call of the loop with that strategy;
    ``x`` the lane inputs of the first call and ``shared`` its other arguments; ``work``
    the run's lane-episodes. Measures at most once per configuration and process.
    """
    mode = host.autotune_mode()
    default = default_strategy()
    key = config_key(spec, len(devices))
    if mode == "0" or (mode == "1" and work < AUTOTUNE_MIN_WORK):
        return default
    if spec.env.n_states > min(c.select_max for c in CANDIDATES if c.select_max) and \
            mode != "always":
        return default  # every [S] and [S * A] table is lane-first whatever the candidate
    if key in host.TUNED:
        return Strategy(host.TUNED[key]["select_max"])
    path = _cache_path()
    cached = _read_cache(path).get(key)
    if isinstance(cached, dict) and isinstance(cached.get("select_max"), int):
        host.TUNED[key] = {**cached, "source": "cache"}
        return Strategy(cached["select_max"])
    t0 = time.perf_counter()
    seconds = measure(make_runner, _first_lanes(x, block_lanes * len(devices)), shared)
    best = min(seconds, key=seconds.get)
    chosen = best if seconds[best] * MARGIN < seconds[default] else default
    entry = {"select_max": chosen.select_max, "strategy": chosen.name,
             "seconds": {c.name: round(s, 6) for c, s in seconds.items()},
             "autotune_seconds": round(time.perf_counter() - t0, 3)}
    host.TUNED[key] = {**entry, "source": "measured"}
    _write_cache(path, key, entry)
    return chosen
