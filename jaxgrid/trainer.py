"""``jaxgrid.train``: every seed of every setting of a sweep in one compiled call."""

from __future__ import annotations

import itertools
import time
from collections.abc import Sequence
from typing import Any

import jax
import numpy as np

from jaxgrid import episodic, loop
from jaxgrid.envs import REGISTRY, Environment, make
from jaxgrid.learners import ALGORITHMS
from jaxgrid.result import Result
from jaxgrid.rng import lane_keys
from jaxgrid.schedules import Schedule, as_schedule
from jaxgrid.validation import (
    as_sweep_list,
    check_choice,
    check_env_params,
    check_in_range,
    check_int,
)

#: Default budget for per-episode records held at once (bytes); larger sweeps are chunked.
DEFAULT_MEMORY_BUDGET = 2 * 1024**3


def resolve_env(env: Environment | str) -> Environment:
    if isinstance(env, Environment):
        return env
    if isinstance(env, str):
        return make(env)
    raise TypeError(
        f"env must be an Environment or one of {', '.join(map(repr, REGISTRY))}, got {env!r}"
    )


def resolve_devices(devices: int | Sequence[jax.Device] | None) -> tuple[jax.Device, ...]:
    """The devices the seed axis is sharded over (default: all local devices)."""
    available = jax.local_devices()
    if devices is None:
        return tuple(available)
    if isinstance(devices, int) and not isinstance(devices, bool):
        if not 1 <= devices <= len(available):
            raise ValueError(
                f"devices must be between 1 and {len(available)} (the local device count), "
                f"got {devices}"
            )
        return tuple(available[:devices])
    devs = tuple(devices)
    if not devs:
        raise ValueError("devices must not be empty")
    return devs


class Sweep:
    """The settings grid of a call to :func:`train`, built and validated on the host."""

    def __init__(
        self,
        env: Environment,
        *,
        alpha: Any,
        gamma: Any,
        epsilon: Any,
        n_episodes: int,
        env_params: dict[str, Any] | None,
    ) -> None:
        self.env = env
        axes: list[str] = []
        coords: dict[str, list[Any]] = {}
        self.values: dict[str, list[Any]] = {}

        alphas, swept = as_sweep_list("alpha", alpha)
        for i, a in enumerate(alphas):
            check_in_range(_item("alpha", i, swept), a, 0.0, 1.0, lo_open=True)
        self._add("alpha", [float(a) for a in alphas], swept, axes, coords)

        gammas, swept = as_sweep_list("gamma", gamma)
        for i, g in enumerate(gammas):
            check_in_range(_item("gamma", i, swept), g, 0.0, 1.0)
        self._add("gamma", [float(g) for g in gammas], swept, axes, coords)

        if isinstance(epsilon, list | tuple):
            if not epsilon:
                raise ValueError("epsilon sweep list is empty; give at least one value")
            schedules, swept = [as_schedule(e) for e in epsilon], True
        else:
            schedules, swept = [as_schedule(epsilon)], False
        self.eps_table = np.stack([_schedule_table(s, n_episodes) for s in schedules])
        self.schedules = schedules
        self._add("epsilon", list(range(len(schedules))), swept, axes, coords)
        if swept:
            coords["epsilon"] = [_schedule_coord(s) for s in schedules]

        env_params = dict(env_params or {})
        names = env.param_names()
        for key in env_params:
            if key not in names:
                check_env_params(env, {key: None})  # raises with a did-you-mean hint
        self.param_settings: dict[str, list[np.ndarray]] = {}
        for key, raw in env_params.items():
            shape = env.param_shape(key)
            options, swept = _param_options(key, raw, shape)
            checked = []
            for i, v in enumerate(options):
                try:
                    params = check_env_params(env, {key: v})
                except (ValueError, TypeError) as err:
                    where = f" (sweep item {i})" if swept else ""
                    raise type(err)(f"{err}{where}") from None
                checked.append(np.asarray(getattr(params, key)))
            self.param_settings[key] = checked
            self._add(key, checked, swept, axes, coords)
            if swept:
                coords[key] = [_coord(v) for v in checked]
        self.axes = tuple(axes)
        self.coords = coords
        self.shape = tuple(len(coords[a]) for a in axes)

    def _add(self, name, values, swept, axes, coords) -> None:
        self.values[name] = values
        if swept:
            axes.append(name)
            coords[name] = list(values)

    @property
    def n_settings(self) -> int:
        return int(np.prod(self.shape, dtype=np.int64)) if self.shape else 1

    def setting_arrays(self) -> dict[str, np.ndarray]:
        """Per-setting values (flattened sweep grid, C order) of every argument."""
        names = ["alpha", "gamma", "epsilon", *self.param_settings]
        choices = []
        for n in names:
            if n in self.axes:
                choices.append(range(len(self.values[n])))
            else:
                choices.append([0])
        combos = list(itertools.product(*choices))
        out: dict[str, np.ndarray] = {}
        for j, n in enumerate(names):
            idx = [c[j] for c in combos]
            if n in ("alpha", "gamma"):
                out[n] = np.asarray([self.values[n][i] for i in idx], np.float32)
            elif n == "epsilon":
                out[n] = np.asarray(idx, np.int32)
            else:
                out[n] = np.stack([self.param_settings[n][i] for i in idx])
        return out

    def describe(self, index: int) -> str:
        if not self.axes:
            return "the only setting"
        combo = np.unravel_index(index, self.shape)
        return ", ".join(f"{a}={self.coords[a][i]}" for a, i in zip(self.axes, combo, strict=True))


