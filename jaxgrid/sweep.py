"""Chunked, resumable and shardable sweeps on disk.

:func:`run_sweep` splits the seed axis of a :func:`jaxgrid.train` call into chunks of
``chunk_seeds`` seeds. Each chunk trains every setting for its seeds in one compiled call
(every chunk has the same lane count, the last one padded, so nothing recompiles) and is
written atomically to ``out_dir/chunks/chunk-NNNNN.npz``; ``out_dir/manifest.json``
records the configuration, its hash and a SHA-256 checksum per finished chunk. A rerun
skips the chunks that are complete and valid and recomputes the rest (a chunk file that
is missing from the manifest, truncated or otherwise corrupt is never trusted). At the
end the chunks are merged into ``out_dir/result.nc``, bitwise equal to one uninterrupted
``train`` call: seed ``i``'s result depends only on ``(seed, setting, i)``.

For job arrays, ``run_sweep(..., shard=(i, N))`` runs only the chunks whose index is
``i`` modulo ``N``; :func:`merge` assembles ``result.nc`` once every chunk exists.

Layout of ``out_dir``::

    manifest.json              config, config hash, layout, finished chunks + sha256
    chunks/chunk-00000.npz     arrays of one chunk, (setting, seed, ...) each
    result.nc                  merged result (jaxgrid.io.save format)
    summary.nc                 summary_only=True: per-episode aggregates instead
"""

from __future__ import annotations

import contextlib
import hashlib
import inspect
import json
import os
import time
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from jaxgrid import io as jio
from jaxgrid.memory import require
from jaxgrid.result import Result
from jaxgrid.trainer import DEFAULT_MEMORY_BUDGET, Plan
from jaxgrid.validation import check_int, plural

__all__ = ["merge", "run_sweep", "sweep_status"]

MANIFEST = "manifest.json"
RESULT = "result.nc"
SUMMARY = "summary.nc"
_FORMAT = "jaxgrid-sweep"
_FORMAT_VERSION = 1
#: Config keys that do not change any number of the result (ignored when resuming).
_NEUTRAL_KEYS = ("devices",)
_ARRAYS = ("returns", "lengths", "q", "explore_counts", "states_visited", "discounted_returns")


