"""Sweeps larger than memory: merge writes result.nc one chunk at a time, lazy results and
reports read one seed block at a time, and the streamed numbers equal the in-memory ones.

Boundedness is checked by counting the chunks and blocks alive at once (each read is
wrapped and its arrays tracked until they are freed), not by measuring memory or time.
The runs share test_sweep_cli.py's shape (2 settings x 256 seeds per chunk), so they
share its compilation.
"""

from __future__ import annotations

import shutil
import weakref
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("xarray")
pytest.importorskip("h5netcdf")
pytest.importorskip("scipy")

import jaxgrid  # noqa: E402
from jaxgrid import io, lazy, memory, sweep  # noqa: E402
from jaxgrid.cli import main  # noqa: E402
from jaxgrid.report import data, exact_reference, figures, tables  # noqa: E402
from tests.bitwise import ARRAYS, assert_bitwise  # noqa: E402

KW = dict(env="simple", alpha=[0.1, 0.5], n_episodes=20, max_steps=30, n_seeds=600)
CHUNK = 256  # -> chunks of 256, 256 and 88 seeds, and HDF5 chunks of 256 seeds
SEED_FIELDS = ("final", "length_last", "length_first", "explore")


class LiveCounter:
    """Wraps a reader of blocks (dicts of arrays): counts reads and the most blocks alive
    at once (a block is alive while any of its arrays is)."""

    def __init__(self, read):
        self.read, self.reads, self.live, self.peak = read, 0, 0, 0

    def __call__(self, *args, **kwargs):
        arrays = self.read(*args, **kwargs)
        self.reads += 1
        self.live += 1
        self.peak = max(self.peak, self.live)
        left = [len(arrays)]

        def freed() -> None:
            left[0] -= 1
            if left[0] == 0:
                self.live -= 1

        for v in arrays.values():
            weakref.finalize(v, freed)
        return arrays


@pytest.fixture(scope="module")
def reference():
    return jaxgrid.train(**KW, chunk_seeds=512, progress=False)


@pytest.fixture(scope="module")
def done(tmp_path_factory):
    """A finished sweep folder (three chunks, result.nc written by the streamed merge)."""
    out = tmp_path_factory.mktemp("stream") / "done"
    sweep.run_sweep(out, chunk_seeds=CHUNK, progress=False, **KW)
    return out


def copy_of(folder: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "copy"
    shutil.copytree(folder, dst)
    return dst


def assert_same_report(mem: data.ReportData, streamed: data.ReportData) -> None:
    """Per-seed summaries and counts bitwise; the curve to float64 rounding."""
    for name in SEED_FIELDS:
        x, y = getattr(mem, name), getattr(streamed, name)
        assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), name
    np.testing.assert_array_equal(mem.policy_counts, streamed.policy_counts)
    np.testing.assert_array_equal(mem.curve.episodes, streamed.curve.episodes)
    for name in ("mean", "lo", "hi"):
        np.testing.assert_allclose(getattr(streamed.curve, name), getattr(mem.curve, name),
                                   rtol=1e-12, atol=1e-12, err_msg=name)
    assert (mem.last, mem.first, mem.window) == (streamed.last, streamed.first, streamed.window)


# --- the same numbers --------------------------------------------------------------------
def test_streamed_merge_writes_the_result_of_one_train_call(done, reference):
    assert_bitwise(io.load(done), reference)
    lz = io.load(done, lazy=True)
    assert isinstance(lz, lazy.LazyResult)
    assert (lz.axes, lz.coords, lz.sweep_shape, lz.n_seeds, lz.n_episodes, lz.total_steps) == (
        reference.axes, reference.coords, reference.sweep_shape, reference.n_seeds,
        reference.n_episodes, reference.total_steps)
    assert lz.config == reference.config and lz.settings() == reference.settings()
    assert_bitwise(lz.load(), reference)


@pytest.mark.parametrize("last, window", [(10, 3), (100, None), (1, 20)])
def test_streamed_report_equals_in_memory(done, reference, last, window):
    lz = lazy.LazyResult(done / sweep.RESULT, block_bytes=1)  # one HDF5 chunk: 3 blocks
    assert lz.block_seeds() == CHUNK
    mem = data.collect(reference, last, window)
    streamed = data.collect(lz, last, window)
    assert_same_report(mem, streamed)
    assert tables.result_table(streamed) == tables.result_table(reference, last)
    assert tables.summary_table(streamed) == reference.summary(last)
    assert lz.summary(last) == reference.summary(last)
    np.testing.assert_array_equal(lz.final_return(last), reference.final_return(last))
    assert lz.summary_frame(last).equals(reference.summary_frame(last))


