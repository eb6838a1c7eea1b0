"""Monte Carlo value learners: constant-alpha Monte Carlo (every-visit and first-visit)
and off-policy Monte Carlo prediction by ordinary and weighted importance sampling
(Sutton & Barto 2018, sections 5.1, 5.5, 5.6 and 6.1)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import lax

from jaxgrid.learners.protocol import Hyperparam, choice
from jaxgrid.prediction.protocol import Context, Episode, ValueLearner, over_steps, step_at
from jaxgrid.prediction.td import apply_targets, init_values, td_target

Array = jax.Array


def returns(ctx: Context, ep: Episode) -> Array:
    r"""float32 ``[T, B]``: the returns :math:`G_t = R_{t+1} + \gamma G_{t+1}`,
    :math:`G_T = 0`, computed backwards (section 3.3). A truncated episode's returns are
    the discounted rewards seen (nothing is bootstrapped)."""
    gamma = ctx.hp["gamma"]

    def body(t: Array, c: tuple[Array, Array]) -> tuple[Array, Array]:
        g, out = c
        st = step_at(ep, t)
        g = jnp.where(st.live, td_target(st.r, gamma, g), g)
        return g, lax.dynamic_update_index_in_dim(out, g, t, 0)

    zeros = jnp.zeros((ctx.n_lanes,), jnp.float32)
    return over_steps(ep, body, (zeros, jnp.zeros_like(ep.rewards)), reverse=True)[1]


VISITS = ("every", "first")
SAMPLING = ("ordinary", "weighted")


def mc_update(ctx: Context, V: Array, ep: Episode) -> Array:
    r"""Constant-alpha Monte Carlo (section 6.1, eq. 6.1): at the episode's end
    :math:`V(S_t) \leftarrow V(S_t) + \alpha [G_t - V(S_t)]` in time order
    ``t = 0 .. T-1``, at every visit (``visits="every"``: a state visited twice is
    updated twice, the second update seeing the first) or at the first visit of each
    state in the episode only (``visits="first"``, section 5.1)."""
    return apply_targets(ctx, V, ep, returns(ctx, ep), ctx.is_choice("visits", "first"))


def _init_counts(ctx: Context) -> tuple[Array, Array]:
    return ctx.v0, ctx.table.full(0.0, jnp.float32)


def is_update(ctx: Context, state: tuple[Array, Array], ep: Episode) -> tuple[Array, Array]:
    r"""Off-policy every-visit Monte Carlo prediction, incremental (section 5.6, the box
    "Off-policy MC prediction", for ``V``), backwards through the episode:

    .. math:: G \leftarrow \gamma G + R_{t+1}, \quad
              W \leftarrow W\,\pi(A_t|S_t)/b(A_t|S_t)

    (``W`` includes ``A_t``: ``V(S_t)`` is the expectation over the action taken there;
    the book's box, for ``Q``, updates ``W`` after), then with ``sampling="weighted"``
    (eq. 5.6) ``C(S_t) += W``, ``V(S_t) += W / C(S_t) (G - V(S_t))``, no change while
    ``C(S_t) = 0``; with ``sampling="ordinary"`` (eq. 5.5) ``N(S_t) += 1``,
    ``V(S_t) += (W G - V(S_t)) / N(S_t)``, the running mean of the scaled returns. Both
    are sample averages: no ``alpha``, and ``v_init`` is forgotten at a state's first
    visit (for weighted sampling, its first visit of positive weight).
    """
    gamma, tab = ctx.hp["gamma"], ctx.table
    weighted = ctx.is_choice("sampling", "weighted")

    def body(t: Array, c: tuple) -> tuple:
        V, count, g, w = c
        st = step_at(ep, t)
        g = jnp.where(st.live, td_target(st.r, gamma, g), g)
        w = jnp.where(st.live, w * st.rho, w)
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


def _values(ctx: Context, state: tuple[Array, Array]) -> Array:
    del ctx
    return state[0]


MC = ValueLearner(
    "mc", init_values, mc_update, lambda ctx, V: V,
    (Hyperparam("visits", "every", choice(VISITS), "Monte Carlo: update at every visit of a "
                "state or at the first visit in each episode only", choices=VISITS),),
    doc="constant-alpha Monte Carlo, sections 5.1 and 6.1")
MC_IS = ValueLearner(
    "mc_importance_sampling", _init_counts, is_update, _values,
    (Hyperparam("sampling", "ordinary", choice(SAMPLING), "off-policy Monte Carlo: ordinary "
                "or weighted importance sampling", choices=SAMPLING),),
    off_policy=True, uses_alpha=False,
    doc="off-policy Monte Carlo prediction by importance sampling, section 5.6")

LEARNERS = {v.name: v for v in (MC, MC_IS)}
