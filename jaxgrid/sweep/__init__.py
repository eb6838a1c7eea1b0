"""Chunked, resumable and shardable sweeps on disk.

:func:`run_sweep` splits the seed axis of a :func:`jaxgrid.train` call into chunks of
``chunk_seeds`` seeds (:mod:`jaxgrid.sweep.chunks`). Each chunk trains every setting for its
seeds in one compiled call and is written atomically to ``out_dir/chunks`` with a
checksum in ``out_dir/manifest.json`` (:mod:`jaxgrid.sweep.storage`). A rerun skips the
chunks that are complete and valid and recomputes the rest. At the end the chunks are
merged into ``out_dir/result.nc``, bitwise equal to one uninterrupted ``train`` call:
seed ``i``'s result depends only on ``(seed, setting, i)``. With ``summary_only`` the
chunks keep per-episode aggregates instead (:mod:`jaxgrid.sweep.summary`).

For job arrays, ``run_sweep(..., shard=(i, N))`` runs only the chunks whose index is
``i`` modulo ``N``; :func:`merge` assembles ``result.nc`` once every chunk exists.
Across the processes of a :mod:`jaxgrid.distributed` run, every process makes the same
call and the processes split the chunks between them (:mod:`jaxgrid.sweep.processes`).
"""

from __future__ import annotations

import os
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from jaxgrid import config as cfg
from jaxgrid import distributed
from jaxgrid import io as jio
from jaxgrid.memory import require
from jaxgrid.result import Result
from jaxgrid.sweep import processes, storage
from jaxgrid.sweep.chunks import ChunkPlan
from jaxgrid.sweep.storage import (
    MANIFEST,
    RESULT,
    SUMMARY,
    chunk_ok,
    chunk_path,
    prepare,
    read_chunk,
    read_manifest,
    write_chunk,
)
from jaxgrid.sweep.summary import chunk_summary, merge_summary
from jaxgrid.validation import check_int

__all__ = ["MANIFEST", "RESULT", "SUMMARY", "merge", "run_sweep", "sweep_status"]


def parse_shard(shard: Any) -> tuple[int, int]:
    if isinstance(shard, str):
        try:
            i, n = (int(v) for v in shard.split("/"))
        except ValueError:
            raise ValueError(f"shard must look like 'i/N' (e.g. '0/4'), got {shard!r}") from None
    else:
        try:
            i, n = shard
        except (TypeError, ValueError):
            raise ValueError(f"shard must be a pair (i, N), got {shard!r}") from None
    n = check_int("shard count N", n, minimum=1)
    i = check_int("shard index i", i, minimum=0)
    if i >= n:
        raise ValueError(f"shard index must be in [0, {n}), got {i}/{n}")
    return i, n


def progress_bar(total: int, initial: int, progress: bool, desc: str):
    if not progress:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return None
    return tqdm(total=total, initial=initial, unit="chunk", desc=desc)