def test_streaming_a_file_saved_in_one_piece(reference, tmp_path):
    """A file from jaxgrid.save (HDF5's own chunking) streams too, in any block size."""
    path = io.save(reference, tmp_path / "r.nc")
    for block_bytes in (1, 50_000, lazy.BLOCK_BYTES):
        lz = lazy.LazyResult(path, block_bytes=block_bytes)
        blocks = list(lz.blocks(variables=("returns",)))
        assert blocks[0].lo == 0 and blocks[-1].hi == reference.n_seeds
        assert all(a.hi == b.lo for a, b in zip(blocks, blocks[1:], strict=False))
        joined = np.concatenate([b.arrays["returns"] for b in blocks], axis=1)
        assert joined.tobytes() == reference.returns.reshape(2, 600, 20).tobytes()
        assert_same_report(data.collect(reference, 7, 2), data.collect(lz, 7, 2))


def test_one_seed_streams_like_in_memory(tmp_path):
    res = jaxgrid.train("simple", n_episodes=20, max_steps=30, n_seeds=1, progress=False)
    lz = io.load(io.save(res, tmp_path / "one.nc"), lazy=True)
    mem, streamed = data.collect(res, 5, 4), data.collect(lz, 5, 4)
    np.testing.assert_allclose(streamed.curve.mean, mem.curve.mean, rtol=1e-12)
    np.testing.assert_array_equal(streamed.curve.lo, streamed.curve.mean)
    assert lz.summary(5) == res.summary(5)


# --- bounded: one chunk, one block at a time ------------------------------------------------
def test_merge_holds_one_chunk_at_a_time(done, reference, tmp_path, monkeypatch):
    out = copy_of(done, tmp_path)
    (out / sweep.RESULT).unlink()
    counter = LiveCounter(sweep.read_chunk)
    monkeypatch.setattr(sweep, "read_chunk", counter)
    lz = sweep.merge(out, lazy=True)
    assert isinstance(lz, lazy.LazyResult)
    assert counter.reads == 3 and counter.peak == 1
    monkeypatch.undo()
    assert_bitwise(io.load(out), reference)


def test_report_holds_one_block_at_a_time(done, reference, monkeypatch, capsys):
    counter = LiveCounter(lazy.read_block)
    monkeypatch.setattr(lazy, "read_block", counter)
    lz = lazy.LazyResult(done / sweep.RESULT, block_bytes=1)
    data.collect(lz, 10, 3)
    assert counter.reads == 3 and counter.peak == 1
    counter.reads = 0
    assert main(["report", str(done), "--no-figures", "--no-progress"]) == 0  # default blocks
    # one pass for the table's numbers, one over the Q-tables alone for the greedy values
    assert counter.reads == 2 and counter.peak == 1
    assert (tables.result_table(reference, 20, exact_reference(reference))
            in capsys.readouterr().out)


