"""``jaxgrid.train``: every seed of every setting of a sweep in one compiled call."""

from __future__ import annotations

import itertools
import time
from collections.abc import Sequence
from typing import Any

import jax
import numpy as np

try:  # NumPy >= 2
    from numpy._core import multiarray as _np_multiarray
except ImportError:  # pragma: no cover - NumPy 1.x
    from numpy.core import multiarray as _np_multiarray

from jaxgrid import algorithms, episodic, loop, memory
from jaxgrid.envs import REGISTRY, Environment, make
from jaxgrid.result import Result
from jaxgrid.schedules import Schedule, as_schedule
from jaxgrid.validation import (
    as_sweep_list,
    check_choice,
    check_env_params,
    check_in_range,
    check_int,
    plural,
)

#: Default budget (bytes) for what one compiled call holds on the device (its lanes'
#: records and tables); larger sweeps run as several equal calls. Calls of at most 256
#: MiB reuse their device buffers instead of touching fresh memory: 10^5 seeds x 1000
#: episodes of the 4x4 grid took 4.3-4.6 s in calls of 128-512 MiB and 5.0-7.1 s in one
#: 830 MiB call.
DEFAULT_MEMORY_BUDGET = 256 * 1024**2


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
        extra: dict[str, tuple[list[Any], bool]] | None = None,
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
        # Learner-specific hyperparameters (validated by algorithms.check_extra) come last.
        self.extra = dict(extra or {})
        for name, (values, swept) in self.extra.items():
            self._add(name, list(values), swept, axes, coords)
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
        names = ["alpha", "gamma", "epsilon", *self.param_settings, *self.extra]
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
            elif n in ("epsilon", "planning_steps"):
                vals = idx if n == "epsilon" else [self.values[n][i] for i in idx]
                out[n] = np.asarray(vals, np.int32)
            elif n in self.extra:
                out[n] = np.asarray([self.values[n][i] for i in idx], np.float32)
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


def _lane_bytes(n_episodes: int, n_entries: int, discounted: bool, episode_buffer: int) -> int:
    """Bytes one lane holds during a call: its per-episode records (returns, lengths) and
    tables, plus, for the episodic learners, its episode buffers (states, actions, rewards,
    returns of ``episode_buffer`` steps), counted twice for the loop's carried copy."""
    return (n_episodes * (8 + (4 if discounted else 0)) + n_entries * 8
            + 2 * 16 * episode_buffer)


