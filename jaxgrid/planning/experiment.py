"""``jaxgrid.planning.run``: every run of every setting of a Dyna study in compiled calls.

Hyperparameters given as lists become sweep axes, in the order ``n, alpha, gamma,
epsilon, kappa``; a *setting* is one point of the grid (C order). Run ``i`` of every
setting uses the key ``fold_in(PRNGKey(seed), first_run + i)`` (:func:`jaxgrid.rng.lane_keys`),
so its numbers depend only on ``(seed, setting, first_run + i)``: not on how many runs or
settings run beside it, on chunking or on the devices (tested bitwise). Settings share
random numbers by run (common random numbers: comparisons are paired by run).
"""

from __future__ import annotations

import time
from typing import Any

import jax
import numpy as np

from jaxgrid import rng
from jaxgrid.grid import StudyParam, coordinate, product_grid
from jaxgrid.planning import dyna, loop
from jaxgrid.planning.result import PlanningResult
from jaxgrid.planning.world import World
from jaxgrid.training import resolve_devices
from jaxgrid.validation import check_in_range, check_int, check_run_range, suggest


def _check_n(label: str, v: Any) -> int:
    return check_int(label, v, minimum=0)


def _check_alpha(label: str, v: Any) -> float:
    return check_in_range(label, v, 0.0, 1.0, lo_open=True)


def _check_unit(label: str, v: Any) -> float:
    return check_in_range(label, v, 0.0, 1.0)


def _check_kappa(label: str, v: Any) -> float:
    return check_in_range(label, v, 0.0, np.inf, hi_open=True)


#: The hyperparameters, their order (the sweep axes') and defaults (Figure 8.4's; theta:
#: Example 8.4's 1e-4).
PARAMS = (StudyParam("n", 10, _check_n, np.int32), StudyParam("alpha", 1.0, _check_alpha),
          StudyParam("gamma", 0.95, _check_unit), StudyParam("epsilon", 0.1, _check_unit),
          StudyParam("kappa", 1e-4, _check_kappa), StudyParam("theta", 1e-4, _check_kappa))
#: Each learner's hyperparameters (the others are unused and held at 0).
LEARNER_PARAMS = {"dyna_q": ("n", "alpha", "gamma", "epsilon"),
                  "dyna_q_plus": ("n", "alpha", "gamma", "epsilon", "kappa"),
                  "prioritized_sweeping": ("n", "alpha", "gamma", "epsilon", "theta")}
LEARNERS = tuple(LEARNER_PARAMS)
#: Calls are padded to a multiple of this many runs per device (the float32 lanes of AVX2).
LANES = 8


