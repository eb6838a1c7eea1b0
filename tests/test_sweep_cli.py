"""Chunked, resumable, sharded sweeps (jaxgrid.sweep) and the command line (jaxgrid.cli).

Every run here has 2 settings x 256 seeds per chunk = 512 lanes per compiled call, the
same shape as the reference ``train(..., chunk_seeds=512)``, so everything shares one
compilation.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("xarray")
pytest.importorskip("h5netcdf")
pytest.importorskip("h5py")

import jaxgrid  # noqa: E402
from jaxgrid import io, sweep  # noqa: E402
from jaxgrid.cli import _build_parser, _sweep_options, main  # noqa: E402
from tests.bitwise import assert_bitwise  # noqa: E402

KW = dict(env="simple", alpha=[0.1, 0.5], n_episodes=20, max_steps=30, n_seeds=600)
CHUNK = 256  # -> chunks of 256, 256 and 88 seeds
ROOT = Path(__file__).resolve().parents[1]
#: Seconds after which a subprocess is taken to hang: a guard, not a speed requirement
#: (the processes need seconds; a slow or busy machine must not fail the test).
HANG_GUARD_S = 900


@pytest.fixture(scope="module")
def reference():
    return jaxgrid.train(**KW, chunk_seeds=512, progress=False)


@pytest.fixture(scope="module")
def done_dir(tmp_path_factory, reference):
    out = tmp_path_factory.mktemp("sweep") / "done"
    res = sweep.run_sweep(out, chunk_seeds=CHUNK, progress=False, **KW)
    assert_bitwise(res, reference)
    return out


def copy_of(done_dir: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "copy"
    shutil.copytree(done_dir, dst)
    return dst


def test_run_sweep_equals_one_train_call(done_dir, reference):
    assert sorted(p.name for p in (done_dir / "chunks").glob("chunk-*.npz")) == [
        "chunk-00000.npz", "chunk-00001.npz", "chunk-00002.npz"]
    merged = io.load(done_dir / "result.nc")
    assert_bitwise(merged, reference)
    assert merged.config == reference.config
    status = sweep.sweep_status(done_dir)
    assert status["done"] == [0, 1, 2] and status["missing"] == []


def test_resume_after_sigkill(tmp_path, reference):
    out = tmp_path / "killed"
    script = textwrap.dedent(f"""
        import sys, time
        import jaxgrid.sweep as sw
        write = sw.write_chunk
        def slow(*args, **kwargs):  # stop after the first chunk until the test kills us
            entry = write(*args, **kwargs)
            while True:
                time.sleep(1)
        sw.write_chunk = slow
        sw.run_sweep(sys.argv[1], chunk_seeds={CHUNK}, progress=False, **{KW!r})
    """)
    proc = subprocess.Popen([sys.executable, "-c", script, str(out)], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    first = out / "chunks" / "chunk-00000.npz"
    try:
        # A guard against a hang, not a speed requirement: the child needs a few seconds.
        deadline = time.monotonic() + HANG_GUARD_S
        while not first.exists() or '"0"' not in (out / "manifest.json").read_text():
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < deadline, "chunk 0 never recorded"
            time.sleep(0.05)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert not (out / "result.nc").exists()
    assert not (out / "chunks" / "chunk-00001.npz").exists()
    mtime = first.stat().st_mtime_ns
    res = sweep.run_sweep(out, chunk_seeds=CHUNK, progress=False, **KW)
    assert first.stat().st_mtime_ns == mtime  # the finished chunk was kept, not redone
    assert_bitwise(res, reference)
    assert_bitwise(io.load(out / "result.nc"), reference)


def test_truncated_chunk_is_recomputed(done_dir, tmp_path, reference):
    out = copy_of(done_dir, tmp_path)
    bad = out / "chunks" / "chunk-00001.npz"
    data = bad.read_bytes()
    bad.write_bytes(data[: len(data) // 2])
    keep = (out / "chunks" / "chunk-00000.npz").stat().st_mtime_ns
    with pytest.raises(ValueError, match="checksum"):
        sweep.merge(out)
    assert sweep.sweep_status(out)["missing"] == [1]
    with pytest.warns(RuntimeWarning, match="chunk 1 .*recomputing"):
        res = sweep.run_sweep(out, chunk_seeds=CHUNK, progress=False, **KW)
    assert bad.read_bytes() == data
    assert (out / "chunks" / "chunk-00000.npz").stat().st_mtime_ns == keep
    assert_bitwise(res, reference)


def test_unrecorded_chunk_file_is_not_trusted(done_dir, tmp_path, reference):
    out = copy_of(done_dir, tmp_path)
    (out / "chunks" / "chunk-00002.npz").write_bytes(b"garbage")
    import json

    manifest = json.loads((out / "manifest.json").read_text())
    del manifest["chunks"]["2"]
    (out / "manifest.json").write_text(json.dumps(manifest))
    with pytest.warns(RuntimeWarning, match="chunk 2"):
        res = sweep.run_sweep(out, chunk_seeds=CHUNK, progress=False, **KW)
    assert_bitwise(res, reference)


def test_different_config_is_refused(done_dir, tmp_path):
    out = copy_of(done_dir, tmp_path)
    with pytest.raises(ValueError, match=r"different configuration.*alpha"):
        sweep.run_sweep(out, chunk_seeds=CHUNK, progress=False, **{**KW, "alpha": [0.1, 0.3]})
    with pytest.raises(ValueError, match=r"chunk_seeds"):
        sweep.run_sweep(out, chunk_seeds=128, progress=False, **KW)
    with pytest.raises(ValueError, match=r"max_steps"):
        sweep.run_sweep(out, chunk_seeds=CHUNK, progress=False, **{**KW, "max_steps": 31})


def test_unwritable_output_folder(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(OSError, match="not writable"):
        sweep.run_sweep(blocker / "out", chunk_seeds=CHUNK, progress=False, **KW)


def test_shards_then_merge(tmp_path, reference):
    out = tmp_path / "sharded"
    assert sweep.run_sweep(out, chunk_seeds=CHUNK, shard=(0, 2), progress=False, **KW) is None
    assert sweep.sweep_status(out)["done"] == [0, 2]
    with pytest.raises(ValueError, match="incomplete"):
        sweep.merge(out)
    assert sweep.run_sweep(out, chunk_seeds=CHUNK, shard="1/2", progress=False, **KW) is None
    assert_bitwise(sweep.merge(out), reference)
    assert_bitwise(io.load(out), reference)
    with pytest.raises(ValueError, match="shard index"):
        sweep.run_sweep(out, chunk_seeds=CHUNK, shard=(2, 2), **KW)


def test_summary_only(tmp_path, reference):
    ds = sweep.run_sweep(tmp_path / "s", chunk_seeds=CHUNK, summary_only=True, final_last=5,
                         progress=False, **KW)
    r64 = reference.returns.astype(np.float64)
    np.testing.assert_allclose(ds["returns_mean"].values, r64.mean(1), rtol=0, atol=1e-12)
    np.testing.assert_allclose(ds["returns_var"].values, r64.var(1, ddof=1), rtol=1e-10,
                               atol=1e-14)
    np.testing.assert_allclose(ds["lengths_mean"].values,
                               reference.lengths.astype(np.float64).mean(1), rtol=1e-12)
    np.testing.assert_allclose(ds["final_return"].values, reference.final_return(5),
                               rtol=1e-6)
    np.testing.assert_array_equal(ds["explore_counts"].values, reference.explore_counts)
    assert ds.attrs["total_steps"] == reference.total_steps
    assert (tmp_path / "s" / "summary.nc").exists()


# --- command line ---------------------------------------------------------------------------
def test_help_everywhere(capsys):
    for argv in (["--help"], ["sweep", "--help"], ["report", "--help"], ["merge", "--help"]):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 0
        assert "examples:" in capsys.readouterr().out
    proc = subprocess.run([sys.executable, "-m", "jaxgrid.cli", "sweep", "--help"], cwd=ROOT,
                          capture_output=True, text=True, timeout=HANG_GUARD_S)
    assert proc.returncode == 0 and "--chunk-seeds" in proc.stdout


def test_cli_sweep_report_merge(tmp_path, reference, capsys):
    toml = tmp_path / "sweep.toml"
    toml.write_text('env = "simple"\nalpha = [0.1, 0.5]\nepisodes = 20\nchunk_seeds = 256\n'
                    f'out = "{tmp_path / "cli"}"\n')
    rc = main(["sweep", "--config", str(toml), "--seeds", "600", "--max-steps", "30",
               "--no-progress"])
    assert rc == 0, capsys.readouterr().err
    assert_bitwise(io.load(tmp_path / "cli"), reference)
    capsys.readouterr()

    assert main(["report", str(tmp_path / "cli"), "--last", "10"]) == 0
    out = capsys.readouterr().out
    assert "IQM" in out and "95% CI" in out and "alpha" in out
    figures = sorted(p.name for p in (tmp_path / "cli" / "figures").glob("*.png"))
    assert figures == ["final_performance.png", "learning_curves.png", "policy.png"]
    for name in figures:
        assert (tmp_path / "cli" / "figures" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    os.remove(tmp_path / "cli" / "result.nc")
    assert main(["merge", str(tmp_path / "cli")]) == 0
    assert_bitwise(io.load(tmp_path / "cli"), reference)


@pytest.mark.parametrize("argv, message", [
    (["sweep", "--env", "nope", "--out", "x"], "unknown environment 'nope'"),
    (["sweep", "--env", "stochastic", "--p-sucess", "0.5", "--out", "x"], "did you mean"),
    (["sweep", "--env", "simple"], "no output folder"),
    (["sweep", "--env", "simple", "--alpha", "0.1,abc", "--out", "x"], "cannot read 'abc'"),
    (["sweep", "--env", "simple", "--alpha", "2", "--out", "{tmp}/o"], "alpha"),
    (["report", "{tmp}/missing"], "no jaxgrid result"),
    (["merge", "{tmp}/missing"], "holds no jaxgrid sweep"),
    (["sweep", "--episode", "3", "--out", "x"], "--episode (did you mean --episodes?)"),
    (["sweep", "--chunk-seed=3", "--out", "x"], "(did you mean --chunk-seeds?)"),
    (["sweep", "--algo", "ucb_q", "--c", "1", "--out", "x"],
     "unknown algorithm 'ucb_q' (did you forget --import MODULE?)"),
    (["sweep", "--algo", "sarsa_lamda", "--out", "x"], "did you mean 'sarsa_lambda'"),
])
def test_cli_errors_are_one_line(argv, message, tmp_path, capsys):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_unknown_flag_of_report_suggests_the_flag(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["report", str(tmp_path), "--lst", "3"])
    assert exc.value.code == 2
    assert "unrecognized arguments: --lst 3 (did you mean --last?)" in capsys.readouterr().err


def test_help_shows_the_learners_own_flags_and_ranges(capsys):
    with pytest.raises(SystemExit):
        main(["sweep", "--algo", "sarsa_lambda", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    own = out.split("hyperparameters of --algo sarsa_lambda:")[1].split("other learners'")[0]
    assert "--lam LAM sarsa_lambda: trace decay lambda (default 0.9), range [0, 1]" in own
    assert "--trace" in own and "--planning-steps" not in own
    assert "dyna_q: planning updates per real step (default 0), range 0..100000" in out
    with pytest.raises(SystemExit):
        main(["sweep", "--help", "--algo", "ucb_q"])
    assert "unknown algorithm 'ucb_q' (did you forget --import MODULE?)" in capsys.readouterr().out


USER_LEARNER = """\
from jaxgrid import learners
from jaxgrid.learners import Learner, real, tabular, td

