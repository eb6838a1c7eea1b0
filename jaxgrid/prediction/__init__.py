"""Prediction: value learners of a fixed policy against the exact ``v_pi``, per episode.

``jaxgrid.predict`` runs a value learner (TD(0), constant-alpha Monte Carlo, n-step TD,
TD(lambda) with accumulating, replacing or dutch traces, true online TD(lambda), the
offline lambda-return algorithm, off-policy Monte Carlo with ordinary or weighted
importance sampling, batch TD(0) and batch Monte Carlo) for thousands of runs of every
setting of a sweep in one compiled call, and records the RMS error of each run's values
against the exact ``v_pi`` after every episode (:class:`PredictionResult`, saved by its
``save`` and read back by :func:`load`). Learners follow the small :class:`ValueLearner`
protocol (:mod:`jaxgrid.prediction.protocol`); :func:`prepare` checks a call without
running it. Studies on disk, resumable and sharded: :func:`jaxgrid.sweep.run_prediction_sweep`
and ``jaxgrid predict``.
"""

from __future__ import annotations

from jaxgrid.prediction.api import LEARNERS, WEIGHTINGS, PredictionPlan, predict, prepare
from jaxgrid.prediction.protocol import Context, Episode, Step, ValueLearner, step_at
from jaxgrid.prediction.result import PredictionResult, load

__all__ = ["LEARNERS", "WEIGHTINGS", "Context", "Episode", "PredictionPlan",
           "PredictionResult", "Step", "ValueLearner", "load", "predict", "prepare", "step_at"]
