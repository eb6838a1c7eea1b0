"""A learner's mistakes are named: a hook that returns the wrong thing fails while the loop
is traced with the learner's name, the hook and the shapes it should have given; so do a
scalar to a Table method and a hyperparameter the learner did not declare. The checks
change nothing else: the same program, the same numbers, and no second trace."""

from __future__ import annotations

import dataclasses
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgrid
from jaxgrid import learners, training
from jaxgrid.engine import lanes as L
from jaxgrid.engine import step_loop
from jaxgrid.learners import Action, EpisodeLearner, StepLearner, Table, checks, tabular

Q, MC = learners.get("q_learning"), learners.get("mc_control")
TINY = dict(n_seeds=2, n_episodes=1, max_steps=3)
SIZES = r"\(B = 64: the lanes of one block, padded to 64 whatever n_seeds; S = 16, A = 4\)"


@pytest.fixture
def register():
    """``register(learner)``, removed from the registry after the test."""
    added = []

    def add(learner):
        added.append(learner.name)
        return learners.register(learner, replace=True)

    yield add
    for name in added:
        learners.REGISTRY.pop(name, None)


def _act_pair(ctx, st, s, t, eps):
    return ctx.epsilon_greedy(st.row, t, eps)  # the pair, not an Action


def _act_short(ctx, st, s, t, eps):
    a, explore = ctx.epsilon_greedy(st.row, t, eps)
    return Action(a[:3], explore)


def _act_int_explore(ctx, st, s, t, eps):
    a, explore = ctx.epsilon_greedy(st.row, t, eps)
    return Action(a, explore.astype(jnp.int32))


def _evaluate_short(ctx, st, tr):
    delta, q_next = Q.evaluate(ctx, st, tr)
    return delta[:3], q_next  # 3 lanes of 64


def _evaluate_scalar(ctx, st, tr):
    delta, q_next = Q.evaluate(ctx, st, tr)
    return delta, jnp.sum(q_next)


def _apply_tuple(ctx, st, tr, ev):
    return tuple(Q.apply(ctx, st, tr, ev))


def _apply_int_row(ctx, st, tr, ev):
    new = Q.apply(ctx, st, tr, ev)
    return new._replace(row=new.row.astype(jnp.int32))


def _values_rows(ctx, st):
    return st.row  # [B, A], not [B, S * A]


def _end_episode_list(ctx, q, ep):
    return [MC.end_episode(ctx, q, ep)]


def _undeclared(ctx, st, tr):
    delta, q_next = Q.evaluate(ctx, st, tr)
    return delta * ctx.hp["bonus"], q_next


def _table_scalar(ctx, st, tr, ev):
    return st._replace(q=ctx.q_table.add(st.q, tr.s * ctx.n_actions + tr.a, 0.5))


CASES = {
    "act_pair": (Q, dict(act=_act_pair), TypeError,
                 r"learner 'bad_act_pair': act must return jaxgrid\.learners\.Action\(a, "
                 r"explore, extra=\(\)\) of \[B\] arrays, got \(int32\[64\], bool\[64\]\) "
                 + SIZES),
    "act_short": (Q, dict(act=_act_short), ValueError,
                  r"act must return Action\.a as an integer \[B\] array, got int32\[3\]"),
    "act_int_explore": (Q, dict(act=_act_int_explore), ValueError,
                        r"Action\.explore as a bool \[B\] array, got int32\[64\]"),
    "evaluate_short": (Q, dict(evaluate=_evaluate_short), ValueError,
                       r"learner 'bad_evaluate_short': evaluate must return arrays with a "
                       r"leading \[B\] axis, one value per lane; \[0\] is float32\[3\]"),
    "evaluate_scalar": (Q, dict(evaluate=_evaluate_scalar), ValueError,
                        r"evaluate must return arrays with a leading \[B\] axis.*\[1\] is "
                        r"float32\[\]"),
    "apply_tuple": (Q, dict(apply=_apply_tuple), TypeError,
                    r"learner 'bad_apply_tuple': apply must return the learner's state as "
                    r"init built it \(the same structure, shapes and dtypes\): expected "
                    r"QState\(q=float32\[\d+,\d+\], row=float32\[64,4\]\), got "
                    r"\(float32\[\d+,\d+\], float32\[64,4\]\) " + SIZES),
    "apply_dtype": (Q, dict(apply=_apply_int_row), TypeError,
                    r"expected QState\(.*row=float32\[64,4\]\), got QState\(.*row=int32"),
    "values_rows": (Q, dict(values=_values_rows), ValueError,
                    r"learner 'bad_values_rows': values must return the lane-first float "
                    r"\[B, S \* A\] table \(64, 64\).*got float32\[64,4\]"),
    "end_episode_list": (MC, dict(end_episode=_end_episode_list), TypeError,
                         r"learner 'bad_end_episode_list': end_episode must return the "
                         r"learner's state as init built it.*got \[float32"),
    "undeclared": (Q, dict(evaluate=_undeclared), KeyError,
                   r"learner 'bad_undeclared' has no hyperparameter 'bonus' in ctx\.hp \(it "
                   r"holds 'alpha', 'gamma'\); declare it with "
                   r"jaxgrid\.learners\.Hyperparam\('bonus', default, check, help\)"),
    "table_scalar": (Q, dict(apply=_table_scalar), TypeError,
                     r"Table\.add: delta must be an array \[B\] = \(64,\), one per lane "
                     r"\(B = 64\), got the float 0\.5; for one value in every lane pass "
                     r"jnp\.full\(64, value\)"),
}


