"""A world that changes during each run: one environment (or params) per phase, switching
at given time steps of the run."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np

from jaxgrid.envs.base import Environment, TabularModel
from jaxgrid.envs.registry import REGISTRY, make
from jaxgrid.validation import check_int


class Timed(NamedTuple):
    """The params of a step of a :class:`Changing` world: the setting's ``params`` and
    the ``phase`` (int32) in force at the step's time."""

    params: Any
    phase: Any


def _phase_env(spec: Any, i: int) -> Environment:
    if isinstance(spec, Environment):
        return spec
    if isinstance(spec, str):
        return make(spec)
    if (isinstance(spec, Sequence) and len(spec) == 2 and isinstance(spec[0], str)
            and isinstance(spec[1], Mapping)):
        return make(spec[0], **dict(spec[1]))
    raise ValueError(f"envs[{i}] must be an Environment, a registered name or a [name, "
                     f"{{arguments}}] pair, got {spec!r}")


def _record(env: Environment) -> Any:
    """``[name, arguments]`` of a registered environment (JSON-able), else the object."""
    args = env.init_args()
    return [env.name, args] if args is not None and REGISTRY.get(env.name) is type(env) \
        else env


class Changing(Environment):
    """A world that changes: phase ``k`` from time step ``switch_at[k - 1]`` of each run.

    ``Changing(envs, switch_at)``: ``envs[0]`` until step ``switch_at[0]``, then
    ``envs[1]``, and so on; ``phase_params[k]`` (optional, ``{field: value}``) replaces
    params fields in phase ``k``, so one environment with a schedule of params is
    ``Changing([env, env], [500], phase_params=[{}, {"wind": [...]}])``. Time is the
    run's step count since the start of training, across episodes (0-based; the step
    ``t`` is taken in the phase of ``t``): the wall of Figure 8.4 moves exactly after step
    1000 (``switch_at=[1000]``), not at the end of the episode running then. An episode
    spanning a switch continues in the new world from the state it is in.

    The phases must share the state and action counts, the fixed start state, the params
    type and the action sets, and draw no per-run instances; the setting's params (sweeps
    included) apply to every phase, ``phase_params`` on top. ``envs`` may be
    environments, registered names or ``[name, {arguments}]`` pairs (which a result's
    config records, so ``jaxgrid report`` rebuilds the world). Every step computes each
    distinct phase's step and keeps the current one (two mazes: twice a maze's step).

    A changing world has one exact model per phase (:meth:`phase_models`), none for the
    whole run: :meth:`model` raises ``NotImplementedError``, so ``exact_reference`` has
    no optimum to give (the report shows none) and ``jaxgrid.predict`` refuses it.
    ``terminal_mask()`` is the last phase's (the world a run ends in, e.g. for policy
    maps). Without a time (``env.step``, or ``transition`` given plain params) it is
    phase 0.
    """

    name = "changing"
    changes = True

    def __init__(self, envs: Sequence[Any], switch_at: Sequence[int],
                 phase_params: Sequence[Mapping[str, Any]] | None = None) -> None:
        if isinstance(envs, str | Environment) or not isinstance(envs, Sequence) \
                or len(envs) < 2:
            raise ValueError(f"envs must list at least two phases, got {envs!r}")
        self.envs = tuple(_phase_env(e, i) for i, e in enumerate(envs))
        self.switch_at = _check_switches(switch_at, len(self.envs))
        first = self.envs[0]
        for i, e in enumerate(self.envs[1:], 1):
            _check_like(first, e, i)
        self.n_states, self.n_actions = first.n_states, first.n_actions
        self.start_state, self.grid_shape = first.start_state, first.grid_shape
        self.action_glyphs, self.params_type = first.action_glyphs, first.params_type
        self.n_uniforms = max(e.n_uniforms for e in self.envs)
        self.n_events = max(e.n_events for e in self.envs)
        given = [{}] * len(self.envs) if phase_params is None else list(phase_params)
        if len(given) != len(self.envs):
            raise ValueError(f"phase_params must hold one dict per phase ({len(self.envs)}), "
                             f"got {len(given)}")
        self.phase_params = tuple(
            _check_overrides(first, dict(p), k) for k, p in enumerate(given))
        self._init_args = {"envs": [_record(e) for e in self.envs],
                           "switch_at": list(self.switch_at),
                           "phase_params": [{k: np.asarray(v).tolist() for k, v in p.items()}
                                            for p in self.phase_params]}

    # --- params ---------------------------------------------------------------------
    def default_params(self) -> Any:
        return self.envs[0].default_params()

    def validate_param(self, name: str, value: np.ndarray) -> None:
        self.envs[0].validate_param(name, value)

    def check_run(self, n_episodes: int, max_steps: int) -> None:
        """The last switch must come before the run's last possible step."""
        steps = int(n_episodes) * int(max_steps)
        if self.switch_at[-1] >= steps:
            raise ValueError(f"switch_at[{len(self.switch_at) - 1}] = {self.switch_at[-1]} is "
                             f"beyond the run: n_episodes x max_steps = {steps} steps at most")

    def params_at(self, params: Any, t: Any) -> Timed:
        t = jnp.asarray(t).astype(jnp.int32)  # below 2**31: train's bound on a run's steps
        phase = sum((t >= s).astype(jnp.int32) for s in self.switch_at)
        return Timed(params, phase)

    def _phases(self, params: Any) -> tuple[list[tuple[Environment, Any]], Any]:
        """Each phase's environment and params, and the phase in force (plain params:
        phase 0)."""
        base, phase = (params if isinstance(params, Timed) else (params, 0))
        return [(e, dataclasses.replace(base, **over) if over else base)
                for e, over in zip(self.envs, self.phase_params, strict=True)], phase

    @staticmethod
    def _pick(phase: Any, values: list[Any]) -> Any:
        out = values[0]
        for k, v in enumerate(values[1:], 1):
            out = jnp.where(phase >= k, v, out)
        return out

    # --- dynamics ---------------------------------------------------------------------
    def transition(self, s, a, u, params):
        phases, phase = self._phases(params)
        steps = [e.transition(s, a, tuple(u[:e.n_uniforms]), p) for e, p in phases]
        return (self._pick(phase, [jnp.asarray(x[0], jnp.int32) for x in steps]),
                self._pick(phase, [jnp.asarray(x[1], jnp.int32) for x in steps]))

    def reward(self, s, a, s2, event, params):
        phases, phase = self._phases(params)
        return self._pick(phase, [jnp.asarray(e.reward(s, a, s2, event, p), jnp.float32)
                                  for e, p in phases])

    def is_terminal(self, s, params):
        phases, phase = self._phases(params)
        return self._pick(phase, [jnp.asarray(e.is_terminal(s, p)) for e, p in phases])

    def terminal_mask(self) -> np.ndarray:
        return np.asarray(self.envs[-1].terminal_mask())

    def available_actions(self) -> np.ndarray | None:
        return self.envs[0].available_actions()

    def phase_models(self, params: Any = None) -> list[TabularModel]:
        """The exact model of every phase under ``params`` (default: the defaults), e.g.
        V* before and after each switch with :func:`jaxgrid.solvers.value_iteration`."""
        base = self.default_params() if params is None else params
        return [e.model(p) for e, p in self._phases(base)[0]]

    def model(self, params: Any = None) -> TabularModel:
        raise NotImplementedError(f"{self!r} changes during a run: it has one model per "
                                  "phase (phase_models()), none for the whole run")

    def outcomes(self, s, a, params):
        raise NotImplementedError(f"{self!r} has one model per phase (phase_models())")

    def structure_key(self) -> tuple:
        return ("changing", tuple(e.structure_key() for e in self.envs), self.switch_at,
                repr(self.phase_params))

    def __repr__(self) -> str:
        extra = (f", phase_params={self._init_args['phase_params']!r}"
                 if any(self.phase_params) else "")
        return f"Changing(envs={list(self.envs)!r}, switch_at={list(self.switch_at)}{extra})"


