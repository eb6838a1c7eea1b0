r"""Exact references for learning curves: the optimum of the plotted quantity and the exact
value of each seed's learned greedy policy, from the environment's model.

A training return is a sum over an episode truncated after ``H = max_steps`` steps, so the
best any policy can expect of it is the optimal ``H``-step value from the start,

.. math:: G^*_H = \sum_s \mu_0(s)\, V^*_H(s), \qquad
   V^*_H(s) = \max_\pi \mathbb E_\pi\Big[\sum_{t=0}^{H-1} \gamma^t R_{t+1}
   \,\Big|\, S_0 = s\Big],

computed by backward induction (:func:`jaxgrid.solvers.finite_horizon_value`; Puterman
1994, section 4.5; ``H`` sweeps of value iteration from zero, Sutton & Barto 2018, section
4.4), with ``mu_0`` the start distribution (``model.start_probs``). Two quantities are
plotted, and each has its own optimum:

* ``quantity="return"``: the undiscounted return ``Result.returns`` (``gamma = 1``
  above), what learning curves show. This is *not* the discounted ``V*(start)`` the agent
  maximises: a discount below 1 trades reward for speed, and the truncation at ``H``
  caps what can be collected.
* ``quantity="discounted"``: the discounted return ``Result.discounted_returns``
  (``train(discounted=True)``, ``sum_k gamma^k r_k`` of each episode), with each
  setting's own ``gamma``. This is ``V*(start)`` of the truncated episode; it differs from
  the infinite-horizon ``V*(start)`` by at most ``gamma^H max_s |V*(s)|``.

The greedy value of a seed is ``G^{pi}_H``, the same expectation under its final greedy
policy ``pi(s) = argmax_a Q(s, a)`` (the first maximum, exactly as
:meth:`jaxgrid.Result.greedy_policy` and the training loop with ``tie_break="first"``;
a ``tie_break="random"`` run is scored by that same first-maximum policy), computed by
:func:`jaxgrid.solvers.finite_horizon_evaluation` (Sutton & Barto 2018, section 4.1,
eq. 4.5, ``H`` sweeps). From them, per seed ``i`` of a setting:

* the **online gap** ``G*_H - mean of the last episodes' returns of seed i``: how far the
  behaviour (epsilon-greedy, still learning) falls short of the optimum of the plotted
  quantity;
* the **greedy gap** ``G*_H - G^{pi_i}_H``: how far the learned greedy policy falls
  short, free of exploration and of sampling noise (0 for an optimal greedy policy).

Everything is computed in float64 from the model (:meth:`Environment.model`), per setting:
a sweep over environment parameters (``p_success``, ...) gets one optimum per value. An
environment with a new instance for every run (``env.instance_fields``, e.g. a random
FrozenLake map per run) gets one optimum per *run*, on that run's own instance
(:meth:`Environment.instance`), and each seed's greedy value on its own instance too: the
gaps are then per run, and :meth:`Reference.setting_optimum` averages the optima over the
runs of a setting.
An environment with no exact model (a custom :class:`~jaxgrid.envs.Environment` that does
not implement ``outcomes``), or a result whose environment cannot be rebuilt from its
config and is not passed (``env=``, needed for a :class:`~jaxgrid.envs.TabularMDP`), has
no reference: :func:`exact_reference` raises :class:`NoExactModel` (a ``ValueError``), or
returns ``None`` with ``missing="none"``, which is how ``jaxgrid report`` skips the gaps.
"""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace
from typing import Any

import numpy as np

from jaxgrid import solvers
from jaxgrid.validation import check_choice, check_int

__all__ = ["QUANTITIES", "NoExactModel", "Reference", "exact_reference", "greedy_returns",
           "max_steps_of", "optimal_returns", "policy_returns", "result_environment",
           "setting_params"]

#: The plotted quantities a reference can be computed for (see the module docstring).
QUANTITIES = ("return", "discounted")

#: Bytes of the per-policy transition matrices evaluated at once (greedy values).
_CHUNK_BYTES = 32 << 20


class NoExactModel(ValueError):
    """The environment of a result has no exact model that a reference can come from."""


