"""The flags of adaptive sweeps, each defined once and added to every subcommand that takes
it: ``sweep`` (seeds in rounds until decided), ``report`` (the rule replayed on a
fixed-budget sweep) and ``plan-seeds`` (the rule simulated on a pilot).

A subcommand adds a flag with :func:`add`, overriding its default or help where the flag
means more there (``plan-seeds --max-seeds`` is the simulated rule's budget, with a
default). Only argparse is imported here: the adaptive machinery loads with the command
that runs it (:mod:`jaxgrid.cli.adaptive`).
"""

from __future__ import annotations

import argparse
from typing import Any

#: What ``--bounds`` says in every subcommand (a negative LO works in both spellings, see
#: :func:`jaxgrid.cli.common.join_negative_values`).
BOUNDS_HELP = ("range of a seed's statistic, e.g. --bounds -1,1 or --bounds=-1,1 (default: "
               "from the environment)")

#: flag -> argparse keywords, as ``jaxgrid sweep`` takes it.
FLAGS: dict[str, dict[str, Any]] = {
    "--max-seeds": {"type": int, "metavar": "N", "help": "budget of seeds per setting"},
    "--round-seeds": {"type": int, "metavar": "N", "help": "seeds per round"},
    "--confidence": {"type": float, "default": 0.95, "metavar": "C",
                     "help": "confidence of the guarantee (default 0.95)"},
    "--last": {"type": int, "metavar": "N",
               "help": "episodes averaged per seed (default min(100, episodes))"},
    "--bounds": {"metavar": "LO,HI", "help": BOUNDS_HELP},
    "--statistic": {"choices": ("final_return", "greedy_value"), "default": "final_return",
                    "help": "a seed's statistic: its mean return over the last episodes "
                            "(default) or its greedy policy's exact value (exact models only)"},
}


def add(group: Any, flag: str, **overrides: Any) -> None:
    """Add the adaptive flag ``flag`` (a key of :data:`FLAGS`) to a parser or group, with
    ``overrides`` of its argparse keywords (``metavar=None``: argparse's own, the dest in
    capitals)."""
    group.add_argument(flag, **{**FLAGS[flag], **overrides})


def add_rule(group: Any, what: str) -> None:
    """The stopping rule's flags (one of them): ``--until-halfwidth H`` or ``--decide``;
    ``what`` starts their help ("add seeds" until ...)."""
    rule = group.add_mutually_exclusive_group()
    rule.add_argument("--until-halfwidth", type=float, metavar="H",
                      help=f"{what} until every setting's interval is narrower than +/-H")
    rule.add_argument("--decide", choices=("best", "ranking"),
                      help=f"{what} until the best setting (or the full order) is decided")


def add_sweep_arguments(s: argparse.ArgumentParser) -> None:
    """The adaptive flags of ``jaxgrid sweep``."""
    a = s.add_argument_group(
        "adaptive sweep (seeds in rounds until decided; anytime-valid confidence sequences)")
    add_rule(a, "add seeds")
    for flag in FLAGS:
        add(a, flag)


def add_report_arguments(r: argparse.ArgumentParser) -> None:
    """The flags of ``jaxgrid report`` that replay an adaptive rule on a fixed sweep (its
    ``--last`` is report's own)."""
    a = r.add_argument_group(
        "how many seeds would have sufficed (replay an adaptive rule on a fixed-budget "
        "sweep, its seeds in order, in rounds)")
    add_rule(a, "seeds")
    add(a, "--round-seeds", default=10, help="seeds per round of the replay (default 10)")
    add(a, "--confidence")
    add(a, "--bounds")


def is_adaptive(args: argparse.Namespace) -> bool:
    """Whether ``sweep``'s flags ask for an adaptive sweep."""
    return (getattr(args, "until_halfwidth", None) is not None
            or getattr(args, "decide", None) is not None
            or getattr(args, "max_seeds", None) is not None)


def wants_replay(args: argparse.Namespace) -> bool:
    """Whether ``report``'s flags ask to replay an adaptive rule."""
    return (getattr(args, "until_halfwidth", None) is not None
            or getattr(args, "decide", None) is not None)


def parse_bounds(text: str | None) -> tuple[float, float] | None:
    """``"LO,HI"`` -> ``(LO, HI)``; ``None`` (not given) stays ``None``."""
    if text is None:
        return None
    try:
        lo, hi = (float(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"--bounds must look like LO,HI (two numbers), got {text!r}") from None
    return lo, hi
