"""Every training setting, defined once.

A :class:`Setting` holds a setting's name (the keyword of :func:`jaxgrid.train`, its key in
TOML files and in the saved config record), default, validation, role and command-line
flag. A learner's own hyperparameters are :class:`~jaxgrid.learners.Hyperparam` next to
its code and join these. ``train()``, ``run_sweep``, the ``jaxgrid`` command's parser,
its TOML reader and the config record all derive from this one list; no other module
names a setting's default or its flag.

Roles: a *sweep* setting is a per-lane traced value, and a list of values is a sweep axis
(so new values never recompile); a *static* setting is compiled structure; a *run*
setting only says how the run executes (devices, chunking, progress bars), never what it
computes, so it is neither recorded with the results nor compared when a sweep resumes.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from jaxgrid import learners
from jaxgrid.validation import check_choice, check_in_range, check_int, suggest

SWEEP, STATIC, RUN = "sweep", "static", "run"
#: Default budget (bytes) for what one compiled call holds on the device (its lanes'
#: records and tables); larger sweeps run as several equal calls. Calls of at most 256
#: MiB reuse their device buffers instead of touching fresh memory: 10^5 seeds x 1000
#: episodes of the 4x4 grid took 4.3-4.6 s in calls of 128-512 MiB and 5.0-7.1 s in one
#: 830 MiB call.
DEFAULT_MEMORY_BUDGET = 256 * 1024**2


@dataclass(frozen=True)
class Setting:
    """One setting of a training run (see the module docstring)."""

    name: str
    default: Any
    help: str
    role: str = STATIC
    check: Callable[[str, Any], Any] | None = None  # one value -> normalised, or raise
    cli: str | None = None  # flag; default "--" + name with dashes; "" = none
    cli_type: type = str  # how one comma-separated item is read
    aliases: tuple[str, ...] = ()  # other TOML keys for it
    #: the help of its flag where the command line differs from ``train()`` (another
    #: default, values it cannot take); ``None``: ``help``
    cli_help: str | None = None

    @property
    def flag(self) -> str:
        return self.cli if self.cli is not None else "--" + self.name.replace("_", "-")


def _positive_int(label: str, v: Any) -> int:
    return check_int(label, v, minimum=1)


def _nonneg_int(label: str, v: Any) -> int:
    return check_int(label, v, minimum=0)


def _bool(label: str, v: Any) -> bool:
    if isinstance(v, bool | np.bool_):
        return bool(v)
    raise TypeError(f"{label} must be True or False, got {v!r}")


def _tie_break(label: str, v: Any) -> str:
    return check_choice(label, v, ("first", "random"))


def _alpha(label: str, v: Any) -> float:
    return check_in_range(label, v, 0.0, 1.0, lo_open=True)


def _gamma(label: str, v: Any) -> float:
    return check_in_range(label, v, 0.0, 1.0)


def _optional_positive_int(label: str, v: Any) -> int | None:
    return None if v is None else check_int(label, v, minimum=1)


#: The core settings, in the order of :func:`jaxgrid.train`'s keywords (sweep axes follow
#: this order, then ``env_params`` keys, then the learner's hyperparameters).
SETTINGS: tuple[Setting, ...] = (
    Setting("algo", "q_learning", "learner (a registered name, see jaxgrid.learners)"),
    Setting("alpha", 0.1, "step size(s) in (0, 1]; for softmax-policy learners, that of the "
            "policy (their value estimate has its own)", SWEEP, _alpha, cli_type=float),
    Setting("gamma", 0.99, "discount(s) in [0, 1]", SWEEP, _gamma, cli_type=float),
    Setting("epsilon", 0.1, "epsilon value(s) or schedule(s): 0.1, linear:START:END:EPISODES,"
            " exp:START:RATE[:FLOOR], a per-episode array", SWEEP,
            cli_help="epsilon value(s) or schedule(s): 0.1, linear:START:END:EPISODES, "
            "exp:START:RATE[:FLOOR]"),
    Setting("n_episodes", 1000, "episodes per seed", STATIC, _positive_int, "--episodes", int,
            ("episodes",)),
    Setting("max_steps", 100, "step limit per episode (truncation)", STATIC, _positive_int,
            cli_type=int),
    Setting("n_seeds", 1000, "seeds per setting", STATIC, _positive_int, "--seeds", int,
            ("seeds",)),
    Setting("seed", 0, "root random seed", STATIC, _nonneg_int, cli_type=int),
    Setting("env_params", None, "environment parameters {name: value or list of values}",
            SWEEP, cli="", aliases=("params", "env_param")),
    Setting("first_seed", 0, "index of the first seed (seeds first_seed .. first_seed + "
            "n_seeds - 1)",
            STATIC, _nonneg_int, cli_type=int),
    Setting("tie_break", "first", "greedy ties: first (np.argmax, the tutorial's) or random",
            STATIC, _tie_break),
    Setting("q_init", 0.0, "initial value of every table entry, or an array of tables",
            STATIC, cli_type=float, cli_help="initial value of every table entry"),
    Setting("discounted", False, "also record each episode's discounted return", STATIC,
            _bool, cli_type=bool),
    Setting("learn", True, "update the tables (False: run the q_init tables frozen)",
            STATIC, _bool, cli=""),
    Setting("devices", None, "number of local devices to shard seeds over (default: all)",
            RUN, cli=""),
    Setting("chunk_seeds", None, "lanes per compiled call (train) or seeds per chunk "
            "(sweep); default from memory_budget", RUN, _optional_positive_int, cli_type=int,
            aliases=("chunk",), cli_help="seeds per chunk: each chunk trains every setting "
            "for its seeds in one compiled call (default min(1024, --seeds))"),
    Setting("memory_budget", DEFAULT_MEMORY_BUDGET, "bytes one compiled call may hold on "
            "the device", RUN, _positive_int, cli=""),
    Setting("progress", None, "progress bar over compiled calls (default: when there are "
            "several)", RUN, cli=""),
)
BY_NAME = {s.name: s for s in SETTINGS}


def learner_hyperparams(algo: str) -> tuple:
    """The registered learner ``algo``'s own hyperparameters."""
    return learners.get(algo).hyperparams


