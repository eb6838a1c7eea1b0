"""A sweep across the processes of a :mod:`jaxgrid.distributed` run.

Every process runs the same :func:`jaxgrid.sweep.run_sweep` call on the same shared
folder. Only process 0 writes ``manifest.json``: the other processes never take its
lock, so the folder needs no file locking that works across hosts. The steps, each
ending where every process meets (:func:`jaxgrid.distributed.agree`, so that an error on
one process is raised on all of them instead of leaving them waiting):

1. process 0 creates or checks the folder (a different configuration is refused as in a
   single process), records the chunks that finished before an interruption (below), and
   lists the chunks still to do; the others check that they see the same folder (the
   manifest process 0 wrote, with their configuration) and can write to it;
2. the chunks to do are dealt out in turn (``todo[k]`` to process ``k % N``); each
   process writes each of its chunks atomically (``chunks/chunk-NNNNN.npz``) and then,
   atomically, its manifest entry beside it (``chunks/chunk-NNNNN.entry.json``: size,
   SHA-256, seeds, config hash);
3. process 0 records every entry whose chunk file matches it in the manifest, removes
   the entry files and merges, as a single process does.

An interrupted run (a process killed, a node lost) leaves finished chunks with their
entry files; the next run's step 1 records them, so no finished chunk is computed twice,
whichever process wrote it and however many processes the rerun has.
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path
from typing import Any

from jaxgrid import io as jio
from jaxgrid.sweep.storage import (
    MANIFEST,
    file_sha256,
    locked,
    read_manifest,
    write_chunk_file,
    write_manifest,
)

ENTRY_SUFFIX = ".entry.json"


def entry_path(out_dir: Path, index: int) -> Path:
    return out_dir / "chunks" / f"chunk-{index:05d}{ENTRY_SUFFIX}"


def write_chunk_and_entry(out_dir: Path, index: int, arrays: dict[str, Any],
                          meta: dict[str, Any]) -> dict[str, Any]:
    """Write chunk ``index`` and then its entry file (both atomically), not the manifest."""
    entry = write_chunk_file(out_dir, index, arrays, meta)
    text = json.dumps({"index": index, **entry})
    try:
        jio.atomic_write(entry_path(out_dir, index), lambda tmp: Path(tmp).write_text(text))
    except OSError as err:
        raise OSError(err.errno, f"could not write the entry of chunk {index} to "
                                 f"{entry_path(out_dir, index)}: {err.strerror or err}; "
                                 "rerun the same command to resume") from err
    return entry


def _entry_ok(out_dir: Path, entry: dict[str, Any], config_hash: str) -> bool:
    path = out_dir / str(entry.get("file", ""))
    try:
        return (entry.get("config_hash") == config_hash and path.is_file()
                and path.stat().st_size == entry["bytes"]
                and file_sha256(path) == entry["sha256"])
    except (OSError, KeyError, TypeError):
        return False


def record_entries(out_dir: Path) -> int:
    """Process 0: record in the manifest every entry file whose chunk file matches it
    (size and SHA-256) and remove the entry files; returns how many were recorded. An
    entry file that does not match (a damaged chunk, an unreadable entry) is removed and
    its chunk computed again."""
    files = sorted((out_dir / "chunks").glob(f"chunk-*{ENTRY_SUFFIX}"))
    if not files:
        return 0
    recorded = 0
    with locked(out_dir):
        manifest = read_manifest(out_dir)
        if manifest is None:
            raise FileNotFoundError(f"{str(out_dir)!r} holds no jaxgrid sweep ({MANIFEST} "
                                    "not found)")
        for f in files:
            try:
                entry = json.loads(f.read_text())
                index = int(entry.pop("index"))
            except (OSError, ValueError, KeyError, TypeError, AttributeError):
                continue
            if 0 <= index < manifest["n_chunks"] and _entry_ok(
                    out_dir, entry, manifest["config_hash"]):
                manifest["chunks"][str(index)] = entry
                recorded += 1
        write_manifest(out_dir, manifest)
    for f in files:
        with contextlib.suppress(FileNotFoundError):
            f.unlink()
    return recorded


def check_folder(out_dir: Path, config_hash: str, rank: int) -> None:
    """A process other than 0: the folder process 0 prepared is visible and writable here."""
    manifest = read_manifest(out_dir)
    if manifest is None or manifest.get("config_hash") != config_hash:
        what = "no sweep manifest" if manifest is None else "another sweep's manifest"
        raise FileNotFoundError(
            f"process {rank} sees {what} in {str(out_dir)!r}, which process 0 prepared; "
            "every process needs the same --out on a folder shared by all hosts")
    probe = out_dir / "chunks" / f".write-probe-{rank}-{os.getpid()}"
    try:
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as err:
        raise OSError(f"output folder {str(out_dir)!r} is not writable from process {rank}: "
                      f"{err.strerror or err}") from None
