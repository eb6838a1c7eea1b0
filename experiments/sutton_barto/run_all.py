"""Run the book's figures and write ``curves.csv``, one PNG per figure and ``timings.json``.

    python experiments/sutton_barto/run_all.py [--figures 4.3,6.3,...] [--quick]
        [--runs-scale F] [--out DIR]

Every figure runs at the book's run counts (times ``--runs-scale``) unless ``--quick``;
``DIR/curves.csv`` is the long table of ``docs/experiments/sutton-barto.md`` (figure,
measure, series, x, mean, lo, hi, n_runs), ``DIR/figure_<id>.png`` the figures,
``DIR/timings.json`` per figure the wall and compilation time, runs and steps, and
``DIR/verdicts.json`` the computed verdicts. XLA's compiled programs are kept in
jaxgrid's compilation cache (``jaxgrid.enable_compilation_cache``), so a second run skips
most compilation; ``--no-cache`` compiles everything.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import _book as B  # noqa: E402

import jaxgrid  # noqa: E402
from jaxgrid import host  # noqa: E402

#: The chapters' scripts, each registering its figures when imported.
CHAPTERS = ("chapter02", "chapter04", "chapter05", "chapter06", "chapter07", "chapter08",
            "chapter12", "chapter13")


def load() -> dict[str, B.Spec]:
    for name in CHAPTERS:
        importlib.import_module(name)
    return B.REGISTRY


def parse(argv: list[str] | None, known: dict[str, B.Spec]) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--figures", default="all",
                   help=f"comma-separated figure ids (default: all: {', '.join(known)})")
    p.add_argument("--quick", action="store_true", help="a small run of each figure")
    p.add_argument("--runs-scale", type=float, default=1.0,
                   help="multiply the book's run counts by this (default 1)")
    p.add_argument("--out", type=Path, default=Path("runs/sutton_barto"),
                   help="output folder (default runs/sutton_barto)")
    p.add_argument("--no-cache", action="store_true", help="do not use the compilation cache")
    args = p.parse_args(argv)
    if not args.runs_scale > 0:
        p.error(f"--runs-scale must be positive, got {args.runs_scale}")
    ids = list(known) if args.figures == "all" else [f.strip() for f in args.figures.split(",")]
    unknown = [f for f in ids if f not in known]
    if unknown:
        p.error(f"--figures: unknown figure(s) {', '.join(unknown)}; known: {', '.join(known)}")
    args.ids = ids
    return args


def main(argv: list[str] | None = None) -> dict:
    known = load()
    args = parse(argv, known)
    if not args.no_cache:
        jaxgrid.enable_compilation_cache()
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    size = B.Size(scale=args.runs_scale, quick=args.quick)
    t0 = time.perf_counter()
    figures, timings, verdicts = [], [], []
    for fid in args.ids:
        fig, timing = B.run(known[fid], size, out)
        figures.append(fig.curves)
        timings.append(timing)
        verdicts += [{"figure": fid, **v} for v in fig.verdicts]
        # written after every figure: an interrupted run keeps what it finished
        B.write_curves(out / "curves.csv", figures)
        B.write_timings(out / "timings.json", timings, _meta(args, time.perf_counter() - t0))
        (out / "verdicts.json").write_text(json.dumps(verdicts, indent=2, default=str) + "\n")
    total = time.perf_counter() - t0
    n_ok = sum(v["supported"] for v in verdicts)
    print(f"\n{len(args.ids)} figures in {total:.1f} s; {n_ok} of {len(verdicts)} verdicts "
          f"SUPPORTED; outputs in {out}")
    return {"timings": timings, "verdicts": verdicts, "wall_s": total}


def _meta(args: argparse.Namespace, wall: float) -> dict:
    cpu = host.cpu_info()
    return {"quick": args.quick, "runs_scale": args.runs_scale, "wall_s": round(wall, 3),
            "cpu": cpu.model, "isa": list(cpu.isa),
            "jaxgrid": jaxgrid.__version__, "cache": not args.no_cache}


if __name__ == "__main__":
    main()
