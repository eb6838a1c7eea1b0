"""Learners: one file each, all behind one protocol (:mod:`jaxgrid.learners.protocol`).

``jaxgrid.train(..., algo=NAME)`` trains any registered learner. The built-ins:

* step learners (the auto-resetting step loop): ``q_learning``, ``sarsa``,
  ``expected_sarsa``, ``double_q_learning``, ``dyna_q`` (``planning_steps``),
  ``q_lambda`` and ``sarsa_lambda`` (``lam``, ``trace``), ``actor_critic``
  (``temperature``, ``alpha_critic``);
* episode learners (the episode loop): ``reinforce`` (``temperature``,
  ``alpha_baseline``), ``mc_control``.

A learner of your own is a :class:`StepLearner` or an :class:`EpisodeLearner` of pure
functions (``Learner(...)`` builds either); :func:`register` it and train it by name
(docs/guides/learners.md walks through one, ``q_lambda.py``, in about 50 lines). It sees
its block through a :class:`Context` and its tables through :class:`Table` (per-lane
values ``[B]`` and rows ``[B, A]``, actions last, whatever the storage).
:mod:`jaxgrid.learners.td` holds the TD errors in rlax's notation,
:mod:`jaxgrid.learners.tabular` the Q-table building blocks the value learners share and
:mod:`jaxgrid.learners.traces` the eligibility traces.
"""

from jaxgrid.layout.tables import Table
from jaxgrid.learners import tabular, td, traces
from jaxgrid.learners.protocol import (
    Action,
    Context,
    Episode,
    EpisodeLearner,
    Hyperparam,
    Learner,
    StepLearner,
    Transition,
    choice,
    cond_update,
    integer,
    real,
)
from jaxgrid.learners.registry import REGISTRY, get, hyperparam_users, register

# The built-in learners register themselves when imported, in this order (plain imports:
# none of them imports this package back).
# isort: off
from jaxgrid.learners import (  # noqa: F401
    q_learning,
    sarsa,
    expected_sarsa,
    double_q_learning,
    dyna_q,
    q_lambda,
    sarsa_lambda,
    actor_critic,
    reinforce,
    mc_control,
)
# isort: on

#: The built-in learners' names (each defined in ``jaxgrid/learners/<name>.py``).
BUILTINS = tuple(REGISTRY)

__all__ = [
    "BUILTINS",
    "REGISTRY",
    "Action",
    "Context",
    "Episode",
    "EpisodeLearner",
    "Hyperparam",
    "Learner",
    "StepLearner",
    "Table",
    "Transition",
    "choice",
    "cond_update",
    "get",
    "hyperparam_users",
    "integer",
    "real",
    "register",
    "tabular",
    "td",
    "traces",
]
