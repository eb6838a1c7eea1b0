"""Command line: ``jaxgrid sweep``, ``jaxgrid report`` and ``jaxgrid merge``.

The options of ``sweep`` come from :mod:`jaxgrid.config` and the registered learners'
hyperparameters, so this module names no setting itself. Comma-separated values become
sweep axes; vector-valued environment parameters (such as ``wind``) take comma-separated
components and ``/`` between settings. Errors print one line and exit with status 2.
"""

from __future__ import annotations

import argparse
import ast
import difflib
import importlib
import os
import sys
import tomllib
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

import jaxgrid
from jaxgrid import config, distributed, launch, learners
from jaxgrid.envs import REGISTRY
from jaxgrid.validation import suggest

__all__ = ["main"]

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

REPORT_EXAMPLES = """\
examples:
  jaxgrid report runs/stoch
  jaxgrid report runs/stoch --last 50 --no-figures

Prints, per setting, the mean final return (mean of the last LAST episodes per seed)
with a 95% t-interval, the interquartile mean (IQM) and the mean episode length; where the
environment has an exact model, the optimum (best expected undiscounted return within
max_steps, by finite-horizon DP), the online gap (optimum - final return) and the greedy
gap (optimum - exact return of each seed's greedy policy), means with 95% t-intervals.
Writes figures into DIR/figures: learning_curves.png (mean with 95% band, the optimum
dashed), final_performance.png (intervals per setting) and, for grid environments,
policy.png (greedy action per state, majority over seeds).

The result is read in one pass over blocks of seeds (about 64 MiB, one in memory at a
time), keeping 28 bytes a seed and setting, and, for the greedy gap, a second pass over
the Q-tables alone: sweeps larger than memory are reported too.
A complete sweep folder without result.nc is merged first (chunk by chunk).
"""

MERGE_EXAMPLES = """\
examples:
  jaxgrid sweep --config sweep.toml --shard 0/2 &
  jaxgrid sweep --config sweep.toml --shard 1/2 &
  wait; jaxgrid merge runs/stoch

Chunks are read one at a time (each checked against its checksum) and written into
result.nc as they come, so merging needs memory for one chunk whatever the sweep's size.
"""

MAIN_EXAMPLES = """\
examples:
  jaxgrid sweep --env stochastic --p-success 1.0,0.8,0.5 --seeds 4096 --chunk-seeds 256 \\
      --episodes 500 --out runs/stoch
  jaxgrid report runs/stoch
  jaxgrid merge runs/stoch

Run `jaxgrid COMMAND --help` for the options of each command.
"""

#: Options of ``sweep`` that are not train() settings: (TOML key, flag).
_SWEEP_ONLY = {"env": "--env", "env_args": "--env-arg", "out": "--out", "shard": "--shard",
               "summary_only": "--summary-only"}


