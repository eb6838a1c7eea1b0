"""Command line: ``jaxgrid sweep``, ``predict``, ``bandit``, ``plan``, ``report``, ``merge``
and ``plan-seeds`` (also run as ``python -m jaxgrid``).

One module per subcommand (:mod:`~jaxgrid.cli.sweep`, :mod:`~jaxgrid.cli.predict`,
:mod:`~jaxgrid.cli.report`, :mod:`~jaxgrid.cli.merge`, :mod:`~jaxgrid.cli.plan_seeds`; the
two studies of chapters 2 and 8, ``bandit`` and ``plan``, share
:mod:`~jaxgrid.cli.studies`), each with its parser and the
function that runs it; :mod:`~jaxgrid.cli.command` builds the parser and dispatches. The
flags of adaptive sweeps are defined once (:mod:`~jaxgrid.cli.adaptive_flags`) and added
to each subcommand that takes them; what runs them is :mod:`~jaxgrid.cli.adaptive`.
"""

from __future__ import annotations

from jaxgrid.cli.command import build_parser, main
from jaxgrid.cli.sweep import sweep_options

__all__ = ["build_parser", "main", "sweep_options"]

#: The names these had when the command line was one module.
_build_parser, _sweep_options = build_parser, sweep_options