def run_sweep(
    out_dir: str | os.PathLike,
    env: Any = None,
    *,
    chunk_seeds: int,
    progress: bool = True,
    shard: tuple[int, int] | str | None = None,
    summary_only: bool = False,
    final_last: int = 100,
    **train_kwargs: Any,
):
    """Run a :func:`jaxgrid.train` sweep in resumable chunks of ``chunk_seeds`` seeds.

    ``env`` and ``train_kwargs`` are :func:`jaxgrid.train`'s arguments. Finished chunks
    are kept in ``out_dir``; calling again with the same arguments resumes, skipping
    valid chunks. A folder that holds a different configuration is refused with a
    ``ValueError`` naming the differing keys.

    Args:
      out_dir: output folder (created if needed; must be writable).
      chunk_seeds: seeds per chunk; each chunk trains all settings for its seeds in one
        compiled call of ``n_settings * chunk_seeds`` lanes (rounded up to a block).
      progress: tqdm progress bar with ETA over chunks.
      shard: ``(i, N)`` or ``"i/N"``: run only chunks with ``index % N == i`` and return
        ``None``; :func:`merge` assembles the result once every shard has finished. Not
        with several processes (:mod:`jaxgrid.distributed`), which split the chunks
        themselves: there, process 0 writes the manifest, merges and returns the result,
        the other processes return ``None``.
      summary_only: keep only aggregates: per-episode mean and variance across seeds
        (merged exactly with Chan et al.'s pairwise update) and per-seed final return,
        explore counts and visited states; returns an ``xarray.Dataset`` (see
        :func:`merge`) written to ``out_dir/summary.nc`` instead of ``result.nc``.
      final_last: episodes averaged into the per-seed final return in summary mode.

    Returns:
      The merged :class:`~jaxgrid.result.Result` (also saved as ``out_dir/result.nc``),
      the summary dataset with ``summary_only=True``, or ``None`` for a shard.
    """
    if "env" in train_kwargs:
        if env is not None:
            raise TypeError("run_sweep got env twice")
        env = train_kwargs.pop("env")
    if env is None:
        raise TypeError("run_sweep needs env (an Environment or a registered name)")
    algo = train_kwargs.get("algo", cfg.BY_NAME["algo"].default)
    run_only = {s.name for s in cfg.SETTINGS if s.role == cfg.RUN} - {
        "devices", "memory_budget"}
    for key in train_kwargs:
        if key in run_only:
            raise TypeError(f"run_sweep got an unexpected argument {key!r} (a train() "
                            "setting run_sweep does not take)")
    if isinstance(algo, str):
        cfg.check_keywords(algo, train_kwargs)
    out = Path(out_dir)
    jio._require("xarray", "run_sweep")  # fail before training, not at the merge
    jio._require("h5netcdf", "run_sweep")
    plan = ChunkPlan(env, chunk_seeds=chunk_seeds, summary_only=summary_only,
                     final_last=final_last, **train_kwargs)
    if distributed.process_count() > 1:
        if shard is not None:
            raise ValueError(f"shard={shard!r} cannot be combined with a run across "
                             f"{distributed.process_count()} processes, which split the "
                             "chunks between them; drop shard (or run the shards as "
                             "separate jobs without jax.distributed)")
        return _run_across_processes(out, plan, progress)
    shard_i, shard_n = parse_shard(shard) if shard is not None else (0, 1)
    manifest = prepare(out, plan)
    if processes.record_entries(out):  # chunks of an interrupted multi-process run
        manifest = read_manifest(out)
    mine = [c for c in range(plan.n_chunks) if c % shard_n == shard_i]
    todo = _todo(out, manifest, mine)
    desc = f"jaxgrid sweep {out.name}" + (f" shard {shard_i}/{shard_n}" if shard else "")
    bar = progress_bar(len(mine), len(mine) - len(todo), progress, desc)
    _train_chunks(out, plan, manifest["config_hash"], todo, write_chunk, bar)
    if shard is not None:
        return None
    return merge(out)


def _todo(out: Path, manifest: dict[str, Any], chunks: list[int]) -> list[int]:
    """The chunks of ``chunks`` that are not complete and valid (warning for damaged ones)."""
    todo = []
    for c in chunks:
        if chunk_ok(out, manifest, c):
            continue
        if str(c) in manifest["chunks"] or chunk_path(out, c).exists():
            warnings.warn(f"chunk {c} in {out} is incomplete or corrupt; recomputing it",
                          RuntimeWarning, stacklevel=3)
        todo.append(c)
    return todo


def _train_chunks(out: Path, plan: ChunkPlan, config_hash: str, chunks: Any,
                  write: Any, bar: Any) -> None:
    """Train and ``write(out, c, arrays, meta)`` each chunk ``c`` of ``chunks``."""
    try:
        for c in chunks:
            c = int(c)
            t0 = time.perf_counter()
            arrays = plan.train_chunk(c)
            if plan.summary_only:
                arrays = chunk_summary(arrays, plan.final_last)
            lo, hi = plan.seed_range(c)
            meta = {"seed_lo": lo, "seed_hi": hi, "config_hash": config_hash,
                    "wall_time": time.perf_counter() - t0}
            write(out, c, arrays, meta)
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()


def _run_across_processes(out: Path, plan: ChunkPlan, progress: bool):
    """:func:`run_sweep` on every process of a run (:mod:`jaxgrid.sweep.processes`
    describes the steps); process 0 returns the merged result, the others ``None``."""
    rank, n = distributed.process_index(), distributed.process_count()
    config_hash = storage.config_hash(plan.identity())
    todo_mask, error = np.zeros(plan.n_chunks, np.uint8), None
    try:
        if rank == 0:
            prepare(out, plan)
            processes.record_entries(out)
            todo_mask[_todo(out, read_manifest(out), list(range(plan.n_chunks)))] = 1
    except Exception as err:  # noqa: BLE001 - agree() raises it on every process
        error = err
    distributed.agree(error, f"preparing {out}")
    try:
        if rank != 0:
            processes.check_folder(out, config_hash, rank)
    except Exception as err:  # noqa: BLE001
        error = err
    distributed.agree(error, f"opening {out}")
    todo = np.flatnonzero(distributed.broadcast(todo_mask))
    mine = todo[rank::n]
    bar = None
    if rank == 0:
        bar = progress_bar(len(mine), 0, progress,
                           f"jaxgrid sweep {out.name} process 0 of {n}")
    try:
        _train_chunks(out, plan, config_hash, mine, processes.write_chunk_and_entry, bar)
    except Exception as err:  # noqa: BLE001
        error = err
    distributed.agree(error, "training its chunks")
    result = None
    try:
        if rank == 0:
            processes.record_entries(out)
            result = merge(out)
    except Exception as err:  # noqa: BLE001
        error = err
    distributed.agree(error, f"merging {out}")
    return result