LAM = learners.Hyperparam("lam", 0.5, real(0.0, 0.5, hi_open=True), "my lambda")


def _evaluate(ctx, st, tr):
    q_next = tabular.next_row(ctx, st.q, tr.s2)
    error = td.q_learning(st.row, tr.a, tr.r, tr.discount, q_next)
    return tabular.step_size(ctx, tr, error), q_next


learners.register(Learner(name="my_q", init=tabular.init, act=tabular.act,
                          evaluate=_evaluate, apply=tabular.apply, values=tabular.values,
                          hyperparams=(LAM,)))
"""


def test_help_is_complete_whatever_the_flag_order(tmp_path):
    (tmp_path / "my_learner.py").write_text(USER_LEARNER)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(tmp_path)])}
    outs = []
    for argv in (["sweep", "--import", "my_learner", "--help"],
                 ["sweep", "--help", "--algo", "my_q", "--import", "my_learner"]):
        proc = subprocess.run([sys.executable, "-m", "jaxgrid.cli", *argv], cwd=ROOT, env=env,
                              capture_output=True, text=True, timeout=HANG_GUARD_S)
        assert proc.returncode == 0, proc.stderr
        outs.append(" ".join(proc.stdout.split()))
    # two learners' declarations of lam, each with its own default and range
    assert ("q_lambda, sarsa_lambda: trace decay lambda (default 0.9), range [0, 1]; "
            "my_q: my lambda (default 0.5), range [0, 0.5)") in outs[0]
    assert "hyperparameters of --algo my_q: --lam LAM my_q: my lambda (default 0.5), " \
           "range [0, 0.5)" in outs[1]


def test_cli_parsing_of_params_and_schedules(tmp_path):
    parser = _build_parser()
    args, extra = parser.parse_known_args([
        "sweep", "--env", "stochastic", "--p-success", "1.0,0.8,0.5",
        "--epsilon", "linear:1.0:0.01:1000,exp:1.0:0.99:0.01", "--gamma", "0.9",
        "--param", "step_reward=-0.01", "--seeds", "4096", "--out", str(tmp_path)])
    kw = _sweep_options(args, extra)
    assert kw["env_params"] == {"p_success": [1.0, 0.8, 0.5], "step_reward": -0.01}
    assert kw["epsilon"] == ["linear:1.0:0.01:1000", "exp:1.0:0.99:0.01"]
    assert kw["gamma"] == 0.9 and kw["alpha"] == 0.1 and kw["n_seeds"] == 4096
    assert kw["chunk_seeds"] == 1024 and kw["out_dir"] == str(tmp_path)

    args, extra = parser.parse_known_args([
        "sweep", "--env", "windy", "--param", "wind=0,0,0,1,1,1,2,2,1,0/0,0,0,0,0,0,0,0,0,0",
        "--out", str(tmp_path)])
    wind = _sweep_options(args, extra)["env_params"]["wind"]
    assert len(wind) == 2 and wind[0].dtype == np.int32 and wind[0].tolist()[6] == 2


def test_per_lane_q_init_is_sliced_per_chunk(tmp_path):
    q0 = np.random.default_rng(1).uniform(0, 0.1, (2 * 600, 16, 4)).astype(np.float32)
    ref = jaxgrid.train(**KW, q_init=q0, chunk_seeds=512, progress=False)
    res = sweep.run_sweep(tmp_path / "q", chunk_seeds=CHUNK, q_init=q0, progress=False, **KW)
    assert_bitwise(res, ref)
    with pytest.raises(ValueError, match="q_init_sha256"):
        sweep.run_sweep(tmp_path / "q", chunk_seeds=CHUNK, q_init=q0 + 1, progress=False, **KW)


def test_two_processes_share_a_sweep(tmp_path, reference):
    """Two CLI processes run the shards of one sweep at the same time (as a job array would)."""
    out = tmp_path / "array"
    argv = [sys.executable, "-m", "jaxgrid.cli", "sweep", "--env", "simple", "--alpha", "0.1,0.5",
            "--episodes", "20", "--max-steps", "30", "--seeds", "600", "--chunk-seeds", "256",
            "--no-progress", "--out", str(out)]
    env = dict(os.environ, JAXGRID_CPU_DEVICES="1")
    procs = [subprocess.Popen([*argv, "--shard", f"{i}/2"], cwd=ROOT, env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
             for i in range(2)]
    for p in procs:
        _, err = p.communicate(timeout=HANG_GUARD_S)
        assert p.returncode == 0, err.decode()
    assert main(["merge", str(out)]) == 0
    assert_bitwise(io.load(out), reference)


def test_full_disk_keeps_finished_chunks_and_resumes(tmp_path, reference, monkeypatch):
    import errno

    out = tmp_path / "full"
    real_savez = np.savez
    calls = {"n": 0}

    def savez_then_full(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 2:  # the disk fills up while writing the second chunk
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_savez(*args, **kwargs)

    monkeypatch.setattr(np, "savez", savez_then_full)
    with pytest.raises(OSError, match="could not write chunk 1 .*No space left.*rerun"):
        sweep.run_sweep(out, chunk_seeds=CHUNK, progress=False, **KW)
    assert sweep.sweep_status(out)["done"] == [0]
    assert not list(out.rglob("*.tmp")), "no partial files may be left behind"
    monkeypatch.setattr(np, "savez", real_savez)
    assert_bitwise(sweep.run_sweep(out, chunk_seeds=CHUNK, progress=False, **KW), reference)


@pytest.mark.parametrize(
    ("algo", "extra"),
    [("dyna_q", {"planning_steps": [0, 4]}), ("reinforce", {"temperature": [0.5, 1.0]}),
     ("mc_control", {})],
)
def test_every_learner_sweeps_in_chunks_and_shards(tmp_path, algo, extra):
    """Chunked and sharded sweeps of the model-based, policy-gradient and Monte Carlo
    learners equal one train() call bitwise, with their own hyperparameters as axes."""
    kw = dict(env="simple", algo=algo, alpha=0.5, n_episodes=15, max_steps=30, n_seeds=300,
              **extra)
    ref = jaxgrid.train(**kw, progress=False)
    out = tmp_path / algo
    for i in range(2):
        assert sweep.run_sweep(out, chunk_seeds=128, shard=(i, 2), progress=False, **kw) is None
    merged = sweep.merge(out)
    assert_bitwise(merged, ref)
    assert merged.config == ref.config and merged.axes == ref.axes


def test_cli_sweeps_a_new_learner_with_its_flags(tmp_path, capsys):
    out = tmp_path / "dyna"
    argv = ["sweep", "--env", "simple", "--algo", "dyna_q", "--planning-steps", "0,3",
            "--alpha", "0.5", "--episodes", "10", "--max-steps", "30", "--seeds", "200",
            "--chunk-seeds", "128", "--no-progress", "--out", str(out)]
    assert main(argv) == 0
    res = io.load(out)
    assert res.axes == ("planning_steps",) and res.coords["planning_steps"] == [0, 3]
    ref = jaxgrid.train("simple", algo="dyna_q", planning_steps=[0, 3], alpha=0.5, n_episodes=10,
                        max_steps=30, n_seeds=200, progress=False)
    assert_bitwise(res, ref)
    assert len(list((out / "chunks").glob("chunk-*.npz"))) == 2
    capsys.readouterr()
    assert main([*argv[:-2], "--temperature", "2", "--out", str(tmp_path / "x")]) == 2
    assert "temperature is not used by algorithm 'dyna_q'" in capsys.readouterr().err


def test_compilation_cache_folder(tmp_path):
    """``enable_compilation_cache`` writes compiled programs where it is told, a second
    process loads them (cache hits, no new entry, same numbers), and ``JAXGRID_CACHE_DIR=0``
    turns it off.

    ``min_compile_secs=0`` caches every program, so the test does not depend on how fast
    this machine compiles.
    """
    script = textwrap.dedent("""
        import os, sys, jax.monitoring, jaxgrid
        hits = []
        jax.monitoring.register_event_listener(
            lambda name, **kw: hits.append(name) if name.endswith("cache_hits") else None)
        path = jaxgrid.enable_compilation_cache(sys.argv[1], min_compile_secs=0)
        res = jaxgrid.train("simple", n_seeds=8, n_episodes=5)
        print(path, len(os.listdir(path)), len(hits), float(res.returns.sum()))
        os.environ["JAXGRID_CACHE_DIR"] = "0"
        print(jaxgrid.enable_compilation_cache())
    """)
    cache = tmp_path / "xla"
    runs = []
    for _ in range(2):
        done = subprocess.run([sys.executable, "-c", script, str(cache)], cwd=ROOT, check=True,
                              capture_output=True, text=True)
        first, second = done.stdout.split("\n")[:2]
        path, entries, hits, total = first.split()
        runs.append((int(entries), int(hits), total))
        assert path == str(cache) and second == "None"
    (written, hits0, total0), (entries1, hits1, total1) = runs
    assert written >= 1 and hits0 == 0, runs
    assert hits1 >= 1 and entries1 == written and total1 == total0, runs
