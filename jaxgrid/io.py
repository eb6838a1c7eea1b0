"""Labelled results on disk: xarray datasets, netCDF files and tidy data frames.

``to_xarray`` turns a :class:`~jaxgrid.result.Result` into an :class:`xarray.Dataset`
with dimensions ``(*sweep axes, seed, episode, state, action)``; ``save`` writes it as
netCDF (h5netcdf engine) atomically and ``load`` reads it back into a ``Result`` whose
arrays, axes, coordinates and config equal the saved ones exactly. ``to_dataframe``
gives the tidy long format (one row per setting x seed x episode, or per setting x
seed) that seaborn takes; :func:`jaxgrid.scores.rliable_scores` gives rliable's score
dicts. :class:`~jaxgrid.result.Result` has all of these as methods too.

xarray, pandas and h5netcdf are optional: install them with ``pip install jaxgrid[io]``.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import importlib
import json
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from jaxgrid.result import Result

__all__ = ["ResultHeader", "SeedBlock", "load", "save", "save_blocks", "to_csv", "to_dataframe",
           "to_parquet", "to_xarray"]

#: Identifies files written by :func:`save`.
FORMAT = "jaxgrid-result"
FORMAT_VERSION = 1
#: Identifies the summary files of ``summary_only`` sweeps.
SUMMARY_FORMAT = "jaxgrid-summary"
_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


class FileFormatError(ValueError):
    """A file that jaxgrid cannot read; the message names the file and what was expected."""

    def __init__(self, path: str | os.PathLike, message: str) -> None:
        super().__init__(f"{os.fspath(path)}: {message}")
        self.path = Path(path)


class NotAResultError(FileFormatError):
    """The file exists and is readable, but jaxgrid did not write it (or wrote another kind)."""


class DamagedFileError(FileFormatError):
    """A jaxgrid file that is truncated, corrupt or fails its checksum."""


class NewerFormatError(FileFormatError):
    """A jaxgrid file written by a newer format version than this jaxgrid reads."""


def check_format_version(path: Path, found: Any, supported: int, what: str) -> None:
    """Raise :class:`NewerFormatError` (or :class:`DamagedFileError`) for an unreadable version."""
    try:
        version = int(found)
    except (TypeError, ValueError):
        raise DamagedFileError(path, f"{what} has no readable format version "
                                     f"({found!r})") from None
    if version > supported:
        import jaxgrid

        raise NewerFormatError(path, f"{what} was written by a newer jaxgrid (format version "
                                     f"{version}; jaxgrid {jaxgrid.__version__} reads up to "
                                     f"{supported}); upgrade jaxgrid to read it")

_SEED_VARS = ("explore_counts", "states_visited")
_UMASK = os.umask(0o022)
os.umask(_UMASK)
_EPISODE_VARS = ("returns", "lengths", "discounted_returns")


def require_extra(module: str, what: str) -> Any:
    """Import the optional ``module`` that ``what`` needs, or raise an ``ImportError``
    naming both and the extra to install."""
    try:
        return importlib.import_module(module)
    except ImportError as err:
        raise ImportError(
            f"{what} needs the optional package {module!r} ({err}); install the extra with "
            "`pip install jaxgrid[io]`"
        ) from None


# --- exact JSON for configs and coordinates -------------------------------------------
def to_json_data(obj: Any) -> Any:
    """Plain JSON data from configs/coords; tuples and arrays are tagged to round-trip."""
    if isinstance(obj, tuple):
        return {"__tuple__": [to_json_data(v) for v in obj]}
    if isinstance(obj, list):
        return [to_json_data(v) for v in obj]
    if isinstance(obj, dict):
        return {str(k): to_json_data(v) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return {"__ndarray__": to_json_data(obj.tolist()), "dtype": obj.dtype.str}
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def from_json_data(obj: Any) -> Any:
    """The inverse of :func:`to_json_data`: tagged tuples and arrays restored."""
    if isinstance(obj, list):
        return [from_json_data(v) for v in obj]
    if isinstance(obj, dict):
        if set(obj) == {"__tuple__"}:
            return tuple(from_json_data(v) for v in obj["__tuple__"])
        if set(obj) == {"__ndarray__", "dtype"}:
            return np.asarray(from_json_data(obj["__ndarray__"]), dtype=np.dtype(obj["dtype"]))
        return {k: from_json_data(v) for k, v in obj.items()}
    return obj


def dumps(obj: Any) -> str:
    """JSON text of a config/coords structure (tuples and arrays preserved by :func:`loads`)."""
    return json.dumps(to_json_data(obj), sort_keys=False)


def loads(text: str) -> Any:
    return from_json_data(json.loads(text))


# --- coordinates ------------------------------------------------------------------------
def coord_label(v: Any) -> str:
    """A coordinate value as text: vectors as ``a,b,c``."""
    if isinstance(v, tuple | list):
        return ",".join(coord_label(x) for x in v)
    return str(v)


def coord_array(values: list[Any]) -> np.ndarray:
    """Index values of a sweep axis: numbers stay numbers, anything else becomes a label."""
    if all(isinstance(v, bool | int | float | np.number) and not isinstance(v, bool)
           for v in values):
        return np.asarray(values)
    return np.asarray([coord_label(v) for v in values], dtype=object)


def to_xarray(result: Result):
    """The result as an :class:`xarray.Dataset`.

    Dimensions ``(*sweep axes, seed, episode, state, action)``; data variables
    ``returns``, ``lengths``, ``q``, ``explore_counts``, ``states_visited`` (and
    ``discounted_returns`` when recorded). Sweep axes are index coordinates (schedule
    labels and vector parameters such as ``wind`` as string labels; a vector parameter
    also gets a ``<name>_value`` coordinate with an extra ``<name>_component`` dim).
    ``attrs`` hold the config as JSON, the jaxgrid and JAX versions, the root seed and
    the creation time.
    """
    xr = require_extra("xarray", "to_xarray")
    S, A = result.q.shape[-2:]
    coords, attrs = dataset_layout(
        tuple(result.axes), result.coords, result.config, result.n_seeds, result.n_episodes,
        S, A, total_steps=int(result.total_steps), wall_time=float(result.wall_time))
    data = {name: (variable_dims(name, result.axes), getattr(result, name))
            for name in RESULT_VARS if getattr(result, name) is not None}
    return xr.Dataset(data, coords=coords, attrs=attrs)


#: Data variables of a saved result, in file order (``discounted_returns`` is optional).
RESULT_VARS = ("returns", "lengths", "q", "explore_counts", "states_visited",
               "discounted_returns")


def variable_dims(name: str, axes: tuple[str, ...] | list[str]) -> tuple[str, ...]:
    """The dimensions of data variable ``name`` of a result with sweep ``axes``."""
    if name == "q":
        return (*axes, "seed", "state", "action")
    if name in _SEED_VARS:
        return (*axes, "seed")
    if name in _EPISODE_VARS:
        return (*axes, "seed", "episode")
    raise ValueError(f"unknown result variable {name!r}; variables are {list(RESULT_VARS)}")


def dataset_layout(axes: tuple[str, ...], coords: dict[str, list[Any]], config: dict[str, Any],
                   n_seeds: int, n_episodes: int, n_states: int, n_actions: int, *,
                   total_steps: int, wall_time: float) -> tuple[dict[str, Any], dict[str, Any]]:
    """The coordinates and attributes of a result's dataset (everything but its arrays).

    Shared by :func:`to_xarray` and the streamed writer :func:`save_blocks`, so that both
    write the same file layout.
    """
    import jax

    import jaxgrid

    for name in axes:
        if name in ("seed", "episode", "state", "action"):
            raise ValueError(f"sweep axis name {name!r} clashes with a jaxgrid dimension")
    out: dict[str, Any] = {
        # Seed labels are seed indices: a run with first_seed=k holds seeds k, k+1, ...
        "seed": int(config.get("first_seed", 0)) + np.arange(n_seeds),
        "episode": np.arange(n_episodes),
        "state": np.arange(n_states),
        "action": np.arange(n_actions),
    }
    for name in axes:
        values = list(coords[name])
        out[name] = coord_array(values)
        if values and isinstance(values[0], tuple | list):
            try:
                vec = np.asarray(values)
            except ValueError:
                vec = None
            if vec is not None and vec.ndim == 2:
                out[f"{name}_value"] = ((name, f"{name}_component"), vec)
    attrs = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "config": dumps(config),
        "axes": dumps(list(axes)),
        "coords": dumps({a: list(coords[a]) for a in axes}),
        "jaxgrid_version": jaxgrid.__version__,
        "jax_version": jax.__version__,
        "seed": int(config.get("seed", 0)),
        "total_steps": int(total_steps),
        "wall_time": float(wall_time),
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }
    return out, attrs


def from_xarray(ds, path: str | os.PathLike = "<dataset>") -> Result:
    """The :class:`~jaxgrid.result.Result` stored in a dataset made by :func:`to_xarray`.

    ``path`` names the dataset's file in error messages.
    """
    check_result_attrs(ds, Path(path))
    try:
        axes = tuple(loads(ds.attrs["axes"]))
        coords = loads(ds.attrs["coords"])
        config = loads(ds.attrs["config"])
    except (KeyError, ValueError, TypeError) as err:
        raise DamagedFileError(path, f"the result's metadata is unreadable ({err})") from None
    order = {
        "q": (*axes, "seed", "state", "action"),
        **{v: (*axes, "seed") for v in _SEED_VARS},
        **{v: (*axes, "seed", "episode") for v in _EPISODE_VARS},
    }
    missing = [v for v in ("returns", "lengths", "q", *_SEED_VARS) if v not in ds]
    if missing:
        raise DamagedFileError(path, f"the result lacks the variables {missing}")

    def get(name: str) -> np.ndarray | None:
        if name not in ds:
            return None
        return np.ascontiguousarray(ds[name].transpose(*order[name]).values)

    return Result(
        returns=get("returns"),
        lengths=get("lengths"),
        q=get("q"),
        explore_counts=get("explore_counts"),
        states_visited=get("states_visited"),
        discounted_returns=get("discounted_returns"),
        axes=axes,
        coords={a: list(coords[a]) for a in axes},
        config=config,
        total_steps=int(ds.attrs.get("total_steps", 0)),
        wall_time=float(ds.attrs.get("wall_time", 0.0)),
    )


def check_result_attrs(ds, path: Path) -> None:
    kind = ds.attrs.get("format")
    if kind == SUMMARY_FORMAT:
        raise NotAResultError(path, "this is the summary of a summary_only sweep (per-episode "
                                    "aggregates, no per-seed records), not a full result; open "
                                    "it with xarray.open_dataset(path, engine='h5netcdf')")
    if kind != FORMAT:
        raise NotAResultError(path, f"not a jaxgrid result: a netCDF file whose 'format' "
                                    f"attribute is {kind!r}, not {FORMAT!r}")
    check_format_version(path, ds.attrs.get("format_version"), FORMAT_VERSION, "this result")


# --- files ------------------------------------------------------------------------------
def atomic_write(path: str | os.PathLike, write) -> Path:
    """Call ``write(tmp_path)`` on a temporary file beside ``path``, then rename it over ``path``.

    Readers see either the old file or the complete new one, never a partial write.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp's 0600 -> what open() would have made
        write(tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def save(result: Result, path: str | os.PathLike, *, compress: bool = True) -> Path:
    """Write ``result`` as a netCDF-4 file (h5netcdf engine), atomically.

    The file is written to a temporary file in the same folder and renamed into place,
    so an interrupted save never leaves a partial ``path``.
    """
    require_extra("h5netcdf", "save")
    ds = to_xarray(result)
    encoding = {}
    for name in ds.data_vars:
        enc: dict[str, Any] = {"_FillValue": None}
        if compress:
            enc.update(zlib=True, complevel=4, shuffle=True)
        encoding[name] = enc
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)  # like the CLI's --out folders
    return atomic_write(
        path, lambda tmp: ds.to_netcdf(tmp, engine="h5netcdf", encoding=encoding)
    )


