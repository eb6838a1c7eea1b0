"""``jaxgrid.train``: every seed of every setting of a sweep in compiled calls over lanes."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from typing import Any

import jax
import numpy as np

from jaxgrid import config, distributed, learners, memory
from jaxgrid.engine import lanes as L
from jaxgrid.engine import strategy
from jaxgrid.engine.episode_loop import EpisodeSpec
from jaxgrid.engine.episode_loop import run_block as run_episodes
from jaxgrid.engine.step_loop import StepSpec
from jaxgrid.engine.step_loop import run_block as run_steps
from jaxgrid.envs import REGISTRY, Environment, make
from jaxgrid.grid import SweepGrid, coordinate
from jaxgrid.learners import checks
from jaxgrid.result import Result
from jaxgrid.validation import plural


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


class Plan:
    """Everything :func:`train` derives from its settings, validated on the host.

    The sweep grid (with the learner's hyperparameters as its last axes), the initial
    tables, the run's configuration record, and :meth:`run_lanes`, which trains any
    subset of lanes in one compiled call. A *lane* is one seed of one setting; global lane
    ``k`` is seed ``first_seed + k % n_seeds`` of setting ``k // n_seeds`` (C order over
    the sweep axes). :func:`train` and :func:`jaxgrid.sweep.run_sweep` both use it, so a
    lane's numbers never depend on how the lanes are chunked.
    """

    def __init__(self, env: Environment | str, **settings: Any) -> None:
        algo = settings.get("algo", config.BY_NAME["algo"].default)
        if not isinstance(algo, str):
            raise TypeError(f"algo must be a learner's name, got {algo!r}")
        self.learner = learners.get(algo)
        config.check_keywords(algo, settings)
        given = {s.name: settings.get(s.name, s.default) for s in config.SETTINGS}
        for s in config.SETTINGS:
            if s.check is not None and s.role != config.SWEEP:
                given[s.name] = s.check(s.name, given[s.name])
        if not self.learner.uses_epsilon and isinstance(given["epsilon"], list | tuple):
            raise ValueError(f"epsilon is not used by {algo!r} (a softmax policy); don't sweep "
                             "it")
        n_episodes, max_steps, n_seeds = given["n_episodes"], given["max_steps"], given["n_seeds"]
        if given["first_seed"] + n_seeds > 2**32:
            raise ValueError(
                "first_seed + n_seeds must be at most 2**32 (seed indices are uint32), got "
                f"first_seed={given['first_seed']}, n_seeds={n_seeds}")
        if max_steps >= 2**31 - 1 or n_episodes * max_steps >= 2**31:
            raise ValueError(f"n_episodes * max_steps must be below 2**31 per seed, got "
                             f"{n_episodes} * {max_steps}")
        self.env = env = resolve_env(env)
        env.check_run(n_episodes, max_steps)
        self.grid = SweepGrid(
            env, alpha=given["alpha"], gamma=given["gamma"], epsilon=given["epsilon"],
            n_episodes=n_episodes, env_params=given["env_params"],
            hyperparams={h: settings.get(h.name) for h in self.learner.hyperparams})
        self.settings = given
        self.algo, self.devices = algo, resolve_devices(given["devices"])
        self.n_episodes, self.max_steps, self.n_seeds = n_episodes, max_steps, n_seeds
        self.seed, self.first_seed = given["seed"], given["first_seed"]
        self.discounted, self.learn = given["discounted"], given["learn"]
        S, A = env.n_states, env.n_actions
        self.n_lanes = self.grid.n_settings * n_seeds
        self.q0_all = _initial_tables(given["q_init"], S, A, self.n_lanes)
        offered = env.available_actions()
        if offered is not None:
            if algo not in MASKED_ACTION_LEARNERS:
                raise ValueError(
                    f"{env!r} offers different actions in different states; algo={algo!r} "
                    f"does not support that (use one of {', '.join(MASKED_ACTION_LEARNERS)})")
            # an unavailable action is worth -inf: never greedy, never a max, never explored
            self.q0_all = np.where(offered.reshape(-1), self.q0_all, -np.inf).astype(np.float32)
        default = strategy.default_strategy()
        # the loops call a checked copy of the learner: a hook that returns the wrong thing
        # fails while tracing with the learner's and the hook's names (learners.checks)
        hooks = checks.checked(self.learner)
        if self.learner.episodic:
            self.spec: Any = EpisodeSpec(env, hooks, n_episodes, max_steps,
                                         given["tie_break"], self.learn, self.discounted,
                                         default)
        else:
            self.spec = StepSpec(env, hooks, n_episodes, given["tie_break"], self.learn,
                                 self.discounted, default)
        self._tuned = False
        self.lane_bytes = _lane_bytes(n_episodes, S * A, self.discounted,
                                      max_steps if self.learner.episodic else 0)
        self.config = self._record(given["q_init"])
        self._settings = self.grid.setting_arrays()

    # --- settings ---------------------------------------------------------------------
    @property
    def setting_arrays(self) -> dict[str, np.ndarray]:
        """Every sweep setting's value per setting of the grid (flattened, C order):
        ``setting_arrays[name][i]`` is setting ``i``'s ``name`` (``alpha``, ``gamma``, an
        environment parameter, ...), as the lanes receive it
        (:meth:`jaxgrid.grid.SweepGrid.setting_arrays`, computed once)."""
        return self._settings

    # --- layout -----------------------------------------------------------------------
    @property
    def lane_unit(self) -> int:
        """Lanes per call are a multiple of this (one block per device)."""
        return L.LANES_PER_BLOCK * len(self.devices)

    def call_size(self, n_lanes: int) -> int:
        """Padded lane count of a compiled call that trains ``n_lanes`` lanes."""
        return L.block_layout(n_lanes, len(self.devices))[1]

    def host_bytes(self, n: int) -> int:
        """Bytes of the host arrays :meth:`empty_arrays` makes for ``n`` lanes."""
        E, SA = self.n_episodes, self.env.n_states * self.env.n_actions
        return n * (E * (12 if self.discounted else 8) + 4 * SA + 20)

    def empty_arrays(self, n: int) -> dict[str, np.ndarray]:
        """Host arrays for the outputs of ``n`` lanes (see :meth:`run_lanes`)."""
        per = {"E": (self.n_episodes,), "SA": (self.env.n_states * self.env.n_actions,),
               "": ()}
        return {k: L.host_empty((n, *per[shape]), dtype)
                for k, (dtype, shape) in L.OUTPUT_LAYOUT.items()
                if k != "discounted_returns" or self.discounted}

    # --- running ----------------------------------------------------------------------
    def run_lanes(self, lanes: np.ndarray, call_size: int,
                  into: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
        """Train the global lanes ``lanes`` in one compiled call of ``call_size`` lanes.

        Returns host arrays named like :class:`Result`'s fields with a leading axis
        ``len(lanes)`` (``q`` as ``[n, S*A]``, plus ``steps``), written into the arrays of
        ``into`` where given. Calls with the same ``call_size`` reuse one compilation.
        """
        return self.collect(self.launch(lanes, call_size), into)

    def launch(self, lanes: np.ndarray, call_size: int) -> tuple[np.ndarray, Any]:
        """Start the compiled call of :meth:`run_lanes` and return without waiting for it
        (JAX dispatches asynchronously); :meth:`collect` copies its results to the host."""
        n = len(lanes)
        if self.call_size(call_size) != call_size:
            raise ValueError(f"call_size {call_size} is not a block layout")
        pad = np.concatenate([lanes, np.full(call_size - n, lanes[-1])])
        q0 = self.q0_all[pad] if self.q0_all.shape[0] > 1 else self.q0_all
        hp_names = ("alpha", "gamma", *(h.name for h in self.learner.hyperparams))
        x = L.lane_inputs(self.env, self._settings, hp_names, pad // self.n_seeds,
                          self.first_seed + pad % self.n_seeds, self.seed, q0,
                          np.arange(call_size) < n)
        eps_table = jax.numpy.asarray(self.grid.eps_table)
        if self.learner.episodic:
            run_block, shared = run_episodes, (eps_table, np.int32(1))
        else:
            run_block, shared = run_steps, (eps_table, np.int32(self.max_steps), np.int32(1))
        if not self._tuned:
            self._tune(run_block, x, shared)
        return lanes, L.compiled(run_block, self.spec, self.devices)(x, *shared)

    def _tune(self, run_block: Any, x: L.LaneInputs, shared: tuple) -> None:
        """Choose the spec's :class:`~jaxgrid.engine.strategy.Strategy` for this host, once
        per plan (:func:`jaxgrid.engine.strategy.choose`); the numbers do not depend on it."""
        def runner(s: strategy.Strategy) -> Any:
            return L.compiled(run_block, dataclasses.replace(self.spec, strategy=s),
                              self.devices)

        chosen = strategy.choose(self.spec, self.devices, L.LANES_PER_BLOCK,
                                 self.n_lanes * self.n_episodes, runner, x, shared)
        self.spec = dataclasses.replace(self.spec, strategy=chosen)
        self._tuned = True

    def collect(self, launched: tuple[np.ndarray, Any],
                into: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
        """Wait for a :meth:`launch`, check finiteness and copy its outputs to the host."""
        lanes, out = launched
        n = len(lanes)
        for what, flag in (("returns", out.finite_returns), ("values", out.finite_q)):
            bad = ~L.to_host(flag, n)
            if bad.any():
                k = int(lanes[int(np.argmax(bad))])
                raise FloatingPointError(
                    f"non-finite {what} for setting {self.grid.describe(k // self.n_seeds)}, "
                    f"seed {self.first_seed + k % self.n_seeds}; check the step sizes, "
                    "rewards and q_init")
        arrays = self.empty_arrays(n) if into is None else into
        for name, dest in arrays.items():
            L.to_host(getattr(out, name), n, dest)
        return arrays

    def result(self, arrays: dict[str, np.ndarray], n_seeds: int, wall_time: float) -> Result:
        """A :class:`Result` from lane-first arrays over every setting x ``n_seeds`` seeds."""
        shape = (*self.grid.shape, n_seeds)
        per = {"E": (self.n_episodes,), "SA": (self.env.n_states, self.env.n_actions), "": ()}
        fields = {k: arrays[k].reshape(*shape, *per[L.OUTPUT_LAYOUT[k][1]])
                  for k in arrays if k != "steps"}
        return Result(**fields, axes=self.grid.axes, coords=self.grid.coords,
                      config=self.config, total_steps=int(arrays["steps"].sum()),
                      wall_time=wall_time)

    # --- the record -------------------------------------------------------------------
    def _record(self, q_init: Any) -> dict[str, Any]:
        """The run's configuration, as saved with its results (JSON-able)."""
        grid, given = self.grid, self.settings
        record: dict[str, Any] = {"env": repr(self.env), "env_name": self.env.name,
                                  "env_args": self.env.init_args()}
        for s in config.SETTINGS:
            if s.role == config.RUN:
                continue
            if s.name == "epsilon":
                labels = [str(sch) for sch in grid.schedules]
                record["epsilon"] = labels if "epsilon" in grid.axes else labels[0]
            elif s.name == "env_params":
                record["env_params"] = {
                    k: ([coordinate(v) for v in vals] if k in grid.axes else coordinate(vals[0]))
                    for k, vals in grid.param_settings.items()}
            elif s.name == "q_init":
                record["q_init"] = q_init if np.ndim(q_init) == 0 else "array"
            elif s.role == config.SWEEP:
                record[s.name] = grid.value(s.name)
            elif s.name in ("discounted", "learn"):
                if given[s.name] != s.default:  # recorded when not the default
                    record[s.name] = given[s.name]
            else:
                record[s.name] = given[s.name]
        record["devices"] = len(self.devices)
        if self.env.instance_fields:  # recorded only where there are any: other configs
            record["instance_fields"] = list(self.env.instance_fields)  # stay as they were
        for name in grid.hyperparams:
            record[name] = grid.value(name)
        return record


