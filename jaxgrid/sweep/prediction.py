"""Prediction sweeps on disk: :func:`jaxgrid.predict` in resumable, shardable chunks of runs.

:func:`run_prediction_sweep` checks the call once (:func:`jaxgrid.prediction.prepare`:
every argument validated and every setting's exact ``v_pi`` computed before anything is
written), then runs its runs in chunks of ``chunk_runs`` runs of every setting. Each chunk
is one :meth:`~jaxgrid.prediction.api.PredictionPlan.run` of a run range, written
atomically to ``out_dir/chunks`` with its checksum in ``out_dir/manifest.json`` (the
storage of control sweeps, :mod:`jaxgrid.sweep.storage`); a rerun skips the valid chunks,
and a folder that holds another configuration is refused naming the differing keys. Run
``i``'s numbers depend only on ``(seed, setting, i)``, so the merged
``out_dir/prediction.npz`` equals one uninterrupted ``predict`` call bit for bit. With
``shard=(i, N)`` only the chunks ``c % N == i`` run; :func:`merge_prediction` assembles
the result once every chunk is there.
"""

from __future__ import annotations

import os
import time
import types
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from jaxgrid.fileformat import dumps, loads
from jaxgrid.memory import require
from jaxgrid.prediction.api import PredictionPlan, prepare
from jaxgrid.prediction.result import RUN_AXIS, PredictionResult, concat_runs, load
from jaxgrid.sweep.shards import parse_shard, progress_bar
from jaxgrid.sweep.storage import (
    chunk_ok,
    chunk_path,
    digest,
    env_digest,
    read_chunk,
    read_manifest,
    write_chunk,
)
from jaxgrid.sweep.storage import prepare as prepare_folder
from jaxgrid.validation import check_int

#: The merged result of a prediction sweep folder.
RESULT = "prediction.npz"
#: ``manifest["identity"]["kind"]`` of a prediction sweep.
KIND = "prediction"


