"""k-armed bandits with a new problem for every run (Sutton & Barto, chapter 2).

The 10-armed testbed draws a new bandit for every run, ``q*(a) ~ N(mean, sd)``, with
Gaussian rewards, stationary or walking (:class:`Testbed`); the learners are
epsilon-greedy with sample averages or a constant step and initial values ``q0``, UCB and
the gradient bandit with or without a baseline (:mod:`jaxgrid.bandits.learners`, pure
``init``/``act``/``update`` functions over a block of runs); :func:`run` plays every run of
every setting of a sweep in compiled calls (:mod:`jaxgrid.bandits.loop`) and returns a
:class:`BanditResult` with per-step records, or per-step means and variances across runs
merged chunk by chunk for 10^5-10^6 runs::

    from jaxgrid import bandits
    res = bandits.run("epsilon_greedy", epsilon=[0.0, 0.01, 0.1], n_runs=2000, n_steps=1000)
    print(res.summary())
"""

from jaxgrid.bandits import learners
from jaxgrid.bandits.experiment import AUTO_FULL_LIMIT, run
from jaxgrid.bandits.learners import BanditLearner
from jaxgrid.bandits.result import BanditResult, Study, load
from jaxgrid.bandits.testbed import Testbed

__all__ = ["AUTO_FULL_LIMIT", "BanditLearner", "BanditResult", "Study", "Testbed",
           "learners", "load", "run"]
