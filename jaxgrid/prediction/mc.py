"""Monte Carlo value learners: constant-alpha Monte Carlo (every-visit and first-visit)
and off-policy Monte Carlo prediction by ordinary and weighted importance sampling
(Sutton & Barto 2018, sections 5.1, 5.5, 5.6 and 6.1)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import lax

from jaxgrid.prediction.protocol import Context, Episode, ValueLearner, over_steps, step_at
from jaxgrid.prediction.td import _init, apply_targets, td_target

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


def mc_update(ctx: Context, V: Array, ep: Episode) -> Array:
    r"""Constant-alpha every-visit Monte Carlo (section 6.1, eq. 6.1): at the episode's
    end :math:`V(S_t) \leftarrow V(S_t) + \alpha [G_t - V(S_t)]` for every visit, in time
    order ``t = 0 .. T-1`` (a state visited twice is updated twice, the second update
    seeing the first)."""
    return apply_targets(ctx, V, ep, returns(ctx, ep))


def mc_first_visit_update(ctx: Context, V: Array, ep: Episode) -> Array:
    """Constant-alpha first-visit Monte Carlo: as :func:`mc_update`, only the first visit
    of each state in the episode (section 5.1) updates it."""
    return apply_targets(ctx, V, ep, returns(ctx, ep), first_visit=True)


def _init_counts(ctx: Context) -> tuple[Array, Array]:
    return ctx.v0, ctx.table.full(0.0, jnp.float32)


def _is_update(weighted: bool):
    def update(ctx: Context, state: tuple[Array, Array], ep: Episode) -> tuple[Array, Array]:
        r"""Off-policy every-visit Monte Carlo prediction, incremental (section 5.6, the
        box "Off-policy MC prediction", for ``V``), backwards through the episode:

        .. math:: G \leftarrow \gamma G + R_{t+1}, \quad
                  W \leftarrow W\,\pi(A_t|S_t)/b(A_t|S_t)

        (``W`` includes ``A_t``: ``V(S_t)`` is the expectation over the action taken
        there; the book's box, for ``Q``, updates ``W`` after), then weighted importance
        sampling (eq. 5.6): ``C(S_t) += W``, ``V(S_t) += W / C(S_t) (G - V(S_t))``, with
        no change while ``C(S_t) = 0``; ordinary importance sampling (eq. 5.5):
        ``N(S_t) += 1``, ``V(S_t) += (W G - V(S_t)) / N(S_t)``, the running mean of the
        scaled returns. Both ignore ``alpha`` (sample averages) and ``v_init`` once a
        state has a visit (a weighted estimate has none until its weight is positive).
        """
        gamma, tab = ctx.hp["gamma"], ctx.table

        def body(t: Array, c: tuple) -> tuple:
            V, count, g, w = c
            st = step_at(ep, t)
            g = jnp.where(st.live, td_target(st.r, gamma, g), g)
            w = jnp.where(st.live, w * st.rho, w)
            v = tab.get(V, st.s)
            if weighted:
                inc = jnp.where(st.live, w, 0.0)
                count = tab.add(count, st.s, inc)
                c_s = tab.get(count, st.s)
                step = jnp.where(st.live & (c_s > 0), w / jnp.where(c_s > 0, c_s, 1.0), 0.0)
                delta = step * (g - v)
            else:
                count = tab.add(count, st.s, jnp.where(st.live, 1.0, 0.0))
                n = jnp.maximum(tab.get(count, st.s), 1.0)
                delta = jnp.where(st.live, (w * g - v) / n, 0.0)
            return tab.add(V, st.s, jnp.where(st.live, delta, -0.0)), count, g, w

        V, count = state
        zeros = jnp.zeros((ctx.n_lanes,), jnp.float32)
        V, count, _, _ = over_steps(ep, body, (V, count, zeros, zeros + 1.0), reverse=True)
        return V, count

    return update


def _values(ctx: Context, state: tuple[Array, Array]) -> Array:
    del ctx
    return state[0]


MC = ValueLearner("mc", _init, mc_update, lambda ctx, V: V,
                  doc="constant-alpha every-visit Monte Carlo, section 6.1")
MC_FIRST_VISIT = ValueLearner("mc_first_visit", _init, mc_first_visit_update,
                              lambda ctx, V: V,
                              doc="constant-alpha first-visit Monte Carlo, section 5.1")
MC_ORDINARY_IS = ValueLearner("mc_ordinary_is", _init_counts, _is_update(False), _values,
                              off_policy=True, uses_alpha=False,
                              doc="off-policy MC, ordinary importance sampling, section 5.6")
MC_WEIGHTED_IS = ValueLearner("mc_weighted_is", _init_counts, _is_update(True), _values,
                              off_policy=True, uses_alpha=False,
                              doc="off-policy MC, weighted importance sampling, section 5.6")

LEARNERS = {v.name: v for v in (MC, MC_FIRST_VISIT, MC_ORDINARY_IS, MC_WEIGHTED_IS)}
