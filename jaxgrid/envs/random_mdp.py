"""Random MDPs with ``b`` branches (Sutton & Barto, Figure 8.8's tasks), a new one for every
run."""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxgrid import rng
from jaxgrid.envs.base import Environment, TabularModel, params_dataclass
from jaxgrid.validation import check_in_range, check_int


@params_dataclass
class RandomMDPParams:
    """``next_states[(s * A + a) * b + i]``: branch ``i``'s next state from ``(s, a)``;
    ``rewards[...]``: its reward (the same layout); ``termination``: the probability that a
    transition ends the episode instead (with reward 0)."""

    next_states: Any = None
    rewards: Any = None
    termination: Any = np.float32(0.1)


#: Streams of a run's task (far above every stream training draws from).
NEXT, REWARD = (1 << 31) + (1 << 29), (1 << 31) + (1 << 29) + 1
#: The book's actions per state.
N_ACTIONS = 2


def task(k0: Any, k1: Any, n_states: int, branches: int,
         n_actions: int = N_ACTIONS) -> tuple[jax.Array, jax.Array]:
    """One run's next states int32 and rewards float32, ``[S, A, b]`` (the book's ``A =
    2``; :class:`RandomMDP`'s tasks and :mod:`jaxgrid.planning.trajectory`'s): the next
    states from the blocks ``(j, NEXT)``, the rewards from ``(j, REWARD)`` (two normals a
    block, :func:`jaxgrid.rng.normal_pair`), ``j`` counting the ``(s, a, branch)`` triples
    in C order."""
    n = n_states * n_actions * branches
    j = jnp.arange(n, dtype=jnp.uint32)
    k0, k1 = jnp.broadcast_to(k0, j.shape), jnp.broadcast_to(k1, j.shape)
    u = rng.uniform24(rng.random_word(k0, k1, j, NEXT))
    nxt = jnp.minimum((u * np.float32(n_states)).astype(jnp.int32), n_states - 1)
    half = jnp.arange(-(-n // 2), dtype=jnp.uint32)
    z0, z1 = rng.normal_pair(*rng.random_words(k0[:half.size], k1[:half.size], half, REWARD))
    r = jnp.stack([z0, z1], axis=1).reshape(-1)[:n]
    shape = (n_states, n_actions, branches)
    return nxt.reshape(shape), r.reshape(shape)


@functools.lru_cache(maxsize=8)
def drawer(n_states: int, n_actions: int, branches: int) -> Any:
    """``f(keys [R, 2]) -> (next states, rewards)``, each ``[R, S * A * b]``: :func:`task`
    of every key in one compiled call (the same numbers as one at a time)."""

    def one(key: jax.Array) -> tuple[jax.Array, jax.Array]:
        nxt, rew = task(key[0], key[1], n_states, branches, n_actions)
        return nxt.reshape(-1), rew.reshape(-1)

    return jax.jit(jax.vmap(one))


class RandomMDP(Environment):
    """Figure 8.8's random tasks as an episodic environment, a new task for every run.

    ``n_states`` non-terminal states ``0 .. n_states - 1`` and one terminal state
    ``n_states``; ``n_actions`` actions (the book's 2). From every ``(s, a)``, ``branches``
    equally likely outcomes, each with its own next state (uniform over the non-terminal
    states, with replacement) and reward (``N(0, 1)``); every transition instead ends the
    episode with probability ``termination`` (reward 0, as in ShangtongZhang's code). The
    start is state 0; episodes are undiscounted in the book (``gamma = 1``).

    Slip model: two uniforms a step, ``u0 < termination`` ends the episode, else the branch
    is ``floor(u1 * branches)`` (the same draws as :mod:`jaxgrid.planning.trajectory`'s
    on-policy simulation). The reward depends on the branch, not on the next state alone
    (two branches may share a next state), so ``event`` is ``1 + branch`` (0: the episode
    ended).

    In training, every run has its own task (:meth:`instance_params`): run ``i`` of
    ``jaxgrid.train(env, seed=k, ...)`` trains on the task that run ``i`` of
    ``jaxgrid.planning.trajectory.run(seed=k, ...)`` plans on (the same draws from the
    run's key; tested), ``env.instance(k, i)``. ``termination`` is a params field that can
    be swept; the tables cannot be set in ``env_params`` (train one fixed task as a
    :class:`~jaxgrid.envs.TabularMDP` of ``env.model(env.instance(k, i))``). The step
    reads each lane's tables with a gather, so the training loops put their fusion barrier
    before the environment's step.
    """

    name = "random_mdp"
    params_type = RandomMDPParams
    n_uniforms = 2
    instance_fields = ("next_states", "rewards")

    def __init__(self, n_states: int = 100, branches: int = 3, n_actions: int = 2) -> None:
        self.n_live = check_int("n_states", n_states, minimum=1)
        self.branches = check_int("branches", branches, minimum=1)
        self.n_actions = check_int("n_actions", n_actions, minimum=1)
        self.n_states = self.n_live + 1  # the terminal state is the last
        self.n_events = self.branches + 1
        self.start_state = 0
        self.action_glyphs = tuple(str(a) for a in range(self.n_actions))

    @property
    def n_entries(self) -> int:
        """Entries of each table: ``n_states * n_actions * branches``."""
        return self.n_live * self.n_actions * self.branches

    def default_params(self) -> RandomMDPParams:
        """Every branch back to state 0 with reward 0: a placeholder (training draws every
        run's tables; :meth:`instance` gives them)."""
        return RandomMDPParams(next_states=np.zeros(self.n_entries, np.int32),
                               rewards=np.zeros(self.n_entries, np.float32))

    def validate_param(self, name: str, value: np.ndarray) -> None:
        if name == "termination":
            check_in_range("termination", value, 0.0, 1.0, lo_open=True)
            return
        arr = np.asarray(value)
        if arr.shape != (self.n_entries,):
            raise ValueError(f"{name} must have shape ({self.n_entries},) (n_states x "
                             f"n_actions x branches, flattened), got shape {arr.shape}")
        if name == "next_states" and (np.any(arr < 0) or np.any(arr >= self.n_live)):
            raise ValueError(f"next_states must be non-terminal states 0 .. "
                             f"{self.n_live - 1}, got values in [{arr.min()}, {arr.max()}]")
        if name == "rewards" and not np.all(np.isfinite(arr)):
            raise ValueError("rewards must be finite; they contain NaN or inf")

    # --- the per-run tasks ------------------------------------------------------------
    def instance_params(self, seed: int, runs: Sequence[int] | np.ndarray
                        ) -> dict[str, np.ndarray]:
        """``{"next_states": int32, "rewards": float32}``, each ``[len(runs), entries]``:
        run ``r``'s task is :func:`jaxgrid.planning.trajectory.task` under the run's key
        ``fold_in(PRNGKey(seed), r)`` (streams far above those training draws from)."""
        seed = check_int("seed", seed, minimum=0)
        runs = np.asarray(runs)
        if runs.ndim != 1 or not np.issubdtype(runs.dtype, np.integer) or np.any(runs < 0):
            raise ValueError(f"runs must be a 1-D array of non-negative run indices, got "
                             f"{runs!r}")
        if not runs.size:
            return {"next_states": np.zeros((0, self.n_entries), np.int32),
                    "rewards": np.zeros((0, self.n_entries), np.float32)}
        nxt, rew = drawer(self.n_live, self.n_actions, self.branches)(
            jnp.asarray(rng.lane_keys(seed, runs)))
        return {"next_states": np.asarray(nxt, np.int32), "rewards": np.asarray(rew, np.float32)}

    # --- dynamics ---------------------------------------------------------------------
    def _entry(self, s: Any, a: Any, branch: Any) -> Any:
        live = jnp.minimum(jnp.asarray(s, jnp.int32), self.n_live - 1)  # terminal: any row
        return (live * self.n_actions + a) * self.branches + branch

    @staticmethod
    def _read(table: Any, k: Any) -> Any:
        # One read per lane at its own entry (the random lake's measured choice: a gather).
        table = jnp.asarray(table)
        if table.ndim == 1:
            return table[k]
        k = jnp.broadcast_to(k, table.shape[:-1])
        return jnp.take_along_axis(table, k[..., None], axis=-1)[..., 0]

    def transition(self, s, a, u, params):
        b = self.branches
        branch = jnp.minimum((u[1] * np.float32(b)).astype(jnp.int32), b - 1)
        nxt = self._read(params.next_states, self._entry(s, a, branch)).astype(jnp.int32)
        ends = (u[0] < params.termination) | self.is_terminal(s, params)
        s2 = jnp.where(ends, self.n_live, nxt)
        return s2, jnp.where(ends, 0, branch + 1).astype(jnp.int32)

    def reward(self, s, a, s2, event, params):
        r = self._read(params.rewards, self._entry(s, a, jnp.maximum(event - 1, 0)))
        return jnp.where(event > 0, r, 0.0).astype(jnp.float32)

    def is_terminal(self, s, params):
        return jnp.asarray(s) == self.n_live

    def terminal_mask(self, params: Any = None) -> np.ndarray:
        return np.arange(self.n_states) == self.n_live

    def outcomes(self, s, a, params):
        k = self._entry_host(s, a)
        keep = (1.0 - float(params.termination)) / self.branches
        return [(float(params.termination), self.n_live, 0.0)] + [
            (keep, int(params.next_states[k + i]), float(params.rewards[k + i]))
            for i in range(self.branches)]

    def _entry_host(self, s: int, a: int) -> int:
        return (int(s) * self.n_actions + int(a)) * self.branches

    def model(self, params: Any = None) -> TabularModel:
        """The exact model (float64) of ``params``' task, built from its tables at once."""
        p = self.default_params() if params is None else params
        S, A, b, L = self.n_states, self.n_actions, self.branches, self.n_live
        term = float(p.termination)
        nxt = np.asarray(p.next_states, np.int64).reshape(L, A, b)
        rew = np.asarray(p.rewards, np.float64).reshape(L, A, b)
        P = np.zeros((S, A, S))
        rows, acts = np.meshgrid(np.arange(L), np.arange(A), indexing="ij")
        for i in range(b):
            np.add.at(P, (rows, acts, nxt[..., i]), (1.0 - term) / b)
        P[:L, :, L] += term
        P[L, :, L] = 1.0
        R = np.zeros((S, A))
        R[:L] = (1.0 - term) * rew.mean(axis=-1)
        return TabularModel(P=P, R=R, terminal=self.terminal_mask(), start=0)

    def __repr__(self) -> str:
        return (f"RandomMDP(n_states={self.n_live}, branches={self.branches}, "
                f"n_actions={self.n_actions})")