def run(learner: str, world: World, *, n_steps: int, n_runs: int = 20, seed: int = 0,
        first_run: int = 0, record_every: int = 1, untried: bool | None = None,
        queue_size: int | None = None, solved_within: float | None = None,
        snapshot_at: Any = None, stop_when_solved: bool = False, devices: Any = None,
        chunk_runs: int = 4096, **hyperparams: Any) -> PlanningResult:
    """Run ``learner`` for ``n_steps`` continuing time steps in ``world``, ``n_runs`` runs per
    setting (:mod:`jaxgrid.planning.dyna` gives the algorithm and its random draws).

    ``learner`` is ``"dyna_q"`` (hyperparameters ``n``, ``alpha``, ``gamma``, ``epsilon``),
    ``"dyna_q_plus"`` (and ``kappa``, the exploration bonus ``kappa sqrt(tau)`` of
    planning) or ``"prioritized_sweeping"`` (:mod:`jaxgrid.planning.sweeping`: ``n``
    updates at most per step, the threshold ``theta``, a queue of at most ``queue_size``
    pairs, default all ``S * 4``). ``solved_within >= 1`` (prioritized sweeping's default
    1; the Dyna learners note nothing unless it is given) notes ``solved_step``, the time
    steps played when the greedy policy's path first is at most ``solved_within`` times the
    shortest, and ``solved_updates``, the updates made by then: prioritized sweeping's
    counted pops; ``(n + 1) solved_step`` for Dyna (the real update and ``n`` planning
    updates per step). ``snapshot_at`` keeps copies of ``Q``: ``K`` time steps in
    ``1..n_steps`` (after that many steps), one list for every run ``(K,)`` or one per run
    ``(*sweep, n_runs, K)``; the result's ``q_snapshots`` is ``(*sweep, run, K, S, 4)``.
    ``stop_when_solved`` (with ``solved_within`` or prioritized sweeping, one record:
    ``record_every = n_steps``, no snapshots) ends each run at its ``solved_step``, so that
    its records, ``q`` and totals are those at that step (at ``n_steps`` if never solved):
    the same ``solved_step`` and ``solved_updates`` as the full run, without the steps after
    (the gallery's Example 8.4 plays 36% of its steps). ``untried``
    (Dyna-Q+ only; default True) lets planning try actions never taken, modelled as
    self-loops of reward 0 (the book's footnote).
    Each hyperparameter is one value or a list (a sweep axis); ``n`` is an integer ``>=
    0`` (``0``: Q-learning for Dyna), ``alpha`` in (0, 1], ``gamma`` and ``epsilon`` in
    [0, 1], ``kappa >= 0``, ``theta >= 0``.
    Records are kept at every ``record_every``-th step (it must divide ``n_steps``).
    ``chunk_runs`` runs go in one compiled call. Every argument is checked before anything
    is compiled.
    """
    t_start = time.perf_counter()
    if learner not in LEARNERS:
        raise ValueError(f"learner must be one of {', '.join(map(repr, LEARNERS))}, got "
                         f"{learner!r}{suggest(str(learner), LEARNERS)}")
    if not isinstance(world, World):
        raise TypeError(f"world must be a jaxgrid.planning.World, got {world!r}")
    n_steps = check_int("n_steps", n_steps, minimum=2)
    if n_steps >= 2**24:
        raise ValueError(f"n_steps must be below 2**24 (times are exact float32), got "
                         f"{n_steps}")
    world.check_steps(n_steps)
    n_runs, first_run = check_run_range(n_runs, first_run)
    seed = check_int("seed", seed, minimum=0)
    record_every = check_int("record_every", record_every, minimum=1)
    if n_steps % record_every:
        raise ValueError(f"record_every must divide n_steps = {n_steps}, got {record_every}")
    chunk_runs = check_int("chunk_runs", chunk_runs, minimum=1)
    untried, algorithm, queue_size = _options(learner, untried, queue_size, world)
    track = solved_within is not None or algorithm == loop.SWEEPING
    solved_within = check_in_range("solved_within", 1.0 if solved_within is None
                                   else solved_within, 1.0, np.inf, hi_open=True)
    if not isinstance(stop_when_solved, bool | np.bool_):
        raise TypeError(f"stop_when_solved must be True or False, got {stop_when_solved!r}")
    if stop_when_solved and (not track or record_every != n_steps or snapshot_at is not None):
        raise ValueError("stop_when_solved=True needs solved_within (or prioritized "
                         f"sweeping), record_every = n_steps = {n_steps} and no snapshot_at; "
                         f"got solved_within={solved_within if track else None}, "
                         f"record_every={record_every}, snapshot_at={snapshot_at!r}")
    names = LEARNER_PARAMS[learner]
    axes, coords, settings = product_grid(learner, names, PARAMS, hyperparams, unused=0.0)
    shape = tuple(len(coords[a]) for a in axes)
    snaps = _snapshots(snapshot_at, (*shape, n_runs), n_steps)
    spec = loop.Spec(world.n_states, n_steps, record_every, untried, algorithm, queue_size,
                     int(loop.solved_lengths(world, solved_within).max()),
                     int(settings["n"].max()), track and algorithm == loop.DYNA,
                     0 if snaps is None else snaps.shape[-1], bool(stop_when_solved))
    devs = resolve_devices(devices)
    arrays = _execute(spec, devs, loop.tables(world, solved_within), seed, settings, n_runs,
                      first_run, chunk_runs, snaps)
    config = {"learner": learner, "world": world.record(), "n_runs": n_runs,
              "n_steps": n_steps, "seed": seed, "first_run": first_run,
              "record_every": record_every, "untried": untried, "queue_size": queue_size,
              "solved_within": solved_within if track else None,
              "snapshot_at": None if snaps is None else snaps.tolist(),
              "stop_when_solved": bool(stop_when_solved),
              **{n: (coords[n] if n in axes else
                     coordinate(np.asarray(settings[n][0], np.float32))) for n in names}}
    lead = (*shape, n_runs)
    extra = {}
    if algorithm == loop.SWEEPING:
        extra = {"updates": arrays["updates"].reshape(*lead, -1),
                 "solved_updates": arrays["solved_updates"].reshape(lead)}
    if track:
        step = arrays["solved_step"].reshape(lead)
        extra["solved_step"] = step
        if algorithm == loop.DYNA:  # n + 1 updates per step
            n_of = settings["n"].astype(np.int64).reshape(*shape, 1)
            extra["solved_updates"] = np.where(step < 0, -1, step * (n_of + 1))
    if snaps is not None:
        q = arrays["q_snapshots"]
        extra["q_snapshots"] = q.reshape(*lead, *q.shape[1:])
    return PlanningResult(
        axes=tuple(axes), coords={a: coords[a] for a in axes}, config=config, world=world,
        cum_reward=arrays["cum_reward"].reshape(*lead, -1),
        episodes=arrays["episodes"].reshape(*lead, -1),
        q=arrays["q"].reshape(*lead, *arrays["q"].shape[1:]),
        wall_time=time.perf_counter() - t_start, **extra)


