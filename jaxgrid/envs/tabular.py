"""Finite MDPs given as arrays or outcome lists (:class:`TabularMDP`); outcome lists are
read by :mod:`jaxgrid.envs.outcomes`."""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from typing import Any

import jax.numpy as jnp
import numpy as np

from jaxgrid.envs.base import Environment, TabularModel
from jaxgrid.envs.outcomes import SUM_ATOL, entry, expected_rewards, merge_outcomes
from jaxgrid.validation import check_int

#: Host tables of at most this many entries are read with a chain of selects (elementwise,
#: vectorised over lanes, fused into the step loop); larger ones with a gather.
SELECT_MAX_ENTRIES = 64
#: Terminal states tested one comparison each; more are read from a mask table.
OR_MAX_TERMINALS = 16
#: Distinct rewards of all outcomes at most, for the sampled step to pay the drawn
#: outcome's reward by its code: ``event`` is the code, read with the next state from one
#: packed table, and the reward a choice among these few values, so that the step reads
#: one table instead of two (more distinct rewards: ``event`` is the outcome's index and
#: the reward one more table read).
MAX_REWARD_CODES = 16


def _index(arr: np.ndarray) -> str:
    return ", ".join(str(int(i)) for i in arr)


def check_model_arrays(P: np.ndarray, R: np.ndarray, terminal: np.ndarray) -> None:
    """Validate ``P[s, a, s']``, ``R[s, a]`` or ``R[s, a, s']`` and ``terminal[s]``
    (host-side, before compiling)."""
    if P.ndim != 3 or P.shape[0] != P.shape[2]:
        raise ValueError(f"P must have shape [S, A, S], got shape {P.shape}")
    S, A = P.shape[:2]
    if R.shape not in ((S, A), (S, A, S)):
        raise ValueError(
            f"R must have shape [S, A] = {(S, A)} (expected rewards) or [S, A, S] = "
            f"{(S, A, S)} (a reward per outcome) to match P, got shape {R.shape}"
        )
    if terminal.shape != (S,):
        raise ValueError(f"terminal must have shape [S] = {(S,)}, got shape {terminal.shape}")
    if not np.all(np.isfinite(P)):
        raise ValueError("P must be finite; it contains NaN or inf")
    if np.any(P < 0):
        s, a, t = np.argwhere(P < 0)[0]
        raise ValueError(f"P must be non-negative, got P[{s}, {a}, {t}] = {P[s, a, t]}")
    sums = P.sum(axis=-1)
    bad = np.argwhere(np.abs(sums - 1.0) > SUM_ATOL)
    if len(bad):
        s, a = bad[0]
        raise ValueError(
            f"each row P[s, a, :] must sum to 1, got sum {sums[s, a]:.6g} at s={s}, a={a}"
        )
    if not np.all(np.isfinite(R)):
        i = np.argwhere(~np.isfinite(R))[0]
        raise ValueError(f"R must be finite, got R[{_index(i)}] = {R[tuple(i)]}")


def _terminal_flags(terminal: Any, S: int) -> np.ndarray:
    if terminal is None:
        return np.zeros(S, bool)
    t = np.asarray(terminal)
    if t.dtype == np.bool_:
        return t
    if t.size and not np.issubdtype(t.dtype, np.number):
        raise TypeError(f"terminal must hold booleans (or 0/1), got dtype {t.dtype}")
    if t.size and not np.all((t == 0) | (t == 1)):
        bad = np.argwhere((t != 0) & (t != 1))[0]
        raise ValueError(
            f"terminal must hold booleans (or 0/1), got terminal[{_index(bad)}] = "
            f"{t[tuple(bad)].item()!r}"
        )
    return t.astype(bool)


