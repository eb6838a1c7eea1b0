"""How the ``jaxgrid`` command runs a process of a multi-process sweep: under a watcher.

JAX's distributed runtime ends a process with ``abort()`` and pages of C++ log when the
run cannot go on: when not every process joins within the initialization timeout, or
when a peer stops sending heartbeats (it died, was killed, hangs). Python cannot catch
that. So ``jaxgrid sweep --distributed`` (or ``--coordinator ...``) runs the sweep in a
child process with the same arguments and watches it: the child's standard output and
its standard error pass through unchanged (progress bars included) until the runtime's
fatal log record starts; that record is kept back, and when the child aborts the watcher
prints one line saying what happened and what to do, and exits with status 2.

The child runs with ``TF_CPP_MIN_LOG_LEVEL=3`` unless it is set (XLA's informational,
warning and error records; the fatal record always comes). It dies with the watcher
(``PR_SET_PDEATHSIG`` on Linux), and a ``SIGTERM`` to the watcher (a scheduler cancelling
the job) is passed on to it; ``Ctrl-C`` reaches both as it reaches every process of the
terminal's foreground group.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
from typing import Any

#: Set in the child's environment: the child runs the sweep itself.
CHILD_ENV = "JAXGRID_DISTRIBUTED_CHILD"
#: The start of an absl/glog fatal record, e.g. ``F1215 08:06:46.920117   15155 client.h:80] ``.
_FATAL = re.compile(rb"(?m)^F\d{4} \d\d:\d\d:\d\d\.\d+ +\d+ [^\]\s]+:\d+\] ")


def is_child() -> bool:
    return os.environ.get(CHILD_ENV) == "1"


def _death_signal() -> Any:
    """A function for the child to call between fork and exec so that it gets SIGKILL
    when the watcher dies (Linux's ``prctl(PR_SET_PDEATHSIG)``); ``None`` elsewhere. The
    C function is looked up here, in the parent: the child only calls it."""
    try:
        import ctypes

        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    return lambda: prctl(1, int(signal.SIGKILL))  # 1 = PR_SET_PDEATHSIG


def reason(fatal: str, timeouts: dict[str, Any]) -> str:
    """What a fatal record of JAX's distributed runtime means, in one sentence."""
    text = " ".join(fatal.split())
    if "heartbeat" in text.lower():
        return (f"another process stopped (no heartbeat for {timeouts['heartbeat']} s, "
                "--heartbeat-timeout: it died, was killed or hangs; see its output); "
                "finished chunks are kept: rerun the same command on every process")
    if "register" in text.lower():
        return (f"not every process joined the run within {timeouts['initialization']} s "
                "(--initialization-timeout): start every process with the same "
                "--coordinator and --num-processes")
    match = re.search(r"absl::Status: (.*?)(?: \*\*\* Check failure|$)", text)
    detail = match.group(1) if match else text[:300]
    return f"JAX's distributed runtime stopped the process ({detail})"


def _forward(data: bytes, out: Any) -> None:
    out.write(data)
    out.flush()


def supervise(argv: list[str], who: str, timeouts: dict[str, Any]) -> int:
    """Run ``python -m jaxgrid.cli *argv`` as a watched child (see the module docstring);
    returns the exit status. ``who`` names the process in the message (``"process 1 of
    2"``)."""
    env = {**os.environ, CHILD_ENV: "1"}
    env.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")
    child = subprocess.Popen([sys.executable, "-m", "jaxgrid.cli", *argv], env=env,
                             stderr=subprocess.PIPE, preexec_fn=_death_signal())
    previous = signal.signal(signal.SIGTERM, lambda *_: child.send_signal(signal.SIGTERM))
    old_int = signal.signal(signal.SIGINT, signal.SIG_IGN)  # the child handles Ctrl-C
    held, fatal, err = b"", b"", sys.stderr.buffer
    try:
        while chunk := os.read(child.stderr.fileno(), 65536):
            if fatal:
                fatal += chunk
                continue
            held += chunk
            match = _FATAL.search(held)
            if match:
                _forward(held[:match.start()], err)
                fatal, held = held[match.start():], b""
                continue
            cut = max(held.rfind(b"\n"), held.rfind(b"\r")) + 1  # whole lines, bar frames
            _forward(held[:cut], err)
            held = held[cut:]
        _forward(held, err)
        status = child.wait()
    finally:
        signal.signal(signal.SIGTERM, previous)
        signal.signal(signal.SIGINT, old_int)
    if status >= 0 and not fatal:
        return status
    if fatal:
        print(f"jaxgrid sweep: error: {who}: {reason(fatal.decode(errors='replace'), timeouts)}",
              file=sys.stderr)
        return 2
    return 128 - status  # killed by a signal: the shell's convention
