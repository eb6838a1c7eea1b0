"""The ``jaxgrid`` command: the parser of its subcommands (one module each) and the dispatch.

Errors print one line and exit with status 2. The modules a subcommand needs beyond its
flags (the sweep runner, the result files, the reports, the adaptive machinery) are
imported when it runs, so ``--help`` and the other subcommands do not load them.
"""

from __future__ import annotations

import argparse
import sys
import warnings

import jaxgrid
from jaxgrid import distributed
from jaxgrid.cli import merge, plan_seeds, predict, processes, report, studies, sweep
from jaxgrid.cli.common import (
    RAW,
    CLIError,
    Parser,
    did_you_mean,
    join_negative_values,
    option_strings,
    subparsers,
    value_flags,
)
from jaxgrid.cli.imports import early, import_modules

MAIN_EXAMPLES = """\
examples:
  jaxgrid sweep --env stochastic --p-success 1.0,0.8,0.5 --seeds 4096 --chunk-seeds 256 \\
      --episodes 500 --out runs/stoch
  jaxgrid report runs/stoch
  jaxgrid merge runs/stoch

Run `jaxgrid COMMAND --help` for the options of each command.
"""

#: The errors a command reports in one line (anything else is a bug: a traceback).
USER_ERRORS = (CLIError, ValueError, TypeError, OSError, ImportError, FloatingPointError,
               KeyError, MemoryError, distributed.DistributedError)


def build_parser(algo: str | None = None) -> argparse.ArgumentParser:
    """The parser; with ``algo`` (the command line's ``--algo``), ``sweep --help`` shows that
    learner's hyperparameters in a group of their own."""
    parser = Parser(
        prog="jaxgrid", formatter_class=RAW, epilog=MAIN_EXAMPLES,
        description="Batch-train tabular RL agents (thousands of seeds x every setting) and "
                    "report the statistics.",
    )
    parser.add_argument("--version", action="version", version=f"jaxgrid {jaxgrid.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    sweep.add_parser(sub, algo)
    predict.add_parser(sub)
    studies.add_bandit_parser(sub)
    studies.add_plan_parser(sub)
    report.add_parser(sub)
    merge.add_parser(sub)
    plan_seeds.add_parser(sub)
    return parser


def _dispatch(args: argparse.Namespace, extra: list[str]) -> int:
    if args.command == "sweep":
        return sweep.run(args, extra)
    if args.command == "predict":
        return predict.run(args, extra)
    if args.command == "bandit":
        return studies.run_bandit(args)
    if args.command == "plan":
        return studies.run_plan(args)
    if args.command == "merge":
        return merge.run(args)
    if args.command == "plan-seeds":
        return plan_seeds.run(args)
    return report.run(args)


def _run(args: argparse.Namespace, extra: list[str]) -> int:
    """Run the command, its warnings and user errors as one line each on stderr."""
    old_show = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        print(f"jaxgrid: warning: {message}", file=sys.stderr)

    warnings.showwarning = show
    try:
        return _dispatch(args, extra)
    except KeyboardInterrupt:
        print("jaxgrid: interrupted; rerun the same command to resume", file=sys.stderr)
        if distributed.is_initialized():
            processes.leave_run(130)
        return 130
    except USER_ERRORS as err:
        message = " ".join(str(err).split()) or type(err).__name__
        if args.command == "sweep" and distributed.is_initialized():
            message += "; finished chunks are kept: rerun the same command on every process"
        print(f"jaxgrid {args.command}: error: {message}", file=sys.stderr)
        if distributed.is_initialized():
            processes.leave_run(2)
        return 2
    finally:
        warnings.showwarning = old_show


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``jaxgrid`` command (``argv``: its arguments, default
    ``sys.argv[1:]``); returns the exit status.

    The ``--import`` modules are imported first, so that the learners they register have
    their flags; a flag that takes a value reads one starting with a minus too
    (``--bounds -1,1``, see :func:`~jaxgrid.cli.common.join_negative_values`).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        import_modules(argv)
    except CLIError as err:
        print(f"jaxgrid: error: {err}", file=sys.stderr)
        return 2
    parser = build_parser(early(argv).algo)
    args, extra = parser.parse_known_args(join_negative_values(argv, value_flags(parser)))
    if args.command is None:
        parser.print_help()
        return 2
    if extra and args.command not in ("sweep", "predict"):
        known = option_strings(subparsers(parser)[args.command])
        hint = did_you_mean(extra[0], known) if extra[0].startswith("--") else ""
        parser.error(f"unrecognized arguments: {' '.join(extra)}{hint}")
    if args.command == "sweep":
        status = processes.supervise(args, argv)  # a run across processes: a watched child
        if status is not None:
            return status
        jaxgrid.enable_compilation_cache()  # JAXGRID_CACHE_DIR=0 turns it off
    if args.command == "predict":
        jaxgrid.enable_compilation_cache()
    return _run(args, extra)
