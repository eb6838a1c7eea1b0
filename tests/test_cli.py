"""The command line's entry points and edges: ``python -m jaxgrid``, ``--import`` of a module
in the current folder or of a file, negative values after a flag (``--bounds -1,1``) and
the settings' help.

Everything runs in-process through ``main([...])`` except ``python -m jaxgrid``, which
needs a process of its own; the one training run is tiny (4 seeds x 5 episodes).
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import jaxgrid
from jaxgrid import config, learners
from jaxgrid.cli import build_parser, main
from jaxgrid.cli.common import join_negative_values, value_flags

ROOT = Path(__file__).resolve().parents[1]
#: Seconds after which a subprocess is taken to hang: a guard, not a speed requirement.
HANG_GUARD_S = 900


def _help(argv: list[str], capsys) -> str:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 0
    return capsys.readouterr().out


# --- entry points ---------------------------------------------------------------------------
def test_python_m_jaxgrid_is_the_command(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "100")  # argparse wraps the help at the terminal's width
    # the fresh process knows the built-in learners only; learners that other tests of this
    # worker registered would add their hyperparameters' flags to this one's help
    for name in [n for n in learners.REGISTRY if n not in learners.BUILTINS]:
        monkeypatch.delitem(learners.REGISTRY, name)
    in_process = _help(["sweep", "--help"], capsys)
    env = {**os.environ, "COLUMNS": "100", "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-m", "jaxgrid", "sweep", "--help"], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=HANG_GUARD_S)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == in_process
    assert proc.stdout.startswith("usage: jaxgrid sweep ")


def test_console_script_is_main():
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    module, _, name = scripts["jaxgrid"].partition(":")
    assert getattr(importlib.import_module(module), name) is main


# --- --import ------------------------------------------------------------------------------
MARKER = "IMPORTED_BY_THE_COMMAND_LINE = True\n"


@pytest.fixture
def bare_path(monkeypatch, tmp_path):
    """The current folder is ``tmp_path`` and not on the module path (as for the installed
    ``jaxgrid`` script, whose own folder is first there); sys.path and sys.modules come
    back as they were."""
    monkeypatch.chdir(tmp_path)
    here = str(tmp_path)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", ".", here)])
    before = set(sys.modules)
    yield tmp_path
    for name in set(sys.modules) - before:
        if name.startswith("cli_user_"):
            del sys.modules[name]


def test_import_finds_a_module_in_the_current_folder(bare_path, capsys):
    (bare_path / "cli_user_here.py").write_text(MARKER)
    assert importlib.util.find_spec("cli_user_here") is None  # not found without the CLI
    _help(["sweep", "--import", "cli_user_here", "--help"], capsys)
    module = sys.modules["cli_user_here"]
    assert module.IMPORTED_BY_THE_COMMAND_LINE
    assert Path(module.__file__) == bare_path / "cli_user_here.py"


@pytest.mark.parametrize("where", ["./sub/cli_user_file.py", "sub/cli_user_file.py", "abs"])
def test_import_loads_a_file(bare_path, capsys, where):
    (bare_path / "sub").mkdir()
    path = bare_path / "sub" / "cli_user_file.py"
    path.write_text(MARKER)
    _help(["sweep", "--help", "--import", str(path) if where == "abs" else where], capsys)
    module = sys.modules["cli_user_file"]
    assert module.IMPORTED_BY_THE_COMMAND_LINE and Path(module.__file__) == path


def test_a_file_registers_its_learner_for_the_flags(bare_path, capsys):
    """A learner registered by ``--import FILE.py`` has its flags in ``--help``."""
    (bare_path / "cli_user_learner.py").write_text(
        "from jaxgrid import learners\n"
        "from jaxgrid.learners import Hyperparam, real\n"
        "learners.register(learners.get('q_learning')._replace(\n"
        "    name='cli_user_q', hyperparams=(Hyperparam('cli_user_knob', 0.5, real(0.0, 1.0),"
        " 'a knob'),)))\n")
    try:
        text = _help(["sweep", "--import", "./cli_user_learner.py", "--algo", "cli_user_q",
                      "--help"], capsys)
    finally:
        learners.REGISTRY.pop("cli_user_q", None)
    assert "hyperparameters of --algo cli_user_q" in text
    assert "--cli-user-knob CLI_USER_KNOB" in text


@pytest.mark.parametrize(("name", "source", "message"), [
    ("cli_user_missing", None, "--import cli_user_missing: No module named 'cli_user_missing'"),
    ("./cli_user_missing.py", None, "--import ./cli_user_missing.py: no such file"),
    ("./sub", None, "--import ./sub: a folder; give a .py file"),
    ("cli_user_raises", "raise RuntimeError('broken\\nconfig')",
     "--import cli_user_raises: RuntimeError: broken config"),
    ("./cli_user_raises.py", "raise RuntimeError('broken')",
     "--import ./cli_user_raises.py: RuntimeError: broken"),
    ("cli_user_syntax", "def f(:\n", "--import cli_user_syntax: SyntaxError: "),
    ("cli_user_dep", "import cli_user_not_there\n",
     "--import cli_user_dep: No module named 'cli_user_not_there'"),
])
def test_import_errors_are_one_line(bare_path, capsys, name, source, message):
    (bare_path / "sub").mkdir()
    if source is not None:
        (bare_path / f"{name.removeprefix('./').removesuffix('.py')}.py").write_text(source)
    assert main(["sweep", "--import", name, "--out", "x"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"jaxgrid: error: {message}"), err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "cli_user_raises" not in sys.modules  # a module that raised is not kept
    assert not (bare_path / "x").exists()


# --- negative values ------------------------------------------------------------------------
@pytest.mark.parametrize("command", [
    ["sweep", "--decide", "best", "--out", "x"],
    ["report", "runs/x"],
    ["plan-seeds", "runs/x", "--halfwidth", "0.1"],
])
@pytest.mark.parametrize("spelling", [["--bounds", "-1,1"], ["--bounds=-1,1"]])
def test_bounds_with_a_negative_low_parse_in_both_spellings(command, spelling):
    parser = build_parser()
    argv = join_negative_values([*command, *spelling, "--confidence", "0.9"],
                                value_flags(parser))
    args, extra = parser.parse_known_args(argv)
    assert (args.bounds, args.confidence, extra) == ("-1,1", 0.9, [])


def test_negative_values_join_only_after_a_flag_that_takes_one():
    flags = value_flags(build_parser())
    assert {"--bounds", "--q-init", "--last"} <= flags
    assert "--no-progress" not in flags and "--discounted" not in flags
    argv = ["sweep", "--q-init", "-.5", "--bounds", "-1e-3,1", "--no-progress", "-1,1",
            "--last", "10", "--", "--bounds", "-1,1"]
    assert join_negative_values(argv, flags) == [
        "sweep", "--q-init=-.5", "--bounds=-1e-3,1", "--no-progress", "-1,1", "--last", "10",
        "--", "--bounds", "-1,1"]


def test_plan_seeds_takes_negative_bounds_in_both_spellings(tmp_path, capsys):
    pytest.importorskip("h5netcdf")
    pilot = jaxgrid.train("simple", alpha=[0.1, 0.5], n_episodes=5, max_steps=20, n_seeds=4,
                          progress=False)
    jaxgrid.save(pilot, tmp_path / "pilot.nc")
    outs = []
    for spelling in (["--bounds", "-2,2"], ["--bounds=-2,2"]):
        assert main(["plan-seeds", str(tmp_path / "pilot.nc"), "--halfwidth", "0.5",
                     "--last", "5", "--max-seeds", "40", *spelling]) == 0, \
            capsys.readouterr().err
        outs.append(capsys.readouterr().out)
    assert "bounds [-2, 2]" in outs[0] and outs[0] == outs[1]


# --- help -----------------------------------------------------------------------------------
#: A help that stops mid-sentence ends with one of these (as "... the policy's" did).
UNFINISHED = re.compile(r"(\b(the|a|an|of|for|to|and|or|in|with|by|from)|'s|[,;:(])$")


def test_every_setting_help_is_a_finished_phrase():
    texts = {s.name: s.help for s in config.SETTINGS}
    texts |= {f"{s.name} (cli)": s.cli_help for s in config.SETTINGS if s.cli_help}
    texts |= {name: h.help for name, h in config.all_hyperparams().items()}
    unfinished = {k: t for k, t in texts.items() if UNFINISHED.search(t.strip())}
    assert not unfinished


def test_chunk_seeds_help_states_the_default_the_command_uses(capsys, tmp_path):
    from jaxgrid.cli import sweep_options

    text = " ".join(_help(["sweep", "--help"], capsys).split())
    assert "--chunk-seeds CHUNK_SEEDS seeds per chunk" in text
    assert "(default min(1024, --seeds))" in text
    parser = build_parser()
    for seeds, chunk in (("600", 600), ("5000", 1024)):
        args, extra = parser.parse_known_args(["sweep", "--seeds", seeds, "--out", str(tmp_path)])
        assert sweep_options(args, extra)["chunk_seeds"] == chunk
