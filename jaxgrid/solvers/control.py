"""Optimal values and policies: value iteration, policy iteration and finite-horizon
backward induction, each on the NumPy backend for concrete inputs and on the JAX backend
when traced."""

from __future__ import annotations

import warnings
from typing import Any

import jax.numpy as jnp
import numpy as np

from jaxgrid.solvers import _jax, _numpy
from jaxgrid.solvers._checks import (
    broadcast_batch,
    is_concrete,
    shape,
    summ,
    validate_int,
    validate_model,
)
from jaxgrid.solvers._jax import Out


def value_iteration(
    P: Any,
    R: Any,
    terminal: Any,
    gamma: Any,
    tol: float = 1e-10,
    max_iter: int = 100_000,
) -> tuple[Out, Out, Out]:
    r"""Optimal values by value iteration.

    Sutton & Barto (2018), section 4.4, eq. 4.10, from ``v_0 = 0``:

        v_{k+1}(s) = max_a [ R(s, a) + gamma sum_s' P(s, a, s') v_k(s') ],

    run with ``lax.while_loop`` until ``||v_{k+1} - v_k||_inf < tol`` (per model when
    batched) or ``max_iter`` sweeps. For ``gamma < 1`` the result is then within
    ``gamma tol / (1 - gamma)`` of ``v_*`` in sup norm (Puterman 1994, thm. 6.3.1).
    ``tol`` is floored at ``4 eps max(1, |v|_inf)`` of the compute dtype (see the
    module docstring). It then finishes with the exact values of an optimal policy (a
    linear solve, ``policy_evaluation``), so the values are ``v_*`` to the solve's
    rounding: within 1e-12 in float64 on every built-in model, ties and ``gamma = 1``
    included (tested). That policy is the greedy one where it is greedy for its own exact
    values; where round-off ties break otherwise, or at ``gamma = 1`` the first tied
    action never terminates (slippery FrozenLake), it is the proper policy among value
    iteration's near-optimal actions, improved on its exact ties (at most 8 linear
    solves; ``_numpy.exact_finish`` documents it). A model where neither is finite and
    greedy for its values keeps value iteration's values. With ``gamma = 1``
    convergence needs every non-terminating behaviour to be penalised; an eager call
    warns (``RuntimeWarning``) when some model hit ``max_iter`` before converging.

    Args:
      P, R, terminal, gamma: as in ``policy_evaluation``.
      tol: stopping threshold on the sup-norm change (> 0).
      max_iter: maximum number of sweeps (>= 1).

    Returns:
      ``(V, Q, policy)``: ``V`` ``[..., S]``, ``Q = q_from_v(V)`` ``[..., S, A]`` and a
      greedy policy ``[..., S]`` int32 (first-max ties, see ``greedy_policy``, except
      where the finish took the proper policy: one action tied with the maximum; 0 on
      terminal states).
    """
    validate_model(P, R, terminal, gamma)
    if is_concrete(tol):
        t = np.asarray(tol, dtype=np.float64)
        if t.ndim != 0 or not (np.isfinite(t) and t > 0):
            raise ValueError(f"tol must be a positive finite scalar; got tol={tol!r}")
    validate_int("max_iter", max_iter, 1)
    if is_concrete(P, R, terminal, gamma, tol, max_iter):
        V, Q, pol, converged = _numpy.value_iteration(*_numpy.host_model(P, R, terminal, gamma),
                                                   float(tol), max_iter)
    else:
        Pj, Rj, tj, gj = _jax.model_arrays(P, R, terminal, gamma)
        V, Q, pol, converged = _jax.value_iteration(Pj, Rj, tj, gj, _jax.as_float(tol),
                                     jnp.asarray(max_iter, jnp.int32))
    if is_concrete(converged) and not bool(np.all(np.asarray(converged))):
        warnings.warn(
            f"value_iteration did not converge to tol={tol} within max_iter={max_iter} "
            f"sweeps for batch indices {summ(~np.asarray(converged)) or '()'}",
            RuntimeWarning,
            stacklevel=2,
        )
    return V, Q, pol


