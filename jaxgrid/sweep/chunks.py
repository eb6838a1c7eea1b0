"""A sweep's chunks: the seed axis split into equal compiled calls over every setting."""

from __future__ import annotations

from typing import Any

import numpy as np

from jaxgrid import config
from jaxgrid import io as jio
from jaxgrid.memory import require
from jaxgrid.sweep.storage import digest, env_digest
from jaxgrid.training import Plan
from jaxgrid.validation import check_int, plural

#: Config keys that do not change any number of the result (ignored when resuming).
NEUTRAL_KEYS = ("devices",)


class ChunkPlan:
    """A training :class:`~jaxgrid.training.Plan` and the chunk layout over its seed axis.

    Chunk ``c`` trains seeds ``c * chunk_seeds ..`` of every setting in one compiled call
    of ``lanes`` lanes (every chunk, the last one included, has that size: nothing
    compiles twice). Memory is planned here, before anything runs: one chunk's device
    buffers and host arrays, and, where ``in_memory`` and not ``summary_only``, the merged
    result (a lazy merge holds one chunk).
    """

    def __init__(self, env: Any, *, chunk_seeds: int, summary_only: bool, final_last: int,
                 in_memory: bool = True, memory_budget: int = config.DEFAULT_MEMORY_BUDGET,
                 **settings: Any) -> None:
        self.plan = plan = Plan(env, **settings)
        memory_budget = check_int("memory_budget", memory_budget, minimum=1)
        self.chunk_seeds = min(check_int("chunk_seeds", chunk_seeds, minimum=1), plan.n_seeds)
        self.n_chunks = -(-plan.n_seeds // self.chunk_seeds)
        n_set = plan.grid.n_settings
        self.lanes = plan.call_size(n_set * self.chunk_seeds)
        if self.lanes * plan.lane_bytes > memory_budget:
            raise ValueError(
                f"one chunk ({n_set} settings x {self.chunk_seeds} seeds = {self.lanes} lanes) "
                f"needs about {self.lanes * plan.lane_bytes / 2**20:.0f} MiB, over "
                f"memory_budget={memory_budget} bytes; lower chunk_seeds")
        self.summary_only = bool(summary_only)
        self.final_last = check_int("final_last", final_last, minimum=1)
        what = (f"run_sweep of {plural(n_set, 'setting')} x {plural(plan.n_seeds, 'seed')} x "
                f"{plural(plan.n_episodes, 'episode')}")
        require(self.lanes * plan.lane_bytes + plan.host_bytes(self.lanes),
                f"{what} (chunks of {self.chunk_seeds} seeds)", "lower chunk_seeds")
        if in_memory and not self.summary_only:  # the merged result is returned in memory
            require(plan.host_bytes(plan.n_lanes) + plan.host_bytes(self.lanes),
                    f"{what} (merged into one result)",
                    "use lazy=True (what `jaxgrid sweep` does), which returns a LazyResult "
                    "whose reports stream over seed blocks, or summary_only=True "
                    "(`jaxgrid sweep --summary-only`), which keeps per-episode aggregates "
                    "instead of per-seed records")

    @property
    def grid(self):
        return self.plan.grid

    @property
    def config(self) -> dict[str, Any]:
        return self.plan.config

    def identity(self) -> dict[str, Any]:
        """What a resumed run must agree on: config, exact inputs and chunk layout."""
        plan = self.plan
        ident = jio.loads(jio.dumps(
            {k: v for k, v in plan.config.items() if k not in NEUTRAL_KEYS}))
        ident["env_model_sha256"] = env_digest(plan.env)
        ident["epsilon_table_sha256"] = digest(plan.grid.eps_table)
        ident["q_init_sha256"] = digest(plan.q0_all)
        ident["chunk_seeds"] = self.chunk_seeds
        ident["summary_only"] = self.summary_only
        if self.summary_only:
            ident["final_last"] = self.final_last
        return ident

    def seed_range(self, index: int) -> tuple[int, int]:
        lo = index * self.chunk_seeds
        return lo, min(lo + self.chunk_seeds, self.plan.n_seeds)

    def train_chunk(self, index: int) -> dict[str, np.ndarray]:
        """Train every setting for the seeds of chunk ``index``; arrays ``(setting, seed, ...)``,
        named like :class:`~jaxgrid.Result`'s fields (plus ``steps``)."""
        plan = self.plan
        lo, hi = self.seed_range(index)
        n_set, n = plan.grid.n_settings, hi - lo
        lanes = (np.arange(n_set)[:, None] * plan.n_seeds + np.arange(lo, hi)[None]).ravel()
        out = plan.run_lanes(lanes, self.lanes)
        S, A = plan.env.n_states, plan.env.n_actions
        return {k: (v.reshape(n_set, n, S, A) if k == "q" else v.reshape(n_set, n, *v.shape[1:]))
                for k, v in out.items()}
