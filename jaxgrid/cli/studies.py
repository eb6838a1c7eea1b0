"""``jaxgrid bandit`` and ``jaxgrid plan``: a bandit study (:func:`jaxgrid.bandits.run`) or a
planning study in a changing world (:func:`jaxgrid.planning.run`) into an output folder,
reported by ``jaxgrid report``. The two share their flags for runs, seed and output, and the
reading of each learner's hyperparameters (comma-separated values: a sweep axis)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from jaxgrid import bandits, planning
from jaxgrid.bandits import learners as bandit_learners
from jaxgrid.cli import options
from jaxgrid.cli.common import RAW, CLIError, did_you_mean
from jaxgrid.envs.maze import DYNA_MAZE
from jaxgrid.planning import experiment as planning_experiment

#: The result file a study writes into its folder.
BANDIT_RESULT, PLANNING_RESULT = "bandit.npz", "planning.npz"
#: ``--world`` names and the :class:`~jaxgrid.planning.World` they build.
WORLDS = ("dyna", "blocking", "shortcut")

BANDIT_EXAMPLES = """\
examples:
  jaxgrid bandit --epsilon 0,0.01,0.1 --runs 2000 --steps 1000 --out runs/fig22
  jaxgrid bandit --learner ucb --c 0.25,0.5,1,2,4 --out runs/ucb
  jaxgrid bandit --learner gradient --alpha 0.1,0.4 --baseline including,none \\
      --mean 4 --out runs/fig25
  jaxgrid bandit --alpha 1/N,0.1 --start equal --walk-sd 0.01 --steps 10000 --out runs/walk
  jaxgrid report runs/fig22
"""

PLAN_EXAMPLES = """\
examples:
  jaxgrid plan --learner dyna_q_plus --world blocking --switch-at 1000 --steps 3000 \\
      --n 10 --alpha 1 --kappa 1e-4 --runs 100 --out runs/fig84
  jaxgrid plan --learner dyna_q --world dyna --n 0,5,50 --alpha 0.1 --steps 3000 --out runs/dyna
  jaxgrid plan --learner prioritized_sweeping --world maze.txt --steps 5000 --out runs/ps
  jaxgrid report runs/fig84

