"""``jaxgrid.policy_gradient.run``: every run of every setting of a REINFORCE study in
compiled calls.

Hyperparameters given as lists become sweep axes, in the order ``alpha, alpha_w,
gamma``; a *setting* is one point of the grid (C order). Run ``i`` of every setting uses
the key ``fold_in(PRNGKey(seed), first_run + i)`` (:func:`jaxgrid.rng.lane_keys`), so its
numbers depend only on ``(seed, setting, first_run + i)``: not on how many runs or
settings run beside it, on chunking or on the devices (tested bitwise). Settings, and the
two learners, share random numbers by run (common random numbers: comparisons are paired
by run).
"""

from __future__ import annotations

import time
from typing import Any

import jax
import numpy as np

from jaxgrid import rng
from jaxgrid.envs.base import Environment, require_one_model
from jaxgrid.grid import StudyParam, coordinate, product_grid
from jaxgrid.policy_gradient import loop
from jaxgrid.policy_gradient.policy import LinearSoftmax
from jaxgrid.policy_gradient.result import PolicyGradientResult
from jaxgrid.training import resolve_devices
from jaxgrid.validation import check_in_range, check_int, check_run_range, suggest


#: The hyperparameters in the order of the sweep axes, with their defaults (Figure 13.2's
#: baseline step 2^-6) and allowed ranges.
def _positive(label: str, v: Any) -> float:
    return check_in_range(label, v, 0.0, np.inf, lo_open=True, hi_open=True)


def _unit(label: str, v: Any) -> float:
    return check_in_range(label, v, 0.0, 1.0)


PARAMS = (StudyParam("alpha", 2.0**-13, _positive), StudyParam("alpha_w", 2.0**-6, _positive),
          StudyParam("gamma", 1.0, _unit))
#: Each learner's hyperparameters.
LEARNER_PARAMS = {"reinforce": ("alpha", "gamma"),
                  "reinforce_baseline": ("alpha", "alpha_w", "gamma")}
LEARNERS = tuple(LEARNER_PARAMS)


def run(learner: str, env: Environment, policy: LinearSoftmax, *, n_episodes: int,
        n_runs: int = 100, max_steps: int = 10_000, seed: int = 0, first_run: int = 0,
        baseline_features: Any = None, env_params: Any = None,
        record_state: int | None = None, devices: Any = None, chunk_runs: int = 4096,
        **hyperparams: Any) -> PolicyGradientResult:
    """Run REINFORCE with the linear-softmax ``policy`` on ``env`` for ``n_episodes``
    episodes, ``n_runs`` runs per setting (:mod:`jaxgrid.policy_gradient.loop` gives the
    algorithm and its random draws).

    ``learner`` is ``"reinforce"`` (hyperparameters ``alpha`` > 0, ``gamma`` in [0, 1];
    Sutton & Barto 2018, Sec. 13.3) or ``"reinforce_baseline"`` (and ``alpha_w`` > 0, the
    step of the learned baseline ``v(s, w) = w^T x_v(s)``, ``w0 = 0``; Sec. 13.4). Each
    is one value or a list (a sweep axis). ``baseline_features`` is ``x_v`` ``[S, d_v]``
    (default: one feature 1 in every state, a constant baseline ``w``). Episodes are cut
    after ``max_steps`` steps (their returns are the rewards seen; the result counts
    them). ``record_state`` is the state whose action probabilities are recorded after
    every episode (default: the fixed start state; required for a random start).
    ``env_params`` is one setting of the environment's params (default its defaults);
    ``chunk_runs`` lanes go in one compiled call. Every argument is checked before
    anything is compiled.
    """
    t_start = time.perf_counter()
    if learner not in LEARNERS:
        raise ValueError(f"learner must be one of {', '.join(map(repr, LEARNERS))}, got "
                         f"{learner!r}{suggest(str(learner), LEARNERS)}")
    if not isinstance(env, Environment):
        raise TypeError(f"env must be a jaxgrid Environment, got {env!r}")
    require_one_model(env, "jaxgrid.policy_gradient")
    if not isinstance(policy, LinearSoftmax):
        raise TypeError(f"policy must be a jaxgrid.policy_gradient.LinearSoftmax, got "
                        f"{policy!r}")
    if (policy.n_states, policy.n_actions) != (env.n_states, env.n_actions):
        raise ValueError(f"policy features are for {policy.n_states} states x "
                         f"{policy.n_actions} actions; {env!r} has {env.n_states} x "
                         f"{env.n_actions}")
    n_episodes = check_int("n_episodes", n_episodes, minimum=1)
    n_runs, first_run = check_run_range(n_runs, first_run)
    max_steps = check_int("max_steps", max_steps, minimum=1)
    seed = check_int("seed", seed, minimum=0)
    if n_episodes * max_steps >= 2**32:
        raise ValueError(f"n_episodes * max_steps must be below 2**32 (the step counter of "
                         f"the random streams), got {n_episodes * max_steps}")
    chunk_runs = check_int("chunk_runs", chunk_runs, minimum=1)
    x_v = _baseline_features(baseline_features, env.n_states)
    state = _record_state(record_state, env)
    params = env.default_params() if env_params is None else env_params
    if not isinstance(params, env.params_type):
        raise TypeError(f"env_params must be a {env.params_type.__name__} (env.make_params"
                        f"(...)), got {type(params).__name__}")
    names = LEARNER_PARAMS[learner]
    axes, coords, settings = product_grid(learner, names, PARAMS, hyperparams)
    shape = tuple(len(coords[a]) for a in axes)
    spec = loop.Spec(env, n_episodes, max_steps, learner == "reinforce_baseline",
                     policy.clip, policy.blind, bool(np.all(x_v == x_v[:1])), state)
    shared = loop.Shared(policy.features, x_v, policy.theta0, params)
    out = _execute(spec, resolve_devices(devices), shared, seed, settings, n_runs,
                   first_run, chunk_runs)
    config = {"learner": learner, "env": repr(env), "policy": policy.record(),
              "n_episodes": n_episodes, "n_runs": n_runs, "max_steps": max_steps,
              "seed": seed, "first_run": first_run, "record_state": state,
              **{n: (coords[n] if n in axes else
                     coordinate(np.asarray(settings[n][0], np.float32))) for n in names}}
    lead = (*shape, n_runs)
    return PolicyGradientResult(
        axes=tuple(axes), coords={a: coords[a] for a in axes}, config=config, env=env,
        policy=policy, total_reward=out["total_reward"].reshape(*lead, n_episodes),
        lengths=out["length"].reshape(*lead, n_episodes),
        probs=out["probs"].reshape(*lead, n_episodes, env.n_actions),
        theta=out["theta"].reshape(*lead, -1),
        w=out["w"].reshape(*lead, -1) if spec.baseline else None,
        truncated=out["truncated"].reshape(lead), steps=out["steps"].reshape(lead),
        wall_time=time.perf_counter() - t_start)


