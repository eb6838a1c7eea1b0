"""Prediction studies on disk: resumable, sharded chunks of runs that merge into exactly one
``jaxgrid.predict`` call, and the ``jaxgrid predict`` / ``report`` / ``merge`` commands."""

from __future__ import annotations

import json

import numpy as np
import pytest

import jaxgrid
from jaxgrid import sweep
from jaxgrid.cli import main
from jaxgrid.prediction.result import RUN_AXIS, load

KW = dict(alpha=[0.05, 0.2], v_init=0.5, n_episodes=12, n_runs=150, seed=4, states=[3])


def same(a, b) -> None:
    for k in (*RUN_AXIS, "v_true", "runs"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)
    assert (a.dims, a.coords, a.states, a.config) == (b.dims, b.coords, b.states, b.config)


@pytest.fixture(scope="module")
def whole():
    return jaxgrid.predict("random_walk", "td0", **KW)


def test_shards_merge_into_one_call_bitwise_and_a_rerun_resumes(tmp_path, whole):
    out = tmp_path / "walk"
    for i in range(3):
        assert sweep.run_prediction_sweep(out, "random_walk", "td0", chunk_runs=64,
                                          shard=f"{i}/3", progress=False, **KW) is None
    merged = sweep.merge_prediction(out)
    same(merged, whole)
    same(load(out / sweep.PREDICTION_RESULT), whole)
    chunks = sorted((out / "chunks").iterdir())
    assert len(chunks) == 3  # 150 runs in chunks of 64
    stamps = [c.stat().st_mtime_ns for c in chunks]
    chunks[1].write_bytes(b"damaged")  # a damaged chunk is recomputed, the others kept
    with pytest.warns(RuntimeWarning, match="chunk 1 .* incomplete or corrupt"):
        again = sweep.run_prediction_sweep(out, "random_walk", "td0", chunk_runs=64,
                                           progress=False, **KW)
    same(again, whole)
    assert [c.stat().st_mtime_ns for c in chunks][::2] == stamps[::2]


def test_an_interrupted_study_keeps_its_finished_chunks(tmp_path, whole, monkeypatch):
    out = tmp_path / "walk"
    real = sweep.prediction.PredictionChunks.run_chunk
    calls = []

    def interrupted(self, c):
        if calls:
            raise KeyboardInterrupt
        calls.append(c)
        return real(self, c)

    monkeypatch.setattr(sweep.prediction.PredictionChunks, "run_chunk", interrupted)
    with pytest.raises(KeyboardInterrupt):
        sweep.run_prediction_sweep(out, "random_walk", "td0", chunk_runs=64, progress=False,
                                   **KW)
    assert sweep.sweep_status(out)["done"] == [0]
    monkeypatch.setattr(sweep.prediction.PredictionChunks, "run_chunk", real)
    same(sweep.run_prediction_sweep(out, "random_walk", "td0", chunk_runs=64,
                                    progress=False, **KW), whole)


def test_another_configuration_in_the_folder_is_refused(tmp_path):
    out = tmp_path / "walk"
    sweep.run_prediction_sweep(out, "random_walk", "td0", chunk_runs=200, progress=False, **KW)
    with pytest.raises(ValueError, match=r"sweep_axes\.alpha \(\[0\.05, 0\.2\] there, "
                                         r"\[0\.05, 0\.3\] now\)"):
        sweep.run_prediction_sweep(out, "random_walk", "td0", chunk_runs=200, progress=False,
                                   **{**KW, "alpha": [0.05, 0.3]})
    with pytest.raises(ValueError, match="v_init_sha256"):
        sweep.run_prediction_sweep(out, "random_walk", "td0", chunk_runs=200, progress=False,
                                   **{**KW, "v_init": 0.25})


def test_the_predict_command_report_and_merge(tmp_path, capsys):
    policy = np.tile([0.5, 0.5], (7, 1))
    np.save(tmp_path / "uniform.npy", policy)
    (tmp_path / "uniform.json").write_text(json.dumps(policy.tolist()))
    args = ["predict", "--learner", "td_lambda", "--lam", "0,0.8", "--alpha", "0.1",
            "--v-init", "0.5", "--episodes", "12", "--runs", "150", "--seed", "4",
            "--chunk-runs", "64", "--no-progress"]
    out = tmp_path / "cli"
    for i, where in enumerate(("uniform.npy", "uniform.json")):
        assert main([*args, "--policy", str(tmp_path / where), "--out", str(out),
                     "--shard", f"{i}/2"]) == 0
    assert "jaxgrid merge" in capsys.readouterr().out
    assert main(["merge", str(out)]) == 0
    assert main(["report", str(out), "--no-figures"]) == 0
    text = capsys.readouterr().out
    assert "td_lambda on RandomWalk(n=5): RMS error" in text and "area (ep 1-12)" in text
    want = jaxgrid.predict("random_walk", "td_lambda", lam=[0.0, 0.8], alpha=0.1, v_init=0.5,
                           n_episodes=12, n_runs=150, seed=4, policy=policy)
    np.testing.assert_array_equal(load(out / sweep.PREDICTION_RESULT).rms, want.rms)
    assert want.summary() in text


@pytest.mark.parametrize("extra,message", [
    (["--learner", "td9"], "unknown learner 'td9'"),
    (["--learner", "td_lambda", "--lamb", "0.5"], "--lamb 0.5 (did you mean --lam?)"),
    (["--learner", "td_lambda", "--lam", "0,2"], "lam must be in [0, 1], got 2.0"),
    (["--policy", "missing.npy"], "--policy: file 'missing.npy' not found"),
    (["--policy", "left"], "--policy: expected 'uniform' or a .npy/.json file"),
    (["--alpha", "0.1,x"], "--alpha: cannot read 'x' as float"),
    (["--param", "tilt=1"], "has no parameter 'tilt'"),
    (["--runs", "0"], "n_runs must be a positive integer, got 0"),
])
def test_bad_input_is_one_line_and_writes_nothing(tmp_path, capsys, monkeypatch, extra, message):
    monkeypatch.chdir(tmp_path)
    assert main(["predict", "--out", "never", "--no-progress", *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err, err
    assert not (tmp_path / "never").exists()