class CLIError(Exception):
    """A user error: printed as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("allow_abbrev", False)  # unknown --NAME options are env params
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _cli_settings() -> list[config.Setting]:
    return [s for s in config.SETTINGS if s.cli != ""]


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


def _early(argv: list[str] | None) -> argparse.Namespace:
    """``--import`` and ``--algo`` from anywhere in the command line (before parsing it)."""
    early = argparse.ArgumentParser(add_help=False, allow_abbrev=False, exit_on_error=False)
    early.add_argument("--import", dest="imports", action="append", default=[])
    early.add_argument("--algo")
    try:
        return early.parse_known_args(argv)[0]
    except argparse.ArgumentError:  # e.g. --algo without a value: the parser says so
        return argparse.Namespace(imports=[], algo=None)


def _build_parser(algo: str | None = None) -> argparse.ArgumentParser:
    """The parser; with ``algo`` (the command line's ``--algo``), ``sweep --help`` shows that
    learner's hyperparameters in a group of their own."""
    fmt = argparse.RawDescriptionHelpFormatter
    parser = _Parser(
        prog="jaxgrid", formatter_class=fmt, epilog=MAIN_EXAMPLES,
        description="Batch-train tabular RL agents (thousands of seeds x every setting) and "
                    "report the statistics.",
    )
    parser.add_argument("--version", action="version", version=f"jaxgrid {jaxgrid.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    s = sub.add_parser("sweep", help="train a sweep into an output folder (resumable)",
                       formatter_class=fmt, epilog=SWEEP_EXAMPLES,
                       description="Train every setting x seed of a sweep in chunks of seeds, "
                                   "writing each finished chunk to OUT; rerun to resume.")
    s.add_argument("--config", metavar="FILE.toml", help="read options from a TOML file")
    s.add_argument("--import", dest="imports", action="append", default=[], metavar="MODULE",
                   help="import MODULE first (it may register learners); repeatable")
    s.add_argument("--env", help=f"environment: {', '.join(REGISTRY)} (default simple)")
    s.add_argument("--env-arg", action="append", default=[], metavar="KEY=VALUE",
                   help="environment constructor argument, e.g. map_name=8x8 (repeatable)")
    for st in _cli_settings():
        default = "" if st.default is None else f" (default {st.default})"
        if st.cli_type is bool:
            s.add_argument(st.flag, dest=st.name, action="store_true", default=None,
                           help=st.help)
        else:
            s.add_argument(st.flag, dest=st.name, help=f"{st.help}{default}")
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
        s.description += (f" (--algo: {_unknown_algorithm(algo)}; its flags are listed once "
                          "its module is imported)")
    s.add_argument("--param", action="append", default=[], metavar="NAME=V1,V2",
                   help="environment parameter value(s) (repeatable); vector parameters "
                        "take comma-separated components and '/' between settings")
    s.add_argument("--summary-only", action="store_true", default=None,
                   help="keep only per-episode aggregates and per-seed final returns")
    s.add_argument("--out", help="output folder (required here or in the config file)")
    s.add_argument("--shard", metavar="i/N", help="run only chunks with index %% N == i")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")
    d = s.add_argument_group(
        "across processes and hosts (jax.distributed; every process gets the same command "
        "and the same --out on a shared folder)")
    d.add_argument("--distributed", action="store_true",
                   help="join a multi-process run, detecting the cluster (SLURM, Open MPI, "
                        "...)")
    d.add_argument("--coordinator", metavar="HOST:PORT",
                   help="address of process 0's coordinator (with --num-processes and "
                        "--process-id; a loopback address binds to loopback only)")
    d.add_argument("--num-processes", type=int, metavar="N", help="processes in the run")
    d.add_argument("--process-id", type=int, metavar="I",
                   help="this process's index, 0 .. N-1")
    d.add_argument("--initialization-timeout", type=int, metavar="S",
                   default=distributed.INITIALIZATION_TIMEOUT,
                   help="seconds to reach the coordinator and for every process to join "
                        f"(default {distributed.INITIALIZATION_TIMEOUT})")
    d.add_argument("--heartbeat-timeout", type=int, metavar="S",
                   default=distributed.HEARTBEAT_TIMEOUT,
                   help="seconds after which a silent process counts as dead and the run "
                        f"stops (default {distributed.HEARTBEAT_TIMEOUT})")

    from jaxgrid import cli_adaptive
    cli_adaptive.add_sweep_arguments(s)
    r = sub.add_parser("report", help="print statistics tables and write figures",
                       formatter_class=fmt, epilog=REPORT_EXAMPLES,
                       description="Summarise a finished sweep folder (or a result .nc file).")
    r.add_argument("dir", metavar="DIR", help="sweep output folder or result file")
    r.add_argument("--last", type=int, default=100,
                   help="episodes averaged into the final return (default 100)")
    r.add_argument("--window", type=int, default=None,
                   help="episodes per point of the learning curves (default: about 100 points)")
    r.add_argument("--no-figures", action="store_true", help="print the tables only")
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    cli_adaptive.add_report_arguments(r)

    m = sub.add_parser("merge", help="merge finished chunks (e.g. of shards) into result.nc",
                       formatter_class=fmt, epilog=MERGE_EXAMPLES,
                       description="Merge the chunks of DIR into DIR/result.nc once every "
                                   "chunk exists.")
    m.add_argument("dir", metavar="DIR", help="sweep output folder")
    m.add_argument("--no-progress", action="store_true", help="no progress bar")
    cli_adaptive.add_plan_parser(sub)
    return parser


def _unknown_algorithm(algo: str) -> str:
    match = difflib.get_close_matches(algo, list(learners.REGISTRY), n=1, cutoff=0.6)
    hint = f"did you mean {match[0]!r}, or forget --import MODULE?" if match \
        else "did you forget --import MODULE?"
    return f"unknown algorithm {algo!r} ({hint}); registered: {', '.join(learners.REGISTRY)}"


def _flags(command: str) -> list[str]:
    """The option strings of a subcommand (for did-you-mean)."""
    parser = _build_parser()
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return [f for a in action.choices[command]._actions for f in a.option_strings]
    return []


def _did_you_mean(flag: str, known: list[str]) -> str:
    """``" (did you mean --x?)"`` for the closest of ``known`` flags, else ``""``."""
    match = difflib.get_close_matches(flag.split("=", 1)[0], known, n=1, cutoff=0.6)
    return f" (did you mean {match[0]}?)" if match else ""


# --- value parsing ----------------------------------------------------------------------
def _number(text: str, kind: type, what: str) -> Any:
    try:
        if kind is int:
            value = float(text)
            if not value.is_integer():
                raise ValueError
            return int(value)
        if kind is bool:
            low = text.strip().lower()
            if low in ("1", "true", "yes"):
                return True
            if low in ("0", "false", "no"):
                return False
            raise ValueError
        if kind is str:
            return text
        return float(text)
    except ValueError:
        raise CLIError(f"{what}: cannot read {text!r} as {kind.__name__}") from None


def _split(text: str, what: str) -> list[str]:
    parts = [p.strip() for p in str(text).split(",")]
    if any(not p for p in parts):
        raise CLIError(f"{what}: empty item in {text!r}")
    return parts


def _values(text: Any, kind: type, what: str) -> Any:
    """``"0,5"`` -> ``[0, 5]`` (a sweep axis), ``"5"`` -> ``5``; TOML values pass through."""
    if not isinstance(text, str):
        return text
    values = [_number(p, kind, what) for p in _split(text, what)]
    return values if len(values) > 1 else values[0]


def _param_values(env: Any, name: str, text: Any) -> Any:
    if not isinstance(text, str):
        return text
    dtype = env.param_dtype(name)
    kind = bool if dtype == np.bool_ else int if np.issubdtype(dtype, np.integer) else float
    what = f"environment parameter {name}"
    if env.param_shape(name) == ():
        return _values(text, kind, what)
    settings = [
        np.asarray([_number(p, kind, what) for p in _split(item, what)], dtype)
        for item in text.split("/")
    ]
    return settings if len(settings) > 1 else settings[0]


def _literal(text: str) -> Any:
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def _key_value(item: str, what: str) -> tuple[str, str]:
    if "=" not in item:
        raise CLIError(f"{what} must look like NAME=VALUE, got {item!r}")
    key, value = item.split("=", 1)
    return key.strip().replace("-", "_"), value.strip()


def _toml_keys() -> dict[str, str]:
    """TOML key (or alias) -> setting name, for every key a config file may hold."""
    keys = {k: k for k in _SWEEP_ONLY}
    for st in _cli_settings() + [config.BY_NAME["env_params"]]:
        keys[st.name] = st.name
        keys.update({a: st.name for a in st.aliases})
    keys.update({name: name for name in config.all_hyperparams()})
    return keys


def _read_toml(path: str) -> dict[str, Any]:
    try:
        with open(path, "rb") as f:
            raw = tomllib.load(f)
    except OSError as err:
        raise CLIError(f"cannot read config file {path!r}: {err.strerror}") from None
    except tomllib.TOMLDecodeError as err:
        raise CLIError(f"config file {path!r} is not valid TOML: {err}") from None
    keys, out = _toml_keys(), {}
    for key, value in raw.items():
        k = key.replace("-", "_")
        if k not in keys:
            raise CLIError(f"{path}: unknown key {key!r}{suggest(k, keys)}")
        out[keys[k]] = value
    return out


def _extra_params(extra: list[str]) -> list[tuple[str, str]]:
    """``--p-success 0.8`` / ``--p-success=0.8`` tokens argparse did not know."""
    pairs = []
    i = 0
    while i < len(extra):
        tok = extra[i]
        if not tok.startswith("--") or len(tok) == 2:
            raise CLIError(f"unexpected argument {tok!r}")
        if "=" in tok:
            name, value = tok[2:].split("=", 1)
            i += 1
        else:
            if i + 1 >= len(extra) or extra[i + 1].startswith("--"):
                raise CLIError(f"option {tok} needs a value")
            name, value = tok[2:], extra[i + 1]
            i += 2
        pairs.append((name.replace("-", "_"), value))
    return pairs


def _environment(opts: dict[str, Any], args: argparse.Namespace):
    env_args = dict(opts.pop("env_args", {}) or {})
    for item in args.env_arg:
        k, v = _key_value(item, "--env-arg")
        env_args[k] = _literal(v)
    name = opts.pop("env", None) or "simple"
    if name not in REGISTRY:
        raise CLIError(f"unknown environment {name!r}{suggest(str(name), REGISTRY)}; "
                       f"choose one of {', '.join(REGISTRY)}")
    try:
        return jaxgrid.make(name, **env_args), name
    except TypeError as err:
        raise CLIError(f"environment {name!r}: {err}") from None


def _env_params(env: Any, name: str, opts: dict[str, Any], args: argparse.Namespace,
                extra: list[str]) -> dict[str, Any]:
    params = dict(opts.pop("env_params", {}) or {})
    known = env.param_names()
    for key, value in [_key_value(item, "--param") for item in args.param] + _extra_params(extra):
        if key not in known:
            listed = ", ".join(known) or "none"
            flag = f"--{key.replace('_', '-')}"
            candidates = _flags("sweep") + [f"--{k.replace('_', '-')}" for k in known]
            raise CLIError(f"unknown option or parameter {flag}{_did_you_mean(flag, candidates)}"
                           f" ({name} parameters: {listed})")
        params[key] = value
    for key in list(params):
        if key not in known:
            raise CLIError(f"{name} has no parameter {key!r}{suggest(key, known)}")
        params[key] = _param_values(env, key, params[key])
    return params


def _sweep_options(args: argparse.Namespace, extra: list[str]) -> dict[str, Any]:
    """run_sweep's keyword arguments from the TOML file and the command line."""
    opts: dict[str, Any] = _read_toml(args.config) if args.config else {}
    hyper = config.all_hyperparams()
    algo = args.algo if getattr(args, "algo", None) is not None else opts.get("algo")
    if algo is not None and algo not in learners.REGISTRY:
        raise CLIError(_unknown_algorithm(str(algo)))
    for name in [st.name for st in _cli_settings()] + list(hyper) + ["env", "summary_only",
                                                                     "out", "shard"]:
        value = getattr(args, name, None)
        if value is not None:
            opts[name] = value
    env, name = _environment(opts, args)
    params = _env_params(env, name, opts, args, extra)
    out = opts.pop("out", None)
    if not out:
        raise CLIError("no output folder: give --out DIR (or 'out' in the config file)")
    kwargs: dict[str, Any] = {"env": env, "env_params": params or None}
    for st in _cli_settings():
        if st.name in opts:  # epsilon items stay text: numbers or schedule strings
            kind = str if st.name == "epsilon" else st.cli_type
            kwargs[st.name] = _values(opts.pop(st.name), kind, st.flag)
        elif st.role != config.RUN:
            kwargs[st.name] = st.default
    for key, h in hyper.items():
        if key in opts:
            kind = str if h.choices else int if np.issubdtype(np.dtype(h.lane_dtype), np.integer) \
                else float
            kwargs[key] = _values(opts.pop(key), kind, h.flag)
    n_seeds = int(kwargs.get("n_seeds", config.BY_NAME["n_seeds"].default))
    kwargs.setdefault("chunk_seeds", min(1024, n_seeds))
    kwargs.update(opts)
    kwargs["out_dir"] = out
    return kwargs


# --- commands -------------------------------------------------------------------------------
def _joins_run(args: argparse.Namespace) -> bool:
    """Whether ``sweep``'s flags ask to join a multi-process run."""
    return bool(args.distributed or args.coordinator is not None
                or args.num_processes is not None or args.process_id is not None)


def _check_join_flags(args: argparse.Namespace) -> None:
    """Check the multi-process flags of ``sweep`` (before any process is started)."""
    explicit = {"--coordinator": args.coordinator, "--num-processes": args.num_processes,
                "--process-id": args.process_id}
    given = [k for k, v in explicit.items() if v is not None]
    if given and len(given) != 3:
        missing = ", ".join(k for k in explicit if k not in given)
        raise CLIError(f"give all of --coordinator, --num-processes and --process-id, or "
                       f"--distributed alone (cluster detection); missing: {missing}")
    if args.shard is not None:
        raise CLIError(f"--shard {args.shard} cannot be combined with a run across processes,"
                       " which split the chunks between them; drop --shard")
    if given:
        try:
            distributed.parse_address(args.coordinator)
        except ValueError:
            raise CLIError("--coordinator must look like HOST:PORT with a port in 1..65535 "
                           f"(e.g. 10.0.0.1:8476), got {args.coordinator!r}") from None
        n, i = args.num_processes, args.process_id
        if n < 1:
            raise CLIError(f"--num-processes must be a positive integer, got {n}")
        if not 0 <= i < n:
            raise CLIError(f"--process-id must be in 0..{n - 1} (--num-processes {n}), "
                           f"got {i}")
    for flag, value in (("--initialization-timeout", args.initialization_timeout),
                        ("--heartbeat-timeout", args.heartbeat_timeout)):
        if value < 1:
            raise CLIError(f"{flag} must be a positive number of seconds, got {value}")


def _join(args: argparse.Namespace) -> distributed.ProcessInfo | None:
    """Join the multi-process run the flags ask for (before anything starts JAX)."""
    if not _joins_run(args):
        return None
    return distributed.initialize(
        args.coordinator, args.num_processes, args.process_id,
        initialization_timeout=args.initialization_timeout,
        heartbeat_timeout=args.heartbeat_timeout)


def _cmd_sweep(args: argparse.Namespace, extra: list[str]) -> int:
    from jaxgrid import sweep

    joined = _join(args)
    kwargs = _sweep_options(args, extra)
    from jaxgrid import cli_adaptive
    if cli_adaptive.is_adaptive(args):
        return cli_adaptive.cmd_sweep(args, kwargs, joined)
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


def _cmd_merge(args: argparse.Namespace) -> int:
    from jaxgrid import sweep

    result = sweep.merge(args.dir, lazy=True, progress=not args.no_progress)
    name = sweep.SUMMARY if isinstance(result, Mapping) else sweep.RESULT
    print(f"wrote {Path(args.dir) / name}")
    return 0


def _load_for_report(path: Path, progress: bool):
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


def _cmd_report(args: argparse.Namespace) -> int:
    from jaxgrid.report import data, figures, reference, tables

    if args.last < 1:
        raise CLIError(f"--last must be a positive integer, got {args.last}")
    if args.window is not None and args.window < 1:
        raise CLIError(f"--window must be a positive integer, got {args.window}")
    progress = not args.no_progress
    from jaxgrid import cli_adaptive
    if cli_adaptive.report_if_adaptive(Path(args.dir), figures=not args.no_figures):
        return 0
    result, folder = _load_for_report(Path(args.dir), progress)
    if cli_adaptive.report_replay(args, result):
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
    if ref is not None:
        print(f"(optimum: the best expected undiscounted return within max_steps="
              f"{ref.max_steps}, by finite-horizon DP;\n online gap = optimum - final return; "
              "greedy gap = optimum - exact return of each seed's greedy policy)")
    if not args.no_figures:
        for p in figures.write_figures(numbers, folder / "figures", reference=ref):
            print(f"wrote {p}")
    return 0


def _leave_run(status: int) -> NoReturn:
    """Exit a failed multi-process run now: JAX's exit handler would wait for the other
    processes at its shutdown barrier and then abort this one with pages of log."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)


def _import_modules(argv: list[str] | None) -> None:
    """Import the ``--import`` modules first: the learners they register add their flags."""
    for module in _early(argv).imports:
        try:
            importlib.import_module(module)
        except ImportError as err:
            sys.exit(f"jaxgrid: error: --import {module}: {err}")


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``jaxgrid`` command; returns the exit status."""
    _import_modules(argv)
    parser = _build_parser(_early(argv).algo)
    args, extra = parser.parse_known_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    if extra and args.command != "sweep":
        hint = _did_you_mean(extra[0], _flags(args.command)) if extra[0].startswith("--") \
            else ""
        parser.error(f"unrecognized arguments: {' '.join(extra)}{hint}")
    if args.command == "sweep" and _joins_run(args):
        try:
            _check_join_flags(args)
        except CLIError as err:
            print(f"jaxgrid sweep: error: {err}", file=sys.stderr)
            return 2
        if not launch.is_child():  # the run goes on in a watched child (jaxgrid.launch)
            who = ("this process" if args.process_id is None
                   else f"process {args.process_id} of {args.num_processes}")
            return launch.supervise(sys.argv[1:] if argv is None else list(argv), who,
                                    {"initialization": args.initialization_timeout,
                                     "heartbeat": args.heartbeat_timeout})
    if args.command == "sweep":
        jaxgrid.enable_compilation_cache()  # JAXGRID_CACHE_DIR=0 turns it off
    old_show = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        print(f"jaxgrid: warning: {message}", file=sys.stderr)

    warnings.showwarning = show
    try:
        if args.command == "sweep":
            return _cmd_sweep(args, extra)
        if args.command == "merge":
            return _cmd_merge(args)
        if args.command == "plan-seeds":
            from jaxgrid import cli_adaptive
            return cli_adaptive.cmd_plan(args)
        return _cmd_report(args)
    except KeyboardInterrupt:
        print("jaxgrid: interrupted; rerun the same command to resume", file=sys.stderr)
        if distributed.is_initialized():
            _leave_run(130)
        return 130
    except (CLIError, ValueError, TypeError, OSError, ImportError, FloatingPointError,
            KeyError, MemoryError, distributed.DistributedError) as err:
        message = " ".join(str(err).split()) or type(err).__name__
        if args.command == "sweep" and distributed.is_initialized():
            message += "; finished chunks are kept: rerun the same command on every process"
        print(f"jaxgrid {args.command}: error: {message}", file=sys.stderr)
        if distributed.is_initialized():
            _leave_run(2)
        return 2
    finally:
        warnings.showwarning = old_show


if __name__ == "__main__":
    sys.exit(main())