@pytest.mark.parametrize("case", CASES)
def test_a_wrong_hook_is_named_while_tracing(case, register):
    base, change, kind, message = CASES[case]
    bad = register(base._replace(name=f"bad_{case}", **change))
    compiled = len(L._COMPILED)
    with pytest.raises(kind, match=message) as raised:
        jaxgrid.train("simple", algo=bad.name, **TINY)
    if case == "table_scalar":  # Table does not know the learner: the note names it
        assert ("(raised in apply of learner 'bad_table_scalar'; B = 64: the lanes of one "
                "block, padded to 64 whatever n_seeds; S = 16, A = 4)") in raised.value.__notes__
    assert len(L._COMPILED) <= compiled + 1  # a cache entry at most, nothing compiled


def test_epsilon_is_not_a_hyperparameter_and_the_error_says_where_it_is(register):
    def evaluate(ctx, st, tr):
        delta, q_next = Q.evaluate(ctx, st, tr)
        return delta * ctx.hp["epsilon"], q_next

    bad = register(Q._replace(name="bad_epsilon", evaluate=evaluate))
    with pytest.raises(KeyError, match="act receives it as eps, evaluate and apply as tr.eps"):
        jaxgrid.train("simple", algo=bad.name, **TINY)


@pytest.mark.parametrize("select_max", [64, 0])  # lane-minor and lane-first storage
def test_table_arguments_are_checked(select_max):
    B, n = 8, 12
    qt = Table(n, B, select_max)
    T, idx = qt.full(0.0, jnp.float32), jnp.zeros(B, jnp.int32)
    stored = (B, n) if select_max == 0 else (n, B)
    with pytest.raises(TypeError, match=r"Table\.add: delta must be an array \[B\] = \(8,\)"):
        qt.add(T, idx, 0.5)
    with pytest.raises(ValueError, match=r"Table\.get: idx must be an array \[B\] = \(8,\), "
                                         r"one per lane \(B = 8\), got an array of shape \(3,\)"):
        qt.get(T, idx[:3])
    with pytest.raises(ValueError, match=r"Table\.get: T must be a table of this layout \(12 "
                                         r"entries x 8 lanes, stored as "
                                         + re.escape(f"{stored}; made by")):
        qt.get(T[:, :2] if select_max == 0 else T[:2], idx)
    with pytest.raises(ValueError, match=r"Table\.from_lane_first: x must be an array "
                                         r"\[B, width\] = \(8, 12\)"):
        qt.from_lane_first(jnp.zeros((12, 8)))
    with pytest.raises(ValueError, match=r"Table\.row: width must be a Python int that "
                                         r"divides the table's 12 entries"):
        qt.row(T, idx, 5)
    with pytest.raises(ValueError, match=r"Table\.fixed_row: s must be a Python int in "
                                         r"\[0, 3\)"):
        qt.fixed_row(T, 3, 4)
    with pytest.raises(ValueError, match=r"Table\.row_add: delta must be an array "
                                         r"\[B, width\] = \(8, 4\)"):
        qt.row_add(T, idx, jnp.zeros((4, 8)), 4)
    with pytest.raises(TypeError, match=r"Table\.set: mask must be an array \[B\]"):
        qt.set(T, idx, jnp.ones(B), True)
    np.testing.assert_array_equal(qt.select(jnp.ones(B, bool), T, 0.0), T)  # scalars pass


