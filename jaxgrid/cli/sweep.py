"""``jaxgrid sweep``: train a sweep into an output folder, in resumable chunks of seeds.

Its options come from :mod:`jaxgrid.config` and the registered learners' hyperparameters,
so this module names no setting's flag itself; the values are read by
:mod:`jaxgrid.cli.options`, the flags across processes are :mod:`jaxgrid.cli.processes`'
and the adaptive ones :mod:`jaxgrid.cli.adaptive_flags`'.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from jaxgrid import config, learners
from jaxgrid.cli import adaptive_flags, options, processes
from jaxgrid.cli.common import RAW, CLIError, Parser, option_strings, unknown_algorithm
from jaxgrid.envs import REGISTRY

SWEEP_EXAMPLES = """\
examples:
  jaxgrid sweep --env stochastic --p-success 1.0,0.8,0.5 --epsilon 0.1 --alpha 0.1 \\
      --gamma 0.99 --seeds 4096 --chunk-seeds 256 --episodes 500 --max-steps 100 \\
      --out runs/stoch
  jaxgrid sweep --env simple --epsilon linear:1.0:0.01:300,exp:1.0:0.99:0.01,0.1 \\
      --algo sarsa --seeds 1024 --episodes 500 --out runs/eps
  jaxgrid sweep --env windy --param wind=0,0,0,1,1,1,2,2,1,0/0,0,0,0,0,0,0,0,0,0 \\
      --out runs/wind
  jaxgrid sweep --env frozenlake --env-arg map_name=8x8 --param success_rate=1.0,0.33 \\
      --out runs/lake
  jaxgrid sweep --config sweep.toml --shard 0/4        # one job of a job array
  jaxgrid sweep --config sweep.toml --distributed      # every task of a SLURM/MPI job
  jaxgrid sweep --config sweep.toml --coordinator 10.0.0.1:8476 --num-processes 2 \\
      --process-id 0                                   # and --process-id 1 on the other
  jaxgrid sweep --import mylearners --algo my_q ...    # a learner of your own

Rerunning the same command resumes an interrupted sweep. Environment parameters can be
given as --param NAME=VALUES or directly as --NAME VALUES (e.g. --p-success 0.8), the
learners' hyperparameters as their flags above (e.g. --algo NAME --HYPERPARAMETER V1,V2).
Compiled training loops are cached in ~/.cache/jaxgrid/xla (JAXGRID_CACHE_DIR=DIR moves
the cache, JAXGRID_CACHE_DIR=0 turns it off).

config file (TOML; command-line options override it; keys are train()'s settings):
  env = "stochastic"
  algo = "q_learning"
  epsilon = ["linear:1.0:0.01:1000", 0.1]
  alpha = 0.1
  seeds = 4096
  chunk_seeds = 256
  episodes = 500
  max_steps = 100
  out = "runs/stoch"
  [env_params]
  p_success = [1.0, 0.8, 0.5]
"""


def _declared_range(h: Any) -> str:
    """The range a hyperparameter's check declares, as ``", range [0, 1)"``, else ``""``: read
    from ``h.range`` where a Hyperparam has one, else from the arguments of the protocol's
    ``real(lo, hi, ...)`` / ``integer(minimum, maximum)`` checks."""
    declared = getattr(h, "range", None)
    if declared is not None:
        return f", range {declared}"
    check = h.check
    code, cells = getattr(check, "__code__", None), getattr(check, "__closure__", None)
    if code is None or not cells or check.__module__ != learners.Hyperparam.__module__:
        return ""
    free = dict(zip(code.co_freevars, (c.cell_contents for c in cells), strict=True))
    if check.__qualname__.startswith("real.") and {"lo", "hi"} <= set(free):
        lo, hi = free["lo"], free["hi"]
        return (f", range {'(' if free.get('lo_open') else '['}{lo:g}, "
                f"{hi:g}{')' if free.get('hi_open') else ']'}")
    if check.__qualname__.startswith("integer.") and "minimum" in free:
        top = free.get("maximum")
        return f", range {free['minimum']}..{'' if top is None else top}"
    return ""


def _hyperparam_help(name: str, only: str | None = None) -> str:
    """Every learner's own help for the hyperparameter ``name`` (its text, default, range
    and choices), learners with the same declaration named together; ``only``: that
    learner's alone."""
    by_declaration: dict[str, list[str]] = {}
    for algo, learner in learners.REGISTRY.items():
        if only is not None and algo != only:
            continue
        for h in learner.hyperparams:
            if h.name == name:
                default = "" if "default" in h.help else f" (default {h.default})"
                choices = f" ({'/'.join(h.choices)})" if h.choices else ""
                text = f"{h.help}{default}{_declared_range(h)}{choices}"
                by_declaration.setdefault(text, []).append(algo)
    return "; ".join(f"{', '.join(users)}: {text}" for text, users in by_declaration.items())



