"""Command line: ``jaxgrid sweep``, ``jaxgrid report`` and ``jaxgrid merge``.

Comma-separated values become sweep axes; vector-valued environment parameters (such
as ``wind``) take comma-separated components and ``/`` between settings. Errors print
one line and exit with status 2.
"""

from __future__ import annotations

import argparse
import ast
import sys
import tomllib
import warnings
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

import jaxgrid
from jaxgrid.algorithms import ALGORITHMS, check_extra
from jaxgrid.envs import REGISTRY
from jaxgrid.result import env_from_config
from jaxgrid.validation import suggest

#: Learner-specific options: (flag, train() keyword, value type).
_EXTRA_OPTIONS = (
    ("--planning-steps", "planning_steps", int),
    ("--temperature", "temperature", float),
    ("--alpha-baseline", "alpha_baseline", float),
    ("--alpha-critic", "alpha_critic", float),
)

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
  jaxgrid sweep --env simple --algo dyna_q --planning-steps 0,5,20 --alpha 0.5 \\
      --seeds 1024 --episodes 100 --out runs/dyna
  jaxgrid sweep --config sweep.toml --shard 0/4        # one job of a job array

Rerunning the same command resumes an interrupted sweep. Environment parameters can be
given as --param NAME=VALUES or directly as --NAME VALUES (e.g. --p-success 0.8).
Compiled training loops are cached in ~/.cache/jaxgrid/xla (JAXGRID_CACHE_DIR=DIR moves
the cache, JAXGRID_CACHE_DIR=0 turns it off).

config file (TOML; command-line options override it):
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
with a 95% t-interval, the interquartile mean (IQM) and the mean episode length, and
writes figures into DIR/figures: learning_curves.png (mean with 95% band),
final_performance.png (intervals per setting) and, for grid environments, policy.png
(greedy action per state, majority over seeds).
"""

MERGE_EXAMPLES = """\
examples:
  jaxgrid sweep --config sweep.toml --shard 0/2 &
  jaxgrid sweep --config sweep.toml --shard 1/2 &
  wait; jaxgrid merge runs/stoch
"""

MAIN_EXAMPLES = """\
examples:
  jaxgrid sweep --env stochastic --p-success 1.0,0.8,0.5 --seeds 4096 --chunk-seeds 256 \\
      --episodes 500 --out runs/stoch
  jaxgrid report runs/stoch
  jaxgrid merge runs/stoch

Run `jaxgrid COMMAND --help` for the options of each command.
"""


class CLIError(Exception):
    """A user error: printed as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("allow_abbrev", False)  # unknown --NAME options are env params
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


_KEY_ALIASES = {
    "seeds": "n_seeds", "episodes": "n_episodes", "params": "env_params",
    "env_param": "env_params", "chunk": "chunk_seeds",
}
_TOML_KEYS = {
    "env", "env_args", "algo", "alpha", "gamma", "epsilon", "n_seeds", "chunk_seeds",
    "n_episodes", "max_steps", "seed", "tie_break", "q_init", "discounted", "out", "shard",
    "summary_only", "env_params", "planning_steps", "temperature", "alpha_baseline",
    "alpha_critic",
}