# --- the plan: train()'s validation, for one chunk of seeds at a time ---------------------
class _Plan(Plan):
    """A :class:`jaxgrid.trainer.Plan` plus the chunk layout over the seed axis."""

    def __init__(self, env: Any, *, chunk_seeds: int, summary_only: bool, final_last: int,
                 memory_budget: int = DEFAULT_MEMORY_BUDGET, **train_kwargs: Any) -> None:
        super().__init__(env, **train_kwargs)
        memory_budget = check_int("memory_budget", memory_budget, minimum=1)
        self.chunk_seeds = min(check_int("chunk_seeds", chunk_seeds, minimum=1), self.n_seeds)
        self.n_chunks = -(-self.n_seeds // self.chunk_seeds)
        n_set = self.sweep.n_settings
        # Every chunk, the last one included, is one call of this many lanes (padded), so
        # nothing is compiled twice.
        self.lanes = self.call_size(n_set * self.chunk_seeds)
        if self.lanes * self.lane_bytes > memory_budget:
            raise ValueError(
                f"one chunk ({n_set} settings x {self.chunk_seeds} seeds = {self.lanes} lanes) "
                f"needs about {self.lanes * self.lane_bytes / 2**20:.0f} MiB, over "
                f"memory_budget={memory_budget} bytes; lower chunk_seeds"
            )
        self.summary_only = bool(summary_only)
        self.final_last = check_int("final_last", final_last, minimum=1)
        what = (f"run_sweep of {plural(n_set, 'setting')} x {plural(self.n_seeds, 'seed')} x "
                f"{plural(self.n_episodes, 'episode')}")
        # One chunk at a time: its device buffers and its host arrays.
        require(self.lanes * self.lane_bytes + self.host_bytes(self.lanes),
                f"{what} (chunks of {self.chunk_seeds} seeds)", "lower chunk_seeds")
        if not self.summary_only:  # merging holds every chunk's arrays at once
            require(self.host_bytes(self.n_lanes) + self.host_bytes(self.lanes),
                    f"{what} (merged into one result)",
                    "use summary_only=True (`jaxgrid sweep --summary-only`), which keeps "
                    "per-episode aggregates instead of per-seed records, or fewer seeds")

    def identity(self) -> dict[str, Any]:
        """What a resumed run must agree on: config, exact inputs and chunk layout."""
        ident = jio.loads(jio.dumps(
            {k: v for k, v in self.config.items() if k not in _NEUTRAL_KEYS}))
        ident["env_model_sha256"] = _env_digest(self.env)
        ident["epsilon_table_sha256"] = _digest(self.sweep.eps_table)
        ident["q_init_sha256"] = _digest(self.q0_all)
        ident["chunk_seeds"] = self.chunk_seeds
        ident["summary_only"] = self.summary_only
        if self.summary_only:
            ident["final_last"] = self.final_last
        return ident

    def seed_range(self, index: int) -> tuple[int, int]:
        lo = index * self.chunk_seeds
        return lo, min(lo + self.chunk_seeds, self.n_seeds)

    def train_chunk(self, index: int) -> dict[str, np.ndarray]:
        """Train every setting for the seeds of chunk ``index``; arrays ``(setting, seed, ...)``."""
        lo, hi = self.seed_range(index)
        n_set, n = self.sweep.n_settings, hi - lo
        lanes = (np.arange(n_set)[:, None] * self.n_seeds + np.arange(lo, hi)[None]).ravel()
        out = self.run_lanes(lanes, self.lanes)
        S, A = self.env.n_states, self.env.n_actions
        arrays = {
            "returns": out["returns"].reshape(n_set, n, self.n_episodes),
            "lengths": out["lengths"].reshape(n_set, n, self.n_episodes),
            "q": out["q"].reshape(n_set, n, S, A),
            "explore_counts": out["explore"].reshape(n_set, n),
            "states_visited": out["visited"].reshape(n_set, n),
            "steps": out["steps"].reshape(n_set, n),
        }
        if "discounted" in out:
            arrays["discounted_returns"] = out["discounted"].reshape(n_set, n, self.n_episodes)
        return arrays


def _digest(arr: np.ndarray) -> str:
    a = np.ascontiguousarray(arr)
    h = hashlib.sha256(f"{a.dtype.str}{a.shape}".encode())
    h.update(a.tobytes())
    return h.hexdigest()


def _env_digest(env: Any) -> str:
    """Digest of the environment's structure and default model (``repr`` may omit fields)."""
    h = hashlib.sha256(repr(env.structure_key()).encode())
    try:
        m = env.model()
    except NotImplementedError:
        return h.hexdigest()
    start = np.asarray(m.start) if m.fixed_start else m.start_probs
    for arr in (m.P, m.R, m.terminal, start):
        h.update(_digest(np.asarray(arr)).encode())
    return h.hexdigest()


def _config_hash(identity: dict[str, Any]) -> str:
    return hashlib.sha256(
        json.dumps(jio._encode(identity), sort_keys=True).encode()).hexdigest()


def _file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


# --- summary mode: per-episode aggregates, merged with Chan et al.'s update ----------------
def _chunk_summary(arrays: dict[str, np.ndarray], final_last: int) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    n = arrays["returns"].shape[1]
    for name in ("returns", "lengths", "discounted_returns"):
        if name not in arrays:
            continue
        x = arrays[name].astype(np.float64)
        mean = x.mean(axis=1)
        out[f"{name}_mean"] = mean
        out[f"{name}_m2"] = ((x - mean[:, None]) ** 2).sum(axis=1)
    out["count"] = np.asarray(n, np.int64)
    out["final_return"] = arrays["returns"][..., -final_last:].mean(axis=-1)
    for name in ("explore_counts", "states_visited", "steps"):
        out[name] = arrays[name]
    return out


def _chan_merge(n_a: int, mean_a, m2_a, n_b: int, mean_b, m2_b):
    """Combine (count, mean, sum of squared deviations) of two disjoint samples."""
    n = n_a + n_b
    delta = mean_b - mean_a
    mean = mean_a + delta * (n_b / n)
    m2 = m2_a + m2_b + delta**2 * (n_a * n_b / n)
    return n, mean, m2


# --- out_dir bookkeeping --------------------------------------------------------------------
@contextlib.contextmanager
def _locked(out_dir: Path) -> Iterator[None]:
    """An exclusive lock on ``out_dir`` for manifest updates (shards may run concurrently)."""
    lock = out_dir / ".manifest.lock"
    with open(lock, "a+") as f:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - non-POSIX
            yield
            return
        fcntl.flock(f.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)


def _read_manifest(out_dir: Path) -> dict[str, Any] | None:
    """The folder's manifest, ``None`` if there is none; errors name the file."""
    path = out_dir / MANIFEST
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text())
    except OSError as err:
        raise OSError(err.errno, f"{path}: cannot read the sweep manifest: "
                                 f"{err.strerror}") from None
    except ValueError as err:
        raise jio.DamagedFileError(path, f"the sweep manifest is damaged or truncated ({err}); "
                                         "remove the folder to start over") from None
    if not isinstance(data, dict) or data.get("format") != _FORMAT:
        raise jio.NotAResultError(path, "not a jaxgrid sweep manifest (no 'format': "
                                        f"{_FORMAT!r}); use another output folder")
    jio.check_format_version(path, data.get("format_version"), _FORMAT_VERSION,
                             "this sweep manifest")
    if not isinstance(data.get("chunks"), dict) or "n_chunks" not in data:
        raise jio.DamagedFileError(path, "the sweep manifest lacks its chunk list; remove the "
                                         "folder to start over")
    return data