def all_hyperparams() -> dict[str, Any]:
    """Every registered learner's hyperparameters by name (the first declaration wins)."""
    out: dict[str, Any] = {}
    for learner in learners.REGISTRY.values():
        for h in learner.hyperparams:
            out.setdefault(h.name, h)
    return out


def check_keywords(algo: str, given: Iterable[str], extra: Iterable[str] = ()) -> None:
    """Raise for a keyword that is no setting, or a hyperparameter ``algo`` does not take."""
    known = set(BY_NAME) | set(extra)
    own = {h.name for h in learners.get(algo).hyperparams}
    everyone = set(all_hyperparams())
    for key in given:
        if key in known or key in own:
            continue
        if key in everyone:
            users = ", ".join(map(repr, learners.hyperparam_users(key)))
            raise ValueError(f"{key} is not used by algorithm {algo!r}; it applies to {users}")
        raise TypeError(f"unexpected setting {key!r}{suggest(key, known | own | everyone)}")


def signature(extra: Iterable[inspect.Parameter] = ()) -> inspect.Signature:
    """``train``'s signature from :data:`SETTINGS` (learner hyperparameters via **kwargs)."""
    params = [inspect.Parameter("env", inspect.Parameter.POSITIONAL_OR_KEYWORD)]
    params += [inspect.Parameter(s.name, inspect.Parameter.KEYWORD_ONLY, default=s.default)
               for s in SETTINGS]
    params += list(extra)
    params.append(inspect.Parameter("hyperparams", inspect.Parameter.VAR_KEYWORD))
    return inspect.Signature(params)


def settings_doc() -> str:
    """The ``Settings:`` section of ``train``'s docstring, from the definitions."""
    lines = ["Settings (a list is a sweep axis where marked *):"]
    for s in SETTINGS:
        mark = "*" if s.role == SWEEP else " "
        lines.append(f"  {mark} {s.name} = {s.default!r}: {s.help}")
    lines.append("Learner hyperparameters (sweepable; only for the learners named):")
    for name, h in all_hyperparams().items():
        users = ", ".join(learners.hyperparam_users(name))
        lines.append(f"  * {name} = {h.default!r} ({users}): {h.help}")
    return "\n".join(lines)