def _add_settings(s: argparse.ArgumentParser, algo: str | None) -> None:
    """The settings of :mod:`jaxgrid.config` as flags, then every registered learner's
    hyperparameters; with ``algo``, that learner's in a group of their own."""
    for st in options.cli_settings():
        default = "" if st.default is None else f" (default {st.default})"
        text = st.help if st.cli_help is None else st.cli_help
        if st.cli_type is bool:
            s.add_argument(st.flag, dest=st.name, action="store_true", default=None,
                           help=text)
        else:
            s.add_argument(st.flag, dest=st.name, help=f"{text}{default}")
    hyper = config.all_hyperparams()
    own = [h.name for h in learners.REGISTRY[algo].hyperparams] if algo in learners.REGISTRY \
        else []
    mine = s.add_argument_group(f"hyperparameters of --algo {algo}") if own else s
    for name in own:
        mine.add_argument(hyper[name].flag, dest=name, help=_hyperparam_help(name, algo))
    others = s.add_argument_group("other learners' hyperparameters") if own else s
    for name, h in hyper.items():
        if name not in own:
            others.add_argument(h.flag, dest=name, help=_hyperparam_help(name))
    if algo is not None and algo not in learners.REGISTRY:
        s.description += (f" (--algo: {unknown_algorithm(algo)}; its flags are listed once "
                          "its module is imported)")


def add_parser(sub: Any, algo: str | None = None) -> argparse.ArgumentParser:
    """The ``sweep`` subcommand; with ``algo`` (the command line's ``--algo``), its help shows
    that learner's hyperparameters in a group of their own."""
    s = sub.add_parser("sweep", help="train a sweep into an output folder (resumable)",
                       formatter_class=RAW, epilog=SWEEP_EXAMPLES,
                       description="Train every setting x seed of a sweep in chunks of seeds, "
                                   "writing each finished chunk to OUT; rerun to resume.")
    s.add_argument("--config", metavar="FILE.toml", help="read options from a TOML file")
    s.add_argument("--import", dest="imports", action="append", default=[], metavar="MODULE",
                   help="import MODULE first (it may register learners): a module name, "
                        "found in the current folder too, or a path to a .py file; "
                        "repeatable")
    s.add_argument("--env", help=f"environment: {', '.join(REGISTRY)} (default simple)")
    s.add_argument("--env-arg", action="append", default=[], metavar="KEY=VALUE",
                   help="environment constructor argument, e.g. map_name=8x8 (repeatable)")
    _add_settings(s, algo)
    s.add_argument("--param", action="append", default=[], metavar="NAME=V1,V2",
                   help="environment parameter value(s) (repeatable); vector parameters "
                        "take comma-separated components and '/' between settings")
    s.add_argument("--summary-only", action="store_true", default=None,
                   help="keep only per-episode aggregates and per-seed final returns")
    s.add_argument("--out", help="output folder (required here or in the config file)")
    s.add_argument("--shard", metavar="i/N", help="run only chunks with index %% N == i")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")
    processes.add_arguments(s)
    adaptive_flags.add_sweep_arguments(s)
    return s