@dataclasses.dataclass(frozen=True, eq=False)  # arrays: no elementwise ==
class Reference:
    """Exact references of one result, per setting (see the module docstring).

    * ``optimum`` float64 ``(*sweep)``: ``G*_H`` of ``quantity`` from the start.
    * ``greedy`` float64 ``(*sweep, seed)``: ``G^{pi}_H`` of each seed's final greedy
      policy, or ``None`` when not computed (``exact_reference(greedy=False)``).
    * ``quantity``: ``"return"`` or ``"discounted"``; ``gamma`` float64 ``(*sweep)`` its
      discount per setting (1.0 for ``"return"``); ``max_steps`` the horizon ``H``.
    * ``per_run``: ``True`` for an environment with a new instance for every run; then
      ``optimum`` is ``(*sweep, seed)``, each run's own ``G*_H`` on its instance.
    """

    optimum: np.ndarray
    greedy: np.ndarray | None
    quantity: str
    gamma: np.ndarray
    max_steps: int
    per_run: bool = False

    def setting_optimum(self) -> np.ndarray:
        """``(*sweep)``: the optimum of each setting; with ``per_run``, the mean of its runs'
        optima."""
        return self.optimum.mean(-1) if self.per_run else self.optimum

    def seed_optimum(self, n_seeds: int) -> np.ndarray:
        """``(*sweep, seed)``: the optimum each seed is compared with (its own with
        ``per_run``, else its setting's, repeated)."""
        if self.per_run:
            return self.optimum
        return np.repeat(self.optimum[..., None], n_seeds, axis=-1)

    def check_matches(self, result: Any, what: str = "reference") -> None:
        """Raise ``ValueError`` unless this reference has ``result``'s settings and seeds."""
        seeds = (*result.sweep_shape, result.n_seeds)
        expected = seeds if self.per_run else tuple(result.sweep_shape)
        if self.optimum.shape != expected:
            raise ValueError(f"{what}: its optimum has shape {self.optimum.shape}, the "
                             f"result's {'seeds' if self.per_run else 'sweep'} {expected}; "
                             "compute it from this result (exact_reference(result))")
        if self.greedy is not None and self.greedy.shape != seeds:
            raise ValueError(f"{what}: its greedy values have shape {self.greedy.shape}, the "
                             f"result's settings x seeds {seeds}")

    def online_gap(self, result: Any, last: int = 100) -> np.ndarray:
        """``G*_H`` minus each seed's mean ``quantity`` over its last ``last`` episodes
        (the float32 mean of :meth:`~jaxgrid.Result.final_return`), float64
        ``(*sweep, seed)``."""
        self.check_matches(result)
        last = min(check_int("last", last, minimum=1), result.n_episodes)
        values = result.returns
        if self.quantity == "discounted":
            values = result.discounted_returns
            if values is None:
                raise ValueError("the reference is of the discounted return, but the result "
                                 "recorded none; train with discounted=True")
        # each seed's float32 mean, as Result.final_return and the report's table take it
        final = values[..., -last:].mean(-1).astype(np.float64)
        return self.seed_optimum(result.n_seeds) - final

    def greedy_gap(self) -> np.ndarray:
        """``G*_H - G^{pi}_H`` per setting and seed, float64 ``(*sweep, seed)``."""
        if self.greedy is None:
            raise ValueError("this reference has no greedy values; use "
                             "exact_reference(result, greedy=True)")
        return self.seed_optimum(self.greedy.shape[-1]) - self.greedy


def optimal_returns(env: Any, params: Any = None, *, max_steps: int,
                    gamma: Any = 1.0) -> Any:
    """``G*_H``: the best expected return within ``max_steps`` steps from the start.

    ``gamma = 1`` (the default) gives the undiscounted return of ``Result.returns``;
    a ``gamma`` below 1 the discounted one. ``params`` is one params object (a float is
    returned) or a list of them (a float64 array, one entry each, in one batched
    backward induction); ``None`` means the environment's defaults. ``gamma`` is a scalar
    or one value per params object.
    """
    max_steps = check_int("max_steps", max_steps, minimum=1)
    single = params is None or not isinstance(params, list | tuple)
    models = [_model(env, p) for p in ([params] if single else params)]
    if not models:
        raise ValueError("params is an empty sequence; give at least one params object")
    g = _gammas(gamma, len(models))
    P, R, T, mu = (np.stack([getattr(m, k) for m in models])
                   for k in ("P", "R", "terminal", "start_probs"))
    V = solvers.finite_horizon_value(P, R, T, g, max_steps)[0]
    best = np.einsum("ms,ms->m", V, mu)
    return float(best[0]) if single else best


