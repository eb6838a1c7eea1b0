"""jaxgrid.io: xarray conversion, exact netCDF round trip and tidy data frames."""

from __future__ import annotations

import sys

import numpy as np
import pytest

pytest.importorskip("xarray")
pytest.importorskip("h5netcdf")
pytest.importorskip("h5py")

import jaxgrid  # noqa: E402
from jaxgrid import io  # noqa: E402
from jaxgrid.result import Result  # noqa: E402
from tests.bitwise import assert_bitwise  # noqa: E402


@pytest.fixture
def synthetic() -> Result:
    rng = np.random.default_rng(0)
    sh = (2, 3, 5)
    wind = [(0, 0, 1), (1, 2, 0), (0, 0, 0)]
    return Result(
        returns=rng.standard_normal((*sh, 7)).astype(np.float32),
        lengths=rng.integers(0, 100, (*sh, 7)).astype(np.int32),
        q=rng.standard_normal((*sh, 4, 2)).astype(np.float32),
        explore_counts=rng.integers(0, 10**6, sh).astype(np.int64),
        states_visited=rng.integers(0, 4, sh).astype(np.int32),
        discounted_returns=rng.standard_normal((*sh, 7)).astype(np.float32),
        axes=("epsilon", "wind"),
        coords={"epsilon": ["linear:1:0.01:20", 0.1], "wind": wind},
        config={"env": "WindyGridWorld(rows=7, cols=10)", "seed": 3, "alpha": 0.1,
                "env_params": {"wind": wind}, "epsilon": ["linear:1:0.01:20", "0.1"]},
        total_steps=123,
        wall_time=1.5,
    )


def test_to_xarray_layout(synthetic):
    ds = io.to_xarray(synthetic)
    assert ds["returns"].dims == ("epsilon", "wind", "seed", "episode")
    assert ds["q"].dims == ("epsilon", "wind", "seed", "state", "action")
    assert ds["explore_counts"].dims == ("epsilon", "wind", "seed")
    assert "discounted_returns" in ds
    assert list(ds["epsilon"].values) == ["linear:1:0.01:20", "0.1"]
    assert list(ds["wind"].values) == ["0,0,1", "1,2,0", "0,0,0"]
    assert ds["wind_value"].values.tolist() == [[0, 0, 1], [1, 2, 0], [0, 0, 0]]
    for key in ("config", "jaxgrid_version", "jax_version", "seed", "created"):
        assert key in ds.attrs
    assert ds.attrs["seed"] == 3
    assert io.loads(ds.attrs["config"]) == synthetic.config


def test_save_load_bitwise(synthetic, tmp_path):
    path = io.save(synthetic, tmp_path / "r.nc")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.nc"]  # no temporary left
    back = io.load(path)
    assert isinstance(back, Result)
    assert_bitwise(synthetic, back, config=True)
    assert back.wall_time == synthetic.wall_time
    assert isinstance(back.coords["wind"][0], tuple)


def test_round_trip_of_a_trained_result(tmp_path):
    res = jaxgrid.train("simple", alpha=[0.1, 0.5], n_episodes=20, max_steps=30, n_seeds=256,
                        chunk_seeds=512, progress=False)
    back = io.load(io.save(res, tmp_path / "t.nc"))
    assert_bitwise(res, back, config=True)
    assert np.array_equal(back.sel(alpha=0.5).returns, res.sel(alpha=0.5).returns)


def test_save_creates_missing_folders(synthetic, tmp_path):
    path = io.save(synthetic, tmp_path / "runs" / "new" / "r.nc")
    assert_bitwise(synthetic, io.load(path), config=True)


def test_save_into_a_file_path_fails_clearly(synthetic, tmp_path):
    (tmp_path / "blocker").write_text("not a folder")
    with pytest.raises(OSError):
        io.save(synthetic, tmp_path / "blocker" / "r.nc")


def test_dataframe_long_format(synthetic):
    df = io.to_dataframe(synthetic)
    assert list(df.columns) == ["epsilon", "wind", "seed", "episode", "value"]
    assert len(df) == synthetic.returns.size
    row = df.iloc[7 * 5 + 2]  # epsilon 0, wind 1, seed 0, episode 2
    assert (row["epsilon"], row["wind"], row["seed"], row["episode"]) == (
        "linear:1:0.01:20", "1,2,0", 0, 2)
    assert row["value"] == synthetic.returns[0, 1, 0, 2]

    final = io.to_dataframe(synthetic, "final", last=3, value_name="final_return")
    assert list(final.columns) == ["epsilon", "wind", "seed", "final_return"]
    assert len(final) == 2 * 3 * 5
    np.testing.assert_array_equal(final["final_return"].to_numpy(),
                                  synthetic.final_return(3).reshape(-1))
    with pytest.raises(ValueError, match="what must be one of"):
        io.to_dataframe(synthetic, "nope")


def test_csv_and_parquet(synthetic, tmp_path):
    import pandas as pd

    io.to_csv(synthetic, tmp_path / "r.csv", what="final")
    back = pd.read_csv(tmp_path / "r.csv")
    assert len(back) == 30 and "value" in back.columns
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match="pyarrow"):
            io.to_parquet(synthetic, tmp_path / "r.parquet")
    else:
        io.to_parquet(synthetic, tmp_path / "r.parquet")
        assert len(pd.read_parquet(tmp_path / "r.parquet")) == synthetic.returns.size


def test_missing_extra_names_it(synthetic, monkeypatch):
    monkeypatch.setitem(sys.modules, "xarray", None)
    with pytest.raises(ImportError, match=r"pip install jaxgrid\[io\]"):
        io.to_xarray(synthetic)


def test_seed_labels_are_seed_indices_with_first_seed():
    r = jaxgrid.train("simple", n_seeds=3, first_seed=5, n_episodes=4, progress=False)
    assert io.to_xarray(r).coords["seed"].values.tolist() == [5, 6, 7]
    df = io.to_dataframe(r, what="final", last=2)
    assert sorted(df["seed"].unique().tolist()) == [5, 6, 7]
