"""``jaxgrid.predict``: value learners of a fixed policy against the exact ``v_pi``."""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Sequence
from typing import Any

import jax
import numpy as np

from jaxgrid import rng, solvers
from jaxgrid.envs import Environment, make
from jaxgrid.envs.base import require_one_model
from jaxgrid.learners.protocol import real
from jaxgrid.memory import require
from jaxgrid.prediction import loop, policies
from jaxgrid.prediction.batch import LEARNERS as _BATCH
from jaxgrid.prediction.mc import LEARNERS as _MC
from jaxgrid.prediction.protocol import ValueLearner
from jaxgrid.prediction.result import PredictionResult
from jaxgrid.prediction.td import LEARNERS as _TD
from jaxgrid.validation import as_sweep_list, check_choice, check_int, check_run_range

#: The built-in value learners by name.
LEARNERS: dict[str, ValueLearner] = {**_TD, **_MC, **_BATCH}
WEIGHTINGS = ("uniform", "on_policy")
_ALPHA = real(0.0, 1.0, lo_open=True)
_GAMMA = real(0.0, 1.0)


def _learner(learner: str | ValueLearner) -> ValueLearner:
    if isinstance(learner, ValueLearner):
        return learner
    return LEARNERS[check_choice("learner", learner, tuple(LEARNERS))]


def _env(env: Environment | str) -> Environment:
    if isinstance(env, str):
        env = make(env)
    if isinstance(env, Environment):
        require_one_model(env, "jaxgrid.predict")
        return env
    raise TypeError(f"env must be an Environment or a registered name, got {env!r}")


def _model(env: Environment, params: Any) -> Any:
    try:
        return env.model(params)
    except NotImplementedError:
        raise ValueError(f"env {env!r} has no finite model (Environment.outcomes), so the "
                         "exact v_pi the errors are measured against cannot be computed"
                         ) from None


def _axis(name: str, value: Any, check: Any) -> tuple[list[Any], bool]:
    values, sweep = as_sweep_list(name, value)
    return [check(name, v) for v in values], sweep


def _weights(weighting: Any, terminal: np.ndarray, model: Any, table: np.ndarray) -> np.ndarray:
    """float64 ``[S]``: the state weighting of the error, normalised (0 at terminals)."""
    S = len(terminal)
    if isinstance(weighting, str):
        check_choice("weighting", weighting, WEIGHTINGS)
        if weighting == "on_policy":
            return policies.on_policy_distribution(model.P, table, terminal, model.start_probs)
        w = (~terminal).astype(np.float64)
    else:
        w = np.asarray(weighting, np.float64)
        if w.shape != (S,) or not np.isfinite(w).all() or (w < 0).any():
            raise ValueError(f"weighting must be 'uniform', 'on_policy' or non-negative finite "
                             f"weights of shape [S] = [{S}], got {np.shape(weighting)}")
        w = np.where(terminal, 0.0, w)
    if w.sum() <= 0:
        raise ValueError("weighting sums to 0 over the non-terminal states; give some "
                         "non-terminal state a positive weight")
    return w / w.sum()


def _v_init(v_init: Any, S: int) -> np.ndarray:
    arr = np.asarray(v_init, np.float64)
    if arr.shape not in ((), (S,)) or not np.isfinite(arr).all():
        raise ValueError(f"v_init must be a finite number or an array of shape [S] = [{S}], "
                         f"got shape {arr.shape}")
    return np.broadcast_to(arr, (S,)).astype(np.float32)


def _points(record: Any, n_episodes: int) -> tuple[int, ...]:
    """The episode counts to record after (``()``: every one, or with ``record=False``
    before and after only)."""
    if isinstance(record, bool | np.bool_):
        return ()
    try:
        points = tuple(check_int("record", e, minimum=0) for e in record)
    except TypeError:
        raise TypeError(f"record must be True, False or a list of episode counts, got "
                        f"{record!r}") from None
    if not points or any(b <= a for a, b in zip(points, points[1:], strict=False)):
        raise ValueError(f"record: the episode counts must be a non-empty increasing list, "
                         f"got {list(points)[:10]}")
    if points[-1] > n_episodes:
        raise ValueError(f"record: episode count {points[-1]} is past n_episodes = "
                         f"{n_episodes}")
    return points


