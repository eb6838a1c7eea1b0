"""Monte Carlo value learners: constant-alpha Monte Carlo (every-visit and first-visit)
and off-policy Monte Carlo prediction by ordinary and weighted importance sampling
(Sutton & Barto 2018, sections 5.1, 5.5, 5.6 and 6.1)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import lax

from jaxgrid.learners.protocol import Hyperparam, choice
from jaxgrid.prediction.protocol import (
    Context,
    Episode,
    Step,
    ValueLearner,
    first_of,
    over_steps,
    replay,
    step_at,
)
from jaxgrid.prediction.td import td_target

Array = jax.Array

VISITS = ("every", "first")
SAMPLING = ("ordinary", "weighted")


def mc_step(ctx: Context, state: tuple[Array, Array, Array], st: Step,
            first: Array) -> tuple[Array, Array, Array]:
    r"""Constant-alpha Monte Carlo (section 6.1, eq. 6.1), online.

    The algorithm: at the episode's end :math:`V(S_t) \leftarrow V(S_t) + \alpha [G_t -
    V(S_t)]` in time order ``t = 0 .. T-1``, at every visit (``visits="every"``: a state
    visited twice is updated twice, the second update seeing the first) or at the first
    visit of each state in the episode only (``visits="first"``, section 5.1).

    Those updates are linear in the rewards, so they are made as the rewards arrive, with
    a weight ``e(s)`` per state: the coefficient of the next reward in what the episode's
    updates will add to ``V(s)``. A (counted) visit to ``s`` scales both by ``1 - alpha``
    and adds ``alpha`` to ``e(s)`` (a new return, nothing of it seen yet); each reward
    ``R`` then adds ``e R`` to every state and ``e`` decays by ``gamma``. At the episode's
    end ``V`` holds exactly the result of the updates above (to rounding); ``e`` starts
    at 0 each episode. A truncated episode's returns are the discounted rewards seen.
    """
    alpha, gamma, tab = ctx.hp["alpha"], ctx.hp["gamma"], ctx.table
    V, e, seen = state
    e = tab.select(first, 0.0, e)
    count = st.live
    if seen.ndim:  # first-visit lanes count a state's first visit only
        seen = tab.select(first, 0.0, seen)
        fv = ctx.is_choice("visits", "first")
        count = count & (~fv | (ctx.get(seen, st.s) == 0))
        seen = tab.set(seen, st.s, jnp.ones_like(st.r), st.live)
    keep = ctx.barrier(jnp.where(count, 1.0 - alpha, 1.0))
    hit = tab.set(tab.full(1.0, jnp.float32), st.s, keep)  # 1 - alpha at S_t, else 1
    V = V * hit
    e = e * hit + (1.0 - hit)  # (1 - alpha) e + alpha at S_t
    r = ctx.barrier(jnp.where(st.live, st.r, 0.0))
    V = tab.axpy(V, r, e)
    return V, tab.select(st.live, tab.scale(e, gamma), e), seen


def _mc_init(ctx: Context) -> tuple[Array, Array, Array]:
    first = "first" in ctx.choices.get("visits", ())
    seen = ctx.table.full(0.0, jnp.float32) if first else jnp.zeros((), jnp.float32)
    return ctx.v0, ctx.table.full(0.0, jnp.float32), seen


def _init_counts(ctx: Context) -> tuple[Array, Array]:
    return ctx.v0, ctx.table.full(0.0, jnp.float32)


def is_update(ctx: Context, state: tuple[Array, Array], ep: Episode) -> tuple[Array, Array]:
    r"""Off-policy every-visit Monte Carlo prediction, incremental (section 5.6, the box
    "Off-policy MC prediction", for ``V``), backwards through the episode:

    .. math:: G \leftarrow \gamma G + R_{t+1}, \quad
              W \leftarrow W\,\pi(A_t|S_t)/b(A_t|S_t)

    (``W`` includes ``A_t``: ``V(S_t)`` is the expectation over the action taken there;
    the book's box, for ``Q``, updates ``W`` after), then, at every visit or (``visits=
    "first"``, Figure 5.4's estimator) at the first visit of ``S_t`` in the episode only
    (a forward pass marks the first visits), with ``sampling="weighted"``
    (eq. 5.6) ``C(S_t) += W``, ``V(S_t) += W / C(S_t) (G - V(S_t))``, no change while
    ``C(S_t) = 0``; with ``sampling="ordinary"`` (eq. 5.5) ``N(S_t) += 1``,
    ``V(S_t) += (W G - V(S_t)) / N(S_t)``, the running mean of the scaled returns. Both
    are sample averages: no ``alpha``, and ``v_init`` is forgotten at a state's first
    visit (for weighted sampling, its first visit of positive weight).
    """
    gamma, tab = ctx.hp["gamma"], ctx.table
    weighted = ctx.is_choice("sampling", "weighted")
    counted = _first_visits(ctx, ep) if "visits" in ctx.choices else None

    def body(t: Array, c: tuple) -> tuple:
        V, count, g, w = c
        st = step_at(ep, t)
        g = jnp.where(st.live, td_target(st.r, gamma, g), g)
        w = jnp.where(st.live, w * st.rho, w)
        if counted is not None:
            st = st._replace(live=st.live & lax.dynamic_index_in_dim(counted, t, 0, False))
        count = tab.add(count, st.s, jnp.where(st.live, jnp.where(weighted, w, 1.0), 0.0))
        c_s = ctx.get(count, st.s)
        safe = jnp.where(c_s > 0, c_s, 1.0)
        v = ctx.get(V, st.s)
        delta = jnp.where(weighted, jnp.where(c_s > 0, w / safe, 0.0) * (g - v),
                          (w * g - v) / safe)
        return tab.add(V, st.s, ctx.barrier(jnp.where(st.live, delta, -0.0))), count, g, w

    V, count = state
    zeros = jnp.zeros((ctx.n_lanes,), jnp.float32)
    V, count, _, _ = over_steps(ep, body, (V, count, zeros, zeros + 1.0), reverse=True)
    return V, count


def _first_visits(ctx: Context, ep: Episode) -> Array:
    """bool ``[T, B]``: the steps a lane counts: every one, or (``visits="first"``) those
    whose ``S_t`` is not an earlier state of the episode."""
    tab, first = ctx.table, ctx.is_choice("visits", "first")

    def body(t: Array, c: tuple[Array, Array]) -> tuple[Array, Array]:
        seen, out = c
        s = lax.dynamic_index_in_dim(ep.states, t, 0, False)
        new = ~first | (ctx.get(seen, s) == 0)
        seen = tab.set(seen, s, jnp.ones(s.shape, jnp.float32))
        return seen, lax.dynamic_update_index_in_dim(out, new, t, 0)

    out = jnp.ones(ep.rewards.shape, bool)
    return over_steps(ep, body, (tab.full(0.0, jnp.float32), out))[1]


def _values(ctx: Context, state: tuple[Array, Array]) -> Array:
    del ctx
    return state[0]


MC = ValueLearner(
    "mc", _mc_init, replay(mc_step), first_of,
    (Hyperparam("visits", "every", choice(VISITS), "Monte Carlo: update at every visit of a "
                "state or at the first visit in each episode only", choices=VISITS),),
    doc="constant-alpha Monte Carlo, sections 5.1 and 6.1", step=mc_step, bounded=True)
MC_IS = ValueLearner(
    "mc_importance_sampling", _init_counts, is_update, _values,
    (Hyperparam("sampling", "ordinary", choice(SAMPLING), "off-policy Monte Carlo: ordinary "
                "or weighted importance sampling", choices=SAMPLING),
     Hyperparam("visits", "every", choice(VISITS), "off-policy Monte Carlo: count every "
                "visit of a state or the first of each episode only", choices=VISITS)),
    off_policy=True, uses_alpha=False,
    doc="off-policy Monte Carlo prediction by importance sampling, section 5.6")

LEARNERS = {v.name: v for v in (MC, MC_IS)}
