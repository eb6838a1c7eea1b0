"""One sweep across processes and hosts, on :mod:`jax.distributed`.

Call :func:`initialize` once per process, before any JAX computation; then
:func:`jaxgrid.train` and :func:`jaxgrid.sweep.run_sweep` run the same code on every
process and split the work between them::

    import jaxgrid
    jaxgrid.distributed.initialize()                 # SLURM, Open MPI, ...: detected
    # or jaxgrid.distributed.initialize("10.0.0.1:8476", num_processes=4, process_id=i)
    result = jaxgrid.train("simple", n_seeds=100_000)   # the full result, on every process

How the work is split (the random stream of a lane depends only on its seed and setting,
so every split gives the numbers of one process, bitwise):

* ``train``: the lanes (every seed of every setting, in the order of
  :class:`jaxgrid.training.Plan`) are cut into one contiguous share per process, aligned
  to blocks of lanes; each process trains its share on its own local devices (``devices=``
  counts local devices) and the shares are then gathered, so that **every process returns
  the full result**. Each process holds the full result plus its own share in memory.
* ``run_sweep``: process 0 prepares the folder and finds the chunks still to do, the
  processes take them in turn (chunk ``todo[k]`` goes to process ``k % N``) and write
  them, and process 0 alone writes the manifest and merges; **process 0 returns the
  result, the other processes** ``None``.

Before JAX's backend starts, :func:`initialize` sets what XLA:CPU needs for collectives
across processes (the Gloo implementation, ``jax_cpu_collectives_implementation``) and,
if asked, the local device count; without it each process keeps the device count that
importing jaxgrid chose (``JAXGRID_CPU_DEVICES``, default one device per core, see
:mod:`jaxgrid.host`). Start one process per host, or split a host's cores between its
processes with ``JAXGRID_CPU_DEVICES`` or ``local_device_count``.

Failures: a process that cannot reach the coordinator raises
:class:`CoordinatorUnreachableError` after ``initialization_timeout`` seconds. JAX itself
aborts the process (it cannot be caught in Python) when a peer does not register within
``initialization_timeout`` or stops sending heartbeats for ``heartbeat_timeout``; the
``jaxgrid`` command turns that abort into a one-line message (see :mod:`jaxgrid.cli`).
An exception raised in one process while training (bad disk, non-finite values) is
raised on every process at the next point where they meet (:func:`agree`).
"""

from __future__ import annotations

import ipaddress
import socket
import time
from typing import Any, NamedTuple

import numpy as np

from jaxgrid.validation import check_int

__all__ = ["CoordinatorUnreachableError", "DistributedError", "ProcessInfo", "agree",
           "allgather", "broadcast", "initialize", "is_initialized", "process_count",
           "process_index"]

#: Defaults of :func:`initialize`'s timeouts, in seconds (JAX's are 300 and 100).
INITIALIZATION_TIMEOUT = 120
HEARTBEAT_TIMEOUT = 60
#: Bytes of an error message carried to the other processes by :func:`agree`.
_MESSAGE_BYTES = 1024
#: Bytes one collective of :func:`gather_rows` brings to each process (its pieces are
#: this divided by the process count), which bounds the memory a gather holds besides
#: its result.
GATHER_BYTES = 256 * 2**20


class DistributedError(RuntimeError):
    """A multi-process run failed, on this process or on another one."""


class CoordinatorUnreachableError(DistributedError, ConnectionError):
    """The coordinator did not accept connections within the initialization timeout."""


class ProcessInfo(NamedTuple):
    """Where this process stands in a run: its index, the process count, its devices."""

    process_id: int
    num_processes: int
    local_devices: int
    global_devices: int