def _states(states: Sequence[int] | None, S: int) -> tuple[int, ...]:
    if states is None:
        return ()
    out = tuple(check_int("states", s, minimum=0) for s in states)
    for s in out:
        if s >= S:
            raise ValueError(f"states: state {s} is not in [0, {S})")
    return out


def predict(env: Environment | str = "random_walk", learner: str | ValueLearner = "td0", *,
            policy: Any = "uniform", target_policy: Any = None, alpha: Any = None,
            gamma: Any = 1.0, v_init: Any = 0.0, n_episodes: int = 100, n_runs: int = 100,
            seed: int = 0, first_run: int = 0, max_steps: int = 1000,
            weighting: Any = "uniform", states: Sequence[int] | None = None,
            env_params: dict[str, Any] | None = None, record: bool = True,
            chunk: int | None = None, devices: int | None = None,
            **hyperparams: Any) -> PredictionResult:
    r"""Estimate ``v_pi`` of a fixed policy with a value learner, for every run of a sweep.

    Each run plays ``n_episodes`` episodes under the behaviour ``policy`` and learns
    from each as it ends (:mod:`jaxgrid.prediction.loop`); after every episode the RMS
    error of its values against the exact ``v_pi``, computed once per setting in float64
    by :func:`jaxgrid.solvers.policy_evaluation`, is recorded, with episode 0 the error
    before any update:

    .. math:: \mathrm{RMS} = \sqrt{\textstyle\sum_s w(s)\,(V(s) - v_\pi(s))^2},
              \quad \textstyle\sum_s w(s) = 1,

    ``w`` uniform over the non-terminal states (``weighting="uniform"``), the on-policy
    distribution ``mu_pi`` (``"on_policy"``, section 9.2) or the given ``[S]`` weights.

    Args:
      env: an :class:`~jaxgrid.Environment` with a finite model, or a registered name.
      learner: a name of :data:`LEARNERS` or a :class:`ValueLearner`.
      policy: the behaviour policy: ``"uniform"``, action probabilities ``[S, A]`` or
        actions ``[S]``; a list of policies (strings or arrays) is a sweep axis.
      target_policy: for the off-policy learners, the policy whose values are learned
        (default: ``policy``); it must take only actions the behaviour takes.
      alpha, gamma: step size in (0, 1] (default 0.1; not taken by the sample-average
        learners) and discount in [0, 1]; a list is a sweep axis.
      v_init: initial values, a number or ``[S]`` (terminal entries are ignored).
      n_episodes, n_runs, max_steps: episodes per run, runs per setting, and the step
        limit of an episode (a truncated episode is not terminated: TD bootstraps from
        its last state, Monte Carlo uses the rewards seen).
      seed, first_run: run ``i`` (``first_run <= i < first_run + n_runs``) uses the key
        ``fold_in(PRNGKey(seed), i)``: its numbers depend only on ``(seed, setting, i)``,
        and settings share runs' random numbers (paired comparisons).
      weighting: the error's state weighting (above).
      states: states whose estimates are recorded after every episode.
      env_params: the environment's parameters (one value each).
      record: record the error after every episode (True), before and after only (False),
        or after the listed episodes only (a sorted list of episode counts in 0 ..
        ``n_episodes``, 0 the initial values: e.g. log-spaced points of a long run).
      chunk: runs per compiled call at most (all lanes in one call by default).
      devices: how many local devices to split lanes over (default: all).
      hyperparams: the learner's own, e.g. ``n`` (n-step TD), ``lam``, ``trace``; a list
        is a sweep axis.

    Every argument is checked before anything compiles; a bad one raises a one-line
    ``ValueError``/``TypeError`` naming it. ``predict(...)`` is ``prepare(...).run()``.
    """
    return prepare(env, learner, policy=policy, target_policy=target_policy, alpha=alpha,
                   gamma=gamma, v_init=v_init, n_episodes=n_episodes, n_runs=n_runs,
                   seed=seed, first_run=first_run, max_steps=max_steps, weighting=weighting,
                   states=states, env_params=env_params, record=record, devices=devices,
                   **hyperparams).run(chunk=chunk)


