"""The learner-facing API: two checked learner types (and the compatibility
constructor), choice hyperparameters by name, per-lane table helpers and the shared
eligibility traces, which give the numbers of the update they replace."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from jaxgrid import learners
from jaxgrid.learners import Context, EpisodeLearner, Learner, StepLearner, Table, traces

Q, MC = learners.get("q_learning"), learners.get("mc_control")


def test_two_learner_types_checked_when_defined():
    assert isinstance(Q, StepLearner) and isinstance(MC, EpisodeLearner)
    assert isinstance(learners.get("q_lambda"), StepLearner) and isinstance(Q, Learner)
    step = Learner(name="compat", init=Q.init, act=Q.act, values=Q.values,
                   evaluate=Q.evaluate, apply=Q.apply)
    assert type(step) is StepLearner and step == Q._replace(name="compat", doc="")
    assert type(Learner("c2", MC.init, MC.act, MC.values, end_episode=MC.end_episode)) \
        is EpisodeLearner
    with pytest.raises(TypeError, match="an EpisodeLearner, not a StepLearner"):
        StepLearner("x", MC.init, MC.act, None, None, MC.values, end_episode=MC.end_episode)
    with pytest.raises(TypeError, match="not both or neither"):
        EpisodeLearner("x", Q.init, Q.act, MC.end_episode, Q.values, evaluate=Q.evaluate,
                       apply=Q.apply)
    with pytest.raises(TypeError, match="give both evaluate and apply"):
        Q._replace(apply=None)
    with pytest.raises(ValueError, match="identifier"):
        StepLearner("not a name", Q.init, Q.act, Q.evaluate, Q.apply, Q.values)


def _context(B: int, hp: dict, choices: dict) -> Context:
    z = jnp.zeros((B,), jnp.uint32)
    return Context(n_states=2, n_actions=2, n_lanes=B, start_state=0, s0=z.astype(jnp.int32),
                   hp=hp, q0=jnp.zeros((B, 4)), k0=z, k1=z, tie_break="first",
                   learner_stream=16, one=jnp.int32(1), eps0=jnp.zeros((B,)),
                   choices=choices)


def test_choice_hyperparameters_compare_by_name():
    ctx = _context(3, {"trace": jnp.array([0, 1, 1], jnp.int32)},
                   {"trace": ("accumulating", "replacing")})
    np.testing.assert_array_equal(ctx.is_choice("trace", "replacing"), [False, True, True])
    with pytest.raises(ValueError, match="not a choice of 'trace'"):
        ctx.is_choice("trace", "dutch")
    with pytest.raises(ValueError, match="not a choice hyperparameter"):
        ctx.is_choice("lam", "x")


@pytest.mark.parametrize("select_max", [64, 0])  # lane-minor and lane-first storage
def test_traces_update_is_the_inline_update_bitwise(select_max):
    B, n = 5, 8
    rng = np.random.default_rng(0)
    qt = Table(n, B, select_max)
    q = qt.from_lane_first(jnp.asarray(rng.normal(size=(B, n)), jnp.float32))
    e = qt.from_lane_first(jnp.asarray(rng.uniform(size=(B, n)), jnp.float32))
    idx = jnp.asarray(rng.integers(0, n, B), jnp.int32)
    step = jnp.asarray(rng.normal(size=B), jnp.float32)
    factor = jnp.asarray(rng.uniform(size=B), jnp.float32)
    replacing = jnp.array([True, False, True, False, True])
    learn = jnp.array([True, True, False, True, True])
    keep = jnp.array([True, False, True, True, False])
    got = traces.update(qt, q, e, idx, step, replacing=replacing, learn=learn, factor=factor,
                        keep=keep)
    # the update both lambda learners made inline before
    one = jnp.ones_like(step)
    e0 = jnp.where(qt.per_lane(keep), e, 0.0)
    e1 = jnp.where(qt.per_lane(replacing), qt.set(e0, idx, one, learn), qt.add(e0, idx, one))
    want = (q + qt.per_lane(step) * e1, e1 * qt.per_lane(factor))
    for g, w in zip(got, want, strict=True):
        np.testing.assert_array_equal(qt.to_lane_first(g), qt.to_lane_first(w))
    np.testing.assert_array_equal(qt.to_lane_first(qt.set(e, idx, step)),
                                  qt.to_lane_first(qt.set(e, idx, step, jnp.ones(B, bool))))


def test_every_field_is_documented_where_it_is_defined():
    """Each field of the named tuples a learner meets has its own documentation (not
    Python's "Alias for field number N"), without a colon (the API pages would take the
    text before it for a type); the dataclasses list every field under Attributes."""
    for cls in (learners.Action, learners.Transition, learners.Episode, learners.Hyperparam):
        for name in cls._fields:
            doc = getattr(cls, name).__doc__
            assert doc and not doc.startswith("Alias for field") and ":" not in doc, (cls, name)
    for cls in (Context, Table):
        attributes = cls.__doc__.split("Attributes:\n", 1)[1]
        for field in dataclasses.fields(cls):
            assert f"\n        {field.name}: " in "\n" + attributes, (cls, field.name)
