"""The random-walk studies of chapters 6, 7 and 12: error curves against the step size.

The book's parameter studies on the 19-state walk (Figures 7.2, 12.3, 12.6, 12.8) plot the
RMS error over the states, averaged over the first 10 episodes and over runs, against
alpha. ``alpha = 0`` learns nothing, so its error is the initial one in every run: it is
written exactly (``lo = hi = mean``) rather than run (``jaxgrid.predict`` takes alpha in
(0, 1]).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import _book as B
import numpy as np

import jaxgrid


def walk19():
    """The 19-state walk with rewards -1 (left) and +1 (right)."""
    return jaxgrid.make("random_walk", n=19)


def early_error(learner: str, alphas: Sequence[float], runs: int, seed: int,
                episodes: int = 10, **hyperparams: Any) -> tuple[np.ndarray, float, int]:
    """``(error [alpha, run], initial error, steps)``: each run's RMS error over the 19
    states after episodes 1..``episodes``, averaged over those episodes, V0 = 0."""
    res = jaxgrid.predict(walk19(), learner, alpha=[a for a in alphas if a > 0], gamma=1.0,
                          v_init=0.0, n_episodes=episodes, n_runs=runs, seed=seed,
                          env_params={"left_reward": -1.0}, **hyperparams)
    err = res.rms[..., 1:episodes + 1].mean(-1)
    initial = float(res.rms.reshape(-1, res.rms.shape[-1])[0, 0])
    return err.reshape(-1, runs), initial, int(res.steps.sum())


def alpha_curve(curves: B.Curves, series: str, alphas: Sequence[float], err: np.ndarray,
                initial: float, runs: int) -> None:
    """One curve of a parameter study: alpha = 0 exact, the others over runs."""
    live = [a for a in alphas if a > 0]
    if len(live) < len(alphas):
        curves.constant("rms_error", series, 0.0, initial, runs)
    curves.runs("rms_error", series, live, err.T)


def best(curves: B.Curves, series: str) -> tuple[float, float]:
    """``(alpha, mean error)`` at the curve's minimum."""
    x, m = curves.lookup("rms_error", series)
    return float(x[np.argmin(m)]), float(m.min())