def policy_iteration(
    P: Any, R: Any, terminal: Any, gamma: Any, max_iter: int = 1000
) -> tuple[Out, Out, Out]:
    r"""Optimal deterministic policy by policy iteration.

    Sutton & Barto (2018), section 4.3: alternate exact policy evaluation (a linear
    solve, see ``policy_evaluation``) and greedy policy improvement (section 4.2,
    eq. 4.9, first-max ties as in ``greedy_policy``), starting from the myopic policy
    ``argmax_a R(s, a)``, until the policy is stable or ``max_iter`` evaluations.

    ``gamma = 1``: states where the current policy may never terminate get value
    ``-inf`` during the iteration (the stochastic-shortest-path convention: improper
    policies are assumed to be infinitely bad), so improvement steers towards proper
    policies. An eager call raises ``ValueError`` if the final values are not finite
    (no policy terminates from some state) and warns when ``max_iter`` was hit; ``V``
    and ``Q`` are then those of the last evaluated policy and ``policy`` its greedy
    improvement.

    Args:
      P, R, terminal, gamma: as in ``policy_evaluation``.
      max_iter: maximum number of evaluation/improvement rounds (>= 1).

    Returns:
      ``(V, Q, policy)``: ``V = v_policy`` ``[..., S]``, ``Q = q_from_v(V)``
      ``[..., S, A]``, ``policy`` int32 ``[..., S]`` (0 on terminal states).
    """
    validate_model(P, R, terminal, gamma)
    validate_int("max_iter", max_iter, 1)
    if is_concrete(P, R, terminal, gamma, max_iter):
        model = _numpy.host_model(P, R, terminal, gamma)
        V, Q, pol, stable = _numpy.policy_iteration(*model, max_iter)
    else:
        Pj, Rj, tj, gj = _jax.model_arrays(P, R, terminal, gamma)
        V, Q, pol, stable = _jax.policy_iteration(Pj, Rj, tj, gj, jnp.asarray(max_iter, jnp.int32))
    if is_concrete(V, stable):
        bad = ~np.isfinite(np.asarray(V))
        if bad.any():
            raise ValueError(
                "policy_iteration: with gamma=1 no policy found reaches a terminal state "
                f"with probability 1 from the states at indices [..., s] = {summ(bad)}; "
                "use gamma < 1 or finite_horizon_value."
            )
        if not bool(np.all(np.asarray(stable))):
            warnings.warn(
                f"policy_iteration: policy not stable after max_iter={max_iter} rounds "
                f"for batch indices {summ(~np.asarray(stable)) or '()'}",
                RuntimeWarning,
                stacklevel=2,
            )
    return V, Q, pol


def finite_horizon_value(
    P: Any, R: Any, terminal: Any, gamma: Any, horizon: Any
) -> tuple[Out, Out, Out]:
    r"""Optimal ``horizon``-step values by backward induction.

    ``V_0 = 0`` and for ``h = 1..H`` (Puterman 1994, section 4.5; equivalently ``H``
    sweeps of value iteration from zero, Sutton & Barto 2018, section 4.4):

        Q_h(s, a) = R(s, a) + gamma sum_s' P(s, a, s') V_{h-1}(s'),
        V_h(s)    = max_a Q_h(s, a),

    with 0 on terminal states. ``V_H(s)`` is the best expected discounted return of an
    episode truncated after ``H`` steps; the optimal policy is non-stationary and the
    returned one is the first decision, ``argmax_a Q_H`` (first-max ties).

    Args:
      P, R, terminal, gamma: as in ``policy_evaluation`` (any gamma in [0, 1]).
      horizon: integer ``>= 0`` (scalar or ``[...]``); 0 gives zeros.

    Returns:
      ``(V_H, Q_H, policy_H)``: ``[..., S]``, ``[..., S, A]``, int32 ``[..., S]``.
    """
    validate_model(P, R, terminal, gamma)
    validate_int("horizon", horizon, 0)
    broadcast_batch([("P", shape(P)[:-3]), ("horizon", shape(horizon))])
    if is_concrete(P, R, terminal, gamma, horizon):
        return _numpy.finite_horizon(*_numpy.host_model(P, R, terminal, gamma), horizon)
    Pj, Rj, tj, gj = _jax.model_arrays(P, R, terminal, gamma)
    return _jax.finite_horizon(Pj, Rj, tj, gj, jnp.asarray(horizon, jnp.int32))