def prepare(env: Environment | str = "random_walk", learner: str | ValueLearner = "td0", *,
            policy: Any = "uniform", target_policy: Any = None, alpha: Any = None,
            gamma: Any = 1.0, v_init: Any = 0.0, n_episodes: int = 100, n_runs: int = 100,
            seed: int = 0, first_run: int = 0, max_steps: int = 1000,
            weighting: Any = "uniform", states: Sequence[int] | None = None,
            env_params: dict[str, Any] | None = None, record: bool = True,
            devices: int | None = None, **hyperparams: Any) -> PredictionPlan:
    """A checked :func:`predict` call, not yet run: every argument validated and the exact
    ``v_pi`` of every setting computed, nothing compiled. ``plan.run()`` runs it;
    ``plan.run(first_run=i, n_runs=n)`` runs only runs ``i .. i + n - 1`` of it (the
    numbers of those runs in the whole call, bit for bit: what resumable sweeps use)."""
    env, vl = _env(env), _learner(learner)
    n_episodes, n_runs, max_steps, first_run = _counts(n_episodes, n_runs, max_steps,
                                                       first_run)
    seed = check_int("seed", seed, minimum=0)
    _check_keywords(vl, hyperparams, target_policy)
    params = env.make_params(**(env_params or {}))
    model = _model(env, params)
    S, term = env.n_states, np.asarray(model.terminal, bool)
    tables, target, sweep_policy = _policies(vl, policy, target_policy, env, term)
    axes = _axes(vl, sweep_policy, len(tables), alpha, gamma, hyperparams)
    v0, named = _v_init(v_init, S), _states(states, S)
    points = _points(record, n_episodes)
    settings = list(itertools.product(*(values for _, values, _ in axes)))
    v_true, weights = _exact(model, tables, target, axes, settings, weighting, term)
    spec = loop.Spec(env, vl, n_episodes, max_steps,
                     all(policies.state_free(t, term) for t in tables),
                     bool(record) if not points else True, named,
                     tuple((h.name, h.choices) for h in vl.hyperparams if h.choices),
                     points=points)
    if devices is not None:
        devices = check_int("devices", devices, minimum=1)
    devs = tuple(jax.local_devices()[:devices]) if devices else tuple(jax.local_devices())
    config = dict(env=repr(env), learner=vl.name, n_episodes=n_episodes, n_runs=n_runs,
                  seed=seed, first_run=first_run, max_steps=max_steps,
                  record=list(points) if points else bool(record),
                  weighting=weighting if isinstance(weighting, str) else "given",
                  **{name: values[0] for name, values, sweep in axes
                     if not sweep and name != "policy"})
    return PredictionPlan(spec, devs, params, axes, settings, policy, tables, target, v0,
                          v_true, weights, _hp_arrays(vl, axes, settings), config)