def _write_manifest(out_dir: Path, data: dict[str, Any]) -> None:
    text = json.dumps(data, indent=1, sort_keys=False)
    jio.atomic_write(out_dir / MANIFEST, lambda tmp: Path(tmp).write_text(text))


def _differences(old: dict[str, Any], new: dict[str, Any], prefix: str = "") -> list[str]:
    keys = []
    for k in sorted(set(old) | set(new)):
        a, b = old.get(k, "<missing>"), new.get(k, "<missing>")
        if isinstance(a, dict) and isinstance(b, dict):
            keys += _differences(a, b, f"{prefix}{k}.")
        elif a != b:
            keys.append(f"{prefix}{k} ({a!r} there, {b!r} now)")
    return keys


def _prepare(out_dir: Path, plan: _Plan) -> dict[str, Any]:
    """Create/check ``out_dir`` and its manifest before anything is trained."""
    try:
        (out_dir / "chunks").mkdir(parents=True, exist_ok=True)
        probe = out_dir / "chunks" / f".write-probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as err:
        raise OSError(
            f"output folder {str(out_dir)!r} is not writable: {err.strerror or err}"
        ) from None
    ident = jio._encode(plan.identity())
    digest = _config_hash(plan.identity())
    with _locked(out_dir):
        manifest = _read_manifest(out_dir)
        if manifest is None:
            manifest = {
                "format": _FORMAT,
                "format_version": _FORMAT_VERSION,
                "config_hash": digest,
                "identity": ident,
                "config": jio._encode(plan.config),
                "axes": list(plan.sweep.axes),
                "coords": jio._encode({a: list(plan.sweep.coords[a]) for a in plan.sweep.axes}),
                "n_chunks": plan.n_chunks,
                "chunks": {},
            }
            _write_manifest(out_dir, manifest)
        elif manifest.get("config_hash") != digest:
            diff = _differences(manifest.get("identity", {}), ident)
            plain = [d for d in diff if "_sha256 " not in d]
            diff = plain or diff  # input hashes only matter when nothing else differs
            raise ValueError(
                f"{str(out_dir)!r} holds a sweep with a different configuration; differing "
                f"keys: {'; '.join(diff) or 'unknown'}. Use another output folder, or remove "
                "this one to start over"
            )
    return manifest


def _chunk_path(out_dir: Path, index: int) -> Path:
    return out_dir / "chunks" / f"chunk-{index:05d}.npz"


def _chunk_ok(out_dir: Path, manifest: dict[str, Any], index: int) -> bool:
    entry = manifest["chunks"].get(str(index))
    path = _chunk_path(out_dir, index)
    if entry is None or not path.exists():
        return False
    try:
        return path.stat().st_size == entry["bytes"] and _file_sha256(path) == entry["sha256"]
    except OSError:
        return False


