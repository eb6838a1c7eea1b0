"""Prediction: value learners of a fixed policy against the exact ``v_pi``, per episode.

``jaxgrid.predict`` runs a value learner (TD(0), constant-alpha Monte Carlo, n-step TD,
TD(lambda) with accumulating, replacing or dutch traces, true online TD(lambda), the
offline lambda-return algorithm, off-policy Monte Carlo with ordinary or weighted
importance sampling) for thousands of runs of every setting of a sweep in one compiled
call, and records the RMS error of each run's values against the exact ``v_pi`` after
every episode (:class:`PredictionResult`). Learners follow the small
:class:`ValueLearner` protocol (:mod:`jaxgrid.prediction.protocol`).
"""

from __future__ import annotations

from jaxgrid.prediction.api import LEARNERS, WEIGHTINGS, predict
from jaxgrid.prediction.protocol import Context, Episode, Step, ValueLearner, step_at
from jaxgrid.prediction.result import PredictionResult

__all__ = ["LEARNERS", "WEIGHTINGS", "Context", "Episode", "PredictionResult", "Step",
           "ValueLearner", "predict", "step_at"]
