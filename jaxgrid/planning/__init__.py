"""Planning and learning in worlds that change (Sutton & Barto, chapter 8).

A :class:`World` is a maze whose map switches at given time steps of a continuing run
(the blocking and shortcut mazes of Figures 8.4 and 8.5); :func:`run` plays tabular
Dyna-Q and Dyna-Q+ (:mod:`jaxgrid.planning.dyna`) and prioritized sweeping
(:mod:`jaxgrid.planning.sweeping`), pure functions of one run ``vmap``-ed over every run
of every setting of a sweep in one compiled loop (:mod:`jaxgrid.planning.loop`), and
returns a :class:`PlanningResult` with the cumulative reward and episodes per time step
(and the updates made, for prioritized sweeping). :mod:`jaxgrid.planning.trajectory` is
Figure 8.8's trajectory sampling on random tasks drawn per run::

    from jaxgrid import planning
    res = planning.run("dyna_q_plus", planning.World.blocking(), n_steps=3000, n=10,
                       alpha=1.0, kappa=1e-4, n_runs=20)
    print(res.summary())
"""

from jaxgrid.planning import dyna, sweeping, trajectory
from jaxgrid.planning.experiment import LEARNERS, run
from jaxgrid.planning.result import PlanningResult, load
from jaxgrid.planning.world import World

__all__ = ["LEARNERS", "PlanningResult", "World", "dyna", "load", "run", "sweeping",
           "trajectory"]