def _start_probs(start: Any, S: int, terminal: np.ndarray) -> np.ndarray:
    """The start distribution ``[S]`` of ``start``: a state index or a probability vector."""
    if np.ndim(start) == 0:
        if isinstance(start, np.ndarray):
            start = start.item()
        s0 = check_int("start", start, minimum=0)
        if s0 >= S:
            raise ValueError(f"start must be a state index in [0, {S - 1}], got {start}")
        if terminal[s0]:
            raise ValueError(f"start state {start} is terminal; episodes would be empty")
        probs = np.zeros(S)
        probs[s0] = 1.0
        return probs
    probs = np.asarray(start)
    if probs.shape != (S,):
        raise ValueError(
            f"start must be a state index or a probability vector of shape [S] = {(S,)}, got "
            f"shape {probs.shape}"
        )
    if not (np.issubdtype(probs.dtype, np.number) or probs.dtype == np.bool_):
        raise TypeError(f"start probabilities must be numbers, got dtype {probs.dtype}")
    probs = probs.astype(np.float64)
    if not np.all(np.isfinite(probs)):
        i = int(np.flatnonzero(~np.isfinite(probs))[0])
        raise ValueError(f"start probabilities must be finite, got start[{i}] = {probs[i]}")
    if np.any(probs < 0):
        i = int(np.flatnonzero(probs < 0)[0])
        raise ValueError(f"start probabilities must be non-negative, got start[{i}] = {probs[i]}")
    total = probs.sum()
    if abs(total - 1.0) > SUM_ATOL:
        raise ValueError(f"start probabilities must sum to 1, got sum {total:.6g}")
    on_terminal = np.flatnonzero((probs > 0) & terminal)
    if on_terminal.size:
        i = int(on_terminal[0])
        raise ValueError(
            f"start gives probability {probs[i]:.6g} to terminal state {i}; episodes starting "
            "there would be empty (start only from non-terminal states)"
        )
    return probs


def _cdf32(probs: np.ndarray) -> np.ndarray:
    """Float32 cumulative probabilities for inverse-CDF sampling; the last entry is 1."""
    cdf = np.cumsum(probs).astype(np.float32)
    cdf[-1:] = 1.0
    return cdf


# --- constant-table reads (elementwise over the index array) ------------------------------
def _take(table: np.ndarray, idx: Any) -> Any:
    """``table[idx]`` for a 1-D host table and an int32 index array.

    Small tables: a chain of selects over the entries that differ from the first (fused
    into the caller's loop); large ones: one gather.
    """
    table = np.asarray(table)
    shape = jnp.shape(idx)
    first = table[0]
    if np.all(table == first):
        return jnp.full(shape, first, table.dtype)
    if table.shape[0] <= SELECT_MAX_ENTRIES:
        out = jnp.full(shape, first, table.dtype)
        for i in np.flatnonzero(table != first):
            out = jnp.where(idx == int(i), table[i], out)
        return out
    return jnp.asarray(table).at[idx].get(mode="promise_in_bounds")


def _take_rows(table: np.ndarray, idx: Any) -> Any:
    """``table[idx]`` for a 2-D host table ``[n, K]``: rows ``[..., K]`` (large tables)."""
    return jnp.asarray(table).at[idx].get(mode="promise_in_bounds")


def _count_below(u: Any, cdf: Any, n: int) -> Any:
    """``sum_{j < n} (u >= cdf[..., j])`` as int32, ``cdf`` a list of ``n`` arrays."""
    k = jnp.zeros(jnp.shape(u), jnp.int32)
    for j in range(n):
        k = k + (u >= cdf[j]).astype(jnp.int32)
    return k


