"""``jaxgrid merge``: the finished chunks of a sweep folder into its result file."""

from __future__ import annotations

import argparse
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from jaxgrid.cli.common import RAW

MERGE_EXAMPLES = """\
examples:
  jaxgrid sweep --config sweep.toml --shard 0/2 &
  jaxgrid sweep --config sweep.toml --shard 1/2 &
  wait; jaxgrid merge runs/stoch

Chunks are read one at a time (each checked against its checksum) and written into
result.nc as they come, so merging needs memory for one chunk whatever the sweep's size.
"""



def add_parser(sub: Any) -> argparse.ArgumentParser:
    """The ``merge`` subcommand."""
    m = sub.add_parser("merge", help="merge finished chunks (e.g. of shards) into result.nc",
                       formatter_class=RAW, epilog=MERGE_EXAMPLES,
                       description="Merge the chunks of DIR into DIR/result.nc once every "
                                   "chunk exists.")
    m.add_argument("dir", metavar="DIR", help="sweep output folder")
    m.add_argument("--no-progress", action="store_true", help="no progress bar")
    return m


def run(args: argparse.Namespace) -> int:
    """``jaxgrid merge DIR``: :func:`~jaxgrid.sweep.merge`."""
    from jaxgrid import sweep

    if sweep.is_prediction_sweep(args.dir):
        sweep.merge_prediction(args.dir)
        print(f"wrote {Path(args.dir) / sweep.PREDICTION_RESULT}")
        return 0
    result = sweep.merge(args.dir, lazy=True, progress=not args.no_progress)
    name = sweep.SUMMARY if isinstance(result, Mapping) else sweep.RESULT
    print(f"wrote {Path(args.dir) / name}")
    return 0