def _item(name: str, i: int, swept: bool) -> str:
    return f"{name}[{i}]" if swept else name


def _schedule_table(s: Schedule, n_episodes: int) -> np.ndarray:
    values = s.values(n_episodes)
    bad = np.flatnonzero(~((values >= 0) & (values <= 1)))
    if bad.size:
        raise ValueError(
            f"epsilon schedule {s} gives {values[bad[0]]!r} at episode {bad[0]}; "
            "epsilon must be in [0, 1]"
        )
    return values


def _schedule_coord(s: Schedule) -> Any:
    try:
        return float(s.label)
    except ValueError:
        return s.label


def _coord(v: np.ndarray) -> Any:
    """A label for one setting: float32 values print as the shortest decimal (0.8, not
    0.800000011920929)."""
    if v.ndim == 0:
        if np.issubdtype(v.dtype, np.floating):
            return float(np.format_float_positional(v[()], unique=True, trim="-"))
        return v.item()
    return tuple(_coord(x) for x in v)


def _param_options(key: str, raw: Any, shape: tuple[int, ...]) -> tuple[list[Any], bool]:
    arr = np.asarray(raw) if not isinstance(raw, list | tuple) else None
    if shape == ():
        return as_sweep_list(f"env_params[{key!r}]", raw)
    # Vector-valued field: one setting has `shape`, a sweep is a list of such arrays.
    if arr is not None and arr.shape == shape:
        return [arr], False
    if isinstance(raw, list | tuple) and raw and np.asarray(raw[0]).shape == shape:
        return list(raw), True
    if isinstance(raw, list | tuple) and not raw:
        raise ValueError(f"env_params[{key!r}] sweep list is empty; give at least one value")
    if isinstance(raw, list | tuple) and np.asarray(raw).shape == shape:
        return [np.asarray(raw)], False
    got = np.shape(raw)
    raise ValueError(
        f"env_params[{key!r}] must have shape {shape} (or be a list of such arrays), got shape "
        f"{got}"
    )


