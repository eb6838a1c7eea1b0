"""Policy gradient with linear-softmax policies over state-action features (Sutton &
Barto, chapter 13).

A :class:`LinearSoftmax` policy has preferences ``theta^T x(s, a)`` over features of the
pair, optionally with its smaller probability clipped (two actions); :func:`run` plays
REINFORCE (Sec. 13.3) and REINFORCE with a learned linear baseline (Sec. 13.4), updating
``theta`` in place along each episode, for every run of every setting of a sweep in one
compiled loop over blocks of lanes (:mod:`jaxgrid.policy_gradient.loop`), and returns a
:class:`PolicyGradientResult` with the total reward, length and policy of every episode::

    from jaxgrid import envs, policy_gradient as pg
    env = envs.ShortCorridor()  # Example 13.1
    policy = pg.LinearSoftmax.state_blind(env.n_states, [[0, 1], [1, 0]], [-1.47, 1.47],
                                          clip=0.05)
    res = pg.run("reinforce", env, policy, alpha=[2**-12, 2**-13], n_episodes=1000)
    print(res.summary())

Why a study of its own rather than a learner of ``jaxgrid.train``: the training engine's
learners index their tables by the environment's true state (the tabular
``"reinforce"`` learner of :mod:`jaxgrid.learners` keeps one row of logits per state),
and the learner protocol has no observation mapping. Example 13.1 is about an agent that
*cannot* tell its states apart, and the book's figures use features shared by every
state; giving the engine an observation mapping would touch every learner and both loops
for one chapter. Features as an input of a small study, like the bandits, prediction and
planning studies beside training, keep the tabular engine as it is and state the
chapter's algorithm (in-place updates along the episode, the clip) in one place.
"""

from jaxgrid.policy_gradient import loop
from jaxgrid.policy_gradient.experiment import LEARNERS, run
from jaxgrid.policy_gradient.policy import LinearSoftmax
from jaxgrid.policy_gradient.result import PolicyGradientResult

__all__ = ["LEARNERS", "LinearSoftmax", "PolicyGradientResult", "loop", "run"]
