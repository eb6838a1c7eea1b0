"""The learner protocol is open: a learner defined here, outside the package, trains through
``train()``, ``run_sweep`` and ``jaxgrid sweep`` like a built-in one; a hyperparameter is
named only next to the learners that take it; malformed learners are refused early."""

from __future__ import annotations

import io as _io
import re
import subprocess
import sys
import tokenize
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

import jaxgrid
from jaxgrid import config, learners, sweep
from jaxgrid.engine import lanes
from jaxgrid.envs.base import Environment
from jaxgrid.learners import Learner, real, tabular, td

ROOT = Path(__file__).resolve().parents[2]
BASE = dict(alpha=0.3, epsilon=0.2, n_episodes=25, max_steps=50, seed=4)
FIELDS = ("returns", "lengths", "q", "explore_counts", "states_visited")

# --- a learner of a user's own, written only with the public protocol --------------------
BONUS = learners.Hyperparam("bonus", 0.0, real(-1.0, 1.0), "reward bonus per step")


def _evaluate(ctx, st, tr):
    q_next = tabular.next_row(ctx, st.q, tr.s2)
    error = td.q_learning(st.row, tr.a, tr.r + ctx.hp["bonus"], tr.discount, q_next)
    return tabular.step_size(ctx, tr, error), q_next


#: Q-learning on rewards shifted by a per-lane bonus (bonus 0: Q-learning itself).
BONUS_Q = learners.register(Learner(
    name="bonus_q", init=tabular.init, act=tabular.act, evaluate=_evaluate,
    apply=tabular.apply, values=tabular.values, hyperparams=(BONUS,)))


def _same(a, b, ia=(), ib=()):
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(a, name)[ia], getattr(b, name)[ib], name)


def test_user_learner_trains_sweeps_and_is_q_learning_at_zero_bonus():
    res = jaxgrid.train("stochastic", algo="bonus_q", bonus=[0.0, 0.05], n_seeds=130, **BASE)
    assert res.axes == ("bonus",) and res.config["bonus"] == [0.0, 0.05]
    q = jaxgrid.train("stochastic", algo="q_learning", n_seeds=130, **BASE)
    _same(res, q, (0,), ())
    assert not np.array_equal(res.q[1], q.q)


def test_user_learner_seeds_do_not_depend_on_batch_chunks_or_devices():
    big = jaxgrid.train("simple", algo="bonus_q", bonus=0.02, n_seeds=300, **BASE)
    alone = jaxgrid.train("simple", algo="bonus_q", bonus=0.02, n_seeds=3, first_seed=37,
                          **BASE)
    _same(alone, big, (), (slice(37, 40),))
    chunked = jaxgrid.train("simple", algo="bonus_q", bonus=0.02, n_seeds=300, chunk_seeds=128,
                            devices=1, **BASE)
    _same(chunked, big)


def test_user_learner_through_run_sweep_shards_and_resume(tmp_path):
    kw = dict(env="simple", algo="bonus_q", bonus=[0.0, 0.1], n_seeds=200, **BASE)
    ref = jaxgrid.train(**kw)
    out = tmp_path / "s"
    for i in range(2):  # the shards of a job array, one after the other
        assert sweep.run_sweep(out, chunk_seeds=64, shard=(i, 2), progress=False, **kw) is None
    (out / "chunks" / "chunk-00002.npz").unlink()  # lost: the rerun recomputes it
    with pytest.warns(RuntimeWarning, match="chunk 2"):
        res = sweep.run_sweep(out, chunk_seeds=64, progress=False, **kw)
    _same(res, ref)
    assert res.config == ref.config


def test_user_learner_through_the_command_line(tmp_path):
    out = tmp_path / "cli"
    argv = [sys.executable, "-m", "jaxgrid.cli", "sweep", "--import",
            "tests.learners.test_protocol", "--env", "simple", "--algo", "bonus_q",
            "--bonus", "0,0.1", "--alpha", "0.3", "--epsilon", "0.2", "--episodes", "25",
            "--max-steps", "50", "--seed", "4", "--seeds", "200", "--chunk-seeds", "64",
            "--no-progress", "--out", str(out)]
    done = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    ref = jaxgrid.train("simple", algo="bonus_q", bonus=[0.0, 0.1], n_seeds=200, **BASE)
    _same(jaxgrid.load(out), ref)


# --- a hyperparameter is written in one place ----------------------------------------------
def _names(path: Path) -> tuple[set[str], set[str]]:
    """Identifiers and string literals of a source file (comments and docstrings aside:
    a docstring is a string literal, but never just one hyperparameter's name)."""
    idents, strings = set(), set()
    for tok in tokenize.generate_tokens(_io.StringIO(path.read_text()).readline):
        if tok.type == tokenize.NAME:
            idents.add(tok.string)
        elif tok.type == tokenize.STRING:
            strings.add(tok.string.strip("\"'"))
    return idents, strings