def _baseline_features(given: Any, n_states: int) -> np.ndarray:
    if given is None:
        return np.ones((n_states, 1), np.float32)
    x_v = np.asarray(given)
    if x_v.ndim != 2 or x_v.shape[0] != n_states or x_v.shape[1] == 0 or not np.issubdtype(
            x_v.dtype, np.number):
        raise ValueError(f"baseline_features must be a numeric [S, d_v] = [{n_states}, d_v] "
                         f"array, got shape {x_v.shape}")
    if not np.all(np.isfinite(x_v)):
        raise ValueError("baseline_features must be finite")
    return x_v.astype(np.float32)


def _record_state(given: int | None, env: Environment) -> int:
    if given is None:
        if env.n_start_uniforms:
            raise ValueError(f"record_state is required: {env!r} starts in a random state")
        return int(env.start_state)
    s = check_int("record_state", given, minimum=0)
    if s >= env.n_states:
        raise ValueError(f"record_state must be a state 0..{env.n_states - 1}, got {s}")
    return s


def _execute(spec: loop.Spec, devices: tuple[jax.Device, ...], shared: loop.Shared,
             seed: int, settings: dict[str, np.ndarray], n_runs: int, first_run: int,
             chunk_runs: int) -> dict[str, np.ndarray]:
    """Every (setting, run) lane in calls of equal padded size (one compilation), whole
    blocks of :data:`loop.LANES` per device (padding lanes repeat the last lane and are
    dropped)."""
    fn = loop.compiled(spec, devices)
    n_lanes = len(settings["alpha"]) * n_runs
    n_calls = -(-n_lanes // chunk_runs)
    unit = loop.LANES * len(devices)
    per_call = -(-n_lanes // n_calls)
    size = -(-per_call // unit) * unit
    out: dict[str, np.ndarray] = {}
    for start in range(0, n_lanes, size):
        lanes = np.arange(start, min(start + size, n_lanes))
        pad = np.concatenate([lanes, np.full(size - len(lanes), lanes[-1])])
        setting, run = pad // n_runs, first_run + pad % n_runs
        keys = rng.lane_keys(seed, run)
        x = loop.Inputs(keys[:, 0], keys[:, 1], *(settings[p.name][setting] for p in PARAMS),
                        live=np.arange(size) < len(lanes))
        got = jax.device_get(fn(x, shared, np.int32(1)))._asdict()
        for name, v in got.items():
            if name not in out:
                out[name] = np.empty((n_lanes, *v.shape[1:]), v.dtype)
            out[name][start:start + len(lanes)] = v[:len(lanes)]
    return out