def _build_parser() -> argparse.ArgumentParser:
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
    s.add_argument("--env", help=f"environment: {', '.join(REGISTRY)} (default simple)")
    s.add_argument("--env-arg", action="append", default=[], metavar="KEY=VALUE",
                   help="environment constructor argument, e.g. map_name=8x8 (repeatable)")
    s.add_argument("--algo", help=f"{', '.join(ALGORITHMS)} (default q_learning)")
    s.add_argument("--alpha", help="step size(s), e.g. 0.1 or 0.05,0.1,0.5 (default 0.1)")
    s.add_argument("--gamma", help="discount(s) (default 0.99)")
    s.add_argument("--epsilon", help="epsilon value(s) or schedule(s): 0.1, "
                                     "linear:START:END:EPISODES, exp:START:RATE[:FLOOR]")
    s.add_argument("--planning-steps", help="dyna_q: planning updates per real step(s), "
                                            "e.g. 0,5,50 (default 0)")
    s.add_argument("--temperature", help="reinforce, actor_critic: softmax temperature(s) "
                                         "(default 1)")
    s.add_argument("--alpha-baseline", help="reinforce: baseline step size(s) (default 0.1)")
    s.add_argument("--alpha-critic", help="actor_critic: critic step size(s) (default 0.1)")
    s.add_argument("--param", action="append", default=[], metavar="NAME=V1,V2",
                   help="environment parameter value(s) (repeatable); vector parameters "
                        "take comma-separated components and '/' between settings")
    s.add_argument("--seeds", type=int, help="seeds per setting (default 1000)")
    s.add_argument("--chunk-seeds", type=int, help="seeds per chunk (default 1024)")
    s.add_argument("--episodes", type=int, help="episodes per seed (default 1000)")
    s.add_argument("--max-steps", type=int, help="step limit per episode (default 100)")
    s.add_argument("--seed", type=int, help="root random seed (default 0)")
    s.add_argument("--tie-break", choices=("first", "random"), help="greedy tie-breaking")
    s.add_argument("--q-init", type=float, help="initial Q-value (default 0)")
    s.add_argument("--discounted", action="store_true", default=None,
                   help="also record discounted returns")
    s.add_argument("--summary-only", action="store_true", default=None,
                   help="keep only per-episode aggregates and per-seed final returns")
    s.add_argument("--out", help="output folder (required here or in the config file)")
    s.add_argument("--shard", metavar="i/N", help="run only chunks with index %% N == i")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")

    r = sub.add_parser("report", help="print statistics tables and write figures",
                       formatter_class=fmt, epilog=REPORT_EXAMPLES,
                       description="Summarise a finished sweep folder (or a result .nc file).")
    r.add_argument("dir", metavar="DIR", help="sweep output folder or result file")
    r.add_argument("--last", type=int, default=100,
                   help="episodes averaged into the final return (default 100)")
    r.add_argument("--window", type=int, default=None,
                   help="episodes per point of the learning curves (default: about 100 points)")
    r.add_argument("--no-figures", action="store_true", help="print the tables only")

    m = sub.add_parser("merge", help="merge finished chunks (e.g. of shards) into result.nc",
                       formatter_class=fmt, epilog=MERGE_EXAMPLES,
                       description="Merge the chunks of DIR into DIR/result.nc once every "
                                   "chunk exists.")
    m.add_argument("dir", metavar="DIR", help="sweep output folder")
    return parser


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
        return float(text)
    except ValueError:
        raise CLIError(f"{what}: cannot read {text!r} as {kind.__name__}") from None


def _split(text: str, what: str) -> list[str]:
    parts = [p.strip() for p in str(text).split(",")]
    if any(not p for p in parts):
        raise CLIError(f"{what}: empty item in {text!r}")
    return parts


def _floats(text: Any, what: str) -> Any:
    if not isinstance(text, str):
        return text
    values = [_number(p, float, what) for p in _split(text, what)]
    return values if len(values) > 1 else values[0]


def _numbers(text: Any, kind: type, what: str) -> Any:
    """``"0,5"`` -> ``[0, 5]`` (a sweep axis), ``"5"`` -> ``5``; TOML values pass through."""
    if not isinstance(text, str):
        return text
    values = [_number(p, kind, what) for p in _split(text, what)]
    return values if len(values) > 1 else values[0]


def _epsilons(text: Any) -> Any:
    if not isinstance(text, str):
        return text
    values = _split(text, "--epsilon")
    return values if len(values) > 1 else values[0]


def _param_values(env: Any, name: str, text: Any) -> Any:
    if not isinstance(text, str):
        return text
    dtype = env.param_dtype(name)
    kind = bool if dtype == np.bool_ else int if np.issubdtype(dtype, np.integer) else float
    what = f"environment parameter {name}"
    if env.param_shape(name) == ():
        values = [_number(p, kind, what) for p in _split(text, what)]
        return values if len(values) > 1 else values[0]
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