def _write_chunk(out_dir: Path, index: int, arrays: dict[str, np.ndarray],
                 meta: dict[str, Any]) -> dict[str, Any]:
    """Write one chunk atomically and record it in the manifest; returns its entry."""
    path = _chunk_path(out_dir, index)
    record: dict[str, Any] = {}

    def write(tmp: str) -> None:
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)
        record["sha256"] = _file_sha256(Path(tmp))
        record["bytes"] = os.path.getsize(tmp)

    try:
        jio.atomic_write(path, write)
    except OSError as err:
        raise OSError(
            err.errno,
            f"could not write chunk {index} to {path}: {err.strerror or err}; the chunks "
            "finished so far are kept, rerun the same command to resume",
        ) from err
    entry = {"file": str(path.relative_to(out_dir)), **meta, **record}
    with _locked(out_dir):
        manifest = _read_manifest(out_dir)
        manifest["chunks"][str(index)] = entry
        _write_manifest(out_dir, manifest)
    return entry


def _read_chunk(out_dir: Path, entry: dict[str, Any], index: int) -> dict[str, np.ndarray]:
    path = _chunk_path(out_dir, index)
    if not path.exists():
        raise FileNotFoundError(f"{path}: chunk {index} of the sweep is missing; rerun the "
                                "sweep command to recompute it")
    if _file_sha256(path) != entry["sha256"]:
        raise jio.DamagedFileError(path, f"chunk {index} fails its checksum (damaged or "
                                         "truncated); rerun the sweep command to recompute it")
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError) as err:
        raise jio.DamagedFileError(path, f"chunk {index} cannot be read ({err}); rerun the "
                                         "sweep command to recompute it") from None


def _parse_shard(shard: Any) -> tuple[int, int]:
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


def _progress(total: int, initial: int, progress: bool, desc: str):
    if not progress:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return None
    return tqdm(total=total, initial=initial, unit="chunk", desc=desc)


# --- public API -----------------------------------------------------------------------------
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
        ``None``; :func:`merge` assembles the result once every shard has finished.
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
    from jaxgrid.trainer import train
    from jaxgrid.validation import suggest

    allowed = (set(inspect.signature(Plan.__init__).parameters) - {"self", "env"}) | {
        "memory_budget"}
    accepted = set(inspect.signature(train).parameters)
    for key in train_kwargs:
        if key not in allowed:
            hint = suggest(key, allowed)
            why = " (not supported by run_sweep)" if key in accepted else ""
            raise TypeError(f"run_sweep got an unexpected argument {key!r}{why}{hint}")
    out = Path(out_dir)
    jio._require("xarray", "run_sweep")  # fail before training, not at the merge
    jio._require("h5netcdf", "run_sweep")
    plan = _Plan(env, chunk_seeds=chunk_seeds, summary_only=summary_only,
                 final_last=final_last, **train_kwargs)
    shard_i, shard_n = _parse_shard(shard) if shard is not None else (0, 1)
    manifest = _prepare(out, plan)
    mine = [c for c in range(plan.n_chunks) if c % shard_n == shard_i]
    todo = []
    for c in mine:
        if _chunk_ok(out, manifest, c):
            continue
        if str(c) in manifest["chunks"] or _chunk_path(out, c).exists():
            warnings.warn(f"chunk {c} in {out} is incomplete or corrupt; recomputing it",
                          RuntimeWarning, stacklevel=2)
        todo.append(c)
    desc = f"jaxgrid sweep {out.name}" + (f" shard {shard_i}/{shard_n}" if shard else "")
    bar = _progress(len(mine), len(mine) - len(todo), progress, desc)
    try:
        for c in todo:
            t0 = time.perf_counter()
            arrays = plan.train_chunk(c)
            if plan.summary_only:
                arrays = _chunk_summary(arrays, plan.final_last)
            lo, hi = plan.seed_range(c)
            meta = {"seed_lo": lo, "seed_hi": hi, "config_hash": manifest["config_hash"],
                    "wall_time": time.perf_counter() - t0}
            _write_chunk(out, c, arrays, meta)
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    if shard is not None:
        return None
    return merge(out)


