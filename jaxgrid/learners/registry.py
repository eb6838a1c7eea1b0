"""Which learners exist: one registry, filled by each learner's own file."""

from __future__ import annotations

from jaxgrid.learners.protocol import Learner, check_learner
from jaxgrid.validation import check_choice

#: name -> Learner, in the order they were registered (the built-ins first).
REGISTRY: dict[str, Learner] = {}


def register(learner: Learner, *, replace: bool = False) -> Learner:
    """Make ``learner`` trainable as ``jaxgrid.train(..., algo=learner.name)`` (and by
    ``jaxgrid sweep --algo``); returns it. A name is registered once unless ``replace``."""
    check_learner(learner)
    if learner.name in REGISTRY and not replace and REGISTRY[learner.name] != learner:
        raise ValueError(f"a learner named {learner.name!r} is already registered; pick "
                         "another name or pass replace=True")
    REGISTRY[learner.name] = learner
    return learner


def get(name: str) -> Learner:
    """The registered learner ``name`` (``ValueError`` with a did-you-mean hint if none)."""
    return REGISTRY[check_choice("algorithm", name, tuple(REGISTRY))]


def hyperparam_users(name: str) -> list[str]:
    """The learners that take the hyperparameter ``name``."""
    return [n for n, lr in REGISTRY.items() if any(h.name == name for h in lr.hyperparams)]
