r"""Batch updating (Sutton & Barto 2018, section 6.3): batch TD(0) and batch Monte Carlo.

After every episode, all the episodes seen so far are presented again and again: each
presentation (a *sweep*) computes the increments of every transition of the batch under
the current values, and the values change once per sweep, by their sum,

.. math:: V(s) \leftarrow V(s) + \alpha \sum_{t:\,S_t = s} [\,G_t - V(s)\,],

with :math:`G_t = R_{t+1} + \gamma V(S_{t+1})` (batch TD(0)) or the return from ``t``
(batch Monte Carlo, every visit), until the values converge. The book: for ``alpha``
small enough both converge "deterministically to a single answer independent of the
step-size parameter" — batch MC to the mean of the returns seen from each state, batch
TD(0) to the certainty-equivalence estimate, the exact values of the maximum-likelihood
model of the batch. The hyperparameter ``batch`` chooses how that answer is reached:

* ``"limit"`` (the default): solved directly after every episode: the mean returns, or
  the linear system :math:`N(s) V(s) - \gamma \sum_{s'} C(s,s') V(s') = R(s)` over the
  visited states (``alpha`` and ``tolerance`` are not used);
* ``"sweeps"``: the book's presentations with step ``alpha``, until a sweep would change
  the values by less than ``tolerance`` in sum, :math:`\sum_s |\alpha\,\text{inc}(s)|`
  (that sweep not applied: the reference code's rule, with ``alpha = 0.001`` and
  ``1e-3``), or after ``max_sweeps`` sweeps. Note that this rule scales with ``alpha``:
  with the reference's settings, the first sweep after a first episode of the 5-state
  walk changes TD(0)'s values by 5e-4 in sum, so batch TD stops before it moves, and the
  values it stops at can lie far from the limit while ``alpha N(s)`` is small.

The batch is kept as its sufficient statistics instead of its episodes: per state, the
visits ``N(s)``, the sum of the rewards that followed (TD) or of the returns (MC), and
for TD the counts ``C(s, s')`` of transitions into each non-terminal ``s'`` (a
truncated episode's last state included: it bootstraps). A sweep's increment is then

.. math:: \text{TD: } R(s) + \gamma \textstyle\sum_{s'} C(s,s') V(s') - N(s) V(s),
          \qquad \text{MC: } G(s) - N(s) V(s),

the same sum as the book's loop over every stored transition, added in another order
(equal to float rounding), in memory ``O(S^2)`` per run whatever the number of episodes.
States never visited keep ``v_init``. The sweeps converge when ``alpha N(s)`` stays
below 1 (MC: each sweep multiplies a state's error by ``1 - alpha N(s)``); a large
``alpha`` diverges and the run fails with a non-finite-values error, as does a TD limit
that does not exist (``gamma = 1`` and visited states that, in the batch, never reach a
terminal or an unvisited state: only truncated episodes can do that). Lanes stop
independently, so a run's numbers do not depend on the runs beside it.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from jaxgrid.learners.protocol import Hyperparam, choice, integer, real
from jaxgrid.prediction.protocol import Context, Episode, ValueLearner, over_steps, step_at
from jaxgrid.prediction.td import td_target

Array = jax.Array

MODES = ("limit", "sweeps")
MODE = Hyperparam("batch", "limit", choice(MODES), "batch updating: 'limit' solves for the "
                  "values the sweeps converge to; 'sweeps' presents the batch with step "
                  "alpha until a sweep changes less than tolerance", choices=MODES)
TOLERANCE = Hyperparam("tolerance", 1e-3, real(0.0, float("inf"), lo_open=True),
                       "batch updating: stop sweeping when a sweep changes the values by "
                       "less than this in sum (default 1e-3)")
MAX_SWEEPS = Hyperparam("max_sweeps", 100_000, integer(1, 2**31 - 1),
                        "batch updating: the most sweeps over the batch after an episode "
                        "(default 100,000)", dtype=np.int32)


class Batch(NamedTuple):
    """The values and the batch's sufficient statistics, lane-first."""

    V: Array  # float32 [B, S]
    visits: Array  # float32 [B, S]: N(s)
    sums: Array  # float32 [B, S]: rewards after (TD) or returns from (MC) each visit
    counts: Array  # float32 [B, S, S] (TD) or [B, 0, 0] (MC): C(s, s'), s' non-terminal
    sweeps: Array  # int32 [B]: sweeps made after the last episode