def greedy_returns(result: Any, env: Any, params: list[Any], *, max_steps: int,
                   gamma: Any = 1.0, progress: bool = False) -> np.ndarray:
    """``G^{pi}_H`` of each seed's final greedy policy, float64 ``[settings, seeds]``.

    ``pi`` is :meth:`~jaxgrid.Result.greedy_policy` (first maximum of the final Q-table);
    ``params`` holds one params object per setting, in C order (:func:`setting_params`),
    and ``gamma`` a scalar or one discount per setting. Seeds with the same policy are
    evaluated once (:func:`policy_returns`). A :class:`~jaxgrid.lazy.LazyResult` is read
    block by block (only its Q-tables), so only the values are held: 8 bytes a seed.
    """
    max_steps = check_int("max_steps", max_steps, minimum=1)
    n, S = result.n_seeds, env.n_states
    n_settings = int(np.prod(result.sweep_shape))
    if len(params) != n_settings:
        raise ValueError(f"params has {len(params)} entries, the result "
                         f"{n_settings} settings; give one params object per setting")
    g = _gammas(gamma, len(params))
    models = [_model(env, p) for p in params]
    out = np.empty((len(params), n))
    if hasattr(result, "blocks"):  # a LazyResult: one block of Q-tables at a time
        for block in result.blocks(progress=progress, variables=("q",)):
            policies = np.argmax(block.arrays["q"], axis=-1).reshape(n_settings, -1, S)
            out[:, block.lo:block.hi] = _policy_values(models, policies, g, max_steps)
            del block
        return out
    policies = result.greedy_policy().reshape(-1, n, S)
    return _policy_values(models, policies, g, max_steps)


def _policy_values(models: list[Any], policies: np.ndarray, gamma: np.ndarray,
                   max_steps: int) -> np.ndarray:
    """``G^pi_H`` of ``policies`` ``[settings, seeds, S]``, each distinct policy of a setting
    evaluated once."""
    out = np.empty(policies.shape[:2])
    for i, m in enumerate(models):
        unique, inverse = np.unique(policies[i], axis=0, return_inverse=True)
        out[i] = policy_returns(m, unique, gamma[i], max_steps)[inverse.reshape(-1)]
    return out