def test_a_checked_learner_compiles_once_and_to_the_same_program(register):
    """The checked copy is one object per learner: a second train() call neither traces
    nor compiles again; and the step loop traced with it is the program traced with the
    learner itself."""
    traces = []

    def init(ctx):
        traces.append(ctx.n_lanes)  # runs once per trace of the loop
        return tabular.init(ctx)

    counted = register(Q._replace(name="counted_q", init=init))
    assert checks.checked(counted) is checks.checked(counted)
    assert checks.checked(checks.checked(counted)) is checks.checked(counted)
    first = jaxgrid.train("simple", algo="counted_q", **TINY)
    n = len(traces)
    second = jaxgrid.train("simple", algo="counted_q", **TINY)
    assert n >= 1 and len(traces) == n  # no second trace
    np.testing.assert_array_equal(first.q, second.q)

    plan = training.Plan("simple", algo="q_learning", n_seeds=L.LANES_PER_BLOCK,
                         n_episodes=2, devices=1)
    lanes = np.arange(L.LANES_PER_BLOCK)
    x = L.lane_inputs(plan.env, plan._settings, ("alpha", "gamma"), lanes // plan.n_seeds,
                      lanes % plan.n_seeds, plan.seed, plan.q0_all, np.ones(len(lanes), bool))
    shared = (jnp.asarray(plan.grid.eps_table), np.int32(plan.max_steps), np.int32(1))
    assert plan.spec.learner is checks.checked(Q)

    def program(spec):
        return str(jax.make_jaxpr(lambda x, *s: step_loop.run_block(spec, x, *s))(x, *shared))

    assert program(plan.spec) == program(dataclasses.replace(plan.spec, learner=Q))


def test_the_builtin_learners_pass_their_checks():
    """Every built-in learner's hooks, traced with a block's shapes, return what the
    protocol asks (the training tests run them all through the checks too)."""
    for name in learners.BUILTINS:
        learner = checks.checked(learners.get(name))
        assert learner.name == name and type(learner) is type(learners.get(name))
        assert all(getattr(getattr(learner, h), "__jaxgrid_checked__", False)
                   for h in ("init", "act", "values")
                   + (("end_episode",) if learner.episodic else ("evaluate", "apply")))


def test_hyperparam_values_is_a_plain_mapping():
    hp = checks.HyperparamValues({"alpha": 1, "gamma": 2}, "x")
    assert dict(hp) == {"alpha": 1, "gamma": 2} and hp.get("lam") is None
    with pytest.raises(KeyError, match=r"learner 'x' has no hyperparameter 'lam'"):
        hp["lam"]


def test_checked_errors_name_episode_learners_too(register):
    def act(ctx, q, s, t, eps):
        a, explore = ctx.epsilon_greedy(ctx.row(q, s), t, eps)
        return Action(a.astype(jnp.float32), explore)

    bad = register(EpisodeLearner("bad_episode_act", MC.init, act, MC.end_episode, MC.values))
    with pytest.raises(ValueError, match=r"learner 'bad_episode_act': act must return "
                                         r"Action\.a as an integer \[B\] array, got "
                                         r"float32\[64\]"):
        jaxgrid.train("simple", algo=bad.name, **TINY)
    assert isinstance(bad, EpisodeLearner) and not isinstance(bad, StepLearner)


def test_a_hook_that_cannot_take_its_arguments_is_refused_before_tracing(register):
    three = register(Q._replace(name="bad_three", act=lambda ctx, st, s: None))
    compiled = len(L._COMPILED)
    with pytest.raises(TypeError, match=r"learner 'bad_three': act must take \(ctx, state, s, "
                                        r"t, eps\), got act\(ctx, st, s\)"):
        jaxgrid.train("simple", algo=three.name, **TINY)
    assert len(L._COMPILED) == compiled
    with pytest.raises(TypeError, match=r"learner 'e': end_episode must take \(ctx, state, "
                                        r"episode\)"):
        checks.check_arguments(EpisodeLearner("e", MC.init, MC.act, lambda ctx, q: q,
                                              MC.values))
    checks.check_arguments(Q._replace(apply=lambda *args: None))  # *args takes them
