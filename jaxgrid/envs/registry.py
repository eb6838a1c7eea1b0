"""The registered environments by name, and the one reader of environment records."""

from __future__ import annotations

import ast
from collections.abc import Mapping
from typing import Any

from jaxgrid.envs.base import Environment
from jaxgrid.envs.blackjack import Blackjack
from jaxgrid.envs.cliffwalking import CliffWalking
from jaxgrid.envs.corridor import ShortCorridor
from jaxgrid.envs.explicit import ExplicitMDP
from jaxgrid.envs.frozenlake import FrozenLake
from jaxgrid.envs.maximization_bias import MaximizationBias
from jaxgrid.envs.maze import BlockingMaze, DynaMaze, Maze, ShortcutMaze
from jaxgrid.envs.one_state import OneStateMDP
from jaxgrid.envs.random_lake import RandomFrozenLake
from jaxgrid.envs.random_mdp import RandomMDP
from jaxgrid.envs.random_walk import RandomWalk
from jaxgrid.envs.simple import SimpleGridWorld
from jaxgrid.envs.stochastic import StochasticGridWorld
from jaxgrid.envs.windy import WindyGridWorld
from jaxgrid.validation import check_choice

REGISTRY: dict[str, type[Environment]] = {
    "simple": SimpleGridWorld,
    "windy": WindyGridWorld,
    "stochastic": StochasticGridWorld,
    "explicit": ExplicitMDP,
    "frozenlake": FrozenLake,
    "random_frozenlake": RandomFrozenLake,
    "random_mdp": RandomMDP,
    "cliffwalking": CliffWalking,
    "random_walk": RandomWalk,
    "blackjack": Blackjack,
    "one_state": OneStateMDP,
    "short_corridor": ShortCorridor,
    "maximization_bias": MaximizationBias,
    "maze": Maze,
    "dyna_maze": DynaMaze,
    "blocking_maze": BlockingMaze,
    "shortcut_maze": ShortcutMaze,
    # "changing": jaxgrid.envs.changing.Changing registers itself there (it builds its
    # phases by name from this registry, so this module cannot import it)
}


def make(name: str, **kwargs: Any) -> Environment:
    """Construct a registered environment by name, e.g. ``make("frozenlake", map_name="8x8")``."""
    check_choice("environment", name, tuple(REGISTRY))
    return REGISTRY[name](**kwargs)


def env_from_config(config: Mapping[str, Any]) -> Environment:
    """The registered environment a run's config records: ``REGISTRY[config["env_name"]]``
    called with ``config["env_args"]`` (its constructor arguments, see
    :meth:`Environment.init_args`).

    Raises ``ValueError`` naming the recorded environment when it cannot be rebuilt, e.g.
    a :class:`~jaxgrid.envs.TabularMDP` (its arguments are arrays) or an environment that
    is not registered. A config written before environments recorded their arguments has
    only the repr (``config["env"]``): its keyword arguments are read as the record
    (literals only, ``ast.literal_eval``; nothing is executed).
    """
    text = str(config.get("env", ""))
    cls = REGISTRY.get(str(config.get("env_name", "")))
    why = "its env_name is not a registered environment"
    if cls is not None:
        args = config.get("env_args")
        if not isinstance(args, dict):
            args, why = _recorded_args(text)
        if args is not None:
            try:
                return cls(**args)
            except (ValueError, TypeError) as err:
                why = f"{cls.__name__} refused its arguments ({err})"
    raise ValueError(f"cannot rebuild the environment {text!r} "
                     f"(env_name={config.get('env_name')!r}) from the result's config: {why}; "
                     "pass the Environment object (env=...)")


def from_record(config: Mapping[str, Any]) -> Environment | None:
    """The environment of a saved run, as :func:`env_from_config`, or ``None`` if it
    cannot be rebuilt (a ``TabularMDP`` of arrays, an environment of your own)."""
    try:
        return env_from_config(config)
    except ValueError:
        return None


def _recorded_args(text: str) -> tuple[dict[str, Any] | None, str]:
    """The ``env_args`` record of a config that has only the repr ``Name(k=v, ...)`` (files
    written before the arguments were recorded), or ``None`` with the reason."""
    try:
        node = ast.parse(text, mode="eval").body
        if not (isinstance(node, ast.Call) and not node.args):
            return None, "it is not a constructor call with keyword arguments"
        return {kw.arg: ast.literal_eval(kw.value) for kw in node.keywords}, ""
    except (ValueError, SyntaxError, TypeError) as err:
        return None, f"its arguments are not literals ({err})"