def train(env: Environment | str, **settings: Any) -> Result:
    """Train ``n_seeds`` agents for every setting of a sweep, in compiled calls over lanes.

    Any sweep setting (marked * below) and each ``env_params`` value may be a list; lists
    become sweep axes (in that order, the learner's hyperparameters last) and every
    setting trains ``n_seeds`` independent agents. ``epsilon`` is a number, a
    :class:`~jaxgrid.schedules.Schedule`, a schedule string such as
    ``"linear:1.0:0.01:1000"`` or ``"exp:1.0:0.99"``, a 1-D array of ``n_episodes``
    per-episode values, or a list of these.

    Seed ``i`` of every setting uses the key ``fold_in(PRNGKey(seed), i)``, so its result
    depends only on ``(seed, setting, i)`` and settings are compared with common random
    numbers. Each agent plays ``n_episodes`` episodes of at most ``max_steps`` steps; see
    :mod:`jaxgrid.engine.step_loop` for the step semantics and each learner's module in
    :mod:`jaxgrid.learners` for its rule. ``env`` is an
    :class:`~jaxgrid.envs.Environment` or a registered name; ``q_init`` one value, an
    ``[S, A]`` table or ``[n_lanes, S, A]`` tables (the initial logits for softmax
    learners); ``first_seed=k, n_seeds=m`` reproduces seeds ``k .. k+m-1`` of a larger run
    exactly. A hyperparameter the learner does not take is a ``ValueError``.

    Across processes (after :func:`jaxgrid.distributed.initialize`, every process making
    the same call), each process trains a contiguous share of the lanes on its own
    ``devices`` (local devices) and every process returns the full result, bitwise equal
    to one process's; the progress bar shows on process 0 only.

    Returns a :class:`~jaxgrid.result.Result`.
    """
    t_start = time.perf_counter()
    run = {s.name: settings.pop(s.name, s.default) for s in config.SETTINGS
           if s.role == config.RUN and s.name != "devices"}
    plan = Plan(env, **settings)
    memory_budget = config.BY_NAME["memory_budget"].check("memory_budget", run["memory_budget"])
    chunk_seeds = config.BY_NAME["chunk_seeds"].check("chunk_seeds", run["chunk_seeds"])
    unit, per_lane = plan.lane_unit, plan.lane_bytes
    if unit * per_lane > memory_budget:
        raise ValueError(
            f"memory_budget={memory_budget} bytes is too small for one chunk of {unit} lanes "
            f"(about {unit * per_lane} bytes); raise memory_budget")
    if chunk_seeds is None:
        chunk = max(unit, (memory_budget // per_lane) // unit * unit)
    else:
        chunk = chunk_seeds
        if chunk * per_lane > memory_budget:
            raise ValueError(
                f"chunk_seeds={chunk} needs about {chunk * per_lane / 2**20:.0f} MiB, over "
                f"memory_budget={memory_budget} bytes; at least {unit * per_lane} bytes are "
                f"needed for one block of {unit} lanes")
    # This process's lanes: all of them, or its share across processes (in blocks of the
    # largest process's lane unit, whatever this one's `devices`: every process must
    # compute the same shares).
    n_lanes = plan.n_lanes
    multi = distributed.process_count() > 1
    share_unit = L.LANES_PER_BLOCK * distributed.max_local_devices() if multi else unit
    lo, hi, per = distributed.share(n_lanes, share_unit)
    # Equal calls: its lanes over the fewest calls of at most `chunk` lanes, so that the
    # last call is not mostly padding (every call has one shape: one compilation).
    span = min(per, n_lanes)
    n_calls = -(-span // chunk)
    chunk = plan.call_size(-(-span // n_calls))
    # The results are held at once on the host, and one call's buffers on the device;
    # across processes, also this process's share and the pieces of the gather (twice:
    # on the device and on the host).
    gathering = plan.host_bytes(per) + 2 * distributed.GATHER_BYTES if multi else 0
    memory.require(
        plan.host_bytes(plan.n_lanes) + gathering + chunk * per_lane,
        f"train() of {plural(plan.grid.n_settings, 'setting')} x "
        f"{plural(plan.n_seeds, 'seed')} x {plural(plan.n_episodes, 'episode')}",
        "train fewer seeds or episodes per call, or stream the sweep to disk with "
        "jaxgrid.sweep.run_sweep(..., summary_only=True) (`jaxgrid sweep --summary-only`), "
        "which keeps per-episode aggregates instead of per-seed records")
    if not multi:
        arrays = plan.empty_arrays(n_lanes)
        _run_range(plan, 0, n_lanes, chunk, arrays, run["progress"])
        return plan.result(arrays, plan.n_seeds, time.perf_counter() - t_start)
    # Across processes: this process trains lanes lo .. hi into an array of `per` lanes
    # (the last share may be shorter or empty), then the shares are gathered in order.
    mine, error = plan.empty_arrays(per), None
    try:
        if hi > lo:
            _run_range(plan, lo, hi, chunk, {k: v[:hi - lo] for k, v in mine.items()},
                       run["progress"] if distributed.process_index() == 0 else False)
    except Exception as err:  # noqa: BLE001 - raised on every process by agree()
        error = err
    distributed.agree(error, "training its share of the lanes")
    arrays = plan.empty_arrays(n_lanes)
    for name, part in mine.items():
        distributed.gather_rows(part, arrays[name])
    del mine
    return plan.result(arrays, plan.n_seeds, time.perf_counter() - t_start)


def _run_range(plan: Plan, lo: int, hi: int, chunk: int, arrays: dict[str, np.ndarray],
               progress: bool | None) -> None:
    """Train lanes ``lo .. hi`` in calls of ``chunk`` lanes into ``arrays`` (row 0 = lane
    ``lo``). Call k+1 is launched before call k's results are copied: the copy
    (memory-bound) overlaps the next call's compute instead of leaving the devices idle.
    Results are filled in place straight from the device buffers: copied once, never held
    twice on the host."""
    starts = list(range(lo, hi, chunk))
    bar = _progress_bar(len(starts), progress, hi - lo)
    try:
        pending = None
        for start in [*starts, None]:
            launched = None
            if start is not None:
                launched = (plan.launch(np.arange(start, min(start + chunk, hi)), chunk),
                            start - lo)
            if pending is not None:
                done, at = pending
                plan.collect(done, {k: v[at:at + len(done[0])] for k, v in arrays.items()})
                if bar is not None:
                    bar.update(1)
            pending = launched
    finally:
        if bar is not None:
            bar.close()


train.__signature__ = config.signature()  # type: ignore[attr-defined]
train.__doc__ = f"{train.__doc__}\n{config.settings_doc()}\n"


def _lane_bytes(n_episodes: int, n_entries: int, discounted: bool, episode_buffer: int) -> int:
    """Bytes one lane holds during a call: its per-episode records (returns, lengths) and
    tables, plus, for the episode learners, its episode buffers (states, actions, rewards
    of ``episode_buffer`` steps), counted twice for the loop's carried copy."""
    return (n_episodes * (8 + (4 if discounted else 0)) + n_entries * 8
            + 2 * 16 * episode_buffer)


#: The learners that train on environments whose states offer different actions
#: (:meth:`jaxgrid.envs.Environment.available_actions`): their policies are epsilon-greedy
#: over the rows and their targets a max, an argmax or the action taken, all of which skip
#: the unavailable actions' -inf (an expectation over the row, Expected Sarsa's, does not).
MASKED_ACTION_LEARNERS = ("q_learning", "double_q_learning", "sarsa")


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


def _progress_bar(total: int, progress: bool | None, n_lanes: int):
    if progress is False or (progress is None and total <= 1):
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return None
    return tqdm(total=total, unit="chunk", desc=f"jaxgrid: {n_lanes} lanes")