def _check_switches(switch_at: Any, n: int) -> tuple[int, ...]:
    if isinstance(switch_at, int | np.integer):
        switch_at = [switch_at]
    switch = tuple(check_int(f"switch_at[{i}]", s, minimum=1) for i, s in enumerate(switch_at))
    if len(switch) != n - 1:
        raise ValueError(f"switch_at must hold one time step per phase after the first: "
                         f"{n} phases need {n - 1}, got {list(switch)}")
    if any(b <= a for a, b in zip(switch, switch[1:], strict=False)):
        raise ValueError(f"switch_at must be strictly increasing, got {list(switch)}")
    return switch


def _check_like(first: Environment, env: Environment, i: int) -> None:
    for what in ("n_states", "n_actions", "start_state", "params_type"):
        if getattr(env, what) != getattr(first, what):
            raise ValueError(f"envs[{i}] ({env!r}) has {what} {getattr(env, what)!r}, envs[0] "
                             f"{getattr(first, what)!r}; every phase must have the same")
    if env.n_start_uniforms or first.n_start_uniforms:
        raise ValueError(f"envs[{i}]: a changing world's phases must start in one fixed state "
                         "(no random start)")
    for e in (first, env):
        if e.instance_fields:
            raise ValueError(f"{e!r} draws per-run instances; a changing world's phases "
                             "cannot")
    a, b = first.available_actions(), env.available_actions()
    if (a is None) != (b is None) or (a is not None and not np.array_equal(a, b)):
        raise ValueError(f"envs[{i}] offers other actions than envs[0]; every phase must "
                         "offer the same")


def _check_overrides(env: Environment, over: dict[str, Any], k: int) -> dict[str, Any]:
    names = env.param_names()
    for name in over:
        if name not in names:
            raise ValueError(f"phase_params[{k}] names {name!r}, not a params field of "
                             f"{env!r} (its fields: {', '.join(names)})")
    made = env.make_params(**over) if over else None
    return {n: getattr(made, n) for n in over}


REGISTRY["changing"] = Changing
