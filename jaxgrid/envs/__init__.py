"""Environments: pure functions over integer state arrays, and a small registry."""

from __future__ import annotations

from jaxgrid.envs.base import Environment, EnvState, TabularModel
from jaxgrid.envs.blackjack import Blackjack
from jaxgrid.envs.bridges import from_gymnasium, to_gymnasium
from jaxgrid.envs.changing import Changing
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
from jaxgrid.envs.registry import REGISTRY, env_from_config, from_record, make
from jaxgrid.envs.simple import SimpleGridWorld
from jaxgrid.envs.spaces import Discrete
from jaxgrid.envs.stochastic import StochasticGridWorld
from jaxgrid.envs.tabular import TabularMDP
from jaxgrid.envs.windy import WindyGridWorld

__all__ = [
    "REGISTRY",
    "Blackjack",
    "BlockingMaze",
    "Changing",
    "CliffWalking",
    "Discrete",
    "DynaMaze",
    "EnvState",
    "Environment",
    "ExplicitMDP",
    "FrozenLake",
    "RandomFrozenLake",
    "RandomMDP",
    "RandomWalk",
    "MaximizationBias",
    "Maze",
    "OneStateMDP",
    "ShortCorridor",
    "ShortcutMaze",
    "SimpleGridWorld",
    "StochasticGridWorld",
    "TabularMDP",
    "TabularModel",
    "WindyGridWorld",
    "env_from_config",
    "from_gymnasium",
    "from_record",
    "make",
    "to_gymnasium",
]
