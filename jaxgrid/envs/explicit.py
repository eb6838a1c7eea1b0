"""The tutorial's 3-state safe/risky MDP, an explicit :class:`~jaxgrid.envs.TabularMDP`."""

from __future__ import annotations

import numpy as np

from jaxgrid.envs.tabular import TabularMDP


class ExplicitMDP(TabularMDP):
    """The tutorial's 3-state MDP: 0 start, 1 intermediate, 2 goal (terminal).

    Action 0 "safe": 0 -> 1 (reward 1), 1 -> 2 (reward 2). Action 1 "risky": from 0,
    reward 5 and the goal with probability 0.7, else back to 0; from 1, reward 10 and the
    goal with probability 0.5, else back to 0. The tutorial discounts with gamma = 0.9
    and simulates at most 20 steps; pass those to the trainer or the solvers.
    """

    name = "explicit"
    SAFE, RISKY = 0, 1

    def __init__(self) -> None:
        P = np.zeros((3, 2, 3))
        P[0, 0, 1] = 1.0
        P[0, 1, 2], P[0, 1, 0] = 0.7, 0.3
        P[1, 0, 2] = 1.0
        P[1, 1, 2], P[1, 1, 0] = 0.5, 0.5
        P[2, :, 2] = 1.0
        R = np.array([[1.0, 5.0], [2.0, 10.0], [0.0, 0.0]])
        super().__init__(P, R, terminal=[False, False, True], start=0, action_glyphs=("S", "R"))

    def __repr__(self) -> str:
        return "ExplicitMDP()"