@dataclasses.dataclass(frozen=True)
class PredictionPlan:
    """A checked prediction call (:func:`prepare`): its compiled loop's structure, its
    settings and their exact values; :meth:`run` runs all or some of its runs."""

    spec: loop.Spec
    devices: tuple[jax.Device, ...]
    params: Any
    axes: list[tuple[str, list[Any], bool]]  # (name, values, is a sweep axis)
    settings: list[tuple]
    policy: Any  # as given (its labels name the policy axis)
    tables: list[np.ndarray]  # the behaviour policies [S, A]
    target: np.ndarray | None
    v0: np.ndarray
    v_true: np.ndarray  # float64 [n_settings, S]
    weights: np.ndarray  # float64 [n_settings, S]
    hp: dict[str, np.ndarray]
    config: dict[str, Any]

    @property
    def n_runs(self) -> int:
        return int(self.config["n_runs"])

    @property
    def first_run(self) -> int:
        return int(self.config["first_run"])

    @property
    def sweep_axes(self) -> dict[str, list[Any]]:
        """The sweep axes and their values, in the result's order."""
        return {name: values for name, values, sweep in self.axes if sweep}

    def lane_bytes(self) -> tuple[int, int]:
        """``(host, device)`` bytes a lane needs: its records on the host; its records,
        episode buffers and tables on the device."""
        spec = self.spec
        records = spec.n_records * (1 + len(spec.states))
        host = 4 * (records + spec.env.n_states + 1)
        return host, host + 4 * (4 * spec.max_steps + 8 * spec.env.n_states)

    def run(self, first_run: int | None = None, n_runs: int | None = None,
            chunk: int | None = None, call_lanes: int | None = None) -> PredictionResult:
        """Run ``n_runs`` runs from ``first_run`` on (default: the plan's) of every
        setting, in compiled calls of at most ``chunk`` lanes (``call_lanes``: pad every
        call to that many, so that calls of fewer runs reuse one compilation). The memory
        they need is checked first (:func:`jaxgrid.memory.require`)."""
        n, first = check_run_range(self.n_runs if n_runs is None else n_runs,
                                   self.first_run if first_run is None else first_run)
        n_lanes = len(self.settings) * n
        host, device = self.lane_bytes()
        per_call = loop.pad_to(max(call_lanes or 0, min(chunk or n_lanes, n_lanes)),
                               loop.lane_unit(self.devices))
        require(n_lanes * host + per_call * device,
                f"predict() of {len(self.settings)} settings x {n} runs x "
                f"{self.spec.n_episodes} episodes", "lower n_runs (or run a resumable "
                "prediction sweep, `jaxgrid predict --chunk-runs`), or give chunk= or "
                "record=False")
        lane_in = _LaneBuilder(self.spec, int(self.config["seed"]), first, n, self.tables,
                               self.target, self.hp, self.v0, self.v_true, self.weights)
        out = _run(self.spec, self.devices, lane_in, n_lanes, chunk, self.params, call_lanes)
        config = dict(self.config, n_runs=n, first_run=first)
        return _result(out, self.axes, self.policy, self.v_true, self.spec.states, n, first,
                       config)


def _counts(n_episodes: Any, n_runs: Any, max_steps: Any, first_run: Any) -> tuple[int, ...]:
    n_episodes = check_int("n_episodes", n_episodes, minimum=1)
    n_runs, first_run = check_run_range(n_runs, first_run)
    max_steps = check_int("max_steps", max_steps, minimum=1)
    if n_episodes * max_steps >= 2**31:
        raise ValueError(f"n_episodes * max_steps must be below 2**31, got {n_episodes} * "
                         f"{max_steps}")
    return n_episodes, n_runs, max_steps, first_run


def _check_keywords(vl: ValueLearner, hyperparams: dict[str, Any], target_policy: Any) -> None:
    own = {h.name for h in vl.hyperparams}
    unknown = sorted(set(hyperparams) - own)
    if unknown:
        raise TypeError(f"predict() got {unknown[0]!r}, which learner {vl.name!r} does not "
                        f"take; its hyperparameters: {sorted(own) or 'none'}")
    if target_policy is not None and not vl.off_policy:
        raise ValueError(f"target_policy is used by the off-policy learners only "
                         f"({', '.join(n for n, v in LEARNERS.items() if v.off_policy)}), "
                         f"not by {vl.name!r}")


def _policies(vl: ValueLearner, policy: Any, target_policy: Any, env: Environment,
              term: np.ndarray) -> tuple[list[np.ndarray], np.ndarray | None, bool]:
    """``(behaviour tables, target table or None, whether policy is a sweep)``."""
    S, A = env.n_states, env.n_actions
    sweep = policies.is_policy_sweep(policy)
    tables = [policies.as_table("policy", p, S, A, term) for p in (policy if sweep else [policy])]
    if not vl.off_policy:
        return tables, None, sweep
    if sweep:
        raise ValueError("policy: a sweep over behaviour policies is not supported with an "
                         "off-policy learner; give one behaviour policy")
    target = policies.as_table("target_policy",
                               policy if target_policy is None else target_policy, S, A, term)
    policies.check_coverage(target, tables[0], term)
    return tables, target, sweep


