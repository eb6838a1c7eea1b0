"""Chunked, resumable and shardable sweeps on disk.

:func:`run_sweep` splits the seed axis of a :func:`jaxgrid.train` call into chunks of
``chunk_seeds`` seeds (:mod:`jaxgrid.sweep.chunks`). Each chunk trains every setting for its
seeds in one compiled call and is written atomically to ``out_dir/chunks`` with a
checksum in ``out_dir/manifest.json`` (:mod:`jaxgrid.sweep.storage`). A rerun skips the
chunks that are complete and valid and recomputes the rest. At the end the chunks are
merged into ``out_dir/result.nc``, one chunk at a time (:func:`merge`), bitwise equal to
one uninterrupted ``train`` call: seed ``i``'s result depends only on ``(seed, setting,
i)``. With ``lazy=True`` the result stays on disk (a :class:`~jaxgrid.lazy.LazyResult`),
so the sweep's records may exceed memory. With ``summary_only`` the chunks keep
per-episode aggregates instead (:mod:`jaxgrid.sweep.summary`).

For job arrays, ``run_sweep(..., shard=(i, N))`` runs only the chunks whose index is
``i`` modulo ``N``; :func:`merge` assembles ``result.nc`` once every chunk exists.
Across the processes of a :mod:`jaxgrid.distributed` run, every process makes the same
call and the processes split the chunks between them (:mod:`jaxgrid.sweep.processes`).
"""

from __future__ import annotations

import dataclasses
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
from jaxgrid.sweep import processes, storage
from jaxgrid.sweep.adaptive import STATE, AdaptiveResult, run_adaptive
from jaxgrid.sweep.chunks import ChunkPlan
from jaxgrid.sweep.prediction import RESULT as PREDICTION_RESULT
from jaxgrid.sweep.prediction import (
    is_prediction_sweep,
    load_folder,
    merge_prediction,
    run_prediction_sweep,
)
from jaxgrid.sweep.prediction_adaptive import run_prediction_adaptive
from jaxgrid.sweep.shards import parse_shard, progress_bar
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

__all__ = ["MANIFEST", "RESULT", "SUMMARY", "merge", "run_sweep", "sweep_status"]
__all__ += ["AdaptiveResult", "run_adaptive"]
__all__ += ["PREDICTION_RESULT", "STATE", "is_prediction_sweep", "load_folder",
            "merge_prediction", "run_prediction_adaptive", "run_prediction_sweep"]


