"""Environments: pure functions over integer state arrays, and a small registry."""

from __future__ import annotations

from typing import Any

from jaxgrid.envs.base import Environment, EnvState, TabularModel
from jaxgrid.envs.bridges import from_gymnasium, to_gymnasium
from jaxgrid.envs.cliffwalking import CliffWalking
from jaxgrid.envs.frozenlake import FrozenLake
from jaxgrid.envs.simple import SimpleGridWorld
from jaxgrid.envs.spaces import Discrete
from jaxgrid.envs.stochastic import StochasticGridWorld
from jaxgrid.envs.tabular import ExplicitMDP, TabularMDP
from jaxgrid.envs.windy import WindyGridWorld
from jaxgrid.validation import check_choice

REGISTRY: dict[str, type[Environment]] = {
    "simple": SimpleGridWorld,
    "windy": WindyGridWorld,
    "stochastic": StochasticGridWorld,
    "explicit": ExplicitMDP,
    "frozenlake": FrozenLake,
    "cliffwalking": CliffWalking,
}


def make(name: str, **kwargs: Any) -> Environment:
    """Construct a registered environment by name, e.g. ``make("frozenlake", map_name="8x8")``."""
    check_choice("environment", name, tuple(REGISTRY))
    return REGISTRY[name](**kwargs)


__all__ = [
    "REGISTRY",
    "CliffWalking",
    "Discrete",
    "EnvState",
    "Environment",
    "ExplicitMDP",
    "FrozenLake",
    "SimpleGridWorld",
    "StochasticGridWorld",
    "TabularMDP",
    "TabularModel",
    "WindyGridWorld",
    "from_gymnasium",
    "make",
    "to_gymnasium",
]