def _axes(vl: ValueLearner, sweep_policy: bool, n_policies: int, alpha: Any, gamma: Any,
          hyperparams: dict[str, Any]) -> list[tuple[str, list[Any], bool]]:
    """``(name, values, is_sweep)`` of every setting axis, in the result's order."""
    axes: list[tuple[str, list[Any], bool]] = [("policy", list(range(n_policies)),
                                                sweep_policy)]
    if vl.uses_alpha:
        axes.append(("alpha", *_axis("alpha", 0.1 if alpha is None else alpha, _ALPHA)))
    elif alpha is not None:
        raise ValueError(f"alpha is not used by {vl.name!r} (sample averages); leave it out")
    axes.append(("gamma", *_axis("gamma", gamma, _GAMMA)))
    for h in vl.hyperparams:
        axes.append((h.name, *_axis(h.name, hyperparams.get(h.name, h.default), h.check)))
    return axes


def _result(out: dict[str, np.ndarray], axes: list, policy: Any, v_true: np.ndarray,
            named: tuple[int, ...], n_runs: int, first_run: int,
            config: dict[str, Any]) -> PredictionResult:
    """The host arrays of every lane as labelled ``[*sweep, run, ...]`` arrays."""
    S = v_true.shape[-1]
    shape = tuple(len(values) for _, values, sweep in axes if sweep)
    dims = tuple(name for name, _, sweep in axes if sweep)
    coords = {name: values for name, values, sweep in axes if sweep}
    if "policy" in coords:
        coords["policy"] = [p if isinstance(p, str) else f"policy {i}"
                            for i, p in enumerate(policy)]
    keep = [i for i, (_, _, sweep) in enumerate(axes) if sweep]
    vt = v_true.reshape(*[len(v) for _, v, _ in axes], S)
    vt = vt[tuple(slice(None) if i in keep else 0 for i in range(len(axes)))]
    E, rec = config["n_episodes"], config["record"]
    episodes = np.asarray(rec if isinstance(rec, list) else range(E + 1) if rec else [0, E],
                          np.int64)
    return PredictionResult(
        rms=out["rms"].reshape(*shape, n_runs, -1), dims=(*dims, "run", "episode"),
        episodes=episodes,
        coords=coords, v_true=vt, values=out["values"].reshape(*shape, n_runs, S),
        named=out["named"].reshape(*shape, n_runs, out["rms"].shape[-1], len(named)),
        states=named, steps=out["steps"].reshape(*shape, n_runs), config=config,
        runs=np.arange(first_run, first_run + n_runs))


def _exact(model: Any, tables: list[np.ndarray], target: np.ndarray | None, axes: list,
           settings: list[tuple], weighting: Any, term: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray]:
    """``(v_true, weights)``, float64 ``[n_settings, S]`` each: the exact values of each
    setting's (target) policy and discount, and its error weighting."""
    gi = [name for name, _, _ in axes].index("gamma")
    cache: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
    vt, ws = [], []
    for s in settings:
        key = (s[0], s[gi])
        if key not in cache:
            pi = tables[s[0]] if target is None else target
            V = np.asarray(solvers.policy_evaluation(model.P, model.R, term, pi, s[gi]))
            cache[key] = (V, _weights(weighting, term, model, tables[s[0]]))
        vt.append(cache[key][0])
        ws.append(cache[key][1])
    return np.asarray(vt), np.asarray(ws)


