"""``jaxgrid sweep`` across processes and hosts (:mod:`jaxgrid.distributed`): its flags,
their checks, joining the run, and the watched child each process runs in
(:mod:`jaxgrid.launch`)."""

from __future__ import annotations

import argparse
import os
import sys
from typing import NoReturn

from jaxgrid import distributed, launch
from jaxgrid.cli.common import CLIError


def add_arguments(s: argparse.ArgumentParser) -> None:
    """The flags of ``sweep`` that join a multi-process run."""
    d = s.add_argument_group(
        "across processes and hosts (jax.distributed; every process gets the same command "
        "and the same --out on a shared folder)")
    d.add_argument("--distributed", action="store_true",
                   help="join a multi-process run, detecting the cluster (SLURM, Open MPI, "
                        "...)")
    d.add_argument("--coordinator", metavar="HOST:PORT",
                   help="address of process 0's coordinator (with --num-processes and "
                        "--process-id; a loopback address binds to loopback only)")
    d.add_argument("--num-processes", type=int, metavar="N", help="processes in the run")
    d.add_argument("--process-id", type=int, metavar="I",
                   help="this process's index, 0 .. N-1")
    d.add_argument("--initialization-timeout", type=int, metavar="S",
                   default=distributed.INITIALIZATION_TIMEOUT,
                   help="seconds to reach the coordinator and for every process to join "
                        f"(default {distributed.INITIALIZATION_TIMEOUT})")
    d.add_argument("--heartbeat-timeout", type=int, metavar="S",
                   default=distributed.HEARTBEAT_TIMEOUT,
                   help="seconds after which a silent process counts as dead and the run "
                        f"stops (default {distributed.HEARTBEAT_TIMEOUT})")


def joins_run(args: argparse.Namespace) -> bool:
    """Whether ``sweep``'s flags ask to join a multi-process run."""
    return bool(args.distributed or args.coordinator is not None
                or args.num_processes is not None or args.process_id is not None)


def check_flags(args: argparse.Namespace) -> None:
    """Check the multi-process flags of ``sweep`` (before any process is started)."""
    explicit = {"--coordinator": args.coordinator, "--num-processes": args.num_processes,
                "--process-id": args.process_id}
    given = [k for k, v in explicit.items() if v is not None]
    if given and len(given) != 3:
        missing = ", ".join(k for k in explicit if k not in given)
        raise CLIError(f"give all of --coordinator, --num-processes and --process-id, or "
                       f"--distributed alone (cluster detection); missing: {missing}")
    if args.shard is not None:
        raise CLIError(f"--shard {args.shard} cannot be combined with a run across processes,"
                       " which split the chunks between them; drop --shard")
    if given:
        try:
            distributed.parse_address(args.coordinator)
        except ValueError:
            raise CLIError("--coordinator must look like HOST:PORT with a port in 1..65535 "
                           f"(e.g. 10.0.0.1:8476), got {args.coordinator!r}") from None
        n, i = args.num_processes, args.process_id
        if n < 1:
            raise CLIError(f"--num-processes must be a positive integer, got {n}")
        if not 0 <= i < n:
            raise CLIError(f"--process-id must be in 0..{n - 1} (--num-processes {n}), "
                           f"got {i}")
    for flag, value in (("--initialization-timeout", args.initialization_timeout),
                        ("--heartbeat-timeout", args.heartbeat_timeout)):
        if value < 1:
            raise CLIError(f"{flag} must be a positive number of seconds, got {value}")


def join(args: argparse.Namespace) -> distributed.ProcessInfo | None:
    """Join the multi-process run the flags ask for (before anything starts JAX)."""
    if not joins_run(args):
        return None
    return distributed.initialize(
        args.coordinator, args.num_processes, args.process_id,
        initialization_timeout=args.initialization_timeout,
        heartbeat_timeout=args.heartbeat_timeout)


def supervise(args: argparse.Namespace, argv: list[str]) -> int | None:
    """For a run across processes: check the flags and, unless this is already the watched
    child, run the same command line as one (:func:`jaxgrid.launch.supervise`) and return
    its exit status; ``None``: go on in this process."""
    if not joins_run(args):
        return None
    try:
        check_flags(args)
    except CLIError as err:
        print(f"jaxgrid sweep: error: {err}", file=sys.stderr)
        return 2
    if launch.is_child():
        return None
    who = ("this process" if args.process_id is None
           else f"process {args.process_id} of {args.num_processes}")
    return launch.supervise(argv, who, {"initialization": args.initialization_timeout,
                                        "heartbeat": args.heartbeat_timeout})


def leave_run(status: int) -> NoReturn:
    """Exit a failed multi-process run now: JAX's exit handler would wait for the other
    processes at its shutdown barrier and then abort this one with pages of log."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)