def _init(ctx: Context, td: bool) -> Batch:
    B, S = ctx.n_lanes, ctx.n_states
    zeros = jnp.zeros((B, S), jnp.float32)
    n = S if td else 0
    return Batch(ctx.table.to_lane_first(ctx.v0), zeros, zeros,
                 jnp.zeros((B, n, n), jnp.float32), jnp.zeros((B,), jnp.int32))


def _observe(ctx: Context, b: Batch, ep: Episode, td: bool) -> Batch:
    """The episode's transitions added to the statistics (backwards, for the returns)."""
    gamma = ctx.hp["gamma"]
    lanes = jnp.arange(ctx.n_lanes)

    def body(t: Array, c: tuple) -> tuple:
        visits, sums, counts, g = c
        st = step_at(ep, t)
        live = st.live.astype(jnp.float32)
        g = jnp.where(st.live, td_target(st.r, gamma, g), g)
        visits = visits.at[lanes, st.s].add(live)
        sums = sums.at[lanes, st.s].add(live * (st.r if td else g))
        if td:
            counts = counts.at[lanes, st.s, st.s2].add(live * st.boot)
        return visits, sums, counts, g

    g0 = jnp.zeros((ctx.n_lanes,), jnp.float32)
    visits, sums, counts, _ = over_steps(ep, body, (b.visits, b.sums, b.counts, g0),
                                         reverse=True)
    return b._replace(visits=visits, sums=sums, counts=counts)


def _sweep(ctx: Context, b: Batch, td: bool) -> Array:
    """float32 ``[B, S]``: ``alpha`` times one sweep's summed increments."""
    inc = b.sums - b.visits * b.V
    if td:
        inc = inc + ctx.hp["gamma"][:, None] * jnp.einsum("bij,bj->bi", b.counts, b.V)
    return ctx.hp["alpha"][:, None] * inc


def _limit(ctx: Context, b: Batch, td: bool) -> Array:
    """float32 ``[B, S]``: the values the sweeps converge to (unvisited states: ``V``)."""
    seen = b.visits > 0
    if not td:
        return jnp.where(seen, b.sums / jnp.where(seen, b.visits, 1.0), b.V)
    gamma = ctx.hp["gamma"][:, None, None]
    eye = jnp.eye(ctx.n_states, dtype=jnp.float32)
    # unvisited rows: V(s) = V(s), so that their values enter the visited rows' equations
    A = jnp.where(seen[:, :, None], b.visits[:, :, None] * eye - gamma * b.counts, eye)
    rhs = jnp.where(seen, b.sums, b.V)
    return jnp.linalg.solve(A, rhs[..., None])[..., 0]


def _update(ctx: Context, b: Batch, ep: Episode, td: bool) -> Batch:
    b = _observe(ctx, b, ep, td)
    tol, cap = ctx.hp["tolerance"], ctx.hp["max_sweeps"]
    limit = ctx.is_choice("batch", "limit")

    def changing(c: tuple[Array, Array, Array]) -> Array:
        return jnp.any(~c[2])

    def body(c: tuple[Array, Array, Array]) -> tuple[Array, Array, Array]:
        V, n, done = c
        delta = _sweep(ctx, b._replace(V=V), td)
        done = done | (jnp.abs(delta).sum(axis=1) < tol) | (n >= cap)
        return jnp.where(done[:, None], V, V + delta), n + (~done).astype(jnp.int32), done

    start = (b.V, jnp.zeros_like(b.sweeps), limit | (ep.length == 0))
    V, n, _ = lax.while_loop(changing, body, start)
    V = jnp.where(limit[:, None] & (ep.length > 0)[:, None], _limit(ctx, b, td), V)
    return b._replace(V=V, sweeps=n)


def _values(ctx: Context, b: Batch) -> Array:
    return ctx.table.from_lane_first(b.V)


BATCH_TD0 = ValueLearner(
    "batch_td0", lambda ctx: _init(ctx, True), lambda ctx, b, ep: _update(ctx, b, ep, True),
    _values, (MODE, TOLERANCE, MAX_SWEEPS), doc="batch TD(0), section 6.3")
BATCH_MC = ValueLearner(
    "batch_mc", lambda ctx: _init(ctx, False), lambda ctx, b, ep: _update(ctx, b, ep, False),
    _values, (MODE, TOLERANCE, MAX_SWEEPS), doc="batch every-visit Monte Carlo, section 6.3")

LEARNERS = {v.name: v for v in (BATCH_TD0, BATCH_MC)}
