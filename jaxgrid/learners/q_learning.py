"""Q-learning (Watkins 1989; Sutton & Barto 2018, Sec. 6.5), the tutorial's agent.

``Q(s, a) += alpha * (r + gamma * (1 - terminated) * max_a' Q(s', a') - Q(s, a))``, acting
epsilon-greedily with respect to Q (ties to the first maximum, or at random with
``tie_break="random"``). The tutorial bootstraps from ``max Q(goal)`` instead of masking
terminal states: identical, because a terminal state's values are never updated and keep
their initial value 0.
"""

from __future__ import annotations

from jaxgrid.learners import tabular, td
from jaxgrid.learners.protocol import Context, Learner, Transition
from jaxgrid.learners.registry import register


def evaluate(ctx: Context, st: tabular.QState, tr: Transition) -> tuple:
    q_next = tabular.next_row(ctx, st.q, tr.s2)
    error = td.q_learning(st.row, tr.a, tr.r, tr.discount, q_next)
    return tabular.step_size(ctx, tr, error), q_next


LEARNER = register(Learner(
    name="q_learning", init=tabular.init, act=tabular.act, evaluate=evaluate,
    apply=tabular.apply, values=tabular.values, doc=__doc__))