class Plan:
    """Everything :func:`train` derives from its arguments, validated on the host.

    The sweep grid (with the learner's extra hyperparameters as its last axes), the
    initial tables, the run's configuration record, and :meth:`run_lanes`, which trains
    any subset of lanes in one compiled call. A *lane* is one seed of one setting;
    global lane ``k`` is seed ``first_seed + k % n_seeds`` of setting ``k // n_seeds``
    (C order over the sweep axes). :func:`train` and :func:`jaxgrid.sweep.run_sweep` both
    use it, so a lane's numbers never depend on how the lanes are chunked.
    """

    def __init__(
        self,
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
        planning_steps: int | list[int] | None = None,
        temperature: float | list[float] | None = None,
        alpha_baseline: float | list[float] | None = None,
        alpha_critic: float | list[float] | None = None,
        _learn: bool = True,
    ) -> None:
        env = resolve_env(env)
        algo = check_choice("algorithm", algo, algorithms.ALGORITHMS)
        extra = algorithms.check_extra(
            algo,
            {
                "planning_steps": planning_steps,
                "temperature": temperature,
                "alpha_baseline": alpha_baseline,
                "alpha_critic": alpha_critic,
            },
        )
        self.episodic = algo in algorithms.EPISODIC_ALGORITHMS
        if self.episodic and not _learn:
            raise ValueError(
                "_learn=False is only supported by "
                f"{', '.join(map(repr, algorithms.LOOP_ALGORITHMS))}"
            )
        if algo in algorithms.SOFTMAX and isinstance(epsilon, list | tuple):
            raise ValueError(f"epsilon is not used by {algo!r} (a softmax policy); don't sweep it")
        tie_break = check_choice("tie_break", tie_break, ("first", "random"))
        n_episodes = check_int("n_episodes", n_episodes, minimum=1)
        max_steps = check_int("max_steps", max_steps, minimum=1)
        n_seeds = check_int("n_seeds", n_seeds, minimum=1)
        seed = check_int("seed", seed, minimum=0)
        first_seed = check_int("first_seed", first_seed, minimum=0)
        if first_seed + n_seeds > 2**32:
            raise ValueError(
                f"first_seed + n_seeds must be at most 2**32 (seed indices are uint32), got "
                f"first_seed={first_seed}, n_seeds={n_seeds}"
            )
        if max_steps >= 2**31 - 1 or n_episodes * max_steps >= 2**31:
            raise ValueError(
                f"n_episodes * max_steps must be below 2**31 per seed, got {n_episodes} * "
                f"{max_steps}"
            )
        self.sweep = Sweep(
            env,
            alpha=alpha,
            gamma=gamma,
            epsilon=epsilon,
            n_episodes=n_episodes,
            env_params=env_params,
            extra=extra,
        )
        self.env, self.algo, self.devices = env, algo, resolve_devices(devices)
        self.n_episodes, self.max_steps = n_episodes, max_steps
        self.n_seeds, self.seed, self.first_seed = n_seeds, seed, first_seed
        self.tie_break, self.discounted, self.learn = tie_break, bool(discounted), bool(_learn)
        S, A = env.n_states, env.n_actions
        self.n_lanes = self.sweep.n_settings * n_seeds
        self.q0_all = _initial_tables(q_init, S, A, self.n_lanes)
        self.lane_bytes = _lane_bytes(n_episodes, S * A, self.discounted,
                                      max_steps if self.episodic else 0)
        self.config = _config(self, q_init)
        self._settings = self.sweep.setting_arrays()

    @property
    def lane_unit(self) -> int:
        """Lanes per call are a multiple of this (one vector quantum per device)."""
        return loop.LANES_PER_BLOCK * len(self.devices)

    def call_size(self, n_lanes: int) -> int:
        """Padded lane count of a compiled call that trains ``n_lanes`` lanes."""
        if self.episodic:
            return -(-n_lanes // self.lane_unit) * self.lane_unit
        return loop.block_layout(n_lanes, len(self.devices))[1]

    def run_lanes(self, lanes: np.ndarray, call_size: int,
                  into: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
        """Train the global lanes ``lanes`` in one compiled call of ``call_size`` lanes.

        Returns host arrays with a leading axis ``len(lanes)``: ``returns``, ``lengths``,
        ``discounted`` (if recorded), ``q`` ``[n, S*A]``, ``explore``, ``visited``,
        ``steps``, written into the arrays of ``into`` where given. Calls with the same
        ``call_size`` reuse one compilation.
        """
        return self.collect(self.launch(lanes, call_size), into)

    def launch(self, lanes: np.ndarray, call_size: int) -> tuple[np.ndarray, Any]:
        """Start the compiled call of :meth:`run_lanes` and return without waiting for it
        (JAX dispatches asynchronously); :meth:`collect` copies its results to the host."""
        n = len(lanes)
        pad = np.concatenate([lanes, np.full(call_size - n, lanes[-1])])
        setting_idx = pad // self.n_seeds
        seed_idx = self.first_seed + pad % self.n_seeds
        q0 = self.q0_all[pad] if self.q0_all.shape[0] > 1 else self.q0_all
        s = self._settings
        eps_table = jax.numpy.asarray(self.sweep.eps_table)
        if self.episodic:
            spec = episodic.EpisodicSpec(
                env=self.env, algo=self.algo, n_episodes=self.n_episodes,
                max_steps=self.max_steps, tie_break=self.tie_break, discounted=self.discounted,
            )
            x = episodic.lane_inputs(self.env, s, setting_idx, seed_idx, self.seed, q0)
            out = episodic.compiled_runner(spec, self.devices)(x, eps_table, np.int32(1))
        else:
            block, size = loop.block_layout(call_size, len(self.devices))
            if size != call_size:
                raise ValueError(f"call_size {call_size} is not a block layout ({size})")
            spec = loop.LoopSpec(
                env=self.env, algo=self.algo, n_episodes=self.n_episodes,
                tie_break=self.tie_break, learn=self.learn, discounted=self.discounted,
                lanes_per_block=block,
            )
            live = np.arange(call_size) < n
            x = loop.lane_inputs(self.env, s, setting_idx, seed_idx, self.seed, q0, live)
            runner = loop.compiled_runner(spec, self.devices)
            out = runner(x, eps_table, np.int32(self.max_steps), np.int32(1))
        return lanes, out

    def collect(self, launched: tuple[np.ndarray, Any],
                into: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
        """Wait for a :meth:`launch`, check finiteness and copy its outputs to the host."""
        lanes, out = launched
        n = len(lanes)
        for what, flag in (("returns", out.finite_returns), ("values", out.finite_q)):
            bad = ~to_host(flag, n)
            if bad.any():
                k = int(lanes[int(np.argmax(bad))])
                raise FloatingPointError(
                    f"non-finite {what} for setting {self.sweep.describe(k // self.n_seeds)}, "
                    f"seed {self.first_seed + k % self.n_seeds}; check the step sizes, "
                    "rewards and q_init"
                )
        arrays = self.empty_arrays(n) if into is None else into
        for name, device in (("returns", out.returns), ("lengths", out.lengths), ("q", out.q),
                             ("explore", out.explore), ("visited", out.visited),
                             ("steps", out.steps), ("discounted", out.discounted)):
            if name in arrays:
                to_host(device, n, arrays[name])
        return arrays

    def host_bytes(self, n: int) -> int:
        """Bytes of the host arrays :meth:`empty_arrays` makes for ``n`` lanes."""
        E, SA = self.n_episodes, self.env.n_states * self.env.n_actions
        return n * (E * (12 if self.discounted else 8) + 4 * SA + 20)

    def empty_arrays(self, n: int) -> dict[str, np.ndarray]:
        """Host arrays for the outputs of ``n`` lanes (see :meth:`run_lanes`)."""
        E, SA = self.n_episodes, self.env.n_states * self.env.n_actions
        shapes = {"returns": ((E,), np.float32), "lengths": ((E,), np.int32),
                  "q": ((SA,), np.float32), "explore": ((), np.int64),
                  "visited": ((), np.int32), "steps": ((), np.int64)}
        if self.discounted:
            shapes["discounted"] = ((E,), np.float32)
        return {k: host_empty((n, *shape), dtype) for k, (shape, dtype) in shapes.items()}

    def result(self, arrays: dict[str, np.ndarray], n_seeds: int, wall_time: float) -> Result:
        """A :class:`Result` from lane-first arrays over every setting x ``n_seeds`` seeds."""
        S, A = self.env.n_states, self.env.n_actions
        shape = (*self.sweep.shape, n_seeds)
        disc = arrays.get("discounted")
        return Result(
            returns=arrays["returns"].reshape(*shape, self.n_episodes),
            lengths=arrays["lengths"].reshape(*shape, self.n_episodes),
            q=arrays["q"].reshape(*shape, S, A),
            explore_counts=arrays["explore"].reshape(shape),
            states_visited=arrays["visited"].reshape(shape),
            discounted_returns=None if disc is None else disc.reshape(*shape, self.n_episodes),
            axes=self.sweep.axes,
            coords=self.sweep.coords,
            config=self.config,
            total_steps=int(arrays["steps"].sum()),
            wall_time=wall_time,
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
    """Train ``n_seeds`` agents for every setting of a sweep, in compiled calls over lanes.

    Any of ``alpha``, ``gamma``, ``epsilon``, each ``env_params`` value and each
    learner-specific hyperparameter may be a list; lists become sweep axes (in that
    argument order) and every setting trains ``n_seeds`` independent agents. ``epsilon``
    is a number, a :class:`~jaxgrid.schedules.Schedule`, a schedule string such as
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
      algo: ``"q_learning"``, ``"sarsa"``, ``"expected_sarsa"``, ``"double_q_learning"``,
        ``"dyna_q"`` (:mod:`jaxgrid.loop`) or ``"reinforce"``, ``"actor_critic"``,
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
        is rejected with a ``ValueError`` for an algorithm that does not use it
        (:mod:`jaxgrid.algorithms`).

    Returns:
      A :class:`~jaxgrid.result.Result`.
    """
    t_start = time.perf_counter()
    plan = Plan(
        env, algo=algo, alpha=alpha, gamma=gamma, epsilon=epsilon, n_episodes=n_episodes,
        max_steps=max_steps, n_seeds=n_seeds, seed=seed, env_params=env_params,
        first_seed=first_seed, tie_break=tie_break, q_init=q_init, discounted=discounted,
        devices=devices, planning_steps=planning_steps, temperature=temperature,
        alpha_baseline=alpha_baseline, alpha_critic=alpha_critic, _learn=_learn,
    )
    memory_budget = check_int("memory_budget", memory_budget, minimum=1)
    unit, per_lane = plan.lane_unit, plan.lane_bytes
    if unit * per_lane > memory_budget:
        raise ValueError(
            f"memory_budget={memory_budget} bytes is too small for one chunk of {unit} lanes "
            f"(about {unit * per_lane} bytes); raise memory_budget"
        )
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
    # Equal calls: n lanes over the fewest calls of at most `chunk` lanes, so that the
    # last call is not mostly padding (every call has one shape: one compilation).
    n_calls = -(-plan.n_lanes // chunk)
    chunk = plan.call_size(-(-plan.n_lanes // n_calls))
    # The results are held at once on the host, and one call's buffers on the device.
    memory.require(
        plan.host_bytes(plan.n_lanes) + chunk * per_lane,
        f"train() of {plural(plan.sweep.n_settings, 'setting')} x "
        f"{plural(plan.n_seeds, 'seed')} x {plural(plan.n_episodes, 'episode')}",
        "train fewer seeds or episodes per call, or stream the sweep to disk with "
        "jaxgrid.sweep.run_sweep(..., summary_only=True) (`jaxgrid sweep --summary-only`), "
        "which keeps per-episode aggregates instead of per-seed records")

    n_lanes = plan.n_lanes
    # Filled in place, chunk by chunk, straight from the device buffers: the records are
    # copied once and never held twice on the host.
    arrays = plan.empty_arrays(n_lanes)
    starts = list(range(0, n_lanes, chunk))
    bar = _progress_bar(len(starts), progress, n_lanes)
    try:
        # Call k+1 is launched before call k's results are copied: the copy (memory-bound)
        # overlaps the next call's compute instead of leaving the devices idle.
        pending = None
        for lo in [*starts, None]:
            launched = None
            if lo is not None:
                launched = (plan.launch(np.arange(lo, min(lo + chunk, n_lanes)), chunk), lo)
            if pending is not None:
                (done, plo) = pending
                plan.collect(done, {k: v[plo:plo + len(done[0])] for k, v in arrays.items()})
                if bar is not None:
                    bar.update(1)
            pending = launched
    finally:
        if bar is not None:
            bar.close()
    return plan.result(arrays, plan.n_seeds, time.perf_counter() - t_start)


def _config(plan: Plan, q_init: Any) -> dict[str, Any]:
    sweep = plan.sweep

    def value(name: str) -> Any:
        return sweep.values[name] if name in sweep.axes else sweep.values[name][0]

    config = {
        "env": repr(plan.env),
        "env_name": plan.env.name,
        "algo": plan.algo,
        "alpha": value("alpha"),
        "gamma": value("gamma"),
        "epsilon": [str(s) for s in sweep.schedules]
        if "epsilon" in sweep.axes
        else str(sweep.schedules[0]),
        "env_params": {
            k: ([_coord(v) for v in vals] if k in sweep.axes else _coord(vals[0]))
            for k, vals in sweep.param_settings.items()
        },
        "n_episodes": plan.n_episodes,
        "max_steps": plan.max_steps,
        "n_seeds": plan.n_seeds,
        "seed": plan.seed,
        "first_seed": plan.first_seed,
        "tie_break": plan.tie_break,
        "q_init": q_init if np.ndim(q_init) == 0 else "array",
        "devices": len(plan.devices),
    }
    for name in sweep.extra:
        config[name] = value(name)
    if plan.discounted:
        config["discounted"] = True
    if not plan.learn:
        config["learn"] = False
    return config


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


def to_host(x: jax.Array, n: int, into: np.ndarray | None = None) -> np.ndarray:
    """The first ``n`` lanes of a lane-sharded device array, as a host array.

    Each device's buffer is read through a zero-copy view (CPU) and copied once into
    ``into`` (or a new array); ``np.asarray`` of the sharded array would assemble it in a
    buffer of its own first.
    """
    if into is None:
        into = host_empty((n, *x.shape[1:]), x.dtype)
    for shard in x.addressable_shards:
        lo = (shard.index[0].start or 0) if shard.index else 0
        if lo >= n:
            continue
        view = np.asarray(shard.data)
        m = min(n - lo, view.shape[0])
        into[lo:lo + m] = view[:m]
    return into


def host_empty(shape: tuple[int, ...], dtype: Any) -> np.ndarray:
    """``np.empty`` without NumPy's transparent-huge-page advice for this allocation.

    NumPy advises the kernel to back large arrays with huge pages. Where the kernel then
    compacts memory synchronously at each fault and gets none (THP ``defrag=madvise`` on
    the development VMs), first touch of fresh memory is 5x slower: 400 MB filled in
    0.93 s with the advice, 0.18 s without. Result arrays are written once, front to
    back, so they gain little from huge pages anyway.
    """
    toggle = getattr(_np_multiarray, "_set_madvise_hugepage", None)
    if toggle is None:
        return np.empty(shape, dtype)
    previous = toggle(False)
    try:
        return np.empty(shape, dtype)
    finally:
        toggle(previous)


def _progress_bar(total: int, progress: bool | None, n_lanes: int):
    if progress is False or (progress is None and total <= 1):
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return None
    return tqdm(total=total, unit="chunk", desc=f"jaxgrid: {n_lanes} lanes")