def parse_address(address: Any) -> tuple[str, int]:
    """``"HOST:PORT"`` (``"[::1]:PORT"`` for IPv6) as ``(host, port)``, or ``ValueError``."""
    if not isinstance(address, str) or ":" not in address:
        raise ValueError(f"coordinator_address must look like HOST:PORT (e.g. "
                         f"'10.0.0.1:8476'), got {address!r}")
    host, _, port_text = address.rpartition(":")
    host = host[1:-1] if host.startswith("[") and host.endswith("]") else host
    try:
        port = int(port_text)
    except ValueError:
        port = -1
    if not host or not 1 <= port <= 65535:
        raise ValueError(f"coordinator_address must look like HOST:PORT with a port in "
                         f"1..65535, got {address!r}")
    return host, port


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _backend_started() -> bool:
    try:
        from jax._src import xla_bridge
    except ImportError:  # pragma: no cover - JAX moved it; JAX's own check remains
        return False
    check = getattr(xla_bridge, "backends_are_initialized", None)
    return bool(check()) if check is not None else False


def is_initialized() -> bool:
    """Whether ``jax.distributed`` is initialized in this process."""
    from jax._src import distributed

    return distributed.global_state.client is not None


def devices() -> list:
    """The local JAX devices the seed axis is sharded over by default (``jaxgrid.devices``)."""
    import jax

    return jax.local_devices()


def process_count() -> int:
    """Processes in the run (1 without :func:`initialize`); starts JAX's backend."""
    import jax

    return jax.process_count()


def process_index() -> int:
    """This process's index in the run (0 without :func:`initialize`)."""
    import jax

    return jax.process_index()


def _info() -> ProcessInfo:
    import jax

    return ProcessInfo(jax.process_index(), jax.process_count(), jax.local_device_count(),
                       jax.device_count())


def _wait_for_coordinator(host: str, port: int, timeout: float, who: str) -> None:
    """Connect to ``host:port`` until it accepts or ``timeout`` seconds have passed."""
    deadline = time.monotonic() + timeout
    reason = "no answer"
    while True:
        left = deadline - time.monotonic()
        try:
            with socket.create_connection((host, port), timeout=max(0.1, min(2.0, left))):
                return
        except OSError as err:
            reason = err.strerror or str(err) or type(err).__name__
        if time.monotonic() >= deadline:
            raise CoordinatorUnreachableError(
                f"{who} could not reach the coordinator at {host}:{port} within "
                f"{timeout:g} s (initialization_timeout; last error: {reason}); start "
                "process 0 with the same coordinator address, check the host and port, "
                "or raise the timeout")
        time.sleep(min(0.25, max(0.0, deadline - time.monotonic())))


def initialize(
    coordinator_address: str | None = None,
    num_processes: int | None = None,
    process_id: int | None = None,
    *,
    local_device_count: int | None = None,
    coordinator_bind_address: str | None = None,
    initialization_timeout: int = INITIALIZATION_TIMEOUT,
    heartbeat_timeout: int = HEARTBEAT_TIMEOUT,
    cluster_detection_method: str | None = None,
) -> ProcessInfo:
    """Join this process to a multi-process run; call it before any JAX computation.

    With no address, ``jax.distributed`` detects the cluster (SLURM, Open MPI,
    Kubernetes, ...; ``cluster_detection_method`` picks one). Otherwise give all three of
    ``coordinator_address`` (``"HOST:PORT"`` of process 0, where it starts the
    coordinator), ``num_processes`` and ``process_id`` (``0 .. num_processes - 1``); every
    process gets the same address and count.

    Args:
      local_device_count: CPU devices of this process (``jax_num_cpu_devices``); default:
        what importing jaxgrid chose (``JAXGRID_CPU_DEVICES`` or one per core).
      coordinator_bind_address: where process 0's coordinator listens. Default: the
        coordinator address itself when it is a loopback address (such a coordinator is
        unreachable from other hosts anyway, so nothing else should see the port),
        otherwise every interface on its port (JAX's default).
      initialization_timeout: seconds within which the coordinator must accept
        connections (else :class:`CoordinatorUnreachableError`) and, after that, within
        which every process must register (else JAX aborts the process).
      heartbeat_timeout: seconds after which a silent process counts as dead and JAX
        aborts the others; also how long a finishing process waits for the others at
        exit (JAX's shutdown barrier).

    A second call in a process that is already initialized changes nothing and returns
    the current :class:`ProcessInfo`. Raises ``RuntimeError`` if JAX's backend has
    started already (a computation ran before this call), ``ValueError`` / ``TypeError``
    for bad arguments.
    """
    if is_initialized():
        return _info()
    initialization_timeout = check_int("initialization_timeout", initialization_timeout,
                                       minimum=1)
    heartbeat_timeout = check_int("heartbeat_timeout", heartbeat_timeout, minimum=1)
    if local_device_count is not None:
        local_device_count = check_int("local_device_count", local_device_count, minimum=1)
    kwargs = _coordinator_kwargs(coordinator_address, num_processes, process_id,
                                 coordinator_bind_address)
    explicit = "coordinator_address" in kwargs
    if cluster_detection_method is not None:
        kwargs["cluster_detection_method"] = cluster_detection_method
    if _backend_started():
        raise RuntimeError("jaxgrid.distributed.initialize must run before any JAX "
                           "computation in the process (JAX's backend has started already)")
    _configure_cpu(local_device_count)
    if explicit and kwargs["process_id"] != 0:
        _wait_for_coordinator(*parse_address(coordinator_address), initialization_timeout,
                              f"process {kwargs['process_id']} of {kwargs['num_processes']}")
    import jax

    try:
        jax.distributed.initialize(initialization_timeout=initialization_timeout,
                                   heartbeat_timeout_seconds=heartbeat_timeout,
                                   shutdown_timeout_seconds=heartbeat_timeout, **kwargs)
    except ValueError as err:
        if explicit:
            raise
        raise ValueError(f"no cluster detected to run across processes ({err}); give "
                         "the coordinator's address, the process count and this process's "
                         "id (coordinator_address, num_processes, process_id; on the "
                         "command line --coordinator, --num-processes, --process-id)"
                         ) from None
    return _info()