def test_report_of_a_result_larger_than_memory(done, reference, tmp_path, monkeypatch, capsys):
    """Memory for the per-seed summaries and a block, not for the records: the report
    streams (the same table, and every figure) where loading is refused."""
    out = copy_of(done, tmp_path)
    monkeypatch.setattr(lazy, "BLOCK_BYTES", 1)  # blocks of one HDF5 chunk: 256 seeds
    lz = io.load(out, lazy=True)
    need = data.SEED_BYTES * 2 * 600 + data.BLOCK_COPIES * lz.block_nbytes()
    assert lz.block_seeds() == CHUNK and need < lz.nbytes
    monkeypatch.setattr(memory, "available_bytes", lambda: need + 1)
    with pytest.raises(memory.InsufficientMemoryError, match="loading"):
        io.load(out)
    assert main(["report", str(out), "--last", "10", "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert tables.result_table(reference, 10, exact_reference(reference)) in printed
    assert sorted(p.name for p in (out / "figures").glob("*.png")) == [
        "final_performance.png", "learning_curves.png", "policy.png"]
    with pytest.raises(memory.InsufficientMemoryError, match="merging the 3 chunks") as err:
        sweep.merge(out)  # in memory: refused before anything is written, with the way out
    assert "lazy=True" in str(err.value)
    assert isinstance(sweep.merge(out, lazy=True), lazy.LazyResult)
    monkeypatch.setattr(memory, "available_bytes", lambda: need - 1)
    with pytest.raises(memory.InsufficientMemoryError, match="28 bytes a seed"):
        data.collect(lz, 10)  # what still cannot be done: the per-seed summaries must fit
    assert main(["report", str(out), "--no-progress"]) == 2
    assert "28 bytes a seed" in capsys.readouterr().err
    monkeypatch.setattr(memory, "available_bytes", lambda: 1000)
    with pytest.raises(memory.InsufficientMemoryError, match="3 chunks .* one at a time"):
        sweep.merge(out, lazy=True)  # nor can a chunk that does not fit


def test_run_sweep_lazy_needs_no_memory_for_the_merged_result(tmp_path, monkeypatch):
    big = dict(env="simple", alpha=0.1, n_episodes=10, max_steps=20, n_seeds=2000)
    monkeypatch.setattr(memory, "available_bytes", lambda: 300_000)  # as test_files.py
    with pytest.raises(memory.InsufficientMemoryError, match="merged into one result") as err:
        sweep.run_sweep(tmp_path / "a", chunk_seeds=20, progress=False, **big)
    assert "lazy=True" in str(err.value)
    lz = sweep.run_sweep(tmp_path / "b", chunk_seeds=20, progress=False, lazy=True, **big)
    assert isinstance(lz, lazy.LazyResult) and lz.n_seeds == 2000
    monkeypatch.setattr(memory, "available_bytes", lambda: None)
    mem = jaxgrid.train(**big, progress=False)
    assert lz.summary(5) == mem.summary(5)


# --- errors name the file or the parameter --------------------------------------------------
def test_streamed_merge_names_a_missing_or_damaged_chunk(done, tmp_path):
    out = copy_of(done, tmp_path)
    (out / sweep.RESULT).unlink()
    chunk = out / "chunks" / "chunk-00001.npz"
    content = chunk.read_bytes()
    chunk.unlink()
    with pytest.raises(FileNotFoundError, match=str(chunk)):
        sweep.merge(out, lazy=True)
    chunk.write_bytes(content[:-10])  # the middle chunk: found after the first is written
    with pytest.raises(io.DamagedFileError, match="fails its checksum") as err:
        sweep.merge(out, lazy=True)
    assert str(chunk) in str(err.value)
    assert not (out / sweep.RESULT).exists() and not list(out.glob(".*.tmp"))  # no partial


def test_damaged_result_names_the_file_when_its_block_is_read(done, tmp_path):
    path = copy_of(done, tmp_path) / sweep.RESULT
    lz = io.load(path, lazy=True)
    raw = bytearray(path.read_bytes())
    mid = len(raw) // 2
    raw[mid:mid + 4096] = bytes(4096)
    path.write_bytes(bytes(raw))
    with pytest.raises(io.DamagedFileError, match="reading seeds") as err:
        data.collect(lz, 10)
    assert str(path) in str(err.value)


def test_bad_arguments_name_the_parameter(done, tmp_path, capsys):
    path = done / sweep.RESULT
    with pytest.raises(TypeError, match="lazy must be True or False, got 'yes'"):
        io.load(path, lazy="yes")
    with pytest.raises(TypeError, match="lazy must be True or False"):
        sweep.merge(done, lazy=1)
    with pytest.raises(ValueError, match="block_bytes"):
        lazy.LazyResult(path, block_bytes=0)
    lz = io.load(path, lazy=True)
    with pytest.raises(ValueError, match=r"variables: \['nope'\] not in"):
        next(lz.blocks(variables=("nope",)))
    with pytest.raises(ValueError, match="block_seeds"):
        next(lz.blocks(block_seeds=0))
    with pytest.raises(ValueError, match="window"):
        data.collect(lz, 10, window=0)
    with pytest.raises(ValueError, match="last"):
        data.collect(lz, 0)
    assert main(["report", str(done), "--window", "0", "--no-progress"]) == 2
    assert "--window must be a positive integer, got 0" in capsys.readouterr().err
    (tmp_path / "manifest.json").write_text("{}")  # a sweep folder, not merged yet
    with pytest.raises(FileNotFoundError, match="jaxgrid merge"):
        io.load(tmp_path, lazy=True)


def test_save_blocks_refuses_blocks_out_of_order(reference, tmp_path):
    header = io.ResultHeader(reference.axes, reference.coords, reference.config, 600, 20, 16, 4)
    flat = {k: getattr(reference, k).reshape(2, 600, *getattr(reference, k).shape[2:])
            for k in ARRAYS}
    part = {k: v[:, 100:200] for k, v in flat.items()}
    with pytest.raises(ValueError, match="block of seeds 100:200 does not follow seed 0"):
        io.save_blocks(tmp_path / "x.nc", header, [io.SeedBlock(100, 200, part)], block_seeds=100)
    with pytest.raises(ValueError, match="the blocks end at seed 300 of 600"):
        io.save_blocks(tmp_path / "x.nc", header,
                       [io.SeedBlock(0, 300, {k: v[:, :300] for k, v in flat.items()})],
                       block_seeds=300)
    assert not (tmp_path / "x.nc").exists()
    path, _ = io.save_blocks(tmp_path / "y.nc", header,
                             [io.SeedBlock(0, 300, {k: v[:, :300] for k, v in flat.items()}),
                              io.SeedBlock(300, 600, {k: v[:, 300:] for k, v in flat.items()})],
                             block_seeds=300)
    got = io.load(path)
    for name in ARRAYS:
        assert getattr(got, name).tobytes() == getattr(reference, name).tobytes(), name


def test_figures_from_streamed_numbers(done, tmp_path):
    lz = io.load(done, lazy=True)
    written = figures.write_figures(lz, tmp_path / "figs", last=10, window=2)
    assert [p.name for p in written] == ["learning_curves.png", "final_performance.png",
                                         "policy.png"]
    numbers = data.collect(lz, 10, curves=False, policy=False)
    with pytest.raises(ValueError, match="no curve"):
        figures.learning_curves(numbers)
    with pytest.raises(ValueError, match="no greedy-action counts"):
        figures.policy_map(lz.environment(), numbers)
