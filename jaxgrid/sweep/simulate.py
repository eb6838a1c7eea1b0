"""Print the miscoverage of the adaptive ``until_halfwidth`` rule beside that of the
naive peeked t-interval, by simulation through the real decision code (no training)::

    python -m jaxgrid.sweep.simulate
    python -m jaxgrid.sweep.simulate --runs 5000 --halfwidth 0.05 --max-seeds 1000

See :func:`jaxgrid.sweep.coverage.simulate_coverage`.
"""

from __future__ import annotations

import argparse
import sys

from jaxgrid.sweep.coverage import simulate_coverage


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m jaxgrid.sweep.simulate",
                                description=__doc__.split("::")[0].strip())
    p.add_argument("--runs", type=int, default=1000, help="simulated runs (default 1000)")
    p.add_argument("--halfwidth", type=float, default=0.1, help="target H (default 0.1)")
    p.add_argument("--confidence", type=float, default=0.9, help="1 - alpha (default 0.9)")
    p.add_argument("--round-seeds", type=int, default=20, help="seeds per round (default 20)")
    p.add_argument("--max-seeds", type=int, default=400, help="budget (default 400)")
    p.add_argument("--seed", type=int, default=21, help="random seed (default 21)")
    a = p.parse_args(argv)
    print("synthetic per-seed statistics: 0 with probability 0.08, else 0.9 + 0.1 "
          "Beta(2, 2) (true mean 0.874, bounds [0, 1])")
    print(simulate_coverage(halfwidth=a.halfwidth, level=a.confidence,
                            round_seeds=a.round_seeds, max_seeds=a.max_seeds, runs=a.runs,
                            seed=a.seed))
    return 0


if __name__ == "__main__":
    sys.exit(main())
