"""``jaxgrid plan-seeds``: the seeds each setting needs, from a pilot sweep."""

from __future__ import annotations

import argparse
from typing import Any

from jaxgrid.cli import adaptive_flags
from jaxgrid.cli.common import RAW

PLAN_HELP = """\
From a pilot sweep (a folder or result file of `jaxgrid sweep`), the seeds each setting
needs: the fixed-n design (Student-t half-width, or Welch's t-test power to detect a
difference D from the best setting, as in Colas et al. 2018) and the expected seeds of
the adaptive rule (`jaxgrid sweep --until-halfwidth H`, anytime-valid), by resampling.

  jaxgrid plan-seeds runs/pilot --halfwidth 0.02
  jaxgrid plan-seeds runs/pilot --delta 0.05 --power 0.8
"""


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """The ``plan-seeds`` subcommand: the adaptive flags with the simulated rule's defaults."""
    p = sub.add_parser("plan-seeds", help="seeds needed per setting, from a pilot sweep",
                       description=PLAN_HELP, formatter_class=RAW)
    p.add_argument("dir", metavar="DIR", help="pilot sweep folder or result file")
    target = p.add_mutually_exclusive_group(required=True)
    target.add_argument("--halfwidth", type=float, metavar="H",
                        help="target half-width of each setting's interval")
    target.add_argument("--delta", type=float, metavar="D",
                        help="difference from the best setting to detect")
    p.add_argument("--power", type=float, default=0.8, help="power for --delta (default 0.8)")
    adaptive_flags.add(p, "--confidence", metavar=None,
                       help="confidence (1 - the test's level) (default 0.95)")
    adaptive_flags.add(p, "--last", default=100, metavar=None,
                       help="episodes averaged per seed (default 100, at most the episodes)")
    adaptive_flags.add(p, "--bounds")
    adaptive_flags.add(p, "--max-seeds", default=10_000,
                       help="budget of the simulated adaptive rule (default 10000)")
    adaptive_flags.add(p, "--round-seeds", default=10,
                       help="seeds per round of the simulated adaptive rule (default 10)")
    return p


def run(args: argparse.Namespace) -> int:
    """``jaxgrid plan-seeds DIR``: :func:`jaxgrid.cli.adaptive.plan_table` of the pilot."""
    from jaxgrid.cli import adaptive

    return adaptive.cmd_plan(args)