def _normalize(raw: dict[str, Any], source: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in raw.items():
        k = key.replace("-", "_")
        k = _KEY_ALIASES.get(k, k)
        if k not in _TOML_KEYS:
            raise CLIError(f"{source}: unknown key {key!r}{suggest(k, _TOML_KEYS)}")
        out[k] = value
    return out


def _read_toml(path: str) -> dict[str, Any]:
    try:
        with open(path, "rb") as f:
            return _normalize(tomllib.load(f), path)
    except OSError as err:
        raise CLIError(f"cannot read config file {path!r}: {err.strerror}") from None
    except tomllib.TOMLDecodeError as err:
        raise CLIError(f"config file {path!r} is not valid TOML: {err}") from None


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


def _sweep_options(args: argparse.Namespace, extra: list[str]) -> dict[str, Any]:
    opts: dict[str, Any] = _read_toml(args.config) if args.config else {}
    cli = {
        "env": args.env, "algo": args.algo, "alpha": args.alpha, "gamma": args.gamma,
        "epsilon": args.epsilon, "n_seeds": args.seeds, "chunk_seeds": args.chunk_seeds,
        "n_episodes": args.episodes, "max_steps": args.max_steps, "seed": args.seed,
        "tie_break": args.tie_break, "q_init": args.q_init, "discounted": args.discounted,
        "summary_only": args.summary_only, "out": args.out, "shard": args.shard,
    }
    opts.update({k: v for k, v in cli.items() if v is not None})
    env_args = dict(opts.pop("env_args", {}) or {})
    for item in args.env_arg:
        k, v = _key_value(item, "--env-arg")
        env_args[k] = _literal(v)
    name = opts.pop("env", "simple")
    if name not in REGISTRY:
        raise CLIError(f"unknown environment {name!r}{suggest(str(name), REGISTRY)}; "
                       f"choose one of {', '.join(REGISTRY)}")
    try:
        env = jaxgrid.make(name, **env_args)
    except TypeError as err:
        raise CLIError(f"environment {name!r}: {err}") from None
    params = dict(opts.pop("env_params", {}) or {})
    given = [_key_value(item, "--param") for item in args.param] + _extra_params(extra)
    known = env.param_names()
    for key, value in given:
        if key not in known:
            listed = ", ".join(known) or "none"
            raise CLIError(f"unknown option or parameter --{key.replace('_', '-')}"
                           f"{suggest(key, known)} ({name} parameters: {listed})")
        params[key] = value
    for key in list(params):
        if key not in known:
            raise CLIError(f"{name} has no parameter {key!r}{suggest(key, known)}")
        params[key] = _param_values(env, key, params[key])
    out = opts.pop("out", None)
    if not out:
        raise CLIError("no output folder: give --out DIR (or 'out' in the config file)")
    kwargs: dict[str, Any] = {
        "env": env,
        "env_params": params or None,
        "alpha": _floats(opts.pop("alpha", 0.1), "--alpha"),
        "gamma": _floats(opts.pop("gamma", 0.99), "--gamma"),
        "epsilon": _epsilons(opts.pop("epsilon", 0.1)),
        "n_seeds": opts.pop("n_seeds", 1000),
        "n_episodes": opts.pop("n_episodes", 1000),
        "max_steps": opts.pop("max_steps", 100),
    }
    for flag, key, kind in _EXTRA_OPTIONS:
        value = getattr(args, key)
        if value is None:
            value = opts.pop(key, None)
        else:
            opts.pop(key, None)
        if value is not None:
            kwargs[key] = _numbers(value, kind, flag)
    kwargs["chunk_seeds"] = opts.pop("chunk_seeds", min(1024, int(kwargs["n_seeds"])))
    kwargs.update(opts)
    kwargs["out_dir"] = out
    return kwargs


# --- commands -------------------------------------------------------------------------------
def _cmd_sweep(args: argparse.Namespace, extra: list[str]) -> int:
    from jaxgrid import sweep

    kwargs = _sweep_options(args, extra)
    out = kwargs.pop("out_dir")
    shard = kwargs.get("shard")
    algo = kwargs.get("algo", "q_learning")
    check_extra(algo, {key: kwargs.get(key) for _, key, _ in _EXTRA_OPTIONS})
    result = sweep.run_sweep(out, progress=not args.no_progress, **kwargs)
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
    print(result.summary(last=min(100, result.n_episodes)))
    print(f"wrote {Path(out) / sweep.RESULT}")
    return 0


def _cmd_merge(args: argparse.Namespace) -> int:
    from jaxgrid import sweep

    result = sweep.merge(args.dir)
    name = sweep.SUMMARY if not isinstance(result, jaxgrid.Result) else sweep.RESULT
    print(f"wrote {Path(args.dir) / name}")
    return 0


def _load_for_report(path: Path):
    from jaxgrid import io, sweep

    if path.is_file():
        return io.load(path), path.parent
    if (path / sweep.RESULT).exists():
        return io.load(path / sweep.RESULT), path
    if (path / sweep.SUMMARY).exists():
        raise CLIError(f"{path} holds a summary-only sweep; report needs a full result "
                       "(rerun without --summary-only)")
    if (path / sweep.MANIFEST).exists():
        status = sweep.sweep_status(path)
        if status["missing"]:
            raise CLIError(f"sweep in {path} is incomplete ({len(status['missing'])} of "
                           f"{status['n_chunks']} chunks missing); rerun it to finish")
        return sweep.merge(path), path
    raise CLIError(f"{path} holds no jaxgrid result (no result.nc or manifest.json)")


def _setting_labels(result) -> list[str]:
    if not result.axes:
        return ["all"]
    return [", ".join(f"{a}={_short(v)}" for a, v in s.items()) for s in result.settings()]


def _short(v: Any) -> str:
    if isinstance(v, tuple | list):
        return "(" + ",".join(map(str, v)) + ")"
    return str(v)


def report_table(result, last: int = 100) -> str:
    """Per setting: mean final return with a 95% t-interval, IQM and mean length (the
    numbers of ``result.summary_frame(last)``)."""
    table = result._summary_table(max(1, min(last, result.n_episodes)))
    cols = table["columns"]
    header = [*result.axes, "seeds", f"final return (last {table['last']})", "95% CI", "IQM",
              "mean length"]
    settings = result.settings() if result.axes else [{}]
    rows = []
    for i, setting in enumerate(settings):
        lo, hi = cols["return_lo"][i], cols["return_hi"][i]
        ci = "n/a" if np.isnan(lo) else f"[{lo:.4f}, {hi:.4f}]"
        rows.append([*(_short(setting[a]) for a in result.axes), str(cols["seeds"][i]),
                     f"{cols['return_mean'][i]:.4f}", ci, f"{cols['return_iqm'][i]:.4f}",
                     f"{cols['length_mean'][i]:.2f}"])
    widths = [max(len(h), *(len(r[j]) for r in rows)) for j, h in enumerate(header)]
    lines = ["  ".join(h.rjust(w) for h, w in zip(header, widths, strict=True))]
    lines += ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    return "\n".join(lines)


def _env_from_config(config: dict[str, Any]):
    """Rebuild the environment from its recorded repr (literal arguments only), or None."""
    try:
        return env_from_config(config)
    except ValueError:
        return None


_ARROW_GLYPHS = {"^": "\u2191", ">": "\u2192", "v": "\u2193", "<": "\u2190"}


def write_figures(result, folder: Path, last: int = 100, window: int | None = None) -> list[Path]:
    """Learning curves, final-performance intervals and (grid envs) greedy policies."""
    try:
        import matplotlib
    except ImportError:
        raise CLIError("figures need matplotlib: `pip install jaxgrid[plot]` "
                       "(or use --no-figures)") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from jaxgrid import stats

    folder.mkdir(parents=True, exist_ok=True)
    written = []
    labels = _setting_labels(result)
    n, E = result.n_seeds, result.n_episodes
    returns = result.returns.reshape(-1, n, E)
    window = window or max(1, E // 100)
    window = min(window, E)

    fig, ax = plt.subplots(figsize=(7, 4.2))
    for i, label in enumerate(labels):
        if n >= 2:
            curve = stats.learning_curve(returns[i], axis_seed=0, window=window)
            x, mean, lo, hi = curve.episodes, curve.mean, curve.lo, curve.hi
        else:
            nb = E // window
            x = np.arange(nb) * window + (window - 1) / 2
            mean = returns[i, 0, : nb * window].reshape(nb, window).mean(-1)
            lo = hi = mean
        (line,) = ax.plot(x, mean, label=label, lw=1.4)
        ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.25, lw=0)
    ax.set_xlabel("episode")
    ax.set_ylabel("return" + (f" (mean of {window} episodes)" if window > 1 else ""))
    ax.set_title(f"{result.config.get('env', '')} {result.config.get('algo', '')}: "
                 f"mean over {n} seeds, 95% band", fontsize=9)
    if len(labels) > 1:
        ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    written.append(folder / "learning_curves.png")
    _save_figure(fig, written[-1])
    plt.close(fig)

    last = max(1, min(last, E))
    final = result.final_return(last).reshape(-1, n)
    fig, ax = plt.subplots(figsize=(7, 0.45 * len(labels) + 1.4))
    y = np.arange(len(labels))
    for i in range(len(labels)):
        if n >= 2:
            m, lo, hi = stats.mean_ci(final[i])
        else:
            m = lo = hi = float(final[i].mean())
        ax.errorbar([m], [y[i]], xerr=[[m - lo], [hi - m]], fmt="o", color="C0", capsize=4,
                    label="mean, 95% CI" if i == 0 else None)
        ax.plot([stats.iqm(final[i])], [y[i]], "x", color="C3",
                label="IQM" if i == 0 else None)
    ax.set_yticks(y, labels, fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel(f"final return (mean of last {last} episodes)")
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    written.append(folder / "final_performance.png")
    _save_figure(fig, written[-1])
    plt.close(fig)

    env = _env_from_config(result.config)
    if env is not None and env.grid_shape is not None:
        written.append(_policy_figure(plt, env, result, labels, folder / "policy.png"))
    return written


def _save_figure(fig, path: Path) -> None:
    """Write a PNG atomically: an interrupted save leaves no partial file."""
    from jaxgrid.io import atomic_write

    atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=120))


