r"""Linear-softmax policies over state-action features (Sutton & Barto 2018, Sec. 13.1).

The policy's preferences are linear in features of the pair, :math:`h(s, a, \theta) =
\theta^\top x(s, a)`, and its probabilities their softmax (eq. 13.2),

.. math:: \pi(a \mid s, \theta) = e^{h(s, a, \theta)} / \textstyle\sum_b e^{h(s, b, \theta)},

with the eligibility vector (eq. 13.9)
:math:`\nabla \ln \pi(a \mid s, \theta) = x(s, a) - \sum_b \pi(b \mid s, \theta) x(s, b)`.

*Clip* (two actions only; the book's corridor code): when the smaller probability is
below ``clip`` it is raised to ``clip`` and the other set to ``1 - clip``, so that no
policy becomes deterministic and every episode of the short corridor ends. The
eligibility vector then uses the clipped probabilities in the sum, as the reference code
does (it is not the gradient of the clipped policy, which is 0 there). ``clip = 0`` is the
plain softmax.

Features that are the same in every state (:meth:`LinearSoftmax.state_blind`) make a
policy that cannot tell the states apart: Example 13.1's agent, whose states all look
alike.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxgrid.validation import check_in_range


class LinearSoftmax:
    """A linear-softmax policy: ``features[s, a]`` = :math:`x(s, a)` (``[S, A, d]``), the
    initial weights ``theta0`` (``[d]``) and the ``clip`` of the smaller probability (in
    ``[0, 0.5)``; two actions only when positive). See the module docstring.

    Everything is checked here, before anything is compiled; the arrays are kept as
    read-only float32 copies.
    """

    def __init__(self, features: Any, theta0: Any, clip: float = 0.0) -> None:
        x = np.asarray(features)
        if x.ndim != 3 or 0 in x.shape or not np.issubdtype(x.dtype, np.number):
            raise ValueError(f"features must be a numeric [S, A, d] array, got shape "
                             f"{x.shape} ({x.dtype})")
        if not np.all(np.isfinite(x)):
            raise ValueError("features must be finite")
        theta = np.asarray(theta0)
        if theta.shape != (x.shape[2],) or not np.issubdtype(theta.dtype, np.number):
            raise ValueError(f"theta0 must be a numeric [d] = [{x.shape[2]}] array (one "
                             f"weight per feature), got shape {theta.shape}")
        if not np.all(np.isfinite(theta)):
            raise ValueError(f"theta0 must be finite, got {theta.tolist()}")
        self.clip = check_in_range("clip", clip, 0.0, 0.5, hi_open=True)
        if self.clip > 0 and x.shape[1] != 2:
            raise ValueError(f"clip={clip!r} needs two actions (the smaller probability is "
                             f"raised); these features have {x.shape[1]}: use clip=0")
        self.features = _frozen(x.astype(np.float32))
        self.theta0 = _frozen(theta.astype(np.float32))
        #: Whether every state has the same features (the loop then skips the lookup).
        self.blind = bool(np.all(self.features == self.features[:1]))

    @classmethod
    def state_blind(cls, n_states: int, action_features: Any, theta0: Any,
                    clip: float = 0.0) -> LinearSoftmax:
        """``x(s, a) = action_features[a]`` in every one of ``n_states`` states: a policy
        that cannot tell the states apart."""
        a = np.asarray(action_features)
        if a.ndim != 2:
            raise ValueError(f"action_features must be an [A, d] array, got shape {a.shape}")
        return cls(np.broadcast_to(a, (int(n_states), *a.shape)), theta0, clip)

    @property
    def n_states(self) -> int:
        return int(self.features.shape[0])

    @property
    def n_actions(self) -> int:
        return int(self.features.shape[1])

    @property
    def n_features(self) -> int:
        return int(self.features.shape[2])

    def probs(self, theta: Any, s: int) -> np.ndarray:
        """``pi(a | s, theta)`` for every action ``a`` (clipped; float64, on the host): for
        reading results."""
        h = self.features[s].astype(np.float64) @ np.asarray(theta, np.float64)
        e = np.exp(h - h.max())
        return clip_probs_np(e / e.sum(), self.clip)

    def record(self) -> dict[str, Any]:
        return {"features": self.features.tolist(), "theta0": self.theta0.tolist(),
                "clip": self.clip}

    def __repr__(self) -> str:
        return (f"LinearSoftmax(S={self.n_states}, A={self.n_actions}, d={self.n_features}, "
                f"clip={self.clip:g}{', state-blind' if self.blind else ''})")


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a)
    a.flags.writeable = False
    return a


def clip_probs_np(pi: np.ndarray, clip: float) -> np.ndarray:
    """The clip of the module docstring, on the host (two actions)."""
    if clip > 0 and pi.min() < clip:
        out = np.full_like(pi, 1.0 - clip)
        out[np.argmin(pi)] = clip
        return out
    return pi


def probs(x_s: jax.Array, theta: jax.Array, clip: float) -> jax.Array:
    """``pi(. | s)`` ``[A, B]`` from the features of each lane's state ``x_s`` ``[A, d, B]``
    (or ``[A, d, 1]``) and weights ``theta`` ``[d, B]``, clipped as the module docstring
    says (ties of the two probabilities: the first action counts as the smaller, as
    ``argmin`` does)."""
    h = jnp.sum(x_s * theta[None], axis=1)  # [A, B]
    pi = jax.nn.softmax(h, axis=0)
    if clip > 0:
        lo = jnp.float32(clip)
        first_smaller = pi[0] <= pi[1]
        low = jnp.minimum(pi[0], pi[1]) < lo
        p0 = jnp.where(low, jnp.where(first_smaller, lo, 1 - lo), pi[0])
        p1 = jnp.where(low, jnp.where(first_smaller, 1 - lo, lo), pi[1])
        pi = jnp.stack([p0, p1])
    return pi


def eligibility(x_s: jax.Array, pi: jax.Array, a: jax.Array) -> jax.Array:
    """``x(s, a) - sum_b pi(b|s) x(s, b)`` ``[d, B]`` (eq. 13.9 with the probabilities
    ``pi`` ``[A, B]`` as given, clipped or not)."""
    A = pi.shape[0]
    chosen = sum(jnp.where(a == j, x_s[j], 0.0) for j in range(A))
    return chosen - jnp.sum(pi[:, None] * x_s, axis=0)