def _hp_arrays(vl: ValueLearner, axes: list, settings: list[tuple]) -> dict[str, np.ndarray]:
    """Per-setting hyperparameter arrays (choices as their index)."""
    names = [name for name, _, _ in axes]
    dtypes = {h.name: h for h in vl.hyperparams}
    out = {}
    for i, name in enumerate(names):
        if name == "policy":
            continue
        h = dtypes.get(name)
        col = [s[i] for s in settings]
        if h is not None and h.choices:
            out[name] = np.asarray([h.choices.index(v) for v in col], np.int32)
        else:
            out[name] = np.asarray(col, h.lane_dtype if h is not None else np.float32)
    if "alpha" not in out:
        out["alpha"] = np.ones(len(settings), np.float32)
    return out


class _LaneBuilder:
    """The per-lane inputs of any set of global lanes (``k``: setting ``k // n_runs``,
    run ``first_run + k % n_runs``)."""

    def __init__(self, spec: loop.Spec, seed: int, first_run: int, n_runs: int,
                 tables: list[np.ndarray], target: np.ndarray | None, hp: dict, v0: np.ndarray,
                 v_true: np.ndarray, weights: np.ndarray) -> None:
        self.seed, self.first_run, self.n_runs = seed, first_run, n_runs
        self.hp, self.v0 = hp, v0
        self.v_true, self.weights = v_true.astype(np.float32), weights.astype(np.float32)
        S, A = spec.env.n_states, spec.env.n_actions
        self.policy_index = np.zeros(len(v_true), np.int64)
        cums = [policies.thresholds(t) for t in tables]
        if spec.state_free:
            live = ~spec.env.terminal_mask()
            self.cum = np.stack([c[np.argmax(live)] for c in cums])
        else:
            self.cum = np.stack([c.reshape(S * (A - 1)) for c in cums])
        self.rho = (policies.ratios(target, tables[0]).reshape(1, S * A) if target is not None
                    else np.zeros((1, 0), np.float32))

    def inputs(self, lanes: np.ndarray, live: np.ndarray, policy_of: np.ndarray) -> loop.Inputs:
        setting, run = lanes // self.n_runs, self.first_run + lanes % self.n_runs
        keys = rng.lane_keys(self.seed, run)
        n = len(lanes)
        return loop.Inputs(
            k0=keys[:, 0], k1=keys[:, 1], hp={k: v[setting] for k, v in self.hp.items()},
            v0=np.broadcast_to(self.v0, (n, len(self.v0))).copy(),
            v_true=self.v_true[setting], weights=self.weights[setting],
            cum=self.cum[policy_of[setting]], rho=np.repeat(self.rho, n, axis=0),
            live=live)


def _run(spec: loop.Spec, devices: tuple, lanes: _LaneBuilder, n_lanes: int,
         chunk: int | None, params: Any, call_lanes: int | None = None
         ) -> dict[str, np.ndarray]:
    """Every lane, in calls of one padded size (one compilation)."""
    unit = loop.lane_unit(devices)
    per_call = n_lanes if chunk is None else check_int("chunk", chunk, minimum=1)
    size = loop.pad_to(max(min(per_call, n_lanes), call_lanes or 0), unit)
    policy_of = _policy_of(lanes, n_lanes)
    fn = loop.compiled(spec, devices)
    parts: dict[str, list[np.ndarray]] = {"rms": [], "named": [], "values": [], "steps": []}
    for lo in range(0, n_lanes, min(per_call, size)):
        ids = np.arange(lo, min(lo + min(per_call, size), n_lanes))
        pad = np.concatenate([ids, np.full(size - len(ids), ids[-1])])
        out = fn(lanes.inputs(pad, np.arange(size) < len(ids), policy_of), params, np.int32(1))
        for name in parts:
            parts[name].append(np.asarray(getattr(out, name))[:len(ids)])
    result = {k: np.concatenate(v) for k, v in parts.items()}
    if not np.isfinite(result["values"]).all():
        raise FloatingPointError("non-finite values; check alpha, the rewards and v_init")
    return result


def _policy_of(lanes: _LaneBuilder, n_lanes: int) -> np.ndarray:
    """The policy index of each setting (the first sweep axis, C order)."""
    n_settings = n_lanes // lanes.n_runs
    n_pol = len(lanes.cum)
    return np.arange(n_settings) // (n_settings // n_pol)