def _own_flags() -> list[str]:
    """The option strings of ``sweep`` (for did-you-mean)."""
    return option_strings(add_parser(Parser(prog="jaxgrid").add_subparsers()))


def sweep_options(args: argparse.Namespace, extra: list[str]) -> dict[str, Any]:
    """run_sweep's keyword arguments from the TOML file and the command line (which wins).

    ``chunk_seeds`` defaults to ``min(1024, n_seeds)`` (run_sweep has no default of its
    own); epsilon items stay text, numbers or schedule strings.
    """
    opts: dict[str, Any] = options.read_toml(args.config) if args.config else {}
    hyper = config.all_hyperparams()
    algo = args.algo if getattr(args, "algo", None) is not None else opts.get("algo")
    if algo is not None and algo not in learners.REGISTRY:
        raise CLIError(unknown_algorithm(str(algo)))
    for name in [st.name for st in options.cli_settings()] + list(hyper) + ["env",
                                                                            "summary_only",
                                                                            "out", "shard"]:
        value = getattr(args, name, None)
        if value is not None:
            opts[name] = value
    env, name = options.environment(opts, args)
    params = options.env_params(env, name, opts, args, extra, _own_flags())
    out = opts.pop("out", None)
    if not out:
        raise CLIError("no output folder: give --out DIR (or 'out' in the config file)")
    kwargs: dict[str, Any] = {"env": env, "env_params": params or None}
    for st in options.cli_settings():
        if st.name in opts:
            kind = str if st.name == "epsilon" else st.cli_type
            kwargs[st.name] = options.values(opts.pop(st.name), kind, st.flag)
        elif st.role != config.RUN:
            kwargs[st.name] = st.default
    for key, h in hyper.items():
        if key in opts:
            kind = str if h.choices else int if np.issubdtype(np.dtype(h.lane_dtype), np.integer) \
                else float
            kwargs[key] = options.values(opts.pop(key), kind, h.flag)
    n_seeds = int(kwargs.get("n_seeds", config.BY_NAME["n_seeds"].default))
    kwargs.setdefault("chunk_seeds", min(1024, n_seeds))
    kwargs.update(opts)
    kwargs["out_dir"] = out
    return kwargs


def run(args: argparse.Namespace, extra: list[str]) -> int:
    """``jaxgrid sweep``: :func:`~jaxgrid.sweep.run_sweep` (or, with a stopping rule,
    :func:`~jaxgrid.sweep.run_adaptive`), then the summary of the result."""
    from jaxgrid import sweep

    joined = processes.join(args)
    kwargs = sweep_options(args, extra)
    if adaptive_flags.is_adaptive(args):
        from jaxgrid.cli import adaptive

        return adaptive.cmd_sweep(args, kwargs, joined)
    out = kwargs.pop("out_dir")
    shard = kwargs.get("shard")
    result = sweep.run_sweep(out, progress=not args.no_progress, lazy=True, **kwargs)
    if joined is not None and joined.process_id != 0:
        print(f"process {joined.process_id} of {joined.num_processes} done; process 0 "
              f"wrote the results in {out}")
        return 0
    if shard is not None:
        status = sweep.sweep_status(out)
        print(f"shard {shard} done; {len(status['done'])} of {status['n_chunks']} chunks "
              f"complete in {out}")
        if not status["missing"]:
            print(f"all chunks complete: run `jaxgrid merge {out}`")
        return 0
    if kwargs.get("summary_only"):
        print(f"wrote {Path(out) / sweep.SUMMARY}")
        return 0
    print(result.summary(last=min(100, result.n_episodes), progress=not args.no_progress))
    print(f"wrote {Path(out) / sweep.RESULT}")
    return 0