def _snapshots(snapshot_at: Any, lead: tuple[int, ...], n_steps: int) -> np.ndarray | None:
    """``snapshot_at`` as int32 ``(K,)`` or ``lead + (K,)``, every step in ``1..n_steps``."""
    if snapshot_at is None:
        return None
    arr = np.asarray(snapshot_at)
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.integer) or arr.size == 0):
        raise TypeError(f"snapshot_at must hold integer time steps, got {snapshot_at!r}")
    if arr.ndim == 0:
        arr = arr[None]
    if arr.size == 0 or (arr.ndim != 1 and arr.shape[:-1] != lead):
        raise ValueError(f"snapshot_at must be K >= 1 time steps for every run, shape (K,), "
                         f"or K per run, shape {(*lead, 'K')}; got shape {arr.shape}")
    if arr.min() < 1 or arr.max() > n_steps:
        bad = arr[(arr < 1) | (arr > n_steps)].reshape(-1)[0]
        raise ValueError(f"snapshot_at must be time steps in 1..n_steps = {n_steps} (after "
                         f"that many steps), got {int(bad)}")
    return arr.astype(np.int32)


def _options(learner: str, untried: Any, queue_size: Any,
             world: World) -> tuple[bool, str, int]:
    """``(untried, algorithm, queue_size)`` checked for ``learner``."""
    if untried is not None and not isinstance(untried, bool | np.bool_):
        raise TypeError(f"untried must be True or False, got {untried!r}")
    if untried is not None and learner != "dyna_q_plus":
        raise ValueError(f"untried={untried!r} is Dyna-Q+'s footnote; learner {learner!r} "
                         "takes no untried")
    if queue_size is not None and learner != "prioritized_sweeping":
        raise ValueError(f"queue_size={queue_size!r} is prioritized sweeping's; learner "
                         f"{learner!r} takes no queue_size")
    if learner == "prioritized_sweeping":
        full = world.n_states * world.n_actions
        size = full if queue_size is None else check_int("queue_size", queue_size, minimum=1)
        return False, loop.SWEEPING, min(size, full)
    return learner == "dyna_q_plus" and untried is not False, loop.DYNA, 0


def _execute(spec: loop.Spec, devices: tuple[jax.Device, ...], tables: loop.Tables,
             seed: int, settings: dict[str, np.ndarray], n_runs: int, first_run: int,
             chunk_runs: int, snaps: np.ndarray | None) -> dict[str, np.ndarray]:
    """Every (setting, run) lane in calls of equal padded size (one compilation), padded to
    whole groups of :data:`LANES` per device: with a single lane per device XLA compiles
    scalar code whose float32 rounding differs from the vectorised code's in the last bit,
    and a run's numbers must not depend on the call."""
    fn = loop.compiled(spec, devices)
    n_lanes = len(settings["n"]) * n_runs
    # each lane's snapshot steps, lane order (setting, run); -1: no snapshot (never played)
    if snaps is None:
        per_lane = np.full((n_lanes, 1), -1, np.int32)
    else:
        per_lane = np.broadcast_to(snaps, (n_lanes, snaps.shape[-1])) if snaps.ndim == 1 \
            else snaps.reshape(n_lanes, -1)
    n_calls = -(-n_lanes // chunk_runs)
    per_call = -(-n_lanes // n_calls)
    # whole blocks of loop.BLOCK runs per device where there are that many
    unit = (loop.BLOCK if per_call >= loop.BLOCK * len(devices) else LANES) * len(devices)
    size = -(-per_call // unit) * unit
    out: dict[str, np.ndarray] = {}
    for start in range(0, n_lanes, size):
        lanes = np.arange(start, min(start + size, n_lanes))
        pad = np.concatenate([lanes, np.full(size - len(lanes), lanes[-1])])
        setting, run = pad // n_runs, first_run + pad % n_runs
        keys = rng.lane_keys(seed, run)
        hp = dyna.Hyper(*(settings[p.name][setting] for p in PARAMS))
        snap = per_lane[pad]
        got = jax.device_get(fn(loop.Inputs(keys[:, 0], keys[:, 1], hp, snap), tables))
        for name, v in got.items():
            if name not in out:
                out[name] = np.empty((n_lanes, *v.shape[1:]), v.dtype)
            out[name][start:start + len(lanes)] = v[:len(lanes)]
    return out