def train(
    env: Environment | str,
    *,
    algo: str = "q_learning",
    alpha: Any = 0.1,
    gamma: Any = 0.99,
    epsilon: Any = 0.1,
    n_episodes: int = 1000,
    max_steps: int = 100,
    n_seeds: int = 1000,
    seed: int = 0,
    env_params: dict[str, Any] | None = None,
    first_seed: int = 0,
    tie_break: str = "first",
    q_init: float | np.ndarray = 0.0,
    discounted: bool = False,
    devices: int | Sequence[jax.Device] | None = None,
    chunk_seeds: int | None = None,
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
    progress: bool | None = None,
    planning_steps: int | list[int] | None = None,
    temperature: float | list[float] | None = None,
    alpha_baseline: float | list[float] | None = None,
    alpha_critic: float | list[float] | None = None,
    _learn: bool = True,
) -> Result:
    """Train ``n_seeds`` agents for every setting of a sweep, in one compiled call.

    Any of ``alpha``, ``gamma``, ``epsilon`` and each ``env_params`` value may be a list;
    lists become sweep axes (in that argument order) and every setting trains
    ``n_seeds`` independent agents. ``epsilon`` is a number, a
    :class:`~jaxgrid.schedules.Schedule`, a schedule string such as
    ``"linear:1.0:0.01:1000"`` or ``"exp:1.0:0.99"``, a 1-D NumPy array of
    ``n_episodes`` per-episode values, or a list of these.

    Seed ``i`` of every setting uses the key ``fold_in(PRNGKey(seed), i)``, so its
    result depends only on ``(seed, setting, i)`` and settings are compared with common
    random numbers. Each agent plays ``n_episodes`` episodes of at most ``max_steps``
    steps; see :mod:`jaxgrid.loop` for the exact step semantics.

    Args:
      env: an :class:`~jaxgrid.envs.Environment` or a registered name (``"simple"``,
        ``"windy"``, ``"stochastic"``, ``"explicit"``, ``"frozenlake"``,
        ``"cliffwalking"``).
      algo: ``"q_learning"``, ``"sarsa"``, ``"expected_sarsa"``, ``"double_q_learning"``
        (:mod:`jaxgrid.loop`) or ``"dyna_q"``, ``"reinforce"``, ``"actor_critic"``,
        ``"mc_control"`` (:mod:`jaxgrid.episodic`; for ``reinforce`` and ``actor_critic``
        ``alpha`` is the policy step size, ``q_init`` the initial logits and ``epsilon``
        is unused, so it may not be swept).
      alpha: step size in (0, 1]. gamma: discount in [0, 1]. epsilon: in [0, 1].
      first_seed: index of the first seed, so that ``train(..., first_seed=k, n_seeds=m)``
        reproduces seeds ``k .. k+m-1`` of a larger run exactly (for sharding by hand).
      tie_break: ``"first"`` (``np.argmax``, the tutorial's) or ``"random"``.
      q_init: initial value of every Q entry, or an array ``[S, A]`` (or
        ``[*sweep, seed, S, A]``-compatible ``[n_lanes, S, A]``) of initial tables.
      discounted: also record each episode's discounted return.
      devices: number of local devices (or the devices) to shard seeds over.
      chunk_seeds: lanes per compiled call; by default sized from ``memory_budget``.
      progress: show a progress bar over chunks (default: when there is more than one).
      planning_steps: Dyna-Q planning updates per real step (default 0), an integer >= 0.
      temperature: softmax temperature of ``reinforce`` and ``actor_critic`` (default 1), > 0.
      alpha_baseline: ``reinforce``'s baseline step size in [0, 1] (default 0.1).
      alpha_critic: ``actor_critic``'s critic step size in (0, 1] (default 0.1).
        Each of these four may be a list (a sweep axis, after the ``env_params`` axes) and
        is rejected with a ``ValueError`` for an algorithm that does not use it.

    Returns:
      A :class:`~jaxgrid.result.Result`.
    """
    t_start = time.perf_counter()
    env = resolve_env(env)
    algo = check_choice("algorithm", algo, ALGORITHMS + episodic.ALGORITHMS)
    extra = episodic.check_extra(
        algo,
        {
            "planning_steps": planning_steps,
            "temperature": temperature,
            "alpha_baseline": alpha_baseline,
            "alpha_critic": alpha_critic,
        },
    )
    if algo in episodic.ALGORITHMS and not _learn:
        raise ValueError(f"_learn=False is only supported by {', '.join(map(repr, ALGORITHMS))}")
    softmax = algo in episodic.ALGORITHMS and algo not in episodic.EPSILON_GREEDY
    if softmax and isinstance(epsilon, list | tuple):
        raise ValueError(f"epsilon is not used by {algo!r} (a softmax policy); don't sweep it")
    tie_break = check_choice("tie_break", tie_break, ("first", "random"))
    n_episodes = check_int("n_episodes", n_episodes, minimum=1)
    max_steps = check_int("max_steps", max_steps, minimum=1)
    n_seeds = check_int("n_seeds", n_seeds, minimum=1)
    seed = check_int("seed", seed, minimum=0)
    first_seed = check_int("first_seed", first_seed, minimum=0)
    if first_seed + n_seeds > 2**32:
        raise ValueError(f"seed indices must stay below 2**32, got first_seed={first_seed}")
    if max_steps >= 2**31 - 1 or n_episodes * max_steps >= 2**31:
        raise ValueError(
            f"n_episodes * max_steps must be below 2**31 per seed, got {n_episodes} * {max_steps}"
        )
    sweep = Sweep(
        env,
        alpha=alpha,
        gamma=gamma,
        epsilon=epsilon,
        n_episodes=n_episodes,
        env_params=env_params,
    )
    devs = resolve_devices(devices)
    S, A = env.n_states, env.n_actions
    n_lanes = sweep.n_settings * n_seeds
    q0_all = _initial_tables(q_init, S, A, n_lanes * episodic.n_extra_settings(extra))
    config = _config(env, algo, sweep, n_episodes, max_steps, n_seeds, seed, first_seed,
                     tie_break, q_init, devs)
    if algo in episodic.ALGORITHMS:
        return episodic.train_episodic(
            env, sweep, extra, algo=algo, n_episodes=n_episodes, max_steps=max_steps,
            n_seeds=n_seeds, seed=seed, first_seed=first_seed, tie_break=tie_break,
            q0_all=q0_all, discounted=bool(discounted), devices=devs, config=config,
            t_start=t_start,
        )
    unit = loop.LANE_QUANTUM * len(devs)
    per_lane = n_episodes * (8 + (4 if discounted else 0)) + S * A * 8
    if chunk_seeds is None:
        chunk = max(unit, (memory_budget // per_lane) // unit * unit)
    else:
        chunk = check_int("chunk_seeds", chunk_seeds, minimum=1)
        if chunk * per_lane > memory_budget:
            need = unit * per_lane
            raise ValueError(
                f"chunk_seeds={chunk} needs about {chunk * per_lane / 2**20:.0f} MiB, over "
                f"memory_budget={memory_budget} bytes; at least {need} bytes are needed for "
                f"one block of {unit} lanes"
            )
        chunk = -(-chunk // unit) * unit
    if unit * per_lane > memory_budget:
        raise ValueError(
            f"memory_budget={memory_budget} bytes is too small for one chunk of {unit} lanes "
            f"(about {unit * per_lane} bytes); raise memory_budget"
        )
    chunk = min(chunk, -(-n_lanes // unit) * unit)
    block, chunk = loop.block_layout(chunk, len(devs))
    spec = loop.LoopSpec(
        env=env,
        algo=algo,
        n_episodes=n_episodes,
        tie_break=tie_break,
        learn=_learn,
        discounted=bool(discounted),
        lanes_per_block=block,
    )

    settings = sweep.setting_arrays()
    setting_of_lane = np.repeat(np.arange(sweep.n_settings), n_seeds)
    seed_of_lane = np.tile(np.arange(first_seed, first_seed + n_seeds), sweep.n_settings)
    runner = loop.compiled_runner(spec, devs)
    eps_table = jax.numpy.asarray(sweep.eps_table)
    max_steps_arr = np.int32(max_steps)

    returns = np.empty((n_lanes, n_episodes), np.float32)
    lengths = np.empty((n_lanes, n_episodes), np.int32)
    disc = np.empty((n_lanes, n_episodes), np.float32) if discounted else None
    q = np.empty((n_lanes, S * A), np.float32)
    explore = np.empty(n_lanes, np.int64)
    visited = np.empty(n_lanes, np.int32)
    steps = np.zeros(n_lanes, np.int64)

    starts = list(range(0, n_lanes, chunk))
    bar = _progress_bar(len(starts), progress, n_lanes)
    try:
        for lo in starts:
            hi = min(lo + chunk, n_lanes)
            inputs = _lane_inputs(
                env,
                settings,
                setting_of_lane[lo:hi],
                seed_of_lane[lo:hi],
                seed,
                q0_all[lo:hi] if q0_all.shape[0] > 1 else q0_all,
                chunk,
            )
            out = runner(inputs, eps_table, max_steps_arr, np.int32(1))
            n = hi - lo
            returns[lo:hi] = np.asarray(out.returns)[:n]
            lengths[lo:hi] = np.asarray(out.lengths)[:n]
            if disc is not None:
                disc[lo:hi] = np.asarray(out.discounted)[:n]
            q[lo:hi] = np.asarray(out.q)[:n]
            explore[lo:hi] = np.asarray(out.explore)[:n]
            visited[lo:hi] = np.asarray(out.visited)[:n]
            steps[lo:hi] = np.asarray(out.steps)[:n]
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()

    _check_finite(sweep, n_seeds, returns, q)
    shape = (*sweep.shape, n_seeds)
    return Result(
        returns=returns.reshape(*shape, n_episodes),
        lengths=lengths.reshape(*shape, n_episodes),
        q=q.reshape(*shape, S, A),
        explore_counts=explore.reshape(shape),
        states_visited=visited.reshape(shape),
        discounted_returns=None if disc is None else disc.reshape(*shape, n_episodes),
        axes=sweep.axes,
        coords=sweep.coords,
        config=config,
        total_steps=int(steps.sum()),
        wall_time=time.perf_counter() - t_start,
    )


def _config(env, algo, sweep, n_episodes, max_steps, n_seeds, seed, first_seed, tie_break,
            q_init, devs) -> dict[str, Any]:
    return {
        "env": repr(env),
        "env_name": env.name,
        "algo": algo,
        "alpha": sweep.values["alpha"] if "alpha" in sweep.axes else sweep.values["alpha"][0],
        "gamma": sweep.values["gamma"] if "gamma" in sweep.axes else sweep.values["gamma"][0],
        "epsilon": [str(s) for s in sweep.schedules]
        if "epsilon" in sweep.axes
        else str(sweep.schedules[0]),
        "env_params": {
            k: ([_coord(v) for v in vals] if k in sweep.axes else _coord(vals[0]))
            for k, vals in sweep.param_settings.items()
        },
        "n_episodes": n_episodes,
        "max_steps": max_steps,
        "n_seeds": n_seeds,
        "seed": seed,
        "first_seed": first_seed,
        "tie_break": tie_break,
        "q_init": q_init if np.ndim(q_init) == 0 else "array",
        "devices": len(devs),
    }


def _initial_tables(q_init: Any, S: int, A: int, n_lanes: int) -> np.ndarray:
    arr = np.asarray(q_init, np.float32)
    if arr.ndim == 0:
        if not np.isfinite(arr):
            raise ValueError(f"q_init must be finite, got {q_init!r}")
        return np.full((1, S * A), arr, np.float32)
    if arr.shape[-2:] != (S, A):
        raise ValueError(
            f"q_init must be a number or have trailing shape {(S, A)}, got {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError("q_init must be finite; it contains NaN or inf")
    flat = arr.reshape(-1, S * A)
    if flat.shape[0] == 1:
        return flat
    if flat.shape[0] != n_lanes:
        raise ValueError(
            f"q_init holds {flat.shape[0]} tables but the sweep has {n_lanes} lanes "
            "(settings x seeds)"
        )
    return flat


def _lane_inputs(env, settings, setting_idx, seed_idx, seed, q0, chunk) -> loop.LaneInputs:
    n = len(setting_idx)

    def padded(a: np.ndarray) -> np.ndarray:
        return loop.pad_lanes(a, chunk)

    # Keys for the padded length, so every chunk of a run reuses one compiled key function.
    keys = lane_keys(seed, padded(seed_idx))
    live = np.zeros(chunk, bool)
    live[:n] = True
    q0 = np.broadcast_to(q0, (n, q0.shape[-1])) if q0.shape[0] == 1 else q0
    return loop.LaneInputs(
        k0=keys[:, 0],
        k1=keys[:, 1],
        alpha=padded(settings["alpha"][setting_idx]),
        gamma=padded(settings["gamma"][setting_idx]),
        eps_row=padded(settings["epsilon"][setting_idx]),
        live=live,
        q0=padded(np.ascontiguousarray(q0, np.float32)),
        env_params=loop.lane_env_params(env, settings, setting_idx, chunk),
    )


def _check_finite(sweep: Sweep, n_seeds: int, returns: np.ndarray, q: np.ndarray) -> None:
    for name, arr in (("returns", returns), ("Q-values", q)):
        bad = ~np.isfinite(arr)
        if bad.any():
            lane = int(np.argwhere(bad)[0][0])
            raise FloatingPointError(
                f"non-finite {name} for setting {sweep.describe(lane // n_seeds)}, seed "
                f"{lane % n_seeds}; check the rewards and q_init"
            )


def _progress_bar(total: int, progress: bool | None, n_lanes: int):
    if progress is False or (progress is None and total <= 1):
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return None
    return tqdm(total=total, unit="chunk", desc=f"jaxgrid: {n_lanes} lanes")