--world is dyna, blocking or shortcut (the book's mazes), or a text file holding a map
(rows of . free, # wall, S start, G goal; several maps separated by a line '---' switch at
the --switch-at steps).
"""


def _common(p: argparse.ArgumentParser, runs: str, steps: str) -> None:
    p.add_argument("--runs", default=runs, help=f"runs per setting (default {runs})")
    p.add_argument("--steps", default=steps, help=f"time steps per run (default {steps})")
    p.add_argument("--seed", default="0", help="root random seed (default 0)")
    p.add_argument("--out", required=True, help="output folder")


def add_bandit_parser(sub: Any) -> argparse.ArgumentParser:
    """The ``bandit`` subcommand."""
    b = sub.add_parser("bandit", help="k-armed bandits, a new instance per run",
                       formatter_class=RAW, epilog=BANDIT_EXAMPLES,
                       description="Play bandit learners on a new testbed instance per run, "
                                   "for every setting of a sweep; writes OUT/bandit.npz.")
    b.add_argument("--learner", default="epsilon_greedy",
                   help=f"{', '.join(bandit_learners.LEARNERS)} (default epsilon_greedy)")
    names = {p.name: p for lr in bandit_learners.LEARNERS.values() for p in lr.params}
    for name, param in names.items():
        b.add_argument(f"--{name}", help=f"{param.help} (default {param.default}); a list "
                                         "is a sweep axis")
    b.add_argument("--arms", default="10", help="arms k (default 10)")
    b.add_argument("--mean", default="0", help="mean of q*(a) (default 0)")
    b.add_argument("--sd", default="1", help="sd of q*(a) across instances (default 1)")
    b.add_argument("--reward-sd", default="1", help="sd of a reward (default 1)")
    b.add_argument("--walk-sd", default="0", help="random-walk step of q* (default 0)")
    b.add_argument("--start", default="normal", help="normal or equal (default normal)")
    b.add_argument("--records", default="auto", help="auto, full or aggregate (default auto)")
    b.add_argument("--tail", default="0", help="also keep means over the last N steps")
    _common(b, "2000", "1000")
    return b


def add_plan_parser(sub: Any) -> argparse.ArgumentParser:
    """The ``plan`` subcommand."""
    p = sub.add_parser("plan", help="planning learners in mazes that change (Dyna-Q, Dyna-Q+, "
                                    "prioritized sweeping)",
                       formatter_class=RAW, epilog=PLAN_EXAMPLES,
                       description="Run planning learners for continuing time steps in a "
                                   "maze world, for every setting of a sweep; writes "
                                   "OUT/planning.npz.")
    p.add_argument("--learner", default="dyna_q",
                   help=f"{', '.join(planning_experiment.LEARNERS)} (default dyna_q)")
    p.add_argument("--world", default="dyna", help="dyna, blocking, shortcut or a map file")
    p.add_argument("--switch-at", help="time step(s) at which the next map takes over")
    for param in planning_experiment.PARAMS:
        p.add_argument(f"--{param.name}", help=f"default {param.default}; a list is a sweep axis")
    p.add_argument("--record-every", default="1", help="steps between records (default 1)")
    p.add_argument("--queue-size", help="prioritized sweeping's queue (default S * 4)")
    _common(p, "20", "3000")
    return p


def _hyper(args: argparse.Namespace, names: list[str], numbers: set[str]) -> dict[str, Any]:
    """The hyperparameters given as flags: comma-separated values (a list: a sweep axis),
    numbers where ``numbers`` names them ('1/N' stays a word: sample averages)."""
    out = {}
    for name in names:
        text = getattr(args, name, None)
        if text is None:
            continue
        items = [v.strip() for v in text.split(",")]
        items = [options.number(v, float, f"--{name}")
                 if name in numbers and v.upper() != "1/N" else v for v in items]
        out[name] = items if len(items) > 1 else items[0]
    return out


def _unused(args: argparse.Namespace, allowed: list[str], every: list[str], what: str) -> None:
    extra = [n for n in every if n not in allowed and getattr(args, n, None) is not None]
    if extra:
        flag = f"--{extra[0]}"
        raise CLIError(f"{flag} is not a hyperparameter of {what} (it takes "
                       f"{', '.join('--' + n for n in allowed)})")


def run_bandit(args: argparse.Namespace) -> int:
    """``jaxgrid bandit ...``: :func:`jaxgrid.bandits.run` into ``OUT/bandit.npz``."""
    learner = bandit_learners.LEARNERS.get(args.learner)
    if learner is None:
        raise CLIError(f"--learner: unknown bandit learner {args.learner!r}"
                       f"{did_you_mean(args.learner, list(bandit_learners.LEARNERS))}; one of "
                       f"{', '.join(bandit_learners.LEARNERS)}")
    names = [p.name for p in learner.params]
    every = sorted({p.name for lr in bandit_learners.LEARNERS.values() for p in lr.params})
    _unused(args, names, every, f"learner {args.learner!r}")
    hyper = _hyper(args, names, {"epsilon", "q0", "c", "alpha"})
    testbed = bandits.Testbed(
        k=options.number(args.arms, int, "--arms"),
        mean=options.number(args.mean, float, "--mean"),
        sd=options.number(args.sd, float, "--sd"),
        reward_sd=options.number(args.reward_sd, float, "--reward-sd"),
        walk_sd=options.number(args.walk_sd, float, "--walk-sd"), start=args.start)
    res = bandits.run(learner, testbed=testbed, n_runs=options.number(args.runs, int, "--runs"),
                      n_steps=options.number(args.steps, int, "--steps"),
                      seed=options.number(args.seed, int, "--seed"), records=args.records,
                      tail=options.number(args.tail, int, "--tail"), **hyper)
    return _write(res, Path(args.out), BANDIT_RESULT)


def world_of(args: argparse.Namespace) -> Any:
    """The :class:`~jaxgrid.planning.World` of ``--world`` and ``--switch-at``."""
    switch = options.values(args.switch_at, int, "--switch-at") if args.switch_at else None
    switch = [] if switch is None else switch if isinstance(switch, list) else [switch]
    if args.world == "dyna":
        if switch:
            raise CLIError("--switch-at: the dyna world has one map")
        return planning.World([DYNA_MAZE])
    if args.world in WORLDS:
        make = planning.World.blocking if args.world == "blocking" else planning.World.shortcut
        return make(*switch[:1])
    path = Path(args.world)
    if not path.is_file():
        raise CLIError(f"--world: {args.world!r} is neither {', '.join(WORLDS)} nor a map file")
    maps = [m.strip("\n") for m in path.read_text().split("\n---\n")]
    return planning.World(maps, switch)


def run_plan(args: argparse.Namespace) -> int:
    """``jaxgrid plan ...``: :func:`jaxgrid.planning.run` into ``OUT/planning.npz``."""
    if args.learner not in planning_experiment.LEARNERS:
        raise CLIError(f"--learner: unknown planning learner {args.learner!r}"
                       f"{did_you_mean(args.learner, list(planning_experiment.LEARNERS))}; "
                       f"one of {', '.join(planning_experiment.LEARNERS)}")
    names = list(planning_experiment.LEARNER_PARAMS[args.learner])
    _unused(args, names, [p.name for p in planning_experiment.PARAMS],
            f"learner {args.learner!r}")
    hyper = _hyper(args, names, set(names))
    if "n" in hyper:
        n = hyper["n"]
        hyper["n"] = [int(v) for v in n] if isinstance(n, list) else int(n)
    extra = {}
    if args.queue_size is not None:
        extra["queue_size"] = options.number(args.queue_size, int, "--queue-size")
    res = planning.run(args.learner, world_of(args),
                       n_steps=options.number(args.steps, int, "--steps"),
                       n_runs=options.number(args.runs, int, "--runs"),
                       seed=options.number(args.seed, int, "--seed"),
                       record_every=options.number(args.record_every, int, "--record-every"),
                       **extra, **hyper)
    return _write(res, Path(args.out), PLANNING_RESULT)


def load_study(path: Path) -> Any:
    """The :class:`~jaxgrid.bandits.BanditResult` or :class:`~jaxgrid.planning.PlanningResult`
    in ``path`` (a file named as :data:`BANDIT_RESULT` or :data:`PLANNING_RESULT`)."""
    return bandits.load(path) if path.name == BANDIT_RESULT else planning.load(path)


def _write(res: Any, out: Path, name: str) -> int:
    out.mkdir(parents=True, exist_ok=True)
    res.save(out / name)
    print(res.summary())
    print(f"wrote {out / name}")
    return 0
