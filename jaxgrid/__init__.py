"""jaxgrid: a JAX-vectorized batch trainer for tabular reinforcement learning.

Thousands of seeds, every epsilon schedule, step size, discount and environment
parameter of a sweep train together in one compiled call::

    import jaxgrid
    result = jaxgrid.train("stochastic", env_params={"p_success": [1.0, 0.8, 0.5]},
                           epsilon=0.1, alpha=0.1, gamma=0.99, n_episodes=2000,
                           max_steps=100, n_seeds=1000)
    print(result.summary())
"""

from jaxgrid.host import configure_host, enable_compilation_cache

# The one process-wide side effect of importing jaxgrid (jaxgrid.host documents it): one
# CPU device per core and the XLA options of jaxgrid.host.XLA_OPTIONS, set before JAX
# creates its CPU backend. JAXGRID_CPU_DEVICES=0 leaves XLA_FLAGS alone.
configure_host()

from jaxgrid import (  # noqa: E402
    bandits,
    distributed,
    envs,
    learners,
    planning,
    policy_gradient,
    schedules,
    scores,
    solvers,
    stats,
)
from jaxgrid._version import __version__  # noqa: E402, F401
from jaxgrid.distributed import devices  # noqa: E402
from jaxgrid.envs import (  # noqa: E402
    CliffWalking,
    Environment,
    ExplicitMDP,
    FrozenLake,
    SimpleGridWorld,
    StochasticGridWorld,
    TabularMDP,
    WindyGridWorld,
    make,
)
from jaxgrid.io import load, save  # noqa: E402
from jaxgrid.lazy import LazyResult  # noqa: E402
from jaxgrid.prediction import PredictionResult, predict  # noqa: E402
from jaxgrid.result import Result  # noqa: E402
from jaxgrid.training import train  # noqa: E402

__all__ = [
    "CliffWalking",
    "Environment",
    "ExplicitMDP",
    "FrozenLake",
    "LazyResult",
    "PredictionResult",
    "Result",
    "SimpleGridWorld",
    "StochasticGridWorld",
    "TabularMDP",
    "WindyGridWorld",
    "bandits",
    "devices",
    "distributed",
    "enable_compilation_cache",
    "envs",
    "learners",
    "load",
    "make",
    "planning",
    "policy_gradient",
    "predict",
    "save",
    "schedules",
    "scores",
    "solvers",
    "stats",
    "train",
]