def test_a_hyperparameter_is_named_only_where_it_is_defined_and_used():
    """Every learner hyperparameter appears in jaxgrid/ (as an identifier, a string or its
    command-line flag) only in the file that defines it and the files of the learners that
    take it: train(), the sweep runner, the CLI, TOML and the records derive the rest."""
    package = Path(jaxgrid.__file__).parent
    sources = {p: _names(p) for p in package.rglob("*.py")}
    builtin = {n: learners.get(n) for n in learners.BUILTINS}
    for name in {h.name for lr in builtin.values() for h in lr.hyperparams}:
        flag = "--" + name.replace("_", "-")
        users = {package / "learners" / f"{n}.py" for n, lr in builtin.items()
                 if any(h.name == name for h in lr.hyperparams)}
        mentioned = {p for p, (idents, strings) in sources.items()
                     if name in idents or name in strings or flag in strings}
        declared = re.compile(r"Hyperparam\(\s*[\"']" + name + r"[\"']")
        definers = {p for p in mentioned if declared.search(p.read_text())}
        assert definers, f"no Hyperparam({name!r}, ...) found in jaxgrid/"
        stray = sorted(str(p.relative_to(package)) for p in mentioned - users - definers)
        assert not stray, f"{name} is named outside its learners: {stray}"


def test_cli_flags_come_from_the_learners(capsys):
    from jaxgrid.cli import main

    with pytest.raises(SystemExit):
        main(["sweep", "--help"])
    help_text = capsys.readouterr().out
    for name, h in config.all_hyperparams().items():
        assert h.flag in help_text, name
    assert "--bonus" in help_text  # the learner registered above


# --- refusals, before anything is compiled ---------------------------------------------
class _ManyEvents(Environment):
    """A grid whose event codes do not fit the step loop's packed integer."""

    name = "many_events"
    n_states, n_actions, start_state, n_events = 16, 4, 0, 2**30

    def transition(self, s, a, u, params):
        return s, jnp.zeros_like(s)

    def reward(self, s, a, s2, event, params):
        return jnp.zeros(s.shape, jnp.float32)

    def is_terminal(self, s, params):
        return s == 15

    def terminal_mask(self):
        return np.arange(16) == 15


def test_malformed_learners_and_oversized_packing_are_refused():
    compiled = len(lanes._COMPILED)
    with pytest.raises(ValueError, match="too many states, actions or events"):
        jaxgrid.train(_ManyEvents(), n_seeds=2, n_episodes=2)
    with pytest.raises(TypeError, match="give both evaluate and apply"):
        learners.register(BONUS_Q._replace(name="half", apply=None))
    with pytest.raises(TypeError, match="either evaluate and apply"):
        learners.register(BONUS_Q._replace(name="both", end_episode=lambda c, s, e: s))
    with pytest.raises(ValueError, match="already registered"):
        learners.register(BONUS_Q._replace(evaluate=BONUS_Q.apply))
    with pytest.raises(ValueError, match="declares a hyperparameter twice"):
        learners.register(BONUS_Q._replace(name="twice", hyperparams=(BONUS, BONUS)))
    with pytest.raises(ValueError, match="did you mean 'bonus_q'"):
        jaxgrid.train("simple", algo="bonus_qq", n_seeds=2)
    with pytest.raises(TypeError, match="unexpected setting 'lam_bda'.*'lam'"):
        jaxgrid.train("simple", algo="q_lambda", lam_bda=0.5, n_seeds=2)
    with pytest.raises(ValueError, match=r"bonus\[1\] must be in \[-1, 1\]"):
        jaxgrid.train("simple", algo="bonus_q", bonus=[0.0, 2.0], n_seeds=2)
    assert len(lanes._COMPILED) == compiled


_CELL = '''
from jaxgrid import learners
from jaxgrid.learners import Learner

base = learners.get("q_learning")
SCALE = {scale}


def init(ctx):
    return base.init(ctx)


def act(ctx, state, s, key, t):
    return base.act(ctx, state, s, key, t)


def values(ctx, state):
    return base.values(ctx, state) * SCALE


registered = learners.register(Learner(
    name="notebook_cell_q", init=init, act=act, values=values, evaluate=base.evaluate,
    apply=base.apply, hyperparams=base.hyperparams))
'''


def _run_cell(source: str) -> dict:
    namespace: dict = {"__name__": "__main__"}
    exec(compile(source, "<notebook cell>", "exec"), namespace)  # a notebook re-runs cells
    return namespace


def test_registering_the_same_definition_again_is_fine():
    try:
        first = _run_cell(_CELL.format(scale="1.0"))["registered"]
        again = _run_cell(_CELL.format(scale="1.0"))  # the cell run again: new functions
        assert again["registered"] is first
        assert learners.get("notebook_cell_q") is first
        assert again["values"] is not first.values  # equal by definition, not by identity
        with pytest.raises(ValueError, match="already registered"):  # another definition
            _run_cell(_CELL.format(scale="1.0").replace("base.init(ctx)", "base.init(ctx) "
                                                        "if ctx else None"))
        changed = _CELL.format(scale="1.0").replace(
            "base.values(ctx, state) * SCALE", "base.values(ctx, state) * SCALE + 1.0")
        with pytest.raises(ValueError, match="already registered"):
            _run_cell(changed)
        replaced = _run_cell(changed.replace("hyperparams=base.hyperparams))",
                                             "hyperparams=base.hyperparams), replace=True)"))
        assert learners.get("notebook_cell_q") is replaced["registered"] is not first
    finally:
        learners.REGISTRY.pop("notebook_cell_q", None)