def _policy_figure(plt, env, result, labels, path: Path) -> Path:
    rows, cols = env.grid_shape
    S, A = env.n_states, env.n_actions
    greedy = result.greedy_policy().reshape(-1, result.n_seeds, S)
    counts = np.stack([(greedy == a).sum(axis=1) for a in range(A)], axis=-1)  # [set, S, A]
    majority = counts.argmax(-1)
    share = counts.max(-1) / result.n_seeds
    try:
        terminal = np.asarray(env.model().terminal, bool)
    except NotImplementedError:
        terminal = np.zeros(S, bool)
    glyphs = [_ARROW_GLYPHS.get(g, g) for g in env.action_glyphs] or [str(a) for a in range(A)]
    k = min(len(labels), 12)
    ncol = min(k, 3)
    nrow = -(-k // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(ncol * (cols * 0.45 + 0.6),
                                                  nrow * (rows * 0.45 + 0.8)), squeeze=False)
    for i in range(nrow * ncol):
        ax = axes[i // ncol][i % ncol]
        ax.axis("off")
        if i >= k:
            continue
        ax.imshow(share[i].reshape(rows, cols), cmap="Greens", vmin=0, vmax=1)
        for s in range(S):
            r, c = divmod(s, cols)
            text = "\u25a0" if terminal[s] else glyphs[majority[i, s]]
            ax.text(c, r, text, ha="center", va="center", fontsize=10)
        ax.set_title(labels[i], fontsize=7)
    fig.suptitle("greedy action (majority over seeds; shade = agreement)", fontsize=8)
    fig.tight_layout()
    _save_figure(fig, path)
    plt.close(fig)
    return path


def _cmd_report(args: argparse.Namespace) -> int:
    if args.last < 1:
        raise CLIError(f"--last must be a positive integer, got {args.last}")
    result, folder = _load_for_report(Path(args.dir))
    cfg = result.config
    print(f"{cfg.get('env')} {cfg.get('algo')}: {result.n_seeds} seeds x "
          f"{result.n_episodes} episodes, max_steps={cfg.get('max_steps')}, "
          f"seed={cfg.get('seed')}")
    print(report_table(result, args.last))
    if not args.no_figures:
        for p in write_figures(result, folder / "figures", args.last, args.window):
            print(f"wrote {p}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``jaxgrid`` command; returns the exit status."""
    parser = _build_parser()
    args, extra = parser.parse_known_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    if extra and args.command != "sweep":
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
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
        return _cmd_report(args)
    except KeyboardInterrupt:
        print("jaxgrid: interrupted; rerun the same command to resume", file=sys.stderr)
        return 130
    except (CLIError, ValueError, TypeError, OSError, ImportError, FloatingPointError,
            KeyError, MemoryError) as err:
        message = " ".join(str(err).split()) or type(err).__name__
        print(f"jaxgrid {args.command}: error: {message}", file=sys.stderr)
        return 2
    finally:
        warnings.showwarning = old_show


if __name__ == "__main__":
    sys.exit(main())
