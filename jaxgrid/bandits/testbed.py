"""The k-armed testbed: a new bandit problem for every run (Sutton & Barto, section 2.3).

Run ``i`` of a call plays its own instance: the arms' true values ``q*(a)`` are drawn once
per run from ``N(mean, sd)`` (``mean`` and ``sd`` are numbers or one value per arm), and
the reward of arm ``a`` at step ``t`` is ``q*_t(a) + reward_sd * Z_t`` with ``Z_t ~ N(0,
1)``. A nonstationary testbed (Exercise 2.5) moves every ``q*(a)`` by an independent
``N(0, walk_sd)`` step after each step; ``start="equal"`` starts every arm at ``mean``
(the exercise's "all the q*(a) start out equal"), ``start="normal"`` draws them as in the
stationary testbed.

Random streams. Run ``i`` owns the key ``fold_in(PRNGKey(seed), i)``
(:func:`jaxgrid.rng.lane_keys`, the same as seed ``i`` of :func:`jaxgrid.train`), and
every number it draws is a Threefry block ``threefry2x32(key, (counter, stream))``:

* :data:`INSTANCE` (``2**31 + 2**30``): ``q*_0``; counter ``j`` gives arms ``2j`` and
  ``2j + 1`` (two normals per block, :func:`jaxgrid.rng.normal_pair`);
* ``jaxgrid.rng.AGENT`` (0), counter ``t``: the learner's policy at step ``t`` (see
  :mod:`jaxgrid.bandits.learners`);
* ``jaxgrid.rng.ENV`` (3), counter ``t``: the reward noise ``Z_t`` (the first normal of
  the block's pair);
* :data:`WALK` ``+ j`` (16 + j), counter ``t``: the walk steps of arms ``2j`` and ``2j + 1``
  after step ``t``.

A run's numbers therefore depend only on ``(seed, setting, i)``, and every setting of a
sweep plays the same instance and noise in run ``i`` (common random numbers: settings are
compared paired by run). ``Z_t`` does not depend on the arm pulled: the reward of step
``t`` is ``q*_t(A_t) + reward_sd * Z_t``, distributed as the book's ``N(q*(A_t), 1)``.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxgrid import rng
from jaxgrid.rng import normal_pair
from jaxgrid.validation import check_choice, check_finite_scalar, check_int

__all__ = ["INSTANCE", "WALK", "Testbed", "normal_pair", "normals"]

#: Stream of the instance draws ``q*_0`` (far from every per-step stream).
INSTANCE = (1 << 31) + (1 << 30)
#: First stream of the nonstationary walk: arms ``2j, 2j + 1`` draw from ``WALK + j``.
WALK = rng.LEARNER_STREAM



def normals(k0: jax.Array, k1: jax.Array, counter: Any, stream: int, n: int) -> jax.Array:
    """``n`` standard normals per lane, ``[n, *lanes]``: normals ``2j`` and ``2j + 1`` from
    the block ``(counter, stream + j)`` when ``counter`` is a step, or ``(counter + j,
    stream)`` for the instance (``stream == INSTANCE``)."""
    out = []
    for j in range(-(-n // 2)):
        if stream == INSTANCE:
            words = rng.random_words(k0, k1, counter + j, stream)
        else:
            words = rng.random_words(k0, k1, counter, stream + j)
        out.extend(normal_pair(*words))
    return jnp.stack(out[:n])


@dataclasses.dataclass(frozen=True)
class Testbed:
    """The k-armed Gaussian testbed with a new instance per run (see the module docstring).

    ``k`` arms (at least 2); ``q*_0(a) ~ N(mean, sd)`` per run, ``mean`` and ``sd`` a
    number or a sequence of ``k`` values (one per arm; ``sd >= 0``); rewards ``N(q*(a),
    reward_sd)``; ``walk_sd > 0`` makes it nonstationary (a ``N(0, walk_sd)`` step of
    every arm after every step); ``start`` is ``"normal"`` (draw ``q*_0``) or ``"equal"``
    (every arm at ``mean``, Exercise 2.5). The book's testbed is ``Testbed()``; Figure
    2.5's is ``Testbed(mean=4.0)``. Every check runs here, on the host, before anything
    is compiled.
    """

    k: int = 10
    mean: Any = 0.0
    sd: Any = 1.0
    reward_sd: float = 1.0
    walk_sd: float = 0.0
    start: str = "normal"

    def __post_init__(self) -> None:
        k = check_int("k", self.k)
        if k < 2:
            raise ValueError(f"k must be an integer >= 2 (a bandit needs two arms), got {k}")
        object.__setattr__(self, "k", k)
        for name in ("mean", "sd"):
            object.__setattr__(self, name, _per_arm(name, getattr(self, name), k))
        if np.any(np.asarray(self.sd) < 0):
            raise ValueError(f"sd must be >= 0 (for every arm), got {_show(self.sd)}")
        for name in ("reward_sd", "walk_sd"):
            v = check_finite_scalar(name, getattr(self, name))
            if v < 0:
                raise ValueError(f"{name} must be >= 0, got {v}")
            object.__setattr__(self, name, v)
        check_choice("start", self.start, ("normal", "equal"))

    @property
    def stationary(self) -> bool:
        return self.walk_sd == 0.0

    def mean_array(self) -> np.ndarray:
        """``mean`` as a float32 ``[k]`` array."""
        return np.broadcast_to(np.asarray(self.mean, np.float32), (self.k,)).copy()

    def sd_array(self) -> np.ndarray:
        """``sd`` as a float32 ``[k]`` array."""
        return np.broadcast_to(np.asarray(self.sd, np.float32), (self.k,)).copy()

    def draw(self, k0: jax.Array, k1: jax.Array) -> jax.Array:
        """``q*_0`` of the runs with keys ``(k0, k1)``, float32 ``[k, *lanes]`` (traceable).

        ``mean + sd * Z`` with the instance's normals (module docstring), or ``mean`` for
        ``start="equal"``."""
        shape = (self.k,) + (1,) * jnp.ndim(k0)
        mean = jnp.asarray(self.mean_array()).reshape(shape)
        if self.start == "equal":
            return jnp.broadcast_to(mean, (self.k, *jnp.shape(k0)))
        z = normals(k0, k1, np.uint32(0), INSTANCE, self.k)
        return mean + jnp.asarray(self.sd_array()).reshape(shape) * z

    def instances(self, seed: int, runs: Any) -> np.ndarray:
        """``q*_0`` of runs ``runs`` (indices) of root seed ``seed``, float32 ``[n, k]``:
        bitwise the instances a call with that seed plays."""
        idx = np.atleast_1d(np.asarray(runs))
        if idx.ndim != 1 or not np.issubdtype(idx.dtype, np.integer) or np.any(idx < 0):
            raise ValueError(f"runs must be non-negative run indices, got {_show(runs)}")
        keys = rng.lane_keys(check_int("seed", seed, minimum=0), idx)
        return np.asarray(_draw_jit(self, keys[:, 0], keys[:, 1])).T

    def instance(self, seed: int, i: int) -> np.ndarray:
        """``q*_0`` of run ``i`` of root seed ``seed``, float32 ``[k]``."""
        return self.instances(seed, [check_int("i", i, minimum=0)])[0]

    def optimal_arms(self, q_star: Any) -> np.ndarray:
        """The best arm of each instance (``[..., k]`` -> ``[...]``; the first of equal
        ones; every arm whose value equals the maximum counts as optimal in the records)."""
        return np.argmax(np.asarray(q_star), axis=-1)


@functools.partial(jax.jit, static_argnums=0)
def _draw_jit(testbed: Testbed, k0: jax.Array, k1: jax.Array) -> jax.Array:
    return testbed.draw(k0, k1)


def _per_arm(name: str, value: Any, k: int) -> Any:
    arr = np.asarray(value, dtype=object if isinstance(value, str) else None)
    if arr.dtype == object or not np.issubdtype(arr.dtype, np.number) or arr.dtype == bool:
        raise TypeError(f"{name} must be a number or a sequence of {k} numbers, got "
                        f"{_show(value)}")
    if arr.shape not in ((), (k,)):
        raise ValueError(f"{name} must be a number or have shape ({k},) (one value per arm), "
                         f"got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {_show(value)}")
    return float(arr) if arr.shape == () else tuple(float(x) for x in arr)


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."
