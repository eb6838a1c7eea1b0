"""Fixed policies as inputs of a prediction study: parsing, checks and what the loop needs.

A policy is ``"uniform"``, a table of action probabilities ``[S, A]`` (rows of terminal
states are ignored), or a deterministic table of actions ``[S]``. Every form becomes a
float64 ``[S, A]`` table on the host (:func:`as_table`); the loop samples an action by
inversion with one 24-bit uniform (:func:`thresholds`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

ROW_TOL = 1e-6  # rows of a probability table sum to 1 within this


def is_policy_sweep(value: Any) -> bool:
    """Whether ``value`` is a list of policies (a sweep axis) rather than one policy: a
    list or tuple whose entries are strings or NumPy arrays (a nested list of numbers
    is one table)."""
    return (isinstance(value, list | tuple) and len(value) > 0
            and all(isinstance(v, str | np.ndarray) for v in value))


def as_table(name: str, value: Any, n_states: int, n_actions: int,
             terminal: np.ndarray) -> np.ndarray:
    """float64 ``[S, A]``: the policy ``value`` as action probabilities.

    Raises ``ValueError`` naming ``name`` for anything else: an unknown string, a wrong
    shape, negative or non-finite entries, rows of non-terminal states that do not sum
    to 1 within :data:`ROW_TOL`, actions outside ``[0, A)``.
    """
    S, A = n_states, n_actions
    if isinstance(value, str):
        if value != "uniform":
            raise ValueError(f"{name} must be 'uniform', a table [S, A] = [{S}, {A}] of "
                             f"action probabilities or [S] = [{S}] of actions, got {value!r}")
        return np.full((S, A), 1.0 / A)
    arr = np.asarray(value)
    if arr.ndim == 1 and arr.shape == (S,) and np.issubdtype(arr.dtype, np.integer):
        live = ~terminal
        bad = live & ((arr < 0) | (arr >= A))
        if bad.any():
            s = int(np.flatnonzero(bad)[0])
            raise ValueError(f"{name}: action {int(arr[s])} of state {s} is not in "
                             f"[0, {A})")
        table = np.zeros((S, A))
        table[np.arange(S), np.clip(arr, 0, A - 1)] = 1.0
        return table
    if arr.shape != (S, A) or not np.issubdtype(arr.dtype, np.number):
        raise ValueError(f"{name} must have shape [S, A] = [{S}, {A}] (probabilities) or "
                         f"[S] = [{S}] (integer actions), got shape {arr.shape} of "
                         f"{arr.dtype}")
    table = arr.astype(np.float64)
    live = ~terminal
    if not np.isfinite(table[live]).all():
        raise ValueError(f"{name} has non-finite probabilities")
    if (table[live] < 0).any():
        s, a = np.argwhere((table < 0) & live[:, None])[0]
        raise ValueError(f"{name} has a negative probability {table[s, a]:g} at state "
                         f"{s}, action {a}")
    sums = table.sum(axis=1)
    off = live & (np.abs(sums - 1.0) > ROW_TOL)
    if off.any():
        s = int(np.flatnonzero(off)[0])
        raise ValueError(f"{name}: the probabilities of state {s} sum to {sums[s]:.9g}, "
                         f"not 1 (within {ROW_TOL:g})")
    table[~live] = 1.0 / A  # never read
    return table


def check_coverage(target: np.ndarray, behaviour: np.ndarray, terminal: np.ndarray) -> None:
    """Raise ``ValueError`` if the target policy takes an action the behaviour policy
    never takes (in a non-terminal state): the importance-sampling ratio of such an
    action is undefined, and ordinary importance sampling with it (section 5.5, the
    assumption of coverage)."""
    bad = (target > 0) & (behaviour == 0) & ~terminal[:, None]
    if bad.any():
        s, a = np.argwhere(bad)[0]
        raise ValueError(
            f"target_policy takes action {a} in state {s} (probability {target[s, a]:g}) "
            "which the behaviour policy never takes: importance sampling needs coverage "
            "(b(a|s) > 0 wherever pi(a|s) > 0, Sutton & Barto section 5.5), so ordinary IS "
            "is undefined there")


def ratios(target: np.ndarray, behaviour: np.ndarray) -> np.ndarray:
    """float32 ``[S, A]``: ``pi(a|s) / b(a|s)``, 0 where ``b(a|s) = 0`` (never taken)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = np.where(behaviour > 0, target / behaviour, 0.0)
    return rho.astype(np.float32)


def thresholds(table: np.ndarray) -> np.ndarray:
    """float32 ``[S, A - 1]``: the cumulative probabilities the loop compares a uniform
    ``u`` in [0, 1) with; the action is the number of thresholds ``<= u``.

    Computed in float64; a threshold after which only actions of probability 0 remain
    is 2 (never reached), so an action of probability 0 is never taken, whatever the
    rounding of the float32 thresholds below it.
    """
    cum = np.cumsum(table, axis=1)[:, :-1]
    rest = table[:, ::-1].cumsum(axis=1)[:, ::-1][:, 1:]  # probability of actions > j
    return np.where(rest > 0, cum, 2.0).astype(np.float32)


def state_free(table: np.ndarray, terminal: np.ndarray) -> bool:
    """Whether every non-terminal state has the same action probabilities (the uniform
    policy): the loop then samples without reading the state."""
    live = table[~terminal]
    return bool(len(live) == 0 or (live == live[0]).all())


def on_policy_distribution(P: np.ndarray, table: np.ndarray, terminal: np.ndarray,
                           start_probs: np.ndarray) -> np.ndarray:
    r"""float64 ``[S]``: the on-policy distribution of an episodic task (section 9.2,
    eqs. 9.2 and 9.3): the expected visits per episode ``eta = h + eta P_pi`` (``h`` the
    start distribution, no discounting), normalised, 0 at terminal states.

    Raises ``ValueError`` when episodes do not end with probability 1 from the start.
    """
    live = ~terminal
    P_pi = np.einsum("sa,sat->st", table, P)[np.ix_(live, live)]
    n = int(live.sum())
    try:
        eta = np.linalg.solve(np.eye(n) - P_pi.T, start_probs[live])
    except np.linalg.LinAlgError:
        eta = np.full(n, np.nan)
    if not np.isfinite(eta).all() or eta.sum() <= 0:
        raise ValueError("weighting='on_policy': the policy does not end its episodes with "
                         "probability 1, so the on-policy distribution is undefined")
    mu = np.zeros(len(terminal))
    mu[live] = np.maximum(eta, 0.0) / eta.sum()
    return mu