def _coordinator_kwargs(coordinator_address: str | None, num_processes: int | None,
                        process_id: int | None,
                        coordinator_bind_address: str | None) -> dict[str, Any]:
    """``jax.distributed.initialize``'s coordinator arguments, validated: all three of
    address, count and id, or none (cluster detection); the bind address defaults to a
    loopback coordinator's own address (see :func:`initialize`)."""
    given = {"coordinator_address": coordinator_address, "num_processes": num_processes,
             "process_id": process_id}
    explicit = {k for k, v in given.items() if v is not None}
    if explicit and len(explicit) != 3:
        missing = ", ".join(k for k in given if k not in explicit)
        raise ValueError(f"give all of coordinator_address, num_processes and process_id, "
                         f"or none of them (cluster detection); missing: {missing}")
    kwargs: dict[str, Any] = {}
    if explicit:
        host, _ = parse_address(coordinator_address)
        num_processes = check_int("num_processes", num_processes, minimum=1)
        process_id = check_int("process_id", process_id, minimum=0)
        if process_id >= num_processes:
            raise ValueError(f"process_id must be in [0, {num_processes}) (num_processes="
                             f"{num_processes}), got {process_id}")
        if coordinator_bind_address is None and _is_loopback(host):
            coordinator_bind_address = coordinator_address
        kwargs.update(coordinator_address=coordinator_address, num_processes=num_processes,
                      process_id=process_id)
    if coordinator_bind_address is not None:
        parse_address(coordinator_bind_address)
        kwargs["coordinator_bind_address"] = coordinator_bind_address
    return kwargs

def _configure_cpu(local_device_count: int | None) -> None:
    """XLA:CPU settings for collectives across processes, set before the backend starts."""
    import jax

    if jax.config.jax_cpu_collectives_implementation in (None, "", "none"):
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
    if local_device_count is not None:
        jax.config.update("jax_num_cpu_devices", local_device_count)


# --------------------------------------------------------------------- between processes
def _process_mesh() -> tuple[Any, Any]:
    """A mesh of one device per process (its lowest-numbered), and this process's one."""
    import jax

    first: dict[int, Any] = {}
    for d in jax.devices():
        if d.process_index not in first or d.id < first[d.process_index].id:
            first[d.process_index] = d
    devices = [first[p] for p in range(jax.process_count())]
    return jax.sharding.Mesh(np.asarray(devices), ("processes",)), first[jax.process_index()]


def _identity(x: Any) -> Any:
    return x