class PredictionChunks:
    """A checked prediction call and its chunks over the run axis (the interface
    :func:`jaxgrid.sweep.storage.prepare` reads: ``identity``, ``config``, ``grid``,
    ``n_chunks``)."""

    def __init__(self, plan: PredictionPlan, chunk_runs: int) -> None:
        self.plan = plan
        self.chunk_runs = min(check_int("chunk_runs", chunk_runs, minimum=1), plan.n_runs)
        self.n_chunks = -(-plan.n_runs // self.chunk_runs)
        axes = plan.sweep_axes
        self.grid = types.SimpleNamespace(axes=tuple(axes), coords=axes)
        self.lanes = len(plan.settings) * self.chunk_runs
        host, device = plan.lane_bytes()
        # one chunk on the device and the host, and the merged result
        require(self.lanes * device + (plan.n_runs * len(plan.settings) + self.lanes) * host,
                f"a prediction sweep of {len(plan.settings)} settings x {plan.n_runs} runs",
                "lower n_runs, or record=False")

    @property
    def config(self) -> dict[str, Any]:
        return dict(self.plan.config, kind=KIND)

    def identity(self) -> dict[str, Any]:
        """What a resumed run must agree on: the call, its exact inputs, the chunks."""
        plan = self.plan
        ident = loads(dumps(self.config))
        ident["sweep_axes"] = loads(dumps(plan.sweep_axes))
        ident["env_model_sha256"] = env_digest(plan.spec.env)
        for name, arr in (("v_true", plan.v_true), ("weights", plan.weights),
                          ("policies", np.stack(plan.tables)), ("v_init", plan.v0)):
            ident[f"{name}_sha256"] = digest(np.asarray(arr))
        if plan.target is not None:
            ident["target_policy_sha256"] = digest(plan.target)
        ident["learner_hyperparams"] = [h.name for h in plan.spec.learner.hyperparams]
        ident["chunk_runs"] = self.chunk_runs
        return ident

    def run_range(self, index: int) -> tuple[int, int]:
        lo = self.plan.first_run + index * self.chunk_runs
        return lo, min(lo + self.chunk_runs, self.plan.first_run + self.plan.n_runs)

    def run_chunk(self, index: int) -> dict[str, np.ndarray]:
        lo, hi = self.run_range(index)
        res = self.plan.run(first_run=lo, n_runs=hi - lo, call_lanes=self.lanes)
        return to_arrays(res)


def to_arrays(res: PredictionResult) -> dict[str, np.ndarray]:
    """A result as the arrays of one chunk file (its labels in a JSON ``header``)."""
    header = {"dims": res.dims, "coords": res.coords, "states": res.states,
              "config": res.config}
    return {"header": np.asarray(dumps(header)), "v_true": res.v_true, "runs": res.runs,
            "episodes": res.episode_counts, **{k: getattr(res, k) for k in RUN_AXIS}}


def from_arrays(arrays: dict[str, np.ndarray]) -> PredictionResult:
    header = loads(str(arrays["header"]))
    return PredictionResult(dims=tuple(header["dims"]), coords=dict(header["coords"]),
                            states=tuple(header["states"]), config=dict(header["config"]),
                            **{k: v for k, v in arrays.items() if k != "header"})


def run_prediction_sweep(out_dir: str | os.PathLike, env: Any = "random_walk",
                         learner: Any = "td0", *, chunk_runs: int, progress: bool = True,
                         shard: tuple[int, int] | str | None = None,
                         **predict_kwargs: Any) -> PredictionResult | None:
    """Run :func:`jaxgrid.predict` ``(env, learner, **predict_kwargs)`` in resumable chunks
    of ``chunk_runs`` runs into ``out_dir``; returns the merged result (also saved as
    ``out_dir/prediction.npz``), or ``None`` for a ``shard`` (``(i, N)`` or ``"i/N"``).
    ``predict_kwargs`` are :func:`jaxgrid.predict`'s, except ``chunk``."""
    if "chunk" in predict_kwargs:
        raise TypeError("run_prediction_sweep takes chunk_runs, not chunk")
    plan = PredictionChunks(prepare(env, learner, **predict_kwargs), chunk_runs)
    out = Path(out_dir)
    manifest = prepare_folder(out, plan)
    shard_i, shard_n = parse_shard(shard) if shard is not None else (0, 1)
    mine = [c for c in range(plan.n_chunks) if c % shard_n == shard_i]
    todo = [c for c in mine if not chunk_ok(out, manifest, c)]
    for c in todo:
        if str(c) in manifest["chunks"] or chunk_path(out, c).exists():
            warnings.warn(f"chunk {c} in {out} is incomplete or corrupt; recomputing it",
                          RuntimeWarning, stacklevel=2)
    bar = progress_bar(len(mine), len(mine) - len(todo), progress,
                       f"jaxgrid predict {out.name}" + (f" shard {shard}" if shard else ""))
    try:
        for c in todo:
            t0 = time.perf_counter()
            arrays = plan.run_chunk(c)
            lo, hi = plan.run_range(c)
            write_chunk(out, c, arrays, {"run_lo": lo, "run_hi": hi,
                                         "config_hash": manifest["config_hash"],
                                         "wall_time": time.perf_counter() - t0})
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return None if shard is not None else merge_prediction(out)


def is_prediction_sweep(out_dir: str | os.PathLike) -> bool:
    """Whether ``out_dir`` holds a prediction sweep (its manifest, or its merged file)."""
    out = Path(out_dir)
    if (out / RESULT).exists():
        return True
    manifest = read_manifest(out) if (out / "manifest.json").exists() else None
    return manifest is not None and manifest["identity"].get("kind") == KIND


def merge_prediction(out_dir: str | os.PathLike) -> PredictionResult:
    """The chunks of ``out_dir`` merged into ``out_dir/prediction.npz`` (returned); an
    incomplete sweep is refused naming the missing chunks."""
    out = Path(out_dir)
    manifest = read_manifest(out)
    if manifest is None:
        raise FileNotFoundError(f"{str(out)!r} holds no jaxgrid sweep (manifest.json not found)")
    missing = [c for c in range(manifest["n_chunks"]) if not chunk_ok(out, manifest, c)]
    if missing:
        shown = ", ".join(map(str, missing[:10])) + (" ..." if len(missing) > 10 else "")
        raise ValueError(f"prediction sweep in {str(out)!r} is incomplete: {len(missing)} of "
                         f"{manifest['n_chunks']} chunks missing ({shown}); run the "
                         "remaining shards first")
    sizes = [int(e["bytes"]) for e in manifest["chunks"].values()]
    require(2 * sum(sizes), f"merging the {len(sizes)} chunks of {out}",
            "merge on a machine with more memory")
    parts = [from_arrays(read_chunk(out, manifest["chunks"][str(c)], c))
             for c in range(manifest["n_chunks"])]
    result = concat_runs(parts)
    result.save(out / RESULT)
    return result


def load_folder(out_dir: str | os.PathLike) -> PredictionResult:
    """The result of a prediction sweep folder (merged first if it is complete)."""
    out = Path(out_dir)
    if out.is_file():
        return load(out)
    if (out / RESULT).exists():
        return load(out / RESULT)
    return merge_prediction(out)


__all__ = ["RESULT", "PredictionChunks", "is_prediction_sweep", "load_folder",
           "merge_prediction", "run_prediction_sweep"]