def sweep_status(out_dir: str | os.PathLike) -> dict[str, Any]:
    """``{"n_chunks", "done", "missing"}`` of the sweep in ``out_dir`` (checksums verified)."""
    out = Path(out_dir)
    manifest = read_manifest(out)
    if manifest is None:
        raise FileNotFoundError(f"{str(out)!r} holds no jaxgrid sweep ({MANIFEST} not found)")
    done = [c for c in range(manifest["n_chunks"]) if chunk_ok(out, manifest, c)]
    missing = sorted(set(range(manifest["n_chunks"])) - set(done))
    return {"n_chunks": manifest["n_chunks"], "done": done, "missing": missing}


def merge(out_dir: str | os.PathLike):
    """Merge the chunks of ``out_dir`` into ``result.nc`` (or ``summary.nc``) and return it.

    Raises ``ValueError`` naming the missing chunks if the sweep is not complete.
    """
    out = Path(out_dir)
    manifest = read_manifest(out)
    if manifest is None:
        raise FileNotFoundError(f"{str(out)!r} holds no jaxgrid sweep ({MANIFEST} not found)")
    n_chunks = manifest["n_chunks"]
    missing = [c for c in range(n_chunks) if str(c) not in manifest["chunks"]]
    if missing:
        shown = ", ".join(map(str, missing[:10])) + (" ..." if len(missing) > 10 else "")
        raise ValueError(f"sweep in {str(out)!r} is incomplete: {len(missing)} of {n_chunks} "
                         f"chunks missing ({shown}); run the remaining shards first")
    config = jio._decode(manifest["config"])
    axes = tuple(manifest["axes"])
    coords = jio._decode(manifest["coords"])
    shape = tuple(len(coords[a]) for a in axes)
    n_seeds = int(config["n_seeds"])
    entries = [manifest["chunks"][str(c)] for c in range(n_chunks)]
    # The merged arrays (the chunk files are uncompressed) plus one chunk being read; a
    # summary keeps only its per-seed arrays (at most 32 bytes a seed) beside the running
    # aggregates.
    sizes = [int(e.get("bytes", 0)) for e in entries]
    if manifest["identity"].get("summary_only"):
        need = 32 * int(np.prod(shape, dtype=np.int64)) * n_seeds + 2 * max(sizes, default=0)
    else:
        need = sum(sizes) + max(sizes, default=0)
    require(need, f"merging the {n_chunks} chunks of {out}",
            "merge on a machine with more memory, or run the sweep with summary_only=True "
            "(`jaxgrid sweep --summary-only`), which keeps per-episode aggregates instead of "
            "per-seed records")
    wall = float(sum(e.get("wall_time", 0.0) for e in entries))
    if manifest["identity"].get("summary_only"):
        return merge_summary(out, entries, config, axes, coords, shape, n_seeds, wall)
    full: dict[str, np.ndarray] = {}
    total_steps = 0
    for c, entry in enumerate(entries):
        arrays = read_chunk(out, entry, c)
        lo, hi = entry["seed_lo"], entry["seed_hi"]
        if not full:
            for k, v in arrays.items():
                full[k] = np.empty((v.shape[0], n_seeds, *v.shape[2:]), v.dtype)
        for k, v in arrays.items():
            full[k][:, lo:hi] = v
        total_steps += int(arrays["steps"].sum())
    del full["steps"]

    def shaped(name: str) -> np.ndarray | None:
        if name not in full:
            return None
        v = full[name]
        return v.reshape(*shape, *v.shape[1:])

    result = Result(
        returns=shaped("returns"), lengths=shaped("lengths"), q=shaped("q"),
        explore_counts=shaped("explore_counts"), states_visited=shaped("states_visited"),
        discounted_returns=shaped("discounted_returns"), axes=axes, coords=coords,
        config=config, total_steps=total_steps, wall_time=wall,
    )
    jio.save(result, out / RESULT)
    return result


