"""What every subcommand of the ``jaxgrid`` command shares: its error type, its parser class,
did-you-mean hints and the reading of negative values after a flag."""

from __future__ import annotations

import argparse
import difflib
import re
from collections.abc import Collection
from typing import Any, NoReturn

from jaxgrid import learners

#: The help layout of every (sub)command: descriptions and examples keep their lines.
RAW = argparse.RawDescriptionHelpFormatter

#: A token that starts with a minus and then a digit (or ``.digit``) is a value, never a
#: flag: no flag of the command starts so (``-1,1``, ``-.5``, ``-1e-3,0``).
_NEGATIVE_VALUE = re.compile(r"-\.?\d")


class CLIError(Exception):
    """A user error: printed as one line, exit status 2."""


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors end with a pointer to ``--help``; abbreviated flags are
    refused, because an unknown ``--NAME`` of ``sweep`` is an environment parameter."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    """The subcommands' parsers of ``parser`` by name (none for a parser without any)."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def option_strings(parser: argparse.ArgumentParser) -> list[str]:
    """Every option string of ``parser`` (for did-you-mean)."""
    return [f for action in parser._actions for f in action.option_strings]


def value_flags(parser: argparse.ArgumentParser) -> set[str]:
    """The flags of ``parser``'s subcommands that take one value (``nargs`` unset: not the
    switches such as ``--no-progress``, whose ``nargs`` is 0)."""
    return {f for sub in subparsers(parser).values() for action in sub._actions
            if action.nargs is None for f in action.option_strings}


def join_negative_values(argv: list[str], flags: Collection[str]) -> list[str]:
    """``FLAG -1,1`` -> ``FLAG=-1,1`` for the ``flags`` that take a value.

    argparse reads a token that starts with ``-`` as a flag unless it is a plain negative
    number (``-1``, ``-0.5``), so ``--bounds -1,1`` would stop with "expected one
    argument". A token that follows such a flag and starts with a minus and a digit (or
    ``.digit``) is taken as its value; tokens after a bare ``--`` are left as they are.
    """
    out: list[str] = []
    i = 0
    while i < len(argv):
        tok = argv[i]
        if tok == "--":
            return out + argv[i:]
        if tok in flags and i + 1 < len(argv) and _NEGATIVE_VALUE.match(argv[i + 1]):
            out.append(f"{tok}={argv[i + 1]}")
            i += 2
            continue
        out.append(tok)
        i += 1
    return out


def did_you_mean(flag: str, known: list[str]) -> str:
    """``" (did you mean --x?)"`` for the closest of ``known`` flags, else ``""``."""
    match = difflib.get_close_matches(flag.split("=", 1)[0], known, n=1, cutoff=0.6)
    return f" (did you mean {match[0]}?)" if match else ""


def unknown_algorithm(algo: str) -> str:
    """The message for a learner name that is not registered, with the closest name."""
    match = difflib.get_close_matches(algo, list(learners.REGISTRY), n=1, cutoff=0.6)
    hint = f"did you mean {match[0]!r}, or forget --import MODULE?" if match \
        else "did you forget --import MODULE?"
    return f"unknown algorithm {algo!r} ({hint}); registered: {', '.join(learners.REGISTRY)}"