def allgather(x: np.ndarray) -> np.ndarray:
    """``[num_processes, *x.shape]``: every process's ``x`` (same shape and dtype on all),
    stacked in process order, on every process. One copy per process, whatever its
    device count."""
    import jax
    from jax.sharding import NamedSharding
    from jax.sharding import PartitionSpec as P

    x = np.ascontiguousarray(x)
    n = jax.process_count()
    if n == 1:
        return x[None]
    mesh, mine = _process_mesh()
    local = jax.device_put(x[None], mine)
    arr = jax.make_array_from_single_device_arrays(
        (n, *x.shape), NamedSharding(mesh, P("processes")), [local])
    try:
        out = jax.jit(_identity, out_shardings=NamedSharding(mesh, P()))(arr)
        return np.asarray(out.addressable_data(0))
    except Exception as err:  # noqa: BLE001 - XLA's runtime errors have no public type
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise DistributedError(
            f"process {jax.process_index()} of {n} lost contact with the other processes "
            f"({first}); another process probably stopped: see its output") from err


def broadcast(x: np.ndarray) -> np.ndarray:
    """Process 0's ``x`` on every process (``x`` of the same shape and dtype on all)."""
    return allgather(x)[0]


def agree(error: BaseException | None, what: str) -> None:
    """A meeting point of every process: raise if any of them failed at ``what``.

    Each process passes the exception it caught (or ``None``). The process that failed
    re-raises its own exception; the others raise :class:`DistributedError` naming the
    first process that failed and its message. With one process, re-raises ``error``.
    """
    if process_count() == 1:
        if error is not None:
            raise error
        return
    text = b"" if error is None else f"{type(error).__name__}: {error}".encode()[
        :_MESSAGE_BYTES]
    mine = np.zeros(_MESSAGE_BYTES + 1, np.uint8)
    mine[0] = 0 if error is None else 1
    mine[1:1 + len(text)] = np.frombuffer(text, np.uint8)
    try:
        everyone = allgather(mine)
    except DistributedError:
        if error is not None:
            raise error from None
        raise
    if error is not None:
        raise error
    failed = np.flatnonzero(everyone[:, 0])
    if failed.size:
        p = int(failed[0])
        message = everyone[p, 1:].tobytes().rstrip(b"\0").decode(errors="replace")
        raise DistributedError(f"process {p} of {len(everyone)} failed while {what}: "
                               f"{message}")


def gather_rows(part: np.ndarray, out: np.ndarray) -> None:
    """Fill ``out`` (``[n, ...]``) with every process's ``part`` (``[per, ...]``, the same
    shape and dtype on all) in process order: rows ``p * per ..`` are process ``p``'s,
    up to row ``n``. Gathered in equal pieces (one compilation), each collective bringing
    at most about :data:`GATHER_BYTES` to each process."""
    per, n, procs = part.shape[0], out.shape[0], process_count()
    row_bytes = max(1, part[:1].nbytes)
    rows = max(1, min(per, GATHER_BYTES // procs // row_bytes))
    piece = np.zeros((rows, *part.shape[1:]), part.dtype)
    for r0 in range(0, per, rows):
        m = min(rows, per - r0)
        piece[:m] = part[r0:r0 + m]
        got = allgather(piece)
        for p in range(procs):
            lo = p * per + r0
            hi = min(lo + m, n)
            if hi > lo:
                out[lo:hi] = got[p, :hi - lo]


def max_local_devices() -> int:
    """The largest local device count of any process of the run (no communication)."""
    import jax

    counts: dict[int, int] = {}
    for d in jax.devices():
        counts[d.process_index] = counts.get(d.process_index, 0) + 1
    return max(counts.values())


def share(n_items: int, unit: int) -> tuple[int, int, int]:
    """``(lo, hi, per)``: this process's contiguous share ``lo .. hi`` of ``n_items``
    items, shares of ``per`` items (a multiple of ``unit``) in process order. Every
    process must pass the same ``unit``, so that all agree on ``per``."""
    n, p = process_count(), process_index()
    per = -(-n_items // n)
    per = -(-per // unit) * unit
    lo = min(p * per, n_items)
    return lo, min(lo + per, n_items), per
