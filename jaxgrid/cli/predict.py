"""``jaxgrid predict``: a prediction study (:func:`jaxgrid.predict`) into an output folder, in
resumable chunks of runs (:mod:`jaxgrid.sweep.prediction`)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from jaxgrid.cli import adaptive_flags, options
from jaxgrid.cli.common import RAW, CLIError, did_you_mean
from jaxgrid.envs import REGISTRY
from jaxgrid.prediction import LEARNERS, WEIGHTINGS

PREDICT_EXAMPLES = """\
examples:
  jaxgrid predict --env random_walk --learner td0 --alpha 0.05,0.1,0.15 --v-init 0.5 \\
      --runs 10000 --chunk-runs 2000 --out runs/walk
  jaxgrid predict --env random_walk --env-arg n=19 --param left_reward=-1 \\
      --learner td_lambda --lam 0,0.4,0.8 --alpha 0.2 --episodes 10 --out runs/walk19
  jaxgrid predict --env blackjack --learner mc_importance_sampling --policy uniform \\
      --target-policy stick20.npy --sampling ordinary,weighted --out runs/bj
  jaxgrid predict ... --shard 0/4          # one job of a job array; then jaxgrid merge
  jaxgrid report runs/walk

A policy is "uniform", a .npy file of action probabilities [S, A] or actions [S], or a
.json file holding either as nested lists. Lists (comma-separated) of --alpha, --gamma and
the learner's own hyperparameters are sweep axes. Rerunning the same command resumes an
interrupted study; every run's numbers are those of one uninterrupted predict() call.
"""


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """The ``predict`` subcommand (the learner's own flags are added once it is known)."""
    p = sub.add_parser("predict", help="estimate v_pi of a fixed policy with value learners "
                                       "(resumable)",
                       formatter_class=RAW, epilog=PREDICT_EXAMPLES,
                       description="Run value learners of a fixed policy for every run of "
                                   "every setting, recording the RMS error against the exact "
                                   "v_pi after each episode, in chunks of runs written to OUT.")
    p.add_argument("--env", default="random_walk",
                   help=f"environment with a finite model: {', '.join(REGISTRY)} "
                        "(default random_walk)")
    p.add_argument("--env-arg", action="append", default=[], metavar="KEY=VALUE",
                   help="environment constructor argument, e.g. n=19 (repeatable)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="environment parameter, one value (repeatable)")
    p.add_argument("--learner", default="td0",
                   help=f"value learner: {', '.join(LEARNERS)} (default td0); its own "
                        "hyperparameters are flags too, e.g. --lam 0.4,0.8")
    p.add_argument("--policy", default="uniform", help="behaviour policy (default uniform)")
    p.add_argument("--target-policy", help="target policy of the off-policy learners")
    p.add_argument("--alpha", help="step size(s) in (0, 1] (default 0.1)")
    p.add_argument("--gamma", default="1", help="discount(s) in [0, 1] (default 1)")
    p.add_argument("--v-init", default="0", help="initial values: a number or a .npy of [S]")
    p.add_argument("--episodes", default="100", help="episodes per run (default 100)")
    p.add_argument("--runs", help="runs per setting (default 100)")
    p.add_argument("--seed", default="0", help="root random seed (default 0)")
    p.add_argument("--max-steps", default="1000", help="step limit of an episode (default 1000)")
    p.add_argument("--weighting", default="uniform",
                   help=f"the error's state weighting: {' or '.join(WEIGHTINGS)} or a .npy of "
                        "[S] weights (default uniform)")
    p.add_argument("--states", help="states whose estimates are recorded, e.g. 1,3")
    p.add_argument("--chunk-runs", default="1000", help="runs per chunk (default 1000)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--shard", metavar="i/N", help="run only chunks with index %% N == i")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    a = p.add_argument_group("adaptive study (runs in rounds until decided; anytime-valid "
                             "confidence sequences; lower errors are better)")
    adaptive_flags.add_rule(a, "add runs")
    a.add_argument("--max-runs", type=int, metavar="N", help="budget of runs per setting")
    a.add_argument("--round-runs", type=int, default=100, metavar="N",
                   help="runs per round (default 100)")
    adaptive_flags.add(a, "--confidence")
    adaptive_flags.add(a, "--bounds", help="range of a run's statistic, e.g. --bounds 0,1 "
                       "(default: from the returns, for td0, nstep, mc, offline_lambda_return)")
    a.add_argument("--statistic", choices=("area", "final"), default="area",
                   help="a run's statistic: its mean RMS error over episodes 1..E (default) "
                        "or its error after the last episode")
    return p


def read_policy(text: str | None, what: str) -> Any:
    """A policy argument: ``uniform``, or an array from a ``.npy`` or ``.json`` file."""
    if text is None or text == "uniform":
        return text
    path = Path(text)
    if path.suffix not in (".npy", ".json"):
        raise CLIError(f"{what}: expected 'uniform' or a .npy/.json file, got {text!r}")
    if not path.is_file():
        raise CLIError(f"{what}: file {text!r} not found")
    try:
        return np.load(path) if path.suffix == ".npy" else np.asarray(json.loads(path.read_text()))
    except (OSError, ValueError) as err:
        raise CLIError(f"{what}: cannot read {text!r}: {err}") from None


def _array_or(text: str, kind: type, what: str) -> Any:
    return np.load(text) if text.endswith(".npy") else options.values(text, kind, what)


def learner_options(learner: str, extra: list[str]) -> dict[str, Any]:
    """The learner's own hyperparameters from the tokens argparse did not know."""
    if learner not in LEARNERS:
        raise CLIError(f"--learner: unknown learner {learner!r}"
                       f"{did_you_mean(learner, list(LEARNERS))}; one of {', '.join(LEARNERS)}")
    own = argparse.ArgumentParser(prog=f"jaxgrid predict --learner {learner}", add_help=False,
                                  allow_abbrev=False)
    kinds = {}
    for h in LEARNERS[learner].hyperparams:
        own.add_argument(h.flag, dest=h.name)
        kinds[h.name] = str if h.choices else int if np.dtype(h.lane_dtype).kind == "i" \
            else float
    got, rest = own.parse_known_args(extra)
    if rest:
        flags = [h.flag for h in LEARNERS[learner].hyperparams]
        raise CLIError(f"unrecognized arguments: {' '.join(rest)}"
                       f"{did_you_mean(rest[0], flags) if rest[0].startswith('--') else ''}"
                       f" (learner {learner!r} takes {', '.join(flags) or 'no flags'})")
    return {k: options.values(v, kinds[k], f"--{k.replace('_', '-')}")
            for k, v in vars(got).items() if v is not None}


def arguments(args: argparse.Namespace, extra: list[str]) -> tuple[Any, dict[str, Any]]:
    """``(env, keyword arguments of run_prediction_sweep)`` from the command line."""
    env, name = options.environment({"env": args.env}, args)
    params = {}
    for item in args.param:
        key, value = options.key_value(item, "--param")
        if key not in env.param_names():
            raise CLIError(f"{name} has no parameter {key!r}; its parameters: "
                           f"{', '.join(env.param_names()) or 'none'}")
        params[key] = options.param_values(env, key, value)
    kw: dict[str, Any] = dict(
        learner=args.learner, policy=read_policy(args.policy, "--policy"),
        target_policy=read_policy(args.target_policy, "--target-policy"),
        gamma=options.values(args.gamma, float, "--gamma"),
        v_init=_array_or(args.v_init, float, "--v-init"),
        n_episodes=options.values(args.episodes, int, "--episodes"),
        seed=options.values(args.seed, int, "--seed"),
        max_steps=options.values(args.max_steps, int, "--max-steps"),
        weighting=_array_or(args.weighting, str, "--weighting"),
        chunk_runs=options.values(args.chunk_runs, int, "--chunk-runs"),
        env_params=params, **learner_options(args.learner, extra))
    if args.alpha is not None:
        kw["alpha"] = options.values(args.alpha, float, "--alpha")
    if args.states is not None:
        states = options.values(args.states, int, "--states")
        kw["states"] = states if isinstance(states, list) else [states]
    return env, kw


def run(args: argparse.Namespace, extra: list[str]) -> int:
    """``jaxgrid predict ...``: :func:`~jaxgrid.sweep.run_prediction_sweep`, or with a
    stopping rule :func:`~jaxgrid.sweep.run_prediction_adaptive`."""
    from jaxgrid import sweep

    env, kw = arguments(args, extra)
    if args.until_halfwidth is not None or args.decide is not None:
        return _adaptive(args, env, kw, sweep)
    if args.max_runs is not None:
        raise CLIError("--max-runs is the budget of an adaptive study: give --until-halfwidth "
                       "H or --decide best/ranking with it, or --runs N for a fixed one")
    kw["n_runs"] = options.values(args.runs or "100", int, "--runs")
    result = sweep.run_prediction_sweep(args.out, env, shard=args.shard,
                                        progress=not args.no_progress, **kw)
    if result is None:
        print(f"shard {args.shard} done; `jaxgrid merge {args.out}` once every shard is")
        return 0
    print(result.summary())
    print(f"wrote {Path(args.out) / sweep.PREDICTION_RESULT}")
    return 0



def _adaptive(args: argparse.Namespace, env: Any, kw: dict[str, Any], sweep: Any) -> int:
    """An adaptive study into ``args.out`` (its state file; a rerun resumes it)."""
    from jaxgrid.report.adaptive import adaptive_table

    if args.max_runs is None:
        raise CLIError("an adaptive study needs --max-runs N, its budget of runs per setting")
    if args.runs is not None or args.shard is not None:
        raise CLIError("--runs and --shard are for fixed studies; an adaptive one runs "
                       "rounds of --round-runs up to --max-runs")
    del kw["chunk_runs"]
    result = sweep.run_prediction_adaptive(
        env, out_dir=args.out, until_halfwidth=args.until_halfwidth, decide=args.decide,
        max_runs=args.max_runs, round_runs=args.round_runs, level=args.confidence,
        statistic=args.statistic, bounds=adaptive_flags.parse_bounds(args.bounds),
        progress=not args.no_progress, **kw)
    print(adaptive_table(result))
    print(f"wrote {Path(args.out) / sweep.STATE}")
    return 0
