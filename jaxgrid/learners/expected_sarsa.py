"""Expected SARSA (Sutton & Barto 2018, Sec. 6.6).

``Q(s, a) += alpha * (r + gamma * (1 - terminated) * sum_a' pi(a'|s') Q(s', a') - Q(s, a))``
with ``pi`` the epsilon-greedy policy of the current episode's epsilon (greedy part: the
first maximum), acting with the same policy.
"""

from __future__ import annotations

from jaxgrid.learners import tabular, td
from jaxgrid.learners.protocol import Context, Learner, Transition
from jaxgrid.learners.registry import register


def evaluate(ctx: Context, st: tabular.QState, tr: Transition) -> tuple:
    q_next = tabular.next_row(ctx, st.q, tr.s2)
    probs = td.epsilon_greedy_probs(q_next, tr.eps)
    error = td.expected_sarsa(st.row, tr.a, tr.r, tr.discount, q_next, probs)
    return tabular.step_size(ctx, tr, error), q_next


LEARNER = register(Learner(
    name="expected_sarsa", init=tabular.init, act=tabular.act, evaluate=evaluate,
    apply=tabular.apply, values=tabular.values, doc=__doc__))
