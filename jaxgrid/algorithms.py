"""The learners :func:`jaxgrid.train` knows, and the hyperparameters each one takes.

Two compiled loops run them:

* :mod:`jaxgrid.loop`, the auto-resetting step loop, runs the one-step learners whose
  update needs only the current transition: the TD family and Dyna-Q.
* :mod:`jaxgrid.episodic` runs the learners that update from whole episodes (Monte Carlo
  control, REINFORCE) and one-step actor-critic (softmax policy, two tables).

Every learner takes ``alpha``, ``gamma`` and ``epsilon``-or-``temperature``; the extra
hyperparameters below are keyword arguments of :func:`jaxgrid.train`, sweepable like
``alpha`` (a list is a sweep axis, placed after the ``env_params`` axes).
"""

from __future__ import annotations

import math
from typing import Any

from jaxgrid.validation import as_sweep_list, check_in_range, check_int

#: Learners run by the step loop (:mod:`jaxgrid.loop`).
LOOP_ALGORITHMS = ("q_learning", "sarsa", "expected_sarsa", "double_q_learning", "dyna_q")
#: Learners run episode by episode (:mod:`jaxgrid.episodic`).
EPISODIC_ALGORITHMS = ("reinforce", "actor_critic", "mc_control")
ALGORITHMS = LOOP_ALGORITHMS + EPISODIC_ALGORITHMS
#: Learners with a softmax policy: they take ``temperature`` and ignore ``epsilon``.
SOFTMAX = ("reinforce", "actor_critic")

#: Hyperparameters of each learner beyond alpha, gamma and epsilon (in sweep-axis order).
EXTRA_PARAMS: dict[str, tuple[str, ...]] = {
    "dyna_q": ("planning_steps",),
    "reinforce": ("temperature", "alpha_baseline"),
    "actor_critic": ("temperature", "alpha_critic"),
}
DEFAULTS: dict[str, Any] = {
    "planning_steps": 0,
    "temperature": 1.0,
    "alpha_baseline": 0.1,
    "alpha_critic": 0.1,
}
MAX_PLANNING_STEPS = 100_000


def check_extra(algo: str, given: dict[str, Any]) -> dict[str, tuple[list[Any], bool]]:
    """Validate the learner-specific arguments (``None`` = not given).

    Returns ``{name: (values, swept)}`` for the parameters ``algo`` uses, defaults filled
    in. Raises ``ValueError`` for an argument ``algo`` does not use or a bad value.
    """
    uses = EXTRA_PARAMS.get(algo, ())
    for name, value in given.items():
        if value is not None and name not in uses:
            users = [a for a, names in EXTRA_PARAMS.items() if name in names]
            raise ValueError(
                f"{name} is not used by algorithm {algo!r} (got {name}={value!r}); it applies "
                f"to {', '.join(map(repr, users))}"
            )
    out: dict[str, tuple[list[Any], bool]] = {}
    for name in uses:
        raw = given.get(name)
        values, swept = as_sweep_list(name, DEFAULTS[name] if raw is None else raw)
        checked: list[Any] = []
        for i, v in enumerate(values):
            item = f"{name}[{i}]" if swept else name
            if name == "planning_steps":
                n = check_int(item, v, minimum=0)
                if n > MAX_PLANNING_STEPS:
                    raise ValueError(f"{item} must be at most {MAX_PLANNING_STEPS}, got {n}")
                checked.append(n)
            elif name == "temperature":
                checked.append(check_in_range(item, v, 0.0, math.inf, lo_open=True, hi_open=True))
            elif name == "alpha_baseline":
                checked.append(check_in_range(item, v, 0.0, 1.0))
            else:  # alpha_critic
                checked.append(check_in_range(item, v, 0.0, 1.0, lo_open=True))
        out[name] = (checked, swept)
    return out
