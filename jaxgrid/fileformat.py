"""The file format of a result on disk: its name and version, the errors of a file that
cannot be read, exact JSON for configs, the dataset layout (coordinates, attributes and
dimensions) written by :func:`jaxgrid.io.save` and by the streamed writer, the folder
names of a sweep and the netCDF reader.

Everything here works on plain data (a :class:`ResultHeader` and arrays, or anything with a
result's fields); :mod:`jaxgrid.io` adds the writers and :func:`~jaxgrid.io.load`.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import json
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import jax
import numpy as np

from jaxgrid._version import __version__
from jaxgrid.report.data import SweepHeader
from jaxgrid.util import atomic_write, coord_array, require_extra
from jaxgrid.validation import check_int

if TYPE_CHECKING:
    from jaxgrid.result import Result

#: The files of a sweep folder: the manifest of its chunks, the merged result and, for a
#: ``summary_only`` sweep, its summary.
MANIFEST_FILE = "manifest.json"
RESULT_FILE = "result.nc"
SUMMARY_FILE = "summary.nc"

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
        raise NewerFormatError(path, f"{what} was written by a newer jaxgrid (format version "
                                     f"{version}; jaxgrid {__version__} reads up to "
                                     f"{supported}); upgrade jaxgrid to read it")

SEED_VARS = ("explore_counts", "states_visited")
EPISODE_VARS = ("returns", "lengths", "discounted_returns")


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


# --- the studies' files: arrays and a JSON header in one .npz ---------------------------
def save_arrays(path: str | os.PathLike, fmt: str, version: int, header: dict[str, Any],
                arrays: dict[str, np.ndarray]) -> Path:
    """Write ``arrays`` and ``header`` (JSON, tuples and arrays kept by :func:`dumps`) to
    ``path`` as one ``.npz``, atomically (a reader sees the old file or the whole new one);
    :func:`load_arrays` reads them back exactly. The studies' results are saved so
    (prediction, bandits, planning), with their format's name and version in the header."""
    text = dumps({"format": fmt, "format_version": version, **header})

    def write(tmp: str) -> None:
        with open(tmp, "wb") as f:
            np.savez(f, header=np.asarray(text), **arrays)
    return atomic_write(path, write)


def load_arrays(path: str | os.PathLike, fmt: str, version: int,
                what: str) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """``(header, arrays)`` of a file of :func:`save_arrays` in format ``fmt``; a file of
    another kind, a damaged one or a newer version is refused naming ``what`` it is not."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError) as err:
        raise DamagedFileError(path, f"cannot be read as {what} ({err})") from None
    if "header" not in arrays:
        raise NotAResultError(path, f"not {what} (no header)")
    header = loads(str(arrays.pop("header")))
    if header.get("format") != fmt:
        raise NotAResultError(path, f"not {what} (format {header.get('format')!r})")
    check_format_version(path, header.get("format_version"), version, what)
    return header, arrays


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
    if name in SEED_VARS:
        return (*axes, "seed")
    if name in EPISODE_VARS:
        return (*axes, "seed", "episode")
    raise ValueError(f"unknown result variable {name!r}; variables are {list(RESULT_VARS)}")


def dataset_layout(axes: tuple[str, ...], coords: dict[str, list[Any]], config: dict[str, Any],
                   n_seeds: int, n_episodes: int, n_states: int, n_actions: int, *,
                   total_steps: int, wall_time: float) -> tuple[dict[str, Any], dict[str, Any]]:
    """The coordinates and attributes of a result's dataset (everything but its arrays).

    Shared by :func:`to_xarray` and the streamed writer :func:`save_blocks`, so that both
    write the same file layout.
    """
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
        "jaxgrid_version": __version__,
        "jax_version": jax.__version__,
        "seed": int(config.get("seed", 0)),
        "total_steps": int(total_steps),
        "wall_time": float(wall_time),
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }
    return out, attrs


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


@dataclasses.dataclass(frozen=True)
class ResultHeader(SweepHeader):
    """Everything of a result but its arrays: what a streamed writer or reader needs first.

    The :class:`~jaxgrid.report.data.SweepHeader` fields (``axes``, ``coords``,
    ``config``, ``n_seeds``, ``n_episodes``; ``sweep_shape``, ``n_settings``), then the
    table sizes ``n_states``, ``n_actions`` and the ``wall_time`` of training.
    """

    n_states: int
    n_actions: int
    wall_time: float = 0.0


class SeedBlock(NamedTuple):
    """Seeds ``lo:hi`` of every setting: arrays ``(setting, seed, ...)`` named like
    :class:`~jaxgrid.Result`'s fields (settings flattened in C order of the sweep axes)."""

    lo: int
    hi: int
    arrays: dict[str, np.ndarray]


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
        values = result.final_return(check_int("last", last, minimum=1))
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
