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
and prints the comparison as a Markdown table (``DIR/comparison.md``). The reference code
needs matplotlib, seaborn and tqdm in the interpreter that runs this script (the figures it
has no function for, 2.5ex, 2.11ex and 8.3, are not timed).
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


_BANDITS = "chapter02/ten_armed_testbed.py"
_LAMBDA = "chapter12/random_walk.py"
_BLACKJACK = "chapter05/blackjack.py"
_WALK = "chapter06/random_walk.py"


def _runs(function: str, n: int) -> tuple[tuple[str, str], ...]:
    """The testbed's ``figure_2_x(runs=2000, ...)`` at ``n`` runs."""
    return ((f"def {function}(runs=2000, time=1000)", f"def {function}(runs={n}, time=1000)"),)


REFERENCE = {
    # the testbed: a unit is one run of 1000 steps of one setting
    "2.2": Ref(_BANDITS, "figure_2_2", _runs("figure_2_2", 20), 60,
               "20 of its 2,000 runs (3 epsilons, 1000 steps)"),
    "2.3": Ref(_BANDITS, "figure_2_3", _runs("figure_2_3", 20), 40,
               "20 of its 2,000 runs (2 methods)"),
    "2.4": Ref(_BANDITS, "figure_2_4", _runs("figure_2_4", 20), 40,
               "20 of its 2,000 runs (2 methods)"),
    "2.5": Ref(_BANDITS, "figure_2_5", _runs("figure_2_5", 20), 80,
               "20 of its 2,000 runs (4 settings)"),
    "2.6": Ref(_BANDITS, "figure_2_6", _runs("figure_2_6", 10), 250,
               "10 of its 2,000 runs (25 settings)"),
    "4.1": Ref("chapter04/grid_world.py", "figure_4_1", (), 1, "as written"),
    "4.2": Ref("chapter04/car_rental.py", "figure_4_2", (), 1,
               "as written (constant returns, Poisson cut at 11)"),
    "4.3": Ref("chapter04/gamblers_problem.py", "figure_4_3", (), 1, "as written"),
    # a unit is 1000 episodes of one run (5.1, 5.3, 5.4: both estimators from the same
    # episodes in 5.3, counted twice as jaxgrid's are); 5.2 is one run of 500,000 episodes
    "5.1": Ref(_BLACKJACK, "figure_5_1", (("monte_carlo_on_policy(500000)",
                                           "monte_carlo_on_policy(50000)"),), 60,
               "10,000 and 50,000 of its 10,000 and 500,000 episodes"),
    "5.2": Ref(_BLACKJACK, "figure_5_2", (("monte_carlo_es(500000)",
                                           "monte_carlo_es(50000)"),), 0.1,
               "50,000 of its 500,000 episodes"),
    "5.3": Ref(_BLACKJACK, "figure_5_3", (("runs = 100\n    error_ordinary",
                                           "runs = 10\n    error_ordinary"),), 200,
               "10 of its 100 runs (10,000 episodes)"),
    "5.4": Ref("chapter05/infinite_variance.py", "figure_5_4",
               (("runs = 10\n    episodes = 100000", "runs = 1\n    episodes = 100000"),), 100,
               "1 of its 10 runs (100,000 episodes)"),
    # its own run: 10 runs x 1000 episodes x 10 step sizes x 3 methods
    "6.3": Ref("chapter06/cliff_walking.py", "figure_6_6", (("runs = 10", "runs = 1"),), 30_000,
               "1 of its 10 runs (1000 episodes, 10 alphas, 3 methods)"),
    "6.5ex": Ref("chapter06/windy_grid_world.py", "figure_6_3", (), 500,
                 "as written (1 run of 500 episodes)"),
    "6.6ex": Ref("chapter06/cliff_walking.py", "figure_6_4", (("runs = 50", "runs = 5"),),
                 5_000, "5 of its 50 runs (500 episodes, 2 methods)"),
    # an episode of one setting (7 step sizes; 6.2: TD and MC)
    "6.2ex": Ref(_WALK, "example_6_2", (("episodes = 100 + 1\n    runs = 100",
                                         "episodes = 100 + 1\n    runs = 10"),), 7_000,
                 "10 of its 100 runs (101 episodes, 7 step sizes) and the values"),
    "6.2": Ref(_WALK, "figure_6_2", (("runs = 100\n    total_errors",
                                      "runs = 2\n    total_errors"),), 400,
               "2 of its 100 runs (101 episodes, TD and MC)"),
    "6.5": Ref("chapter06/maximization_bias.py", "figure_6_7",
               (("runs = 1000", "runs = 100"),), 60_000,
               "100 of its 1,000 runs (300 episodes, 2 methods)"),
    # a unit is an episode of one setting (10 n x 11 alphas)
    "7.2": Ref("chapter07/random_walk.py", "figure7_2", (("runs = 100", "runs = 2"),), 2_200,
               "2 of its 100 runs (10 episodes, 110 settings)"),
    # a unit: 1000 steps of one method (8.4: 3000 steps, 8.5: 6000), or an episode (8.2)
    "8.2": Ref("chapter08/maze.py", "figure_8_2", (("runs = 10", "runs = 1"),), 150,
               "1 of its 10 runs (50 episodes, 3 planning counts)"),
    "8.4": Ref("chapter08/maze.py", "figure_8_4",
               (("dyna_params.runs = 20", "dyna_params.runs = 2"),), 12,
               "2 of its 20 runs (3000 steps, 2 methods)"),
    "8.5": Ref("chapter08/maze.py", "figure_8_5",
               (("dyna_params.runs = 5", "dyna_params.runs = 1"),), 12,
               "1 of its 5 runs (6000 steps, 2 methods)"),
    # a unit: one method on one maze size (8.4ex) or one task (8.8) of one run
    "8.4ex": Ref("chapter08/maze.py", "example_8_4",
                 (("many runs...\n    runs = 5", "many runs...\n    runs = 1"),
                  ("num_of_mazes = 5", "num_of_mazes = 4")), 8,
                 "1 of its 5 runs, its first 4 maze sizes (jaxgrid's)"),
    "8.8": Ref("chapter08/trajectory_sampling.py", "figure_8_8",
               (("n_tasks = 30", "n_tasks = 1"), ("num_states = [1000, 10000]",
                                                  "num_states = [1000]")), 6,
               "1 of its 30 tasks, 1,000 states only (b = 1, 3, 10)"),
    # an episode of one (lambda, alpha) setting: 88 or 89 settings x 10 episodes per run
    "12.3": Ref(_LAMBDA, "figure_12_3", (("OffLineLambdaReturn, 50,",
                                          "OffLineLambdaReturn, 1,"),), 880,
                "1 of its 50 runs (88 settings, 10 episodes)"),
    "12.6": Ref(_LAMBDA, "figure_12_6", (("TemporalDifferenceLambda, 50,",
                                          "TemporalDifferenceLambda, 1,"),), 890,
                "1 of its 50 runs (89 settings, 10 episodes)"),
    "12.8": Ref(_LAMBDA, "figure_12_8", (("TrueOnlineTemporalDifferenceLambda, 50,",
                                          "TrueOnlineTemporalDifferenceLambda, 1,"),), 880,
                "1 of its 50 runs (88 settings, 10 episodes)"),
    # an episode of one agent
    "13.1": Ref("chapter13/short_corridor.py", "figure_13_1",
                (("num_trials = 100", "num_trials = 2"),), 6_000,
                "2 of its 100 runs (1000 episodes, 3 step sizes)"),
    "13.2": Ref("chapter13/short_corridor.py", "figure_13_2",
                (("num_trials = 100", "num_trials = 2"),), 4_000,
                "2 of its 100 runs (1000 episodes, 2 agents)"),
}

CHILD = """
import sys, time, matplotlib, numpy
matplotlib.use("Agg")
numpy.int, numpy.float, numpy.bool = int, float, bool  # aliases NumPy 1.24 removed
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
