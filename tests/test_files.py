"""Every error about a file names the file and says what was expected; oversized calls are
refused before anything runs; nothing is left half-written."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

import jaxgrid
from jaxgrid import io, memory, sweep
from jaxgrid.cli import main
from jaxgrid.engine import lanes
from jaxgrid.report.figures import write_figures

KW = dict(env="simple", alpha=0.1, n_episodes=10, max_steps=20, n_seeds=40)


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """A small finished sweep folder (result.nc, manifest, two chunks)."""
    out = tmp_path_factory.mktemp("files") / "sweep"
    res = sweep.run_sweep(out, chunk_seeds=20, progress=False, **KW)
    return out, res


def _copy(saved, tmp_path):
    dst = tmp_path / "copy"
    shutil.copytree(saved[0], dst)
    return dst


# --- load -------------------------------------------------------------------------------
def test_load_missing_file_and_folder(tmp_path):
    with pytest.raises(FileNotFoundError, match=str(tmp_path / "nope.nc")):
        io.load(tmp_path / "nope.nc")
    with pytest.raises(FileNotFoundError, match="no jaxgrid result in this folder"):
        io.load(tmp_path)


def test_load_unmerged_sweep_says_merge(saved, tmp_path):
    out = _copy(saved, tmp_path)
    (out / "result.nc").unlink()
    with pytest.raises(FileNotFoundError, match="jaxgrid merge"):
        io.load(out)


def test_load_not_a_result(tmp_path):
    text = tmp_path / "notes.nc"
    text.write_text("hello")
    with pytest.raises(io.NotAResultError, match="not a netCDF-4/HDF5 file") as err:
        io.load(text)
    assert str(text) in str(err.value)
    other = tmp_path / "other.nc"
    import xarray as xr

    xr.Dataset({"x": ("i", np.arange(3))}).to_netcdf(other, engine="h5netcdf")
    with pytest.raises(io.NotAResultError, match="'format' attribute is None") as err:
        io.load(other)
    assert str(other) in str(err.value)


def test_load_empty_and_truncated(saved, tmp_path):
    empty = tmp_path / "empty.nc"
    empty.write_bytes(b"")
    with pytest.raises(io.DamagedFileError, match="empty"):
        io.load(empty)
    cut = tmp_path / "cut.nc"
    data = (saved[0] / "result.nc").read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(io.DamagedFileError, match="damaged or truncated") as err:
        io.load(cut)
    assert str(cut) in str(err.value)


def test_load_newer_format_version(saved, tmp_path):
    import xarray as xr

    with xr.open_dataset(saved[0] / "result.nc", engine="h5netcdf") as ds:
        ds = ds.load()
    ds.attrs["format_version"] = io.FORMAT_VERSION + 1
    newer = tmp_path / "newer.nc"
    ds.to_netcdf(newer, engine="h5netcdf")
    with pytest.raises(io.NewerFormatError, match="newer jaxgrid .*format version 2") as err:
        io.load(newer)
    assert str(newer) in str(err.value)


def test_load_summary_says_what_it_is(tmp_path):
    out = tmp_path / "summ"
    sweep.run_sweep(out, chunk_seeds=20, progress=False, summary_only=True, **KW)
    with pytest.raises(io.NotAResultError, match="summary_only sweep"):
        io.load(out)
    with pytest.raises(io.NotAResultError, match="summary of a summary_only sweep"):
        io.load(out / sweep.SUMMARY)


# --- merge and resume -------------------------------------------------------------------
def test_merge_and_resume_with_a_damaged_manifest(saved, tmp_path):
    out = _copy(saved, tmp_path)
    manifest = out / sweep.MANIFEST
    text = manifest.read_text()
    manifest.write_text(text[: len(text) // 2])
    for call in (lambda: sweep.merge(out),
                 lambda: sweep.run_sweep(out, chunk_seeds=20, progress=False, **KW)):
        with pytest.raises(io.DamagedFileError, match="manifest is damaged") as err:
            call()
        assert str(manifest) in str(err.value)


def test_merge_newer_and_foreign_manifests(saved, tmp_path):
    out = _copy(saved, tmp_path)
    manifest = out / sweep.MANIFEST
    data = json.loads(manifest.read_text())
    manifest.write_text(json.dumps({**data, "format_version": 99}))
    with pytest.raises(io.NewerFormatError, match="format version 99"):
        sweep.merge(out)
    manifest.write_text(json.dumps({"hello": 1}))
    with pytest.raises(io.NotAResultError, match="not a jaxgrid sweep manifest"):
        sweep.merge(out)


def test_merge_missing_and_damaged_chunks(saved, tmp_path):
    out = _copy(saved, tmp_path)
    chunk = out / "chunks" / "chunk-00001.npz"
    data = chunk.read_bytes()
    chunk.unlink()
    with pytest.raises(FileNotFoundError, match=str(chunk)):
        sweep.merge(out)
    chunk.write_bytes(data[:100])
    with pytest.raises(io.DamagedFileError, match="fails its checksum") as err:
        sweep.merge(out)
    assert str(chunk) in str(err.value)


def test_cli_errors_name_the_file(tmp_path, capsys):
    junk = tmp_path / "junk.nc"
    junk.write_text("x")
    assert main(["report", str(junk)]) == 2
    err = capsys.readouterr().err
    assert str(junk) in err and "not a jaxgrid result" in err and err.count("\n") == 1


# --- nothing half-written ----------------------------------------------------------------
def test_interrupted_save_and_figures_leave_no_file(saved, tmp_path, monkeypatch):
    res = saved[1]
    import xarray as xr

    def interrupted(self, path, *args, **kwargs):
        with open(path, "wb") as f:
            f.write(b"\x89HDF\r\n\x1a\npartial")
        raise KeyboardInterrupt

    monkeypatch.setattr(xr.Dataset, "to_netcdf", interrupted)
    with pytest.raises(KeyboardInterrupt):
        io.save(res, tmp_path / "r.nc")
    assert list(tmp_path.iterdir()) == []
    monkeypatch.undo()

    import matplotlib.figure

    def broken(self, fname, *args, **kwargs):
        with open(fname, "wb") as f:
            f.write(b"\x89PNG partial")
        raise KeyboardInterrupt

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", broken)
    with pytest.raises(KeyboardInterrupt):
        write_figures(res, tmp_path / "figures")
    assert list((tmp_path / "figures").iterdir()) == []


# --- memory planned before running ------------------------------------------------------
def test_oversized_train_is_refused_before_compiling(monkeypatch):
    monkeypatch.setattr(memory, "available_bytes", lambda: 2**30)
    compiled = len(lanes._COMPILED)
    with pytest.raises(memory.InsufficientMemoryError) as err:
        jaxgrid.train("simple", n_seeds=10**6, n_episodes=1000)
    msg = str(err.value)
    assert "1000000 seeds x 1000 episodes needs about" in msg
    assert f"{err.value.needed} bytes" in msg and f"{2**30} bytes" in msg
    assert "summary_only=True" in msg and err.value.needed > 8 * 10**9
    assert len(lanes._COMPILED) == compiled
    assert isinstance(err.value, MemoryError)


def test_the_real_host_refuses_a_billion_seeds():
    """No mock: 10^9 seeds x 1000 episodes (several TiB of records) fit on no test machine."""
    with pytest.raises(memory.InsufficientMemoryError, match="TiB"):
        jaxgrid.train("simple", n_seeds=10**9, n_episodes=1000)


def test_oversized_sweep_merge_and_load_are_refused(saved, tmp_path, monkeypatch):
    big = dict(KW, n_seeds=2000)  # one 128-lane call: about 120 KiB; merged: about 700 KiB
    monkeypatch.setattr(memory, "available_bytes", lambda: 300_000)
    with pytest.raises(memory.InsufficientMemoryError, match="merged into one result"):
        sweep.run_sweep(tmp_path / "big", chunk_seeds=20, progress=False, **big)
    ds = sweep.run_sweep(tmp_path / "s", chunk_seeds=20, progress=False, summary_only=True, **big)
    assert int(ds.attrs["n_seeds"]) == 2000  # summaries stream: the same sweep fits
    monkeypatch.setattr(memory, "available_bytes", lambda: 10_000)
    with pytest.raises(memory.InsufficientMemoryError, match="chunks of 20 seeds"):
        sweep.run_sweep(tmp_path / "big", chunk_seeds=20, progress=False, **big)
    assert not (tmp_path / "big").exists()
    with pytest.raises(memory.InsufficientMemoryError, match="merging the 2 chunks"):
        sweep.merge(_copy(saved, tmp_path))
    with pytest.raises(memory.InsufficientMemoryError, match="loading .*result.nc"):
        io.load(saved[0])
    assert main(["report", str(saved[0]), "--no-figures"]) == 2  # streamed: 2 blocks > 10 kB
    monkeypatch.setattr(memory, "available_bytes", lambda: None)  # unknown: never refuses
    assert io.load(saved[0]).n_seeds == KW["n_seeds"]


def test_memory_figures():
    assert memory.format_bytes(1536) == "1.5 KiB" and memory.format_bytes(10) == "10 B"
    avail = memory.available_bytes()
    assert avail is None or avail > 0