def run_sweep(
    out_dir: str | os.PathLike,
    env: Any = None,
    *,
    chunk_seeds: int,
    progress: bool = True,
    shard: tuple[int, int] | str | None = None,
    summary_only: bool = False,
    final_last: int = 100,
    lazy: bool = False,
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
      lazy: return a :class:`~jaxgrid.lazy.LazyResult` of ``out_dir/result.nc`` instead of
        the result in memory (see :func:`merge`); only then may the merged records exceed
        the available memory (checked before anything runs otherwise).

    Returns:
      The merged :class:`~jaxgrid.result.Result` (also saved as ``out_dir/result.nc``),
      a :class:`~jaxgrid.lazy.LazyResult` with ``lazy=True``, the summary dataset with
      ``summary_only=True``, or ``None`` for a shard.
    """
    if not isinstance(lazy, bool):
        raise TypeError(f"run_sweep: lazy must be True or False, got {lazy!r}")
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
    jio.require_extra("xarray", "run_sweep")  # fail before training, not at the merge
    jio.require_extra("h5netcdf", "run_sweep")
    plan = ChunkPlan(env, chunk_seeds=chunk_seeds, summary_only=summary_only,
                     final_last=final_last, in_memory=not lazy and shard is None,
                     **train_kwargs)
    if distributed.process_count() > 1:
        if shard is not None:
            raise ValueError(f"shard={shard!r} cannot be combined with a run across "
                             f"{distributed.process_count()} processes, which split the "
                             "chunks between them; drop shard (or run the shards as "
                             "separate jobs without jax.distributed)")
        return _run_across_processes(out, plan, progress, lazy)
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
    return merge(out, lazy=lazy, progress=progress)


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


def _run_across_processes(out: Path, plan: ChunkPlan, progress: bool, lazy: bool):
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
            result = merge(out, lazy=lazy, progress=progress)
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


def merge(out_dir: str | os.PathLike, *, lazy: bool = False, progress: bool = False):
    """Merge the chunks of ``out_dir`` into ``result.nc`` (or ``summary.nc``) and return it.

    The chunks are read one at a time (each checked against its checksum) and written
    into ``result.nc`` as they come, so merging holds one chunk, whatever the size of the
    sweep. With ``lazy=False`` the merged :class:`~jaxgrid.Result` is returned in memory:
    that is refused before anything is written, with
    :class:`~jaxgrid.memory.InsufficientMemoryError`, where it does not fit. With
    ``lazy=True`` a :class:`~jaxgrid.lazy.LazyResult` of ``result.nc`` is returned
    instead (its summaries and reports stream over seed blocks). A summary-only sweep
    returns its ``xarray.Dataset`` either way (per-seed summaries only). ``progress``
    shows a bar over the chunks.

    Raises ``ValueError`` naming the missing chunks if the sweep is not complete, and
    ``FileNotFoundError`` / :class:`~jaxgrid.io.DamagedFileError` naming a chunk file that
    is missing or fails its checksum.
    """
    if not isinstance(lazy, bool):
        raise TypeError(f"merge: lazy must be True or False, got {lazy!r}")
    out = Path(out_dir)
    manifest = read_manifest(out)
    if manifest is None:
        raise FileNotFoundError(f"{str(out)!r} holds no jaxgrid sweep ({MANIFEST} not found)")
    entries = _complete_entries(out, manifest)
    config = jio.from_json_data(manifest["config"])
    axes = tuple(manifest["axes"])
    coords = jio.from_json_data(manifest["coords"])
    shape = tuple(len(coords[a]) for a in axes)
    n_seeds = int(config["n_seeds"])
    sizes = [int(e.get("bytes", 0)) for e in entries]
    wall = float(sum(e.get("wall_time", 0.0) for e in entries))
    what = f"merging the {len(entries)} chunks of {out}"
    if manifest["identity"].get("summary_only"):
        # The per-seed summaries (at most 32 bytes a seed) beside two chunks.
        need = 32 * int(np.prod(shape, dtype=np.int64)) * n_seeds + 2 * max(sizes)
        require(need, what, "merge on a machine with more memory")
        return merge_summary(out, entries, config, axes, coords, shape, n_seeds, wall)
    if lazy:  # one chunk read, and the one being written
        require(2 * max(sizes), f"{what} one at a time", "merge on a machine with more "
                "memory, or run the sweep with a smaller chunk_seeds")
    else:  # the merged arrays (the chunk files are uncompressed) and one chunk
        require(sum(sizes) + max(sizes), what,
                "merge with lazy=True (what `jaxgrid merge` does), which returns a "
                "LazyResult whose reports stream over seed blocks, or run the sweep with "
                "summary_only=True (`jaxgrid sweep --summary-only`)")
    header = jio.ResultHeader(axes, {a: list(coords[a]) for a in axes}, config, n_seeds,
                              int(config["n_episodes"]), 0, 0, wall)
    _write_records(out, entries, header, progress)
    return jio.load(out / RESULT, lazy=lazy)


def _complete_entries(out: Path, manifest: dict[str, Any]) -> list[dict[str, Any]]:
    """The manifest entries of every chunk, in order; an incomplete sweep, or a chunk
    file that is gone, is refused before anything is read."""
    n_chunks = manifest["n_chunks"]
    missing = [c for c in range(n_chunks) if str(c) not in manifest["chunks"]]
    if missing:
        shown = ", ".join(map(str, missing[:10])) + (" ..." if len(missing) > 10 else "")
        raise ValueError(f"sweep in {str(out)!r} is incomplete: {len(missing)} of {n_chunks} "
                         f"chunks missing ({shown}); run the remaining shards first")
    for c in range(n_chunks):
        if not chunk_path(out, c).exists():
            raise FileNotFoundError(f"{chunk_path(out, c)}: chunk {c} of the sweep is "
                                    "missing; rerun the sweep command to recompute it")
    return [manifest["chunks"][str(c)] for c in range(n_chunks)]


def _write_records(out: Path, entries: list[dict[str, Any]], header: jio.ResultHeader,
                   progress: bool) -> None:
    """Stream the chunks' records into ``out/result.nc`` (the table shape is read from
    the first chunk)."""
    first = read_chunk(out, entries[0], 0)
    n_states, n_actions = first["q"].shape[-2:]
    header = dataclasses.replace(header, n_states=int(n_states), n_actions=int(n_actions))
    blocks = _chunk_blocks(out, entries, first, progress)
    del first
    block_seeds = int(entries[0]["seed_hi"]) - int(entries[0]["seed_lo"])
    jio.save_blocks(out / RESULT, header, blocks, block_seeds=block_seeds)


def _chunk_blocks(out: Path, entries: list[dict[str, Any]], first: dict[str, np.ndarray],
                  progress: bool):
    """The chunks as :class:`~jaxgrid.io.SeedBlock` s, read one at a time (the first one
    already read)."""
    bar = progress_bar(len(entries), 0, progress, f"jaxgrid merge {out.name}")
    try:
        for c, entry in enumerate(entries):
            block = jio.SeedBlock(int(entry["seed_lo"]), int(entry["seed_hi"]),
                                  first if c == 0 else read_chunk(out, entry, c))
            first = None
            yield block
            del block
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
