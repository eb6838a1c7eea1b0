"""The adaptive sweeps' part of the command line that runs them: ``jaxgrid sweep`` with a
stopping rule, ``jaxgrid plan-seeds`` and ``jaxgrid report`` of an adaptive run or with a
rule to replay. Loaded by the commands that run it (its flags are
:mod:`jaxgrid.cli.adaptive_flags`)."""

from __future__ import annotations

import argparse
import textwrap
from pathlib import Path
from typing import Any

import numpy as np

from jaxgrid import io, stats
from jaxgrid.cli.adaptive_flags import parse_bounds, wants_replay
from jaxgrid.report.adaptive import adaptive_table
from jaxgrid.sweep.adaptive import (
    STATE,
    environment_bounds,
    replay_adaptive,
    report_folder,
    run_adaptive,
    seed_statistics,
)
from jaxgrid.training import Plan


def cmd_sweep(args: argparse.Namespace, kwargs: dict[str, Any], joined: Any) -> int:
    """``jaxgrid sweep`` with an adaptive rule: :func:`~jaxgrid.sweep.run_adaptive`."""
    if args.until_halfwidth is None and args.decide is None:
        raise ValueError("--max-seeds needs a stopping rule: --until-halfwidth H or "
                         "--decide best|ranking")
    if args.max_seeds is None:
        raise ValueError("an adaptive sweep needs a budget: give --max-seeds N")
    if joined is not None:
        raise ValueError("an adaptive sweep runs in one process; drop --distributed and "
                         "the process flags")
    for flag, value in (("--seeds", getattr(args, "n_seeds", None)),
                        ("--first-seed", kwargs.get("first_seed")),
                        ("--shard", kwargs.get("shard")),
                        ("--summary-only", kwargs.get("summary_only"))):
        if value:
            raise ValueError(f"{flag} cannot be combined with an adaptive sweep (the rounds "
                             "choose the seeds; give --max-seeds and --round-seeds)")
    out = kwargs.pop("out_dir")
    for key in ("n_seeds", "first_seed", "chunk_seeds", "shard", "summary_only"):
        kwargs.pop(key, None)
    n_episodes = int(kwargs.get("n_episodes") or 1000)
    last = args.last if args.last is not None else min(100, n_episodes)
    result = run_adaptive(
        kwargs.pop("env"), out, until_halfwidth=args.until_halfwidth, decide=args.decide,
        max_seeds=args.max_seeds, round_seeds=args.round_seeds, level=args.confidence,
        last=last, bounds=parse_bounds(args.bounds), statistic=args.statistic,
        progress=not args.no_progress, **kwargs)
    print(adaptive_table(result))
    print(f"wrote {Path(out) / STATE}")
    return 0


def _pilot_bounds(result: Any, given: tuple[float, float] | None) -> tuple[float, float]:
    if given is not None:
        return given
    cfg = result.config
    try:
        env = result.environment()
        params = {k: v for k, v in (cfg.get("env_params") or {}).items()}
        plan = Plan(env, env_params=params or None, max_steps=cfg["max_steps"], n_seeds=1,
                    n_episodes=cfg.get("n_episodes", result.n_episodes))
        b = environment_bounds(plan)
    except (ValueError, NotImplementedError, KeyError, TypeError) as err:
        raise ValueError(f"cannot derive bounds on the return of this pilot ({err}); give "
                         "--bounds LO,HI") from None
    return float(b[:, 0].min()), float(b[:, 1].max())