def sweep_status(out_dir: str | os.PathLike) -> dict[str, Any]:
    """``{"n_chunks", "done", "missing"}`` of the sweep in ``out_dir`` (checksums verified)."""
    out = Path(out_dir)
    manifest = _read_manifest(out)
    if manifest is None:
        raise FileNotFoundError(f"{str(out)!r} holds no jaxgrid sweep ({MANIFEST} not found)")
    done = [c for c in range(manifest["n_chunks"]) if _chunk_ok(out, manifest, c)]
    missing = sorted(set(range(manifest["n_chunks"])) - set(done))
    return {"n_chunks": manifest["n_chunks"], "done": done, "missing": missing}


def merge(out_dir: str | os.PathLike):
    """Merge the chunks of ``out_dir`` into ``result.nc`` (or ``summary.nc``) and return it.

    Raises ``ValueError`` naming the missing chunks if the sweep is not complete.
    """
    out = Path(out_dir)
    manifest = _read_manifest(out)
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
        return _merge_summary(out, entries, config, axes, coords, shape, n_seeds, wall)
    full: dict[str, np.ndarray] = {}
    total_steps = 0
    for c, entry in enumerate(entries):
        arrays = _read_chunk(out, entry, c)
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


def _merge_summary(out: Path, entries, config, axes, coords, shape, n_seeds, wall):
    xr = jio._require("xarray", "merge")
    acc: dict[str, Any] = {}
    per_seed: dict[str, np.ndarray] = {}
    count = 0
    for c, entry in enumerate(entries):
        arrays = _read_chunk(out, entry, c)
        lo, hi = entry["seed_lo"], entry["seed_hi"]
        n = int(arrays["count"])
        for name in ("returns", "lengths", "discounted_returns"):
            if f"{name}_mean" not in arrays:
                continue
            mean_b, m2_b = arrays[f"{name}_mean"], arrays[f"{name}_m2"]
            if name not in acc:
                acc[name] = (mean_b, m2_b)
            else:
                _, mean, m2 = _chan_merge(count, *acc[name], n, mean_b, m2_b)
                acc[name] = (mean, m2)
        count += n
        for name in ("final_return", "explore_counts", "states_visited", "steps"):
            v = arrays[name]
            if name not in per_seed:
                per_seed[name] = np.empty((v.shape[0], n_seeds), v.dtype)
            per_seed[name][:, lo:hi] = v
    dims = (*axes, "seed")
    data: dict[str, Any] = {}
    for name, (mean, m2) in acc.items():
        var = m2 / (count - 1) if count > 1 else np.full_like(m2, np.nan)
        data[f"{name}_mean"] = ((*axes, "episode"), mean.reshape(*shape, -1))
        data[f"{name}_var"] = ((*axes, "episode"), var.reshape(*shape, -1))
    total_steps = int(per_seed.pop("steps").sum())
    for name, v in per_seed.items():
        data[name] = (dims, v.reshape(*shape, n_seeds))
    final = per_seed["final_return"].reshape(*shape, n_seeds).astype(np.float64)
    qs = np.asarray([0.05, 0.25, 0.5, 0.75, 0.95])
    data["final_return_quantile"] = (
        ("quantile", *axes), np.quantile(final, qs, axis=-1))
    ds_coords: dict[str, Any] = {
        a: jio._coord_array(list(coords[a])) for a in axes
    }
    ds_coords.update(seed=int(config.get("first_seed", 0)) + np.arange(n_seeds), quantile=qs)
    import jax

    import jaxgrid

    ds = xr.Dataset(data, coords=ds_coords, attrs={
        "format": "jaxgrid-summary", "config": jio.dumps(config), "axes": jio.dumps(list(axes)),
        "coords": jio.dumps(coords), "n_seeds": count, "total_steps": total_steps,
        "wall_time": wall, "jaxgrid_version": jaxgrid.__version__,
        "jax_version": jax.__version__, "seed": int(config.get("seed", 0)),
    })
    encoding = {name: {"_FillValue": None} for name in ds.data_vars}
    jio.atomic_write(out / SUMMARY,
                     lambda tmp: ds.to_netcdf(tmp, engine="h5netcdf", encoding=encoding))
    return ds