def policy_returns(model: Any, policies: np.ndarray, gamma: float,
                   horizon: int) -> np.ndarray:
    """``G^pi_H = sum_s mu_0(s) V^pi_H(s)`` of deterministic policies ``policies`` int
    ``[U, S]`` from the model's start distribution, float64 ``[U]``.

    The backup of :func:`jaxgrid.solvers.finite_horizon_evaluation` (Sutton & Barto 2018,
    section 4.1, eq. 4.5), ``v_{k+1} = r_pi + gamma P_pi v_k`` (0 on terminal states) from
    ``v_0 = 0``, with the one-hot policy's ``P_pi`` taken by indexing, gives the same
    numbers; but a policy leaves the loop once its values on the states it can reach from
    the start stop changing (``v_{k+1} == v_k`` there exactly: those states' backups read
    only each other, so every later sweep repeats them). A policy that ends its episodes
    in a few steps thus costs a few sweeps even when ``horizon`` is 10,000, whatever it
    does in states it never reaches. Policies go in chunks of at most 32 MiB of ``P_pi``.
    """
    S = model.P.shape[0]
    step = max(1, _CHUNK_BYTES // (8 * S * S))
    V = np.concatenate([_chunk_values(model, policies[k:k + step], gamma, horizon)
                        for k in range(0, len(policies), step)]).reshape(len(policies), S)
    return np.asarray(model.start_value(V), np.float64).reshape(len(policies))


def _chunk_values(model: Any, policies: np.ndarray, gamma: Any,
                  horizon: int) -> np.ndarray:
    """``V^pi_H`` on the states each policy reaches from the start (elsewhere stale).

    ``model`` has one ``P [S, A, S]`` for every policy, or one model per policy (``P [U, S,
    A, S]``, ``R``, ``terminal`` and ``start_probs`` with a leading ``U``; ``gamma`` a
    scalar or ``[U]``): the per-run instances of :func:`_per_run_values`."""
    terminal, start = np.asarray(model.terminal, bool), np.asarray(model.start_probs) > 0
    live = ~terminal
    states = np.arange(live.shape[-1])
    P, R = np.asarray(model.P, np.float64), np.asarray(model.R, np.float64)
    if P.ndim == 4:  # one model per policy
        own = np.arange(len(policies))[:, None]
        P, R = P[own, states, policies], R[own, states, policies]
    else:
        P, R = P[states, policies], R[states, policies]
    P = np.where(live[..., None], P, 0.0)
    R = np.where(live, R, 0.0)
    reach = _reachable(P > 0, start)
    live = np.broadcast_to(live, R.shape)
    g = np.broadcast_to(np.asarray(gamma, np.float64), (len(policies),))[:, None]
    V = np.zeros(R.shape)
    active = np.arange(len(policies))
    Pa, Ra, Va, reach_a, live_a, g_a = P, R, V, reach, live, g
    for _ in range(horizon):
        Vn = np.where(live_a, Ra + g_a * np.matmul(Pa, Va[..., None])[..., 0], 0.0)
        moving = np.any((Vn != Va) & reach_a, axis=-1)
        V[active] = Vn
        if not moving.all():
            active = active[moving]
            if not active.size:
                break
            Pa, Ra, Vn, reach_a = Pa[moving], Ra[moving], Vn[moving], reach_a[moving]
            live_a, g_a = live_a[moving], g_a[moving]
        Va = Vn
    return V


def _reachable(edges: np.ndarray, start: np.ndarray) -> np.ndarray:
    """``[U, S]``: the states each policy's ``edges[u, s, s']`` lead to from ``start``."""
    reach = np.broadcast_to(start, edges.shape[:-1]).copy()
    while True:
        new = reach | np.any(edges & reach[..., :, None], axis=-2)
        if np.array_equal(new, reach):
            return reach
        reach = new


def exact_reference(result: Any, env: Any = None, *, quantity: str = "return",
                    max_steps: int | None = None, greedy: bool = True,
                    missing: str = "raise", progress: bool = False) -> Reference | None:
    """The exact optimum of ``quantity`` per setting and each seed's greedy value.

    Args:
      result: a :class:`~jaxgrid.Result`, or a :class:`~jaxgrid.lazy.LazyResult` (its
        Q-tables are read in one streamed pass over seed blocks for the greedy values;
        ``progress`` shows it), or, with ``greedy=False``, anything with a result's config,
        axes and coordinates (a :class:`~jaxgrid.report.data.ReportData`).
      env: the environment it was trained on; by default rebuilt from its config (pass it
        for a :class:`~jaxgrid.envs.TabularMDP`).
      quantity: ``"return"`` (undiscounted, ``Result.returns``) or ``"discounted"``
        (``Result.discounted_returns``, each setting's ``gamma``).
      max_steps: the horizon ``H``; by default ``config["max_steps"]``, the truncation the
        episodes had.
      greedy: also evaluate every seed's greedy policy (``Reference.greedy``).
      missing: ``"raise"`` (:class:`NoExactModel` when there is no exact model) or
        ``"none"`` (return ``None`` then).

    Returns:
      a :class:`Reference`, e.g. ``exact_reference(result).optimum`` for the dashed lines
      of :func:`jaxgrid.report.figures.learning_curves` and
      ``reference.greedy_gap()`` for the greedy gaps.
    """
    check_choice("quantity", quantity, QUANTITIES)
    check_choice("missing", missing, ("raise", "none"))
    if not isinstance(greedy, bool | np.bool_):
        raise TypeError(f"greedy must be True or False, got {greedy!r}")
    max_steps = max_steps_of(result, max_steps)
    try:
        env = result_environment(result, env)
        params = setting_params(result, env)
        gamma = _setting_gammas(result) if quantity == "discounted" else np.ones(len(params))
        if getattr(env, "instance_fields", ()):
            return _per_run_reference(result, env, params, gamma, quantity, max_steps,
                                      greedy, progress)
        best = optimal_returns(env, params, max_steps=max_steps, gamma=gamma)
    except NoExactModel:
        if missing == "none":
            return None
        raise
    shape = tuple(result.sweep_shape)
    values = (greedy_returns(result, env, params, max_steps=max_steps, gamma=gamma,
                             progress=progress) if greedy else None)
    return Reference(
        optimum=np.asarray(best, np.float64).reshape(shape),
        greedy=None if values is None else values.reshape(*shape, result.n_seeds),
        quantity=quantity, gamma=gamma.reshape(shape), max_steps=max_steps)


def _per_run_reference(result: Any, env: Any, params: list[Any], gamma: np.ndarray,
                       quantity: str, max_steps: int, greedy: bool,
                       progress: bool) -> Reference:
    """The :class:`Reference` of an environment with per-run instances: every run's
    optimum and greedy value on its own instance (``per_run=True``)."""
    shape, n = tuple(result.sweep_shape), result.n_seeds
    best = np.empty((len(params), n))
    values = np.empty((len(params), n)) if greedy else None
    if not greedy:
        _per_run_values(result, env, params, gamma, max_steps, 0, None, best, None)
    elif hasattr(result, "blocks"):  # a LazyResult: one block of Q-tables at a time
        for block in result.blocks(progress=progress, variables=("q",)):
            policies = np.argmax(block.arrays["q"], axis=-1).reshape(len(params), -1,
                                                                     env.n_states)
            _per_run_values(result, env, params, gamma, max_steps, block.lo, policies,
                            best, values)
            del block
    else:
        policies = result.greedy_policy().reshape(len(params), n, env.n_states)
        _per_run_values(result, env, params, gamma, max_steps, 0, policies, best, values)
    return Reference(optimum=best.reshape(*shape, n),
                     greedy=None if values is None else values.reshape(*shape, n),
                     quantity=quantity, gamma=gamma.reshape(shape), max_steps=max_steps,
                     per_run=True)


def _per_run_values(result: Any, env: Any, params: list[Any], gamma: np.ndarray,
                    max_steps: int, lo: int, policies: np.ndarray | None, best: np.ndarray,
                    values: np.ndarray | None) -> None:
    """Fill ``best[:, lo:hi]`` (and ``values``) for the seeds ``lo .. hi`` of ``policies``
    ``[settings, hi - lo, S]`` (all seeds when ``policies`` is ``None``).

    Run ``i`` (seed index ``first_seed + i``) is solved on ``env.instance(seed, i)`` with
    each setting's other params: models of at most 32 MiB at once, one per distinct
    setting params, in one batched backward induction per distinct discount."""
    seed, first = int(result.config.get("seed", 0)), int(result.config.get("first_seed", 0))
    hi = result.n_seeds if policies is None else lo + policies.shape[1]
    S, A = env.n_states, env.n_actions
    step = max(1, _CHUNK_BYTES // (8 * S * A * S))
    for a in range(lo, hi, step):
        b = min(a + step, hi)
        drawn = env.instance_params(seed, first + np.arange(a, b))
        models: dict[str, Any] = {}
        optima: dict[tuple[str, float], np.ndarray] = {}
        for k, p in enumerate(params):
            key = repr(p)
            if key not in models:
                models[key] = _stacked([_model(env, dataclasses.replace(
                    p, **{f: v[j] for f, v in drawn.items()})) for j in range(b - a)])
            m = models[key]
            if (key, gamma[k]) not in optima:
                V = solvers.finite_horizon_value(m.P, m.R, m.terminal,
                                                 np.full(b - a, gamma[k]), max_steps)[0]
                optima[key, gamma[k]] = np.einsum("ms,ms->m", V, m.start_probs)
            best[k, a:b] = optima[key, gamma[k]]
            if values is not None:
                V = _chunk_values(m, policies[k, a - lo:b - lo], gamma[k], max_steps)
                values[k, a:b] = np.einsum("ms,ms->m", V, m.start_probs)


def _stacked(models: list[Any]) -> Any:
    """The arrays of ``models`` stacked along a new first axis (one model per policy)."""
    return SimpleNamespace(**{k: np.stack([getattr(m, k) for m in models])
                              for k in ("P", "R", "terminal", "start_probs")})


def result_environment(result: Any, env: Any = None) -> Any:
    """The environment of ``result``: ``env`` checked against the recorded one, or the one
    rebuilt from its config (:class:`NoExactModel` when it cannot be)."""
    if env is None:
        try:
            env = result.environment()
        except ValueError as err:
            raise NoExactModel(str(err)) from None
    else:
        recorded = result.config.get("env")
        if recorded is not None and str(recorded) != repr(env):
            raise ValueError(f"env={env!r} is not the environment the result was trained on "
                             f"({recorded})")
    shape = _table_shape(result)
    if shape is not None and (env.n_states, env.n_actions) != shape:
        S, A = shape
        raise ValueError(f"env={env!r} has {env.n_states} states and {env.n_actions} actions, "
                         f"the result's Q-tables {S} and {A}")
    return env


def setting_params(result: Any, env: Any) -> list[Any]:
    """The params object of every setting (C order), as the run used them (float32)."""
    names = env.param_names()
    recorded = dict(result.config.get("env_params") or {})
    fixed = {k: v for k, v in recorded.items() if k not in result.axes}
    for key, value in fixed.items():
        if isinstance(value, list):
            raise ValueError(f"config['env_params'][{key!r}] is a sweep list {value!r}, but "
                             f"the result has no {key!r} axis; select settings with "
                             "Result.sel/isel, which keep the config in step")
    swept = [a for a in result.axes if a in names]
    settings = result.settings() if result.axes else [{}]
    return [env.make_params(**fixed, **{a: s[a] for a in swept}) for s in settings]


def max_steps_of(result: Any, max_steps: int | None = None) -> int:
    """The horizon ``H``: ``max_steps`` if given (checked), else ``config["max_steps"]``."""
    if max_steps is not None:
        return check_int("max_steps", max_steps, minimum=1)
    if "max_steps" not in result.config:
        raise ValueError("the result's config records no max_steps; pass max_steps=")
    return check_int("config['max_steps']", result.config["max_steps"], minimum=1)


# --- internals ------------------------------------------------------------------------------
def _table_shape(result: Any) -> tuple[int, int] | None:
    """``(S, A)`` of the result's Q-tables, from its arrays, its file's header (a lazy
    result) or its greedy-action counts (a report's numbers); ``None`` if unknown."""
    q = getattr(result, "q", None)
    if q is not None:
        return tuple(int(x) for x in np.shape(q)[-2:])
    header = getattr(result, "header", None)
    if header is not None:
        return int(header.n_states), int(header.n_actions)
    counts = getattr(result, "policy_counts", None)
    return None if counts is None else tuple(int(x) for x in counts.shape[-2:])


def _model(env: Any, params: Any) -> Any:
    try:
        return env.model(params)
    except NotImplementedError as err:
        why = str(err) or ("its outcomes() or terminal_mask() is not implemented")
        raise NoExactModel(f"{env!r} has no exact model: {why}") from None


def _setting_gammas(result: Any) -> np.ndarray:
    """Each setting's discount (C order): its ``gamma`` coordinate, else the config's."""
    settings = result.settings() if result.axes else [{}]
    recorded = result.config.get("gamma")
    if "gamma" not in result.axes and (recorded is None or np.ndim(recorded) != 0):
        raise ValueError(f"the result's config records no scalar gamma ({recorded!r}) and "
                         "gamma is not a sweep axis")
    return np.asarray([float(s.get("gamma", recorded)) for s in settings], np.float64)


def _gammas(gamma: Any, n: int) -> np.ndarray:
    g = np.asarray(gamma, np.float64)
    if g.ndim == 0:
        g = np.full(n, float(g))
    if g.shape != (n,) or not np.all((g >= 0) & (g <= 1)):
        raise ValueError(f"gamma must be a discount in [0, 1] or one per params object "
                         f"({n}), got {gamma!r}")
    return g
