"""Runs across processes (jaxgrid.distributed): two processes on 127.0.0.1 against one.

Every multi-process run here starts real processes on the loopback interface, with the
coordinator bound to 127.0.0.1 on a free port, and waits for them under a guard against
hangs (a bound, not a speed requirement). The sweep is test_sweep_cli's: 2 settings x 600
seeds x 20 episodes, compared bitwise with one in-process ``train`` call.
"""

from __future__ import annotations

import os
import signal
import socket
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
from jaxgrid import distributed, io, sweep  # noqa: E402
from jaxgrid.cli import main  # noqa: E402
from tests.bitwise import ARRAYS, assert_bitwise  # noqa: E402

KW = dict(env="simple", alpha=[0.1, 0.5], n_episodes=20, max_steps=30, n_seeds=600)
SWEEP = ["sweep", "--env", "simple", "--alpha", "0.1,0.5", "--episodes", "20",
         "--max-steps", "30", "--seeds", "600", "--no-progress"]
ROOT = Path(__file__).resolve().parents[1]
#: Seconds after which a process is taken to hang: a guard, not a speed requirement.
HANG_GUARD_S = 600


@pytest.fixture(scope="module")
def reference():
    return jaxgrid.train(**KW, progress=False)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start(argv: list[str], devices: int, **env: str) -> subprocess.Popen:
    """``python ARGV`` in the repository with ``devices`` CPU devices."""
    flags = " ".join(f for f in os.environ.get("XLA_FLAGS", "").split()  # ours: inherited
                     if not f.startswith("--xla_force_host_platform_device_count"))
    full = {**os.environ, "PYTHONPATH": str(ROOT), "JAXGRID_CPU_DEVICES": str(devices),
            "XLA_FLAGS": flags, **env}
    return subprocess.Popen([sys.executable, *argv], cwd=ROOT, env=full, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def finish(procs: list[subprocess.Popen]) -> list[tuple[int, str, str]]:
    """Wait for every process (killing all of them past the guard); (rc, out, err) each."""
    deadline = time.monotonic() + HANG_GUARD_S
    done = []
    try:
        for p in procs:
            out, err = p.communicate(timeout=max(1.0, deadline - time.monotonic()))
            done.append((p.returncode, out, err))
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    return done


def cli(*args: str) -> list[str]:
    return ["-m", "jaxgrid.cli", *args]


#: Runs a ``jaxgrid sweep`` process without the watcher of jaxgrid.launch (half the
#: start-up time); the tests of failures keep it.
UNWATCHED = {"JAXGRID_DISTRIBUTED_CHILD": "1"}


def joined(port: int, i: int, heartbeat: int = 20) -> list[str]:
    return ["--coordinator", f"127.0.0.1:{port}", "--num-processes", "2",
            "--process-id", str(i), "--initialization-timeout", "120",
            "--heartbeat-timeout", str(heartbeat)]


TRAIN_SCRIPT = textwrap.dedent("""
    import sys
    import numpy as np
    import jaxgrid
    jaxgrid.enable_compilation_cache()  # the test session's ($JAXGRID_CACHE_DIR)
    jaxgrid.distributed.GATHER_BYTES = 2 * 16384  # several pieces per array, a short last one
    port, pid, out = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
    info = jaxgrid.distributed.initialize(f"127.0.0.1:{port}", 2, pid,
                                          initialization_timeout=120, heartbeat_timeout=20)
    arrays = {"info": np.array(info)}
    for tag, kw in (("big", KW), ("small", dict(KW, alpha=0.3, n_seeds=50))):
        r = jaxgrid.train(**kw, progress=False)
        arrays.update({f"{tag}_{k}": getattr(r, k) for k in ARRAYS})
        arrays[f"{tag}_total_steps"] = np.array(r.total_steps)
    np.savez(out, **arrays)
""")


@pytest.mark.parametrize("devices", [(1, 1), (2, 2), (1, 2)], ids=["1+1", "2+2", "1+2"])
def test_train_two_processes_equals_one(tmp_path, reference, devices):
    """Each process returns the full result, bitwise that of one process: with shares of
    320 + 280 lanes (1 device each) or 384 + 216 (2 devices, or 1 and 2), and with 50
    lanes, which leave process 1 nothing to train; gathered in pieces of 16 KiB."""
    script = f"KW = {KW!r}\nARRAYS = {ARRAYS!r}\n{TRAIN_SCRIPT}"
    port = free_port()
    outs = [tmp_path / f"p{i}.npz" for i in range(2)]
    procs = [start(["-c", script, str(port), str(i), str(outs[i])], devices[i])
             for i in range(2)]
    for rc, _, err in finish(procs):
        assert rc == 0, err
    small = jaxgrid.train(**dict(KW, alpha=0.3, n_seeds=50), progress=False)
    for i, path in enumerate(outs):
        with np.load(path) as z:
            assert tuple(z["info"]) == (i, 2, devices[i], sum(devices))
            for tag, ref in (("big", reference), ("small", small)):
                for k in ARRAYS:
                    assert z[f"{tag}_{k}"].tobytes() == getattr(ref, k).tobytes(), (tag, k)
                    assert z[f"{tag}_{k}"].shape == getattr(ref, k).shape
                assert int(z[f"{tag}_total_steps"]) == ref.total_steps


def test_summary_sweep_two_processes_equals_one(tmp_path):
    """``--summary-only`` across processes: the summary of one process, bitwise."""
    port = free_port()
    args = [*SWEEP, "--chunk-seeds", "256", "--summary-only"]
    procs = [start(cli(*args, "--out", str(tmp_path / "two"), *joined(port, i)), 1,
                   **UNWATCHED) for i in range(2)]
    for rc, _, err in finish(procs):
        assert rc == 0, err
    assert main([*args, "--out", str(tmp_path / "one")]) == 0
    two, one = (io.open_netcdf(tmp_path / f / "summary.nc").load() for f in ("two", "one"))
    assert sorted(two.data_vars) == sorted(one.data_vars)
    for name in one.data_vars:
        assert two[name].values.tobytes() == one[name].values.tobytes(), name
    assert two.attrs["total_steps"] == one.attrs["total_steps"]


@pytest.mark.parametrize("devices", [1, 2])
def test_sweep_two_processes_equals_one(tmp_path, reference, devices):
    out = tmp_path / "sweep"
    port = free_port()
    args = [*SWEEP, "--chunk-seeds", "256", "--out", str(out)]
    procs = [start(cli(*args, *joined(port, i)), devices, **UNWATCHED) for i in range(2)]
    (rc0, out0, err0), (rc1, out1, err1) = finish(procs)
    assert rc0 == 0 and rc1 == 0, err0 + err1
    assert "return(last 20)" in out0 and f"wrote {out / 'result.nc'}" in out0
    assert "process 1 of 2 done" in out1
    assert not list((out / "chunks").glob("*.entry.json"))  # all in the manifest now
    assert_bitwise(io.load(out / "result.nc"), reference)
    assert sweep.sweep_status(out)["missing"] == []
    # The folder is a sweep like any other: a single-process rerun finds it complete.
    assert_bitwise(sweep.run_sweep(out, chunk_seeds=256, progress=False, **KW),
                   reference)


KILLED_SCRIPT = textwrap.dedent("""
    import sys, time
    import jaxgrid.sweep.processes as p
    from jaxgrid.cli import main
    write = p.write_chunk_and_entry
    def stall(*args, **kwargs):  # stop after this process's first chunk, until killed
        write(*args, **kwargs)
        while True:
            time.sleep(1)
    p.write_chunk_and_entry = stall
    sys.exit(main(sys.argv[1:]))
""")


def test_sweep_process_killed_then_rerun(tmp_path, reference):
    """Process 1 is killed after its first chunk: process 0 stops with one line, and the
    rerun keeps every chunk finished before the kill and ends bitwise equal."""
    out = tmp_path / "killed"
    port = free_port()
    args = [*SWEEP, "--chunk-seeds", "64", "--out", str(out)]  # 10 chunks
    first = [start(cli(*args, *joined(port, 0, heartbeat=3)), 1),
             start(["-c", KILLED_SCRIPT, *args, *joined(port, 1, heartbeat=3)], 1,
                   **UNWATCHED)]  # the sweep in this process: no watcher in between
    entry = out / "chunks" / "chunk-00001.entry.json"
    try:
        deadline = time.monotonic() + HANG_GUARD_S
        while not entry.exists():
            assert first[1].poll() is None, first[1].communicate()[1]
            assert time.monotonic() < deadline, "process 1 never wrote its first chunk"
            time.sleep(0.05)
    finally:
        first[1].send_signal(signal.SIGKILL)
    (rc0, _, err0), _ = finish(first)
    assert rc0 == 2
    last = err0.strip().splitlines()[-1]
    assert last.startswith("jaxgrid sweep: error: process 0 of 2"), err0
    assert "rerun the same command on every process" in last
    assert "Check failure" not in err0 and "***" not in err0
    assert not (out / "result.nc").exists()
    kept = {p.name: p.stat().st_mtime_ns for p in (out / "chunks").glob("chunk-*.npz")}
    assert "chunk-00001.npz" in kept  # the killed process's
    port = free_port()
    again = [start(cli(*args, *joined(port, i)), 1, **UNWATCHED) for i in range(2)]
    for rc, _, err in finish(again):
        assert rc == 0, err
    for name, mtime in kept.items():  # finished before the kill: recorded, not redone
        assert (out / "chunks" / name).stat().st_mtime_ns == mtime, name
    assert_bitwise(io.load(out / "result.nc"), reference)


def test_unreachable_coordinator_is_one_line_within_timeout(tmp_path):
    port = free_port()  # nobody listens there
    (rc, out, err), = finish([start(cli(*SWEEP, "--out", str(tmp_path / "x"),
                                        "--coordinator", f"127.0.0.1:{port}",
                                        "--num-processes", "2", "--process-id", "1",
                                        "--initialization-timeout", "2"), 1)])
    assert rc == 2
    assert err.strip() == (
        f"jaxgrid sweep: error: process 1 of 2 could not reach the coordinator at "
        f"127.0.0.1:{port} within 2 s (initialization_timeout; last error: Connection "
        "refused); start process 0 with the same coordinator address, check the host and "
        "port, or raise the timeout")
    assert not (tmp_path / "x").exists()


def test_missing_peer_is_one_line_within_timeout(tmp_path):
    """Process 0 starts the coordinator, the other process never comes: JAX aborts it
    after the initialization timeout, and the watcher says so in one line."""
    port = free_port()
    (rc, out, err), = finish([start(cli(*SWEEP, "--out", str(tmp_path / "x"),
                                        "--coordinator", f"127.0.0.1:{port}",
                                        "--num-processes", "2", "--process-id", "0",
                                        "--initialization-timeout", "2"), 1)])
    assert rc == 2
    assert err.strip().splitlines() == [
        "jaxgrid sweep: error: process 0 of 2: not every process joined the run within 2 s "
        "(--initialization-timeout): start every process with the same --coordinator and "
        "--num-processes"], err


@pytest.mark.parametrize("argv, message", [
    (["--coordinator", "127.0.0.1:1234"], "missing: --num-processes, --process-id"),
    (["--coordinator", "nohost", "--num-processes", "2", "--process-id", "0"],
     "--coordinator must look like HOST:PORT"),
    (["--coordinator", "h:70000", "--num-processes", "2", "--process-id", "0"],
     "port in 1..65535"),
    (["--coordinator", "h:1", "--num-processes", "2", "--process-id", "2"],
     "--process-id must be in 0..1 (--num-processes 2), got 2"),
    (["--coordinator", "h:1", "--num-processes", "0", "--process-id", "0"],
     "--num-processes must be a positive integer, got 0"),
    (["--distributed", "--shard", "0/2"], "--shard 0/2 cannot be combined"),
    (["--distributed", "--heartbeat-timeout", "0"], "--heartbeat-timeout must be a positive"),
])
def test_bad_flags_fail_before_starting(tmp_path, capsys, argv, message):
    assert main([*SWEEP, "--out", str(tmp_path / "x"), *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("jaxgrid sweep: error: ") and message in err, err
    assert not (tmp_path / "x").exists()


def test_initialize_checks_arguments_and_timing():
    with pytest.raises(ValueError, match="missing: num_processes, process_id"):
        distributed.initialize("127.0.0.1:1234")
    with pytest.raises(ValueError, match=r"process_id must be in \[0, 2\).*got 2"):
        distributed.initialize("127.0.0.1:1234", 2, 2)
    with pytest.raises(ValueError, match="HOST:PORT"):
        distributed.initialize("127.0.0.1", 2, 0)
    with pytest.raises(ValueError, match="initialization_timeout must be a positive"):
        distributed.initialize("127.0.0.1:1234", 2, 0, initialization_timeout=0)
    jaxgrid.devices()  # JAX's backend is running in this process: too late to join
    with pytest.raises(RuntimeError, match="before any JAX computation"):
        distributed.initialize("127.0.0.1:1234", 2, 1)
    assert not distributed.is_initialized()
    assert distributed.share(600, 64) == (0, 600, 640)  # one process: all of it
    assert distributed.allgather(np.arange(3)).tolist() == [[0, 1, 2]]
    with pytest.raises(KeyError):
        distributed.agree(KeyError("x"), "testing")
