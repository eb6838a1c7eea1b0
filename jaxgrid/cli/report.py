"""``jaxgrid report``: the statistics tables and figures of a sweep folder or result file,
or of an adaptive run; with a stopping rule, the rule replayed on a fixed-budget sweep."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from jaxgrid.cli import adaptive_flags, studies
from jaxgrid.cli.common import RAW, CLIError

REPORT_EXAMPLES = """\
examples:
  jaxgrid report runs/stoch
  jaxgrid report runs/stoch --last 50 --no-figures

Prints, per setting, the mean final return (mean of the last LAST episodes per seed)
with a 95% t-interval, the interquartile mean (IQM) and the mean episode length; where the
environment has an exact model, the optimum (best expected undiscounted return within
max_steps, by finite-horizon DP), the online gap (optimum - final return) and the greedy
gap (optimum - exact return of each seed's greedy policy), means with 95% t-intervals;
for an environment with a new instance per run (random_frozenlake: a map per run) the
optimum and both gaps are per run, on the run's own instance, and the optimum column is
their mean.
Writes figures into DIR/figures: learning_curves.png (mean with 95% band, the optimum
dashed), final_performance.png (intervals per setting) and, for grid environments,
policy.png (greedy action per state, majority over seeds).

The result is read in one pass over blocks of seeds (about 64 MiB, one in memory at a
time), keeping 28 bytes a seed and setting, and, for the greedy gap, a second pass over
the Q-tables alone: sweeps larger than memory are reported too.
A complete sweep folder without result.nc is merged first (chunk by chunk).

A bandit or planning study (`jaxgrid bandit`, `jaxgrid plan`): its table (means with 95%
t-intervals across runs) and figures/<quantity>.png (curves with bands; for a bandit sweep
over one hyperparameter, parameter_study.png on a log2 axis, as Figure 2.6).
A prediction study (`jaxgrid predict`): per setting, the mean RMS error against the exact
v_pi at a few episodes and the area under the error curve, with 95% t-intervals across
runs, and figures/error_curves.png.
"""



def add_parser(sub: Any) -> argparse.ArgumentParser:
    """The ``report`` subcommand."""
    r = sub.add_parser("report", help="print statistics tables and write figures",
                       formatter_class=RAW, epilog=REPORT_EXAMPLES,
                       description="Summarise a finished sweep folder (or a result .nc file).")
    r.add_argument("dir", metavar="DIR", help="sweep output folder or result file")
    r.add_argument("--last", type=int, default=100,
                   help="episodes averaged into the final return (default 100)")
    r.add_argument("--window", type=int, default=None,
                   help="episodes per point of the learning curves (default: about 100 points)")
    r.add_argument("--no-figures", action="store_true", help="print the tables only")
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    adaptive_flags.add_report_arguments(r)
    return r


def _load_for_report(path: Path, progress: bool) -> tuple[Any, Path]:
    """The result to report, lazily (its arrays stay on disk), and its folder."""
    from jaxgrid import io, sweep

    if path.is_file():
        return io.load(path, lazy=True), path.parent
    if (path / sweep.RESULT).exists():
        return io.load(path / sweep.RESULT, lazy=True), path
    if (path / sweep.SUMMARY).exists():
        raise CLIError(f"{path} holds a summary-only sweep; report needs a full result "
                       "(rerun without --summary-only)")
    if (path / sweep.MANIFEST).exists():
        status = sweep.sweep_status(path)
        if status["missing"]:
            raise CLIError(f"sweep in {path} is incomplete ({len(status['missing'])} of "
                           f"{status['n_chunks']} chunks missing); rerun it to finish")
        return sweep.merge(path, lazy=True, progress=progress), path
    raise CLIError(f"{path} holds no jaxgrid result (no result.nc or manifest.json)")


def _study_file(path: Path) -> Path | None:
    """The bandit or planning result of ``path`` (a folder of ``jaxgrid bandit`` or ``plan``,
    or the file itself), else ``None``."""
    names = (studies.BANDIT_RESULT, studies.PLANNING_RESULT)
    if path.is_file():
        return path if path.name in names else None
    return next((path / n for n in names if (path / n).is_file()), None)


def _report_study(path: Path, args: argparse.Namespace) -> int:
    """A bandit or planning study: its table, and its curves (and, for a bandit sweep over
    one numeric hyperparameter, the parameter study on a log2 axis) as figures."""
    bandit = path.name == studies.BANDIT_RESULT
    result = studies.load_study(path)
    print(result.summary())
    if args.no_figures:
        return 0
    import matplotlib.pyplot as plt

    folder = path.parent / "figures"
    folder.mkdir(exist_ok=True)
    quantities = ("reward", "optimal") if bandit else ("cum_reward",)
    for q in quantities:
        ax = result.plot(q)
        ax.figure.savefig(folder / f"{q}.png", dpi=120)
        plt.close(ax.figure)
        print(f"wrote {folder / f'{q}.png'}")
    if bandit and len(result.axes) == 1 and all(
            isinstance(v, int | float) and v > 0 for v in result.coords[result.axes[0]]):
        ax = result.plot_study()
        ax.figure.savefig(folder / "parameter_study.png", dpi=120)
        plt.close(ax.figure)
        print(f"wrote {folder / 'parameter_study.png'}")
    return 0


def _report_prediction(result: Any, args: argparse.Namespace) -> int:
    """A prediction study: its error table, and its error curves as a figure."""
    print(result.summary())
    if not args.no_figures:
        import matplotlib.pyplot as plt

        path = Path(args.dir)
        folder = (path.parent if path.is_file() else path) / "figures"
        folder.mkdir(exist_ok=True)
        ax = result.plot()
        ax.figure.savefig(folder / "error_curves.png", dpi=120)
        plt.close(ax.figure)
        print(f"wrote {folder / 'error_curves.png'}")
    return 0


def run(args: argparse.Namespace) -> int:
    """``jaxgrid report DIR``."""
    from jaxgrid.report import data, figures, reference, tables

    if args.last < 1:
        raise CLIError(f"--last must be a positive integer, got {args.last}")
    if args.window is not None and args.window < 1:
        raise CLIError(f"--window must be a positive integer, got {args.window}")
    progress = not args.no_progress
    from jaxgrid import sweep

    study = _study_file(Path(args.dir))
    if study is not None:
        return _report_study(study, args)
    if sweep.is_prediction_sweep(args.dir) or args.dir.endswith(".npz"):
        return _report_prediction(sweep.load_folder(args.dir), args)
    from jaxgrid.cli import adaptive

    if adaptive.report_if_adaptive(Path(args.dir), figures=not args.no_figures):
        return 0
    result, folder = _load_for_report(Path(args.dir), progress)
    if adaptive.report_replay(args, result):
        return 0
    # One streamed pass over the result's seed blocks gives the table and every figure.
    numbers = data.collect(result, min(args.last, result.n_episodes), args.window,
                           curves=not args.no_figures, policy=not args.no_figures,
                           progress=progress)
    cfg = result.config
    print(f"{cfg.get('env')} {cfg.get('algo')}: {result.n_seeds} seeds x "
          f"{result.n_episodes} episodes, max_steps={cfg.get('max_steps')}, "
          f"seed={cfg.get('seed')}")
    try:
        ref = reference.exact_reference(result, progress=progress)
    except reference.NoExactModel as err:
        ref = None
        print(f"(no exact optimum or gaps: {' '.join(str(err).split())})")
    print(tables.result_table(numbers, reference=ref))
    if ref is not None and ref.per_run:
        print(f"(optimum: per run, on the run's own instance (env.instance(seed, run)): the "
              f"best expected undiscounted return within max_steps={ref.max_steps}, by "
              "finite-horizon DP, averaged over the runs;\n online gap = the run's optimum - "
              "its final return; greedy gap = the run's optimum - exact return of its "
              "greedy policy on its instance; both averaged over the runs)")
    elif ref is not None:
        print(f"(optimum: the best expected undiscounted return within max_steps="
              f"{ref.max_steps}, by finite-horizon DP;\n online gap = optimum - final return; "
              "greedy gap = optimum - exact return of each seed's greedy policy)")
    if not args.no_figures:
        for p in figures.write_figures(numbers, folder / "figures", reference=ref):
            print(f"wrote {p}")
    return 0