def plan_table(result: Any, *, halfwidth: float | None = None, delta: float | None = None,
               power: float = 0.8, level: float = 0.95, last: int = 100,
               bounds: tuple[float, float] | None = None, max_seeds: int = 10_000,
               round_seeds: int = 10) -> str:
    """The table of ``jaxgrid plan-seeds`` for a pilot :class:`~jaxgrid.Result`."""
    last = min(last, result.n_episodes)
    x = seed_statistics(result, last)
    shape = x.shape[:-1]
    x = x.reshape(-1, x.shape[-1])
    n_pilot = x.shape[-1]
    if n_pilot < 2:
        raise ValueError("the pilot needs at least 2 seeds per setting")
    axes = list(result.axes)
    labels = []
    for i in range(x.shape[0]):
        combo = np.unravel_index(i, shape) if axes else ()
        labels.append(", ".join(f"{a}={result.coords[a][j]}" for a, j in zip(axes, combo,
                                                                             strict=True))
                      or "the only setting")
    mean, sd = x.mean(axis=-1), x.std(axis=-1, ddof=1)
    lo, hi = _pilot_bounds(result, bounds)
    head = ["setting", "mean", "sd"]
    rows = [[labels[i], f"{mean[i]:.4f}", f"{sd[i]:.4f}"] for i in range(len(labels))]
    if halfwidth is not None:
        fixed = np.atleast_1d(stats.seeds_for_halfwidth(sd, halfwidth, level))
        exp = stats.expected_seeds_cs(x, lo, hi, halfwidth, level=level, round_size=round_seeds,
                                      max_seeds=max_seeds, n_sim=100)
        e_mean, e_reach = np.atleast_1d(exp.mean), np.atleast_1d(exp.reached)
        head += ["fixed-n t", "adaptive CS (mean)", "reached"]
        for i, row in enumerate(rows):
            row += [str(int(fixed[i])), f"{e_mean[i]:.0f}" + ("" if e_reach[i] == 1 else "+"),
                    f"{e_reach[i]:.0%}"]
        what = (f"seeds for a half-width of +/-{halfwidth:g} at confidence {level:g}: the "
                f"fixed-n t-interval (n fixed in advance) and the expected seeds of the "
                f"adaptive rule (rounds of {round_seeds}, confidence sequence valid at any "
                f"stop, bounds [{lo:g}, {hi:g}]; 100 resampled runs, '+': some runs hit "
                f"{max_seeds})")
    else:
        best = int(np.argmax(mean))
        head += ["fixed-n Welch"]
        for i, row in enumerate(rows):
            if i == best:
                row.append("best")
                continue
            try:
                n = stats.seeds_for_difference(sd[best], sd[i], delta, 1 - level, power)
            except ValueError as err:
                n = f"({' '.join(str(err).split())})"
            row.append(str(n))
        what = (f"seeds per setting for Welch's t-test (level {1 - level:g}, power {power:g}) "
                f"to detect a difference of {delta:g} from the best setting of the pilot "
                "(Colas et al. 2018)")
    widths = [max(len(r[j]) for r in [head, *rows]) for j in range(len(head))]
    lines = [f"pilot: {n_pilot} seeds per setting, statistic: mean return over the last "
             f"{last} episodes", textwrap.fill(what, 88), ""]
    for r in [head, ["-" * w for w in widths], *rows]:
        lines.append("  ".join(c.ljust(w) if j == 0 else c.rjust(w)
                               for j, (c, w) in enumerate(zip(r, widths, strict=True))))
    return "\n".join(lines)


def cmd_plan(args: argparse.Namespace) -> int:
    """``jaxgrid plan-seeds``: :func:`plan_table` of the pilot in ``args.dir``."""
    result = io.load(Path(args.dir))
    print(plan_table(result, halfwidth=args.halfwidth, delta=args.delta, power=args.power,
                     level=args.confidence, last=args.last, bounds=parse_bounds(args.bounds),
                     max_seeds=args.max_seeds, round_seeds=args.round_seeds))
    return 0


def report_replay(args: argparse.Namespace, result: Any) -> bool:
    """With ``--until-halfwidth`` or ``--decide``: print the rule replayed on the fixed
    sweep ``result`` (:func:`~jaxgrid.sweep.adaptive.replay_adaptive`) and return True."""
    if not wants_replay(args):
        return False
    last = min(args.last, result.n_episodes)
    x = seed_statistics(result, last)
    x = x.reshape(-1, x.shape[-1])
    lo, hi = _pilot_bounds(result, parse_bounds(args.bounds))
    r = replay_adaptive(
        x, until_halfwidth=args.until_halfwidth, decide=args.decide, level=args.confidence,
        round_seeds=args.round_seeds, bounds=(lo, hi), labels=result_labels(result),
        statistic=f"final return (a seed's mean over its last {last} episodes)")
    print(adaptive_table(r, replayed=True))
    return True


def result_labels(result: Any) -> list[str]:
    """One label per setting of a result (flattened grid, C order)."""
    axes = list(result.axes)
    shape = tuple(len(result.coords[a]) for a in axes)
    labels = []
    for i in range(int(np.prod(shape, dtype=np.int64))):
        combo = np.unravel_index(i, shape) if axes else ()
        labels.append(", ".join(f"{a}={result.coords[a][j]}"
                                for a, j in zip(axes, combo, strict=True)) or "the only setting")
    return labels


def report_if_adaptive(folder: Path, figures: bool = False) -> bool:
    """Print the adaptive report when ``folder`` holds an adaptive run's state (and, with
    ``figures``, write its figure of the confidence sequences)."""
    if not (folder.is_dir() and (folder / STATE).is_file()):
        return False
    print(report_folder(folder, figures=figures))
    return True