class TabularMDP(Environment):
    """A user-supplied finite MDP: ``TabularMDP(P, R, terminal, start)``.

    * ``P[s, a, s']``: transition probabilities; rows sum to 1 (within 1e-6).
    * ``R``: ``R[s, a, s']``, the reward of the outcome ``s'`` of ``a`` in ``s`` (the
      sampled step pays the reward of the sampled outcome), or ``R[s, a]``, the same
      reward for every outcome (the form of the tutorial's ExplicitMDP). The exact model
      keeps the expected reward ``R[s, a] = sum_s' P[s, a, s'] R[s, a, s']``, the
      solvers' format. :meth:`from_outcomes` takes Gymnasium-style outcome lists instead,
      where one ``(s, a, s')`` may carry several rewards.
    * ``terminal[s]`` (booleans, default none): terminal states end the episode and are
      absorbing (reward 0); their rows of ``P`` and ``R`` are not used.
    * ``start``: a state index (every episode starts there), or a probability vector over
      states, summing to 1 within 1e-6 and used as given (each episode's start is drawn
      from it with one uniform, by inverse CDF like the step; ``start_state`` is then
      ``None`` and the model's ``start_probs`` is the vector). A one-hot vector is the
      fixed start. Start states must not be terminal.
    * ``action_glyphs``: one printable glyph per action (default ``"0"``, ``"1"``, ...);
      ``label``: the repr (``from_gymnasium`` names its source there).

    Sampling uses one uniform per step and the cumulative probabilities of the outcomes
    (inverse-CDF), rounded to float32; outcomes of probability 0 are never drawn. The
    arrays are structure (baked into the compiled step); sweep different MDPs by
    constructing several environments. Environments built from equal arrays compare
    equal and share compiled code (the label and glyphs are not part of the structure).
    """

    name = "tabular"
    n_uniforms = 1

    def __init__(self, P, R, terminal=None, start: Any = 0, action_glyphs=None,
                 label: str | None = None) -> None:
        P = np.asarray(P, dtype=np.float64)
        R = np.asarray(R, dtype=np.float64)
        terminal = _terminal_flags(terminal, P.shape[0] if P.ndim else 0)
        check_model_arrays(P, R, terminal)
        S, A = P.shape[:2]
        probs = _start_probs(start, S, terminal)
        outcomes = []
        for s in range(S):
            for a in range(A):
                support = np.flatnonzero(P[s, a] > 0)
                rewards = R[s, a] if R.ndim == 2 else R[s, a, support]
                outcomes.append((support, np.zeros(len(support), np.int32), P[s, a, support],
                                 np.broadcast_to(rewards, support.shape)))
        # Cumulative probabilities over the states (zero-probability states add nothing).
        cdf = np.cumsum(P, axis=-1)
        cdfs = [cdf[s, a, outcomes[s * A + a][0]] for s in range(S) for a in range(A)]
        self.P, self.R, self.terminal = P, R, terminal
        # The model's expected rewards: R itself, or sum_s' P R over each pair's outcomes.
        expected = R.copy() if R.ndim == 2 else expected_rewards(outcomes, S, A)
        legacy = R.ndim == 2 and np.count_nonzero(probs) == 1
        self._setup(S, A, outcomes, cdfs, terminal, probs, expected, action_glyphs, label,
                    legacy)

    @classmethod
    def from_outcomes(
        cls,
        outcomes: Any,
        terminal: Any = None,
        start: Any = 0,
        action_glyphs: Sequence[str] | None = None,
        label: str | None = None,
    ) -> TabularMDP:
        """An MDP from outcome lists: ``outcomes[s][a]`` is a list of ``(probability,
        next_state, reward)``, the form of :meth:`Environment.outcomes` and of
        Gymnasium's ``P`` tables without the termination flag.

        Outcomes with the same next state and reward are merged (their probabilities
        added). One next state may carry up to four different rewards (slippery
        CliffWalking's start: falling off the cliff and bumping into the wall both land
        there): the sampled step draws each with its own probability and pays its reward.
        ``P`` and ``R`` of the result are ``P[s, a, s']`` and the expected reward of each
        outcome ``R[s, a, s']``; the model has ``R[s, a]``. Rows of terminal states are
        not used and may be empty.
        """
        if not isinstance(outcomes, Mapping | Sequence) or isinstance(outcomes, str | bytes):
            raise TypeError(
                "outcomes must be a list (or dict) over states of lists over actions of "
                f"(probability, next_state, reward) lists, got {type(outcomes).__name__}"
            )
        S = len(outcomes)
        if S == 0:
            raise ValueError("outcomes must list at least one state, got none")
        rows = [entry(outcomes, s, "outcomes", S) for s in range(S)]
        A = len(rows[0])
        if A == 0:
            raise ValueError("outcomes[0] must list at least one action, got none")
        for s, row in enumerate(rows):
            if len(row) != A:
                raise ValueError(
                    f"every state must list the same actions: outcomes[0] has {A}, "
                    f"outcomes[{s}] has {len(row)}"
                )
        terminal = _terminal_flags(terminal, S)
        if terminal.shape != (S,):
            raise ValueError(f"terminal must have shape [S] = {(S,)}, got shape {terminal.shape}")
        probs = _start_probs(start, S, terminal)
        merged, cdfs = [], []
        P = np.zeros((S, A, S))
        R = np.zeros((S, A, S))
        for s in range(S):
            for a in range(A):
                entries = entry(rows[s], a, f"outcomes[{s}]", A)
                out = merge_outcomes(entries, s, a, S, required=not terminal[s])
                nxt, ev, pr, rw = out
                merged.append(out)
                cdfs.append(np.cumsum(pr))
                np.add.at(P[s, a], nxt, pr)
                np.add.at(R[s, a], nxt, pr * rw)
        R = np.divide(R, P, out=np.zeros_like(R), where=P > 0)
        for s in np.flatnonzero(terminal):  # rows of terminal states are not used
            P[s] = 0.0
            P[s, :, s] = 1.0
            R[s] = 0.0
        env = cls.__new__(cls)
        env.P, env.R, env.terminal = P, R, terminal
        env._setup(S, A, merged, cdfs, terminal, probs, expected_rewards(merged, S, A),
                   action_glyphs, label, False)
        return env

    # --- construction ------------------------------------------------------------------
    def _setup(self, S, A, outcomes, cdfs, terminal, probs, expected, action_glyphs, label,
               legacy):
        """Outcome tables ``[S*A, K]`` (next state, event, float32 CDF, float32 reward) and
        the start distribution, from per-pair outcome lists ``(next, event, prob, reward)``
        and their float64 cumulative probabilities; ``expected`` is the model's ``R[s, a]``."""
        if action_glyphs is not None and len(tuple(action_glyphs)) != A:
            raise ValueError(
                f"action_glyphs must have one glyph per action ({A}), got {tuple(action_glyphs)!r}")
        if label is not None and not isinstance(label, str):
            raise TypeError(f"label must be a string or None, got {label!r}")
        self.n_states, self.n_actions = S, A
        self.action_glyphs = (
            tuple(action_glyphs) if action_glyphs else tuple(str(a) for a in range(A))
        )
        self.label = label
        self._expected_R = expected
        K = max([len(o[0]) for i, o in enumerate(outcomes) if not terminal[i // A]], default=1)
        nxt = np.zeros((S * A, K), np.int32)
        ev = np.zeros((S * A, K), np.int32)
        cdf = np.ones((S * A, K), np.float32)
        rew = np.zeros((S * A, K), np.float32)
        self._outcomes: list[list[tuple[float, int, float]]] = []
        for i, (n_i, e_i, p_i, r_i) in enumerate(outcomes):
            s = i // A
            if terminal[s]:  # absorbing, reward 0
                n_i, e_i, p_i, r_i = [s], [0], [1.0], [0.0]
                c_i = np.ones(1)
            else:
                c_i = cdfs[i]
            m = len(n_i)
            nxt[i, :m], nxt[i, m:] = n_i, n_i[-1]
            ev[i, :m], ev[i, m:] = e_i, e_i[-1]
            cdf[i, : m - 1] = np.asarray(c_i[: m - 1], np.float32)  # the last outcome: 1
            r32 = np.asarray(r_i, np.float32)
            rew[i, :m], rew[i, m:] = r32, r32[-1]
            self._outcomes.append(
                [(float(p), int(t), float(r)) for p, t, r in zip(p_i, n_i, r_i, strict=True)])
        rew[rew == 0] = 0.0  # no negative zeros
        self._next, self._event, self._cdf, self._rew = nxt, ev, cdf, rew
        self._n_outcomes = K
        self._reward_per_pair = bool(np.all(rew == rew[:, :1]))
        self._setup_events(S, A)
        self._start_probs = probs
        support = np.flatnonzero(probs > 0)
        if len(support) == 1:
            self.start_state = int(support[0])
            self.n_start_uniforms = 0
        else:
            self.start_state = None
            self.n_start_uniforms = 1
        self._start_support = support.astype(np.int32)
        self._start_cdf = _cdf32(probs[support])
        if legacy:  # the key of the original (P, R[s, a], start) form, unchanged
            arrays = (self.P.tobytes(), self.R.tobytes(), self.terminal.tobytes())
            self._key = (type(self), self.P.shape, arrays, self.start_state)
        else:
            h = hashlib.sha256()
            for arr in (self.P, self.R, self.terminal, probs, nxt, ev, cdf, rew):
                arr = np.ascontiguousarray(arr)
                h.update(f"{arr.dtype.str}{arr.shape}".encode())
                h.update(arr.tobytes())
            self._key = (type(self), self.P.shape, h.hexdigest())

    def _setup_events(self, S: int, A: int) -> None:
        """What the sampled step's ``event`` is, and the packed table it is read from.

        With at most :data:`MAX_REWARD_CODES` distinct rewards (Taxi has 3, FrozenLake and
        CliffWalking 2), ``event`` is the drawn outcome's reward code, an index into
        ``_reward_values`` (sorted), stored above the next state's bits of one table:
        the step reads next state and code with one look-up and pays the reward by a
        choice among the few values. Otherwise ``event`` is the outcome's index ``k`` and
        the reward is one more read of ``rew[s * A + a, k]`` (0 where the reward does not
        depend on the outcome). The rewards are the same float32 values either way.
        """
        values = np.unique(self._rew)
        s_bits = max(1, int(np.ceil(np.log2(S))))
        c_bits = max(1, int(np.ceil(np.log2(len(values)))))
        # the step loop packs action, flag, event and next state into 31 bits
        fits = s_bits + c_bits + max(1, int(np.ceil(np.log2(A)))) + 1 <= 31
        if len(values) <= MAX_REWARD_CODES and fits:
            codes = np.searchsorted(values, self._rew).astype(np.int32)
            self._reward_values = values.astype(np.float32)
            self._s_bits = s_bits
            self._packed = (self._next | (codes << s_bits)).astype(np.int32)
            self.n_events = len(values)
        else:
            self._reward_values = None
            self.n_events = 1 if self._reward_per_pair else self._n_outcomes

    def _unpack(self, packed: Any) -> tuple[Any, Any]:
        """``(s2, reward code)`` from an entry of the packed table."""
        return packed & ((1 << self._s_bits) - 1), packed >> self._s_bits

    # --- dynamics ----------------------------------------------------------------------
    @property
    def _small(self) -> bool:
        return self.n_states * self.n_actions <= SELECT_MAX_ENTRIES

    def transition(self, s, a, u, params):
        """The outcome ``k`` of ``(s, a)`` drawn by inverse CDF (the number of cumulative
        probabilities ``u`` reaches); ``event`` is ``k`` where rewards differ between
        outcomes, else 0."""
        idx = jnp.asarray(s, jnp.int32) * self.n_actions + jnp.asarray(a, jnp.int32)
        K = self._n_outcomes
        coded = self._reward_values is not None
        nxt = self._packed if coded else self._next  # see _setup_events
        if K == 1 or self._small:
            s2 = _take(nxt[:, 0], idx)
            k = jnp.zeros(jnp.shape(idx), jnp.int32)
            for j in range(K - 1):  # cdf is non-decreasing: the last crossing wins
                up = u[0] >= _take(self._cdf[:, j], idx)
                s2 = jnp.where(up, _take(nxt[:, j + 1], idx), s2)
                k = k + up.astype(jnp.int32)
        else:
            cdf = _take_rows(self._cdf[:, : K - 1], idx)
            k = jnp.sum((u[0][..., None] >= cdf).astype(jnp.int32), axis=-1)
            s2 = _take(nxt.ravel(), idx * K + k)
        if coded:
            return self._unpack(s2)
        return s2, (jnp.zeros_like(k) if self._reward_per_pair else k)

    def reward(self, s, a, s2, event, params):
        """The drawn outcome's reward: the value of its code ``event``, or
        ``rew[s * A + a, event]`` where ``event`` is its index (see ``_setup_events``)."""
        if self._reward_values is not None:
            return _take(self._reward_values, event)  # at most 16 values: selects
        idx = jnp.asarray(s, jnp.int32) * self.n_actions + jnp.asarray(a, jnp.int32)
        if self._reward_per_pair:
            return _take(self._rew[:, 0], idx)
        K = self._n_outcomes
        if self._small:
            r = _take(self._rew[:, 0], idx)
            for j in range(1, K):
                r = jnp.where(event == j, _take(self._rew[:, j], idx), r)
            return r
        return _take(self._rew.ravel(), idx * K + jnp.asarray(event, jnp.int32))

    def is_terminal(self, s, params):
        terminals = np.flatnonzero(self.terminal)
        if len(terminals) > OR_MAX_TERMINALS:
            return _take(self.terminal, jnp.asarray(s, jnp.int32))
        hit = jnp.zeros(jnp.shape(s), bool)
        for i in terminals:
            hit = hit | (s == int(i))
        return hit

    def terminal_mask(self) -> np.ndarray:
        return self.terminal.copy()

    def outcomes(self, s, a, params):
        return list(self._outcomes[s * self.n_actions + a])

    # --- start -------------------------------------------------------------------------
    def initial_state(self, u, params):
        if not self.n_start_uniforms:
            return super().initial_state(u, params)
        support, cdf = self._start_support, self._start_cdf
        n = len(support)
        if n - 1 <= SELECT_MAX_ENTRIES:
            k = _count_below(u[0], [jnp.float32(c) for c in cdf[:-1]], n - 1)
        else:
            k = jnp.searchsorted(jnp.asarray(cdf[:-1]), u[0], side="right",
                                 method="scan_unrolled").astype(jnp.int32)
        return _take(support, k)

    def start_distribution(self, params=None) -> np.ndarray:
        return self._start_probs.copy()

    # --- model -------------------------------------------------------------------------
    def model(self, params=None) -> TabularModel:
        P = self.P.copy()
        R = self._expected_R.copy()
        for s in np.flatnonzero(self.terminal):
            P[s] = 0.0
            P[s, :, s] = 1.0
            R[s] = 0.0
        if self.n_start_uniforms:
            return TabularModel(P=P, R=R, terminal=self.terminal.copy(),
                                start_probs=self._start_probs.copy())
        return TabularModel(P=P, R=R, terminal=self.terminal.copy(), start=self.start_state)

    def structure_key(self) -> tuple:
        return self._key

    def __repr__(self) -> str:
        if self.label:
            return self.label
        return f"TabularMDP(n_states={self.n_states}, n_actions={self.n_actions})"