@dataclasses.dataclass(frozen=True)
class ResultHeader:
    """Everything of a result but its arrays: what a streamed writer or reader needs first."""

    axes: tuple[str, ...]
    coords: dict[str, list[Any]]
    config: dict[str, Any]
    n_seeds: int
    n_episodes: int
    n_states: int
    n_actions: int
    wall_time: float = 0.0

    @property
    def sweep_shape(self) -> tuple[int, ...]:
        return tuple(len(self.coords[a]) for a in self.axes)

    @property
    def n_settings(self) -> int:
        return int(np.prod(self.sweep_shape, dtype=np.int64))


class SeedBlock(NamedTuple):
    """Seeds ``lo:hi`` of every setting: arrays ``(setting, seed, ...)`` named like
    :class:`~jaxgrid.Result`'s fields (settings flattened in C order of the sweep axes)."""

    lo: int
    hi: int
    arrays: dict[str, np.ndarray]


#: Target size of one HDF5 chunk of a streamed result (whole seeds, one setting).
STREAM_CHUNK_BYTES = 1 << 22


def _seeds_per_chunk(block_seeds: int, seed_bytes: int) -> int:
    """The largest divisor of ``block_seeds`` whose seeds take at most STREAM_CHUNK_BYTES
    (at least 1): HDF5 chunks that never straddle two incoming blocks, so every chunk is
    compressed once."""
    k = max(1, -(-block_seeds * seed_bytes // STREAM_CHUNK_BYTES))
    while block_seeds % k:
        k += 1
    return block_seeds // k


def save_blocks(path: str | os.PathLike, header: ResultHeader, blocks: Iterable[SeedBlock],
                *, block_seeds: int, compress: bool = True) -> tuple[Path, int]:
    """Write a result that arrives seed block by seed block, holding one block at a time.

    The file is the one :func:`save` writes for the same arrays (same variables,
    coordinates and attributes; :func:`load` gives equal arrays), written atomically.
    ``blocks`` must cover seeds ``0 .. n_seeds`` in order; every block but the last has
    ``block_seeds`` seeds, and HDF5 chunks divide that size, so each is compressed once.
    A block may carry ``steps`` (per-seed step counts), summed into ``total_steps``.
    Returns the path and the total number of steps.
    """
    xr = require_extra("xarray", "save_blocks")
    h5netcdf = require_extra("h5netcdf", "save_blocks")
    path = Path(path)
    coords, attrs = dataset_layout(header.axes, header.coords, header.config, header.n_seeds,
                                   header.n_episodes, header.n_states, header.n_actions,
                                   total_steps=0, wall_time=header.wall_time)
    total = [0]

    def write(tmp: str) -> None:
        xr.Dataset(coords=coords, attrs=attrs).to_netcdf(tmp, engine="h5netcdf")
        with h5netcdf.File(tmp, "a") as f:
            total[0] = _write_blocks(f, header, blocks, block_seeds, compress)
            f.attrs["total_steps"] = np.int64(total[0])

    path.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write(path, write), total[0]


def _write_blocks(f: Any, header: ResultHeader, blocks: Iterable[SeedBlock], block_seeds: int,
                  compress: bool) -> int:
    """The blocks' arrays into the open file ``f``; returns the summed ``steps``."""
    n_seeds, total, expect = header.n_seeds, 0, 0
    variables: dict[str, Any] = {}
    for block in blocks:
        if block.lo != expect or not block.lo < block.hi <= n_seeds:
            raise ValueError(f"save_blocks: block of seeds {block.lo}:{block.hi} does not "
                             f"follow seed {expect} (blocks must cover 0:{n_seeds} in order)")
        expect = block.hi
        total += _write_block(f, header, block, variables, block_seeds, compress)
        del block  # hold one block: the next is read after this one is dropped
    if expect != n_seeds:
        raise ValueError(f"save_blocks: the blocks end at seed {expect} of {n_seeds}")
    return total


def _write_block(f: Any, header: ResultHeader, block: SeedBlock, variables: dict[str, Any],
                 block_seeds: int, compress: bool) -> int:
    """One block into ``f`` (creating the variables at the first); returns its steps."""
    steps = 0
    at = (slice(None),) * len(header.axes) + (slice(block.lo, block.hi),)
    for name, v in block.arrays.items():
        if name == "steps":
            steps += int(v.sum(dtype=np.int64))
            continue
        if name not in variables:
            variables[name] = _create_variable(f, header, name, v, block_seeds, compress)
        variables[name][at] = v.reshape(*header.sweep_shape, *v.shape[1:])
    return steps


def _create_variable(f: Any, header: ResultHeader, name: str, block: np.ndarray,
                     block_seeds: int, compress: bool) -> Any:
    dims = variable_dims(name, header.axes)
    rest = block.shape[2:]
    seeds = _seeds_per_chunk(min(block_seeds, header.n_seeds),
                             block.dtype.itemsize * int(np.prod(rest, dtype=np.int64)))
    chunks = (1,) * len(header.axes) + (seeds, *rest)
    extra: dict[str, Any] = (dict(compression="gzip", compression_opts=4, shuffle=True)
                             if compress else {})
    return f.create_variable(name, dims, block.dtype, chunks=chunks, **extra)


def open_netcdf(path: str | os.PathLike, what: str = "a jaxgrid result"):
    """``xarray.open_dataset`` of a jaxgrid netCDF file (lazy), with errors that name it.

    Distinguishes a missing file (``FileNotFoundError``), a file that is not netCDF-4/HDF5
    at all (:class:`NotAResultError`) and one that starts like HDF5 but cannot be opened
    (:class:`DamagedFileError`: truncated or corrupt).
    """
    xr = require_extra("xarray", "reading results")
    require_extra("h5netcdf", "reading results")
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file (expected {what})")
    if path.is_dir():
        raise IsADirectoryError(f"{path}: is a folder, not {what} file")
    try:
        with open(path, "rb") as f:
            head = f.read(8)
    except OSError as err:
        raise OSError(err.errno, f"{path}: cannot read it: {err.strerror}") from None
    if not head:
        raise DamagedFileError(path, f"the file is empty (expected {what}: an interrupted "
                                     "write of another program?)")
    if head != _HDF5_SIGNATURE:
        raise NotAResultError(path, f"not {what}: not a netCDF-4/HDF5 file (it starts with "
                                    f"{head!r})")
    try:
        return xr.open_dataset(path, engine="h5netcdf", mask_and_scale=False,
                               decode_times=False, decode_timedelta=False)
    except (OSError, ValueError, KeyError, RuntimeError) as err:
        raise DamagedFileError(path, f"{what} that is damaged or truncated; it cannot be "
                                     f"opened ({' '.join(str(err).split())})") from None


def result_bytes(ds) -> int:
    """Bytes the variables of a lazily opened dataset take once loaded."""
    return int(sum(v.nbytes for v in ds.data_vars.values()))


def _result_file(path: Path) -> Path:
    """The result file at ``path``: the file itself, or a sweep folder's ``result.nc``."""
    if path.is_dir():
        folder, path = path, path / "result.nc"
        if not path.exists():
            if (folder / "summary.nc").exists():
                raise NotAResultError(folder / "summary.nc", "this folder holds a summary_only "
                                      "sweep (summary.nc, no per-seed records); open it with "
                                      "xarray.open_dataset(path, engine='h5netcdf')")
            if (folder / "manifest.json").exists():
                raise FileNotFoundError(f"{folder}: the sweep in this folder has no result.nc "
                                        f"yet; finish it, then run `jaxgrid merge {folder}`")
            raise FileNotFoundError(f"{folder}: no jaxgrid result in this folder (no result.nc)")
    return path


def load(path: str | os.PathLike, *, lazy: bool = False) -> Result:
    """Read a file written by :func:`save` (or ``run_sweep``) back into a ``Result``.

    ``path`` is the file or a sweep folder (its ``result.nc``). Every error names the
    file: ``FileNotFoundError`` when it is missing, :class:`NotAResultError` when it is
    not a jaxgrid result, :class:`DamagedFileError` when it is truncated or corrupt,
    :class:`NewerFormatError` when a newer jaxgrid wrote it, and
    :class:`~jaxgrid.memory.InsufficientMemoryError` before loading one that does not fit
    in the available memory.

    With ``lazy=True`` no array is loaded: the return value is a
    :class:`~jaxgrid.lazy.LazyResult`, whose summaries and reports read the arrays in
    blocks of seeds, one block in memory at a time (for results larger than memory).
    """
    from jaxgrid.memory import format_bytes, require

    if not isinstance(lazy, bool):
        raise TypeError(f"load: lazy must be True or False, got {lazy!r}")
    path = _result_file(Path(path))
    if lazy:
        from jaxgrid.lazy import LazyResult

        return LazyResult(path)
    with open_netcdf(path) as ds:
        check_result_attrs(ds, path)
        need = result_bytes(ds)
        # The arrays, plus one variable's worth for a transpose to jaxgrid's axis order.
        largest = max((v.nbytes for v in ds.data_vars.values()), default=0)
        require(need + largest, f"loading {path} ({format_bytes(need)} of arrays)",
                "load it on a machine with more memory, or select the variables you need "
                "with xarray.open_dataset(path, engine='h5netcdf')")
        try:
            ds.load()
        except (OSError, ValueError, RuntimeError) as err:
            raise DamagedFileError(path, f"damaged or truncated: reading its arrays failed "
                                         f"({' '.join(str(err).split())})") from None
        return from_xarray(ds, path)


# --- tidy frames ------------------------------------------------------------------------
def to_dataframe(result: Result, what: str = "returns", last: int = 100,
                 value_name: str = "value"):
    """Tidy long-format :class:`pandas.DataFrame` of one quantity.

    ``what``: ``"returns"``, ``"lengths"`` or ``"discounted_returns"`` give one row per
    setting x seed x episode; ``"final"`` (mean return of the last ``last`` episodes),
    ``"explore_counts"`` or ``"states_visited"`` one row per setting x seed. Columns: one
    per sweep axis (schedule and vector labels as strings), ``seed``, ``episode`` (per
    episode quantities only) and ``value_name``.
    """
    pd = require_extra("pandas", "to_dataframe")
    per_episode = {"returns", "lengths", "discounted_returns"}
    per_seed = {"final", "explore_counts", "states_visited"}
    if what not in per_episode | per_seed:
        raise ValueError(
            f"what must be one of {sorted(per_episode | per_seed)}, got {what!r}"
        )
    if what == "final":
        if last < 1:
            raise ValueError(f"last must be a positive integer, got {last}")
        values = result.final_return(last)
    else:
        values = getattr(result, what)
        if values is None:
            raise ValueError(f"this result has no {what} (train with discounted=True)")
    shape = values.shape
    grids = np.indices(shape, sparse=False).reshape(len(shape), -1) if values.size else None
    cols: dict[str, Any] = {}
    for i, name in enumerate(result.axes):
        labels = coord_array(list(result.coords[name]))
        cols[name] = labels[grids[i]] if grids is not None else labels[:0]
    k = len(result.axes)
    first = int(result.config.get("first_seed", 0))
    cols["seed"] = first + grids[k] if grids is not None else np.zeros(0, int)
    if what in per_episode:
        cols["episode"] = grids[k + 1] if grids is not None else np.zeros(0, int)
    cols[value_name] = values.reshape(-1)
    return pd.DataFrame(cols)


def to_csv(result: Result, path: str | os.PathLike, what: str = "returns", last: int = 100,
           value_name: str = "value") -> Path:
    """Write :func:`to_dataframe` as CSV (atomically)."""
    df = to_dataframe(result, what, last, value_name)
    return atomic_write(path, lambda tmp: df.to_csv(tmp, index=False))


def to_parquet(result: Result, path: str | os.PathLike, what: str = "returns",
               last: int = 100, value_name: str = "value") -> Path:
    """Write :func:`to_dataframe` as Parquet (needs ``pyarrow``), atomically."""
    try:
        importlib.import_module("pyarrow")
    except ImportError:
        raise ImportError(
            "to_parquet needs the optional package 'pyarrow'; install it with "
            "`pip install pyarrow` (or use to_csv)"
        ) from None
    df = to_dataframe(result, what, last, value_name)
    return atomic_write(path, lambda tmp: df.to_parquet(tmp, index=False))
