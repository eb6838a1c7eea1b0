"""Time the book's most used reference code beside jaxgrid's gallery, per figure.

    python experiments/sutton_barto/reference_timings.py --repo PATH \\
        --ours runs/sutton_barto/timings.json [--figures 6.3,...] [--out DIR]

``PATH`` is a checkout of ``ShangtongZhang/reinforcement-learning-an-introduction`` (not
part of jaxgrid). Each figure's function of that code runs in a child process, in a
scratch folder (it saves its PNG to ``../images``), at its own settings or, where those
would take hours, at a fraction of its runs or episodes (the table says which), with the
Python loops as written. Work is counted in *units*: episodes x settings for the sampled
figures (a setting: one method at one step size), one for an exact solve; the ratio is the
reference code's seconds per unit over jaxgrid's at the book's run counts
(``run_all.py``'s ``timings.json``), on the same machine. Writes ``DIR/reference.json``
and prints the comparison as a Markdown table (``DIR/comparison.md``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path


@dataclasses.dataclass(frozen=True)
class Ref:
    """One figure's function in the reference code, and how much of it is timed."""

    path: str  # the chapter's file in the reference repository
    function: str  # its function drawing the figure
    patch: tuple[tuple[str, str], ...]  # source replacements that shorten the run
    units: float  # the work timed, in the figure's units
    settings: str  # what was timed, in words


REFERENCE = {
    "4.1": Ref("chapter04/grid_world.py", "figure_4_1", (), 1, "as written"),
    "4.2": Ref("chapter04/car_rental.py", "figure_4_2", (), 1,
               "as written (constant returns, Poisson cut at 11)"),
    "4.3": Ref("chapter04/gamblers_problem.py", "figure_4_3", (), 1, "as written"),
    # its own run: 10 runs x 1000 episodes x 10 step sizes x 3 methods
    "6.3": Ref("chapter06/cliff_walking.py", "figure_6_6", (("runs = 10", "runs = 1"),), 30_000,
               "1 of its 10 runs (1000 episodes, 10 alphas, 3 methods)"),
    "6.5ex": Ref("chapter06/windy_grid_world.py", "figure_6_3", (), 500,
                 "as written (1 run of 500 episodes)"),
    "6.6ex": Ref("chapter06/cliff_walking.py", "figure_6_4", (("runs = 50", "runs = 5"),),
                 5_000, "5 of its 50 runs (500 episodes, 2 methods)"),
}

CHILD = """
import sys, time, matplotlib
matplotlib.use("Agg")
source = open(sys.argv[1]).read().split("if __name__ == '__main__':")[0]
for old, new in eval(sys.argv[3]):
    assert old in source, old
    source = source.replace(old, new)
namespace = {"__name__": "reference"}
exec(compile(source, sys.argv[1], "exec"), namespace)
t0 = time.perf_counter()
namespace[sys.argv[2]]()
print(time.perf_counter() - t0)
"""


def time_reference(repo: Path, ref: Ref) -> float:
    """Seconds the reference function takes (its imports excluded), in a child process."""
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp) / "run"
        work.mkdir()
        (Path(tmp) / "images").mkdir()
        out = subprocess.run([sys.executable, "-c", CHILD, str(repo / ref.path), ref.function,
                              repr(ref.patch)], cwd=work, capture_output=True, text=True,
                             check=False)
        if out.returncode != 0:
            raise RuntimeError(f"{ref.path}:{ref.function} failed:\n{out.stderr[-2000:]}")
        return float(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--repo", type=Path, required=True, help="the reference code's checkout")
    p.add_argument("--ours", type=Path, required=True, help="run_all.py's timings.json")
    p.add_argument("--figures", default="all")
    p.add_argument("--out", type=Path, default=None, help="default: --ours's folder")
    args = p.parse_args(argv)
    ours = {t["figure"]: t for t in json.loads(args.ours.read_text())["figures"]}
    ids = [f for f in REFERENCE if f in ours] if args.figures == "all" else \
        args.figures.split(",")
    missing = [f for f in ids if f not in REFERENCE or f not in ours]
    if missing:
        p.error(f"--figures: no reference or no jaxgrid timing for {', '.join(missing)}")
    out = args.out or args.ours.parent
    rows = []
    for fid in ids:
        ref, mine = REFERENCE[fid], ours[fid]
        t0 = time.perf_counter()
        seconds = time_reference(args.repo, ref)
        per_ref, per_ours = seconds / ref.units, mine["wall_s"] / mine["units"]
        rows.append({"figure": fid, "reference_settings": ref.settings,
                     "reference_s": round(seconds, 3), "reference_units": ref.units,
                     "jaxgrid_s": mine["wall_s"], "jaxgrid_units": mine["units"],
                     "jaxgrid_runs": mine["runs"], "book_runs": mine["book_runs"],
                     "ratio_per_unit": per_ref / per_ours})
        print(f"{fid}: reference {seconds:.1f} s for {ref.units:g} units "
              f"({time.perf_counter() - t0:.0f} s with start-up); jaxgrid "
              f"{mine['wall_s']:.1f} s for {mine['units']:g}: {per_ref / per_ours:.0f}x per unit")
    (out / "reference.json").write_text(json.dumps(rows, indent=2) + "\n")
    table = markdown(rows)
    (out / "comparison.md").write_text(table)
    print(table)
    return rows


def _ratio(x: float) -> str:
    return f"{x:,.0f}x" if x >= 10 else f"{x:.2g}x"


def markdown(rows: list[dict]) -> str:
    lines = ["| figure | book's runs | reference code: timed | its time | jaxgrid: runs | "
             "its time | per unit |", "| --- | ---: | --- | ---: | ---: | ---: | ---: |"]
    for r in rows:
        lines.append(f"| {r['figure']} | {r['book_runs']:,} | {r['reference_settings']} | "
                     f"{r['reference_s']:.1f} s | {r['jaxgrid_runs']:,} | {r['jaxgrid_s']:.1f} s "
                     f"| {_ratio(r['ratio_per_unit'])} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
