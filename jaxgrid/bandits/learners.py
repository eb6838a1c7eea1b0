"""Bandit learners as pure functions over a block of runs (Sutton & Barto, chapter 2).

Each learner is a :class:`BanditLearner`: ``init(k, hp) -> state``, ``act(state, hp, t,
x0, x1) -> actions`` and ``update(state, hp, t, actions, rewards) -> state``, in the
spirit of rlax/optax. Arrays are arm-major, ``[k, B]`` over a block of ``B`` runs (so
every operation is elementwise along the runs); ``hp`` maps each hyperparameter to its
per-run float32 values ``[B]``; ``t`` is the 0-based step (the book's ``t`` is ``t +
1``); ``x0, x1`` are the two uint32 words of the run's policy block at step ``t``
(stream ``jaxgrid.rng.AGENT``), consumed as documented per learner.

* :data:`EPSILON_GREEDY` (section 2.2-2.6): explore with probability ``epsilon`` (coin:
  the top 24 bits of ``x0`` below ``epsilon``), then a uniform arm from the top 24 bits of
  ``x1`` (``floor(u * k)``: each arm's probability within ``2**-24`` of ``1/k``);
  otherwise greedy with ties broken uniformly at random by the same ``x1`` (never used
  twice in one step: exploring and exploiting are exclusive).
* :data:`UCB` (section 2.7, eq. 2.10): ``argmax_a Q(a) + c sqrt(ln t / N(a))`` with
  ``t`` the 1-based step; an arm never tried is maximising (untried arms first, in a
  random order), ties broken at random by ``x1`` as above.
* :data:`GRADIENT` (section 2.8, eq. 2.12): soft-max over preferences ``H``, sampled by
  inverse CDF from the top 24 bits of ``x0``.

The value learners estimate ``Q`` by sample averages (``alpha="1/N"``, eq. 2.3: step
``1/N(a)``; the first reward of an arm replaces ``q0`` exactly, so ``q0`` has no effect
after an arm's first pull, as the book says) or a constant step ``alpha`` (eq. 2.5,
``q0`` weighted by ``(1 - alpha)**N``: optimistic initial values, Figure 2.3).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxgrid.rng import uniform24
from jaxgrid.validation import check_choice, check_finite_scalar, check_in_range, suggest

__all__ = [
    "EPSILON_GREEDY",
    "GRADIENT",
    "LEARNERS",
    "UCB",
    "BanditLearner",
    "GradientState",
    "Param",
    "ValueState",
    "argmax_random",
    "get",
    "softmax",
]

Array = jax.Array
SAMPLE_AVERAGE = "1/N"
BASELINES = ("including", "before", "none")


class Param(NamedTuple):
    """A learner's hyperparameter: ``check(label, value)`` returns the value as labelled
    in results (or raises naming ``label``); ``encode(label)`` its per-run float32."""

    name: str
    default: Any
    check: Callable[[str, Any], Any]
    encode: Callable[[Any], float]
    help: str


class BanditLearner(NamedTuple):
    """A bandit learner as pure functions over a block of runs (module docstring);
    ``values(state)`` is what the result reports as the final estimates (``Q`` or
    ``H``, ``[k, B]``)."""

    name: str
    params: tuple[Param, ...]
    init: Callable[[int, dict[str, Array]], Any]
    act: Callable[..., Array]
    update: Callable[..., Any]
    values: Callable[[Any], Array]


# --- building blocks --------------------------------------------------------------------


def argmax_random(values: Array, u: Array) -> Array:
    """A uniformly random maximising row of ``values [k, B]`` per run, chosen by ``u`` in
    [0, 1): the ``floor(u * ties)``-th maximiser in arm order."""
    k = values.shape[0]
    best = values[0]
    for j in range(1, k):
        best = jnp.maximum(best, values[j])
    ties = [values[j] == best for j in range(k)]
    count = sum(tie.astype(jnp.int32) for tie in ties)
    pick = jnp.minimum((u * count.astype(jnp.float32)).astype(jnp.int32), count - 1)
    idx = jnp.zeros(best.shape, jnp.int32)
    seen = jnp.zeros(best.shape, jnp.int32)
    for j in range(k):
        idx = jnp.where(ties[j] & (seen == pick), j, idx)
        seen = seen + ties[j].astype(jnp.int32)
    return idx


def uniform_arm(k: int, u: Array) -> Array:
    """``floor(u * k)`` for ``u`` in [0, 1) (clipped at ``k - 1`` against rounding)."""
    return jnp.minimum((u * np.float32(k)).astype(jnp.int32), k - 1)


def softmax(h: Array) -> Array:
    r"""``pi(a) = exp(H(a)) / sum_b exp(H(b))`` over the rows of ``h [k, B]`` (eq. 2.11),
    computed as ``exp(H - max H)`` so that large preferences do not overflow."""
    m = jnp.max(h, axis=0)
    e = jnp.exp(h - m)
    return e / jnp.sum(e, axis=0)


def one_hot(k: int, actions: Array) -> Array:
    return jnp.arange(k, dtype=jnp.int32)[:, None] == actions[None]


# --- action-value learners ----------------------------------------------------------------


class ValueState(NamedTuple):
    """``q``: the estimates ``Q(a)``; ``n``: pulls ``N(a)`` so far (float32, exact below
    2**24); both ``[k, B]``."""

    q: Array
    n: Array


def value_init(k: int, hp: dict[str, Array]) -> ValueState:
    q0 = jnp.broadcast_to(hp["q0"], (k, *hp["q0"].shape))
    return ValueState(q0, jnp.zeros_like(q0))


def value_update(state: ValueState, hp: dict[str, Array], t: Array, actions: Array,
                 rewards: Array) -> ValueState:
    r"""``Q(A) <- Q(A) + step (R - Q(A))`` (eq. 2.4 / 2.5), ``step = alpha`` or ``1/N(A)``
    (``alpha`` encoded as 0 for ``"1/N"``); a sample average's first reward is taken as
    is."""
    hot = one_hot(state.q.shape[0], actions)
    n = state.n + hot.astype(jnp.float32)
    alpha = hp["alpha"][None]
    sample_average = alpha == 0
    step = jnp.where(sample_average, 1.0 / jnp.maximum(n, 1.0), alpha)
    moved = state.q + step * (rewards[None] - state.q)
    moved = jnp.where(sample_average & (n == 1), rewards[None], moved)
    return ValueState(jnp.where(hot, moved, state.q), n)


def epsilon_greedy_act(state: ValueState, hp: dict[str, Array], t: Array, x0: Array,
                       x1: Array) -> Array:
    """Epsilon-greedy (section 2.2); the words as in the module docstring."""
    explore = uniform24(x0) < hp["epsilon"]
    u = uniform24(x1)
    return jnp.where(explore, uniform_arm(state.q.shape[0], u), argmax_random(state.q, u))


def ucb_act(state: ValueState, hp: dict[str, Array], t: Array, x0: Array,
            x1: Array) -> Array:
    r"""Upper confidence bound (eq. 2.10): :math:`A_t = \arg\max_a Q_t(a) + c\sqrt{\ln t /
    N_t(a)}`, ``t`` 1-based; untried arms are maximising (their bound is infinite)."""
    log_t = jnp.log((t + 1).astype(jnp.float32))
    bonus = hp["c"][None] * jnp.sqrt(log_t / jnp.maximum(state.n, 1.0))
    bound = jnp.where(state.n == 0, jnp.inf, state.q + bonus)
    return argmax_random(bound, uniform24(x1))


# --- gradient bandit ------------------------------------------------------------------------


class GradientState(NamedTuple):
    """``h``: preferences ``H(a)``; ``pi``: the soft-max policy of ``h`` (kept so that it
    is computed once per step); ``rbar``: the mean of the rewards so far (``[B]``)."""

    h: Array
    pi: Array
    rbar: Array


def gradient_init(k: int, hp: dict[str, Array]) -> GradientState:
    shape = (k, *hp["alpha"].shape)
    return GradientState(jnp.zeros(shape, jnp.float32), jnp.full(shape, 1.0 / k, jnp.float32),
                         jnp.zeros(shape[1:], jnp.float32))


def gradient_act(state: GradientState, hp: dict[str, Array], t: Array, x0: Array,
                 x1: Array) -> Array:
    """Arm ``a`` with ``F(a - 1) <= u < F(a)``, ``F`` the cumulative ``pi`` in arm order."""
    u = uniform24(x0)
    k = state.pi.shape[0]
    cdf = jnp.zeros_like(u)
    arm = jnp.zeros(u.shape, jnp.int32)
    for j in range(k - 1):
        cdf = cdf + state.pi[j]
        arm = arm + (u >= cdf).astype(jnp.int32)
    return arm


def gradient_update(state: GradientState, hp: dict[str, Array], t: Array, actions: Array,
                    rewards: Array) -> GradientState:
    r"""Eq. 2.12: :math:`H(a) \leftarrow H(a) + \alpha (R_t - \bar R)(\mathbb 1_{a = A_t}
    - \pi_t(a))`, which keeps :math:`\sum_a H(a)` at 0 (up to rounding).

    The baseline :math:`\bar R` (``hp["baseline"]``, the index of :data:`BASELINES`):

    * ``"including"`` (0): the mean of :math:`R_1..R_t`, updated with the current reward
      before the preferences, as the reproduction of Figure 2.5 does;
    * ``"before"`` (1): the mean of :math:`R_1..R_{t-1}`, with :math:`\bar R_1 = R_1` (the
      book's text: "up to but not including time t"), so the first step changes nothing;
    * ``"none"`` (2): 0 (Figure 2.5's "without baseline").

    The mean is a sample average (step ``1/t``), for stationary and walking testbeds.
    """
    k = state.h.shape[0]
    count = (t + 1).astype(jnp.float32)
    rbar = state.rbar + (rewards - state.rbar) / count
    kind = hp["baseline"]
    before = jnp.where(t == 0, rewards, state.rbar)
    baseline = jnp.where(kind == 0, rbar, jnp.where(kind == 1, before, 0.0))
    g = hp["alpha"] * (rewards - baseline)
    target = one_hot(k, actions).astype(jnp.float32)
    h = state.h + g[None] * (target - state.pi)
    return GradientState(h, softmax(h), rbar)


# --- hyperparameters ------------------------------------------------------------------------


def _step_size(label: str, v: Any) -> Any:
    if isinstance(v, str):
        if v.replace(" ", "").upper() == "1/N":
            return SAMPLE_AVERAGE
        raise ValueError(f"{label} must be '1/N' (sample averages) or in (0, 1], got {v!r}")
    return check_in_range(label, v, 0.0, 1.0, lo_open=True)


def _baseline(label: str, v: Any) -> str:
    if isinstance(v, bool | np.bool_):
        return "including" if v else "none"
    return check_choice(label, v, BASELINES)


def _positive(label: str, v: Any) -> float:
    x = check_finite_scalar(label, v)
    if x <= 0:
        raise ValueError(f"{label} must be a finite number > 0, got {v!r}")
    return x


def _float(label: str, v: Any) -> float:
    return check_finite_scalar(label, v)


def _nonneg(label: str, v: Any) -> float:
    x = check_finite_scalar(label, v)
    if x < 0:
        raise ValueError(f"{label} must be >= 0, got {v!r}")
    return x


_ALPHA = Param("alpha", SAMPLE_AVERAGE, _step_size,
               lambda v: 0.0 if v == SAMPLE_AVERAGE else float(v),
               "step size: '1/N' (sample averages) or a constant in (0, 1]")
_Q0 = Param("q0", 0.0, _float, float, "initial estimate Q_1(a) of every arm")

EPSILON_GREEDY = BanditLearner(
    "epsilon_greedy",
    (Param("epsilon", 0.1, lambda label, v: check_in_range(label, v, 0.0, 1.0), float,
           "exploration probability in [0, 1]"), _ALPHA, _Q0),
    value_init, epsilon_greedy_act, value_update, lambda s: s.q)
UCB = BanditLearner(
    "ucb",
    (Param("c", 2.0, _nonneg, float, "exploration weight c >= 0"), _ALPHA, _Q0),
    value_init, ucb_act, value_update, lambda s: s.q)
GRADIENT = BanditLearner(
    "gradient",
    # Not capped at 1: alpha is an ascent step, not an averaging weight (Figure 2.6 goes
    # to 4).
    (Param("alpha", 0.1, _positive, float, "preference step size > 0"),
     Param("baseline", "including", _baseline, lambda v: float(BASELINES.index(v)),
           "'including', 'before' or 'none' (True: 'including', False: 'none')")),
    gradient_init, gradient_act, gradient_update, lambda s: s.h)

LEARNERS = {x.name: x for x in (EPSILON_GREEDY, UCB, GRADIENT)}


def get(name: Any) -> BanditLearner:
    """The learner named ``name`` (one of :data:`LEARNERS`), or a ``BanditLearner``."""
    if isinstance(name, BanditLearner):
        return name
    if not isinstance(name, str) or name not in LEARNERS:
        hint = suggest(name, LEARNERS) if isinstance(name, str) else ""
        raise ValueError(f"unknown learner {name!r}{hint}; known: "
                         f"{', '.join(map(repr, LEARNERS))}")
    return LEARNERS[name]
