"""The floors of the package: every import of a jaxgrid module goes down (or stays on its
floor), and no chain of imports comes back to where it started.

Every import is read with ``ast``, at the top of a module and inside its functions (a
function-level import is still an edge of the graph: it runs as soon as the function is
called). Imports under ``if TYPE_CHECKING:`` are for annotations only and are not edges.
"""

from __future__ import annotations

import ast
import collections
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "jaxgrid"

#: The floors, bottom up: a module may import modules of its own floor and those below.
#: A module belongs to the first entry that names it or a package above it.
FLOORS: list[tuple[str, tuple[str, ...]]] = [
    ("basics", ("jaxgrid._version", "jaxgrid.util", "jaxgrid.validation", "jaxgrid.memory",
                "jaxgrid.rng", "jaxgrid.host", "jaxgrid.distributed")),
    # solvers: the package (evaluation, control) over _checks, _common and its two
    # backends, _numpy and _jax (see SOLVER_BACKENDS)
    ("maths", ("jaxgrid.stats", "jaxgrid.solvers", "jaxgrid.schedules")),
    # layout: the table type a learner writes to and the barrier its context places
    # (neither imports anything of jaxgrid), below both the learners and the engine
    ("layout", ("jaxgrid.layout",)),
    ("definitions", ("jaxgrid.envs", "jaxgrid.learners", "jaxgrid.config", "jaxgrid.grid",
                     "jaxgrid.record")),
    # the numbers, tables and figures of a result, from anything with a result's fields
    # (a Result, a LazyResult's seed blocks, a ReportData): below the store, whose
    # Result.summary() and LazyResult.summary() are their convenient face
    ("report", ("jaxgrid.report",)),
    ("store", ("jaxgrid.fileformat", "jaxgrid.result", "jaxgrid.lazy", "jaxgrid.io")),
    # the studies beside training: prediction of a fixed policy's values, bandits, planning
    # in changing worlds, policy gradient over features, each with its own compiled loop
    # over the engine's lanes
    ("engine, training and the studies", ("jaxgrid.engine", "jaxgrid.training",
                                          "jaxgrid.prediction", "jaxgrid.bandits",
                                          "jaxgrid.planning", "jaxgrid.policy_gradient")),
    ("scores", ("jaxgrid.scores",)),
    # cli: a package, one module per subcommand
    ("sweep, cli, launch", ("jaxgrid.sweep", "jaxgrid.cli", "jaxgrid.launch", "jaxgrid")),
]

#: Imports of jaxgrid modules inside functions, each with its reason. Any other
#: function-level import of a jaxgrid module fails :func:`test_function_level_imports`.
ALLOWED_FUNCTION_IMPORTS: dict[tuple[str, str], str] = {
    ("jaxgrid.cli.sweep", "jaxgrid.sweep"): "lazy subcommand load (sweep)",
    ("jaxgrid.cli.sweep", "jaxgrid.cli.adaptive"): "lazy subcommand load (adaptive sweep)",
    ("jaxgrid.cli.merge", "jaxgrid.sweep"): "lazy subcommand load (merge)",
    ("jaxgrid.cli.predict", "jaxgrid.sweep"): "lazy subcommand load (predict)",
    ("jaxgrid.cli.predict", "jaxgrid.report.adaptive"):
        "lazy subcommand load (an adaptive prediction study's table)",
    ("jaxgrid.cli.report", "jaxgrid.sweep"): "lazy subcommand load (report)",
    ("jaxgrid.cli.report", "jaxgrid.io"): "lazy subcommand load (report)",
    ("jaxgrid.cli.report", "jaxgrid.report.data"): "lazy subcommand load (report)",
    ("jaxgrid.cli.report", "jaxgrid.report.figures"): "lazy subcommand load (report)",
    ("jaxgrid.cli.report", "jaxgrid.report.reference"): "lazy subcommand load (report)",
    ("jaxgrid.cli.report", "jaxgrid.report.tables"): "lazy subcommand load (report)",
    ("jaxgrid.cli.report", "jaxgrid.cli.adaptive"):
        "lazy subcommand load (report of an adaptive run, or a rule replayed)",
    ("jaxgrid.cli.plan_seeds", "jaxgrid.cli.adaptive"): "lazy subcommand load (plan-seeds)",
}

#: Import cycles that remain, each as its sorted module list, with its reason (none: the
#: last one, learners.protocol <-> engine.lanes, went with the barrier's move to
#: layout.fusion; the built-in learners are registered by plain imports that do not
#: import the package back).
KNOWN_CYCLES: dict[tuple[str, ...], str] = {}

#: Imports that go up a floor, (importer, imported) -> reason. Each is a known exception.
KNOWN_UPWARD: dict[tuple[str, str], str] = {}

#: Function-level import statements of jaxgrid modules when the floors were first
#: declared (result.py 11, report/data.py 9, report/reference.py 6, lazy.py 5, scores.py 5,
#: report/tables.py 5, config.py 4, io.py 4, cli.py 4, ...), and now (the cli package's
#: subcommands 10: report 4, sweep 2, predict 2, merge 1, plan_seeds 1, each loading what
#: it runs).
#: The adaptive sweeps had brought the count from 6 to 31 (cli_adaptive.py 11,
#: report/adaptive.py 5, sweep/adaptive.py 5, cli.py 4); all but the command line's are
#: now at the top of their modules.
FUNCTION_IMPORTS_BEFORE = 61
FUNCTION_IMPORTS_NOW = 10

#: The solvers' modules, each with the solvers' modules it may import: the backends never
#: import each other and the NumPy backend imports no JAX.
SOLVER_MODULES: dict[str, set[str]] = {
    "jaxgrid.solvers._checks": set(),
    "jaxgrid.solvers._common": set(),
    "jaxgrid.solvers._numpy": {"jaxgrid.solvers._checks", "jaxgrid.solvers._common"},
    "jaxgrid.solvers._jax": {"jaxgrid.solvers._common"},
    "jaxgrid.solvers.evaluation": {"jaxgrid.solvers._checks", "jaxgrid.solvers._jax",
                                   "jaxgrid.solvers._numpy"},
    "jaxgrid.solvers.control": {"jaxgrid.solvers._checks", "jaxgrid.solvers._jax",
                                "jaxgrid.solvers._numpy"},
    "jaxgrid.solvers": {"jaxgrid.solvers._checks", "jaxgrid.solvers._jax",
                        "jaxgrid.solvers.control", "jaxgrid.solvers.evaluation"},
}
SOLVER_BACKENDS = ("jaxgrid.solvers._numpy", "jaxgrid.solvers._jax")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


class Import:
    def __init__(self, importer: str, imported: str, line: int, in_function: bool) -> None:
        self.importer, self.imported = importer, imported
        self.line, self.in_function = line, in_function

    def __repr__(self) -> str:
        where = "in a function" if self.in_function else "at the top"
        return f"{self.importer}:{self.line} -> {self.imported} ({where})"


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


class _Visitor(ast.NodeVisitor):
    """The jaxgrid imports of one module, noting those inside functions."""

    def __init__(self, name: str, is_package: bool, resolve, mods: dict[str, Path]) -> None:
        self.name, self.is_package, self.resolve, self.mods = name, is_package, resolve, mods
        self.depth = 0
        self.found: list[Import] = []

    def visit_FunctionDef(self, node: ast.AST) -> None:
        self.depth += 1
        self.generic_visit(node)
        self.depth -= 1

    visit_AsyncFunctionDef = visit_FunctionDef
    visit_Lambda = visit_FunctionDef

    def visit_If(self, node: ast.If) -> None:
        if _is_type_checking(node.test):
            for child in node.orelse:
                self.visit(child)
            return
        self.generic_visit(node)

    def visit_Import(self, node: ast.Import) -> None:
        for alias in node.names:
            if alias.name.split(".")[0] == "jaxgrid":
                self.found.append(Import(self.name, self.resolve(alias.name), node.lineno,
                                         self.depth > 0))

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        if node.level:
            base = self.name.split(".") if self.is_package else self.name.split(".")[:-1]
            base = base[: len(base) - (node.level - 1)]
            module = ".".join([*base, *([node.module] if node.module else [])])
        else:
            module = node.module or ""
        if module.split(".")[0] != "jaxgrid":
            return
        targets = {f"{module}.{a.name}" if f"{module}.{a.name}" in self.mods
                   else self.resolve(module) for a in node.names}
        for target in sorted(targets):
            self.found.append(Import(self.name, target, node.lineno, self.depth > 0))


def imports() -> list[Import]:
    """Every import of a jaxgrid module by a jaxgrid module (``from a import b`` counts as
    an import of ``a.b`` where that is a module, else of ``a``)."""
    mods = modules()

    def resolve(name: str) -> str:
        while name not in mods:
            name = name.rpartition(".")[0]
        return name

    out: list[Import] = []
    for name, path in mods.items():
        visitor = _Visitor(name, path.name == "__init__.py", resolve, mods)
        visitor.visit(ast.parse(path.read_text(), str(path)))
        out += visitor.found
    return [i for i in out if i.imported != i.importer]


def floor_of(module: str) -> int:
    best, level = -1, -1
    for i, (_, prefixes) in enumerate(FLOORS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > best:
                best, level = len(prefix), i
    assert level >= 0, f"{module} is on no floor; add it to FLOORS"
    return level


def cycles(edges: list[Import]) -> list[tuple[str, ...]]:
    """The strongly connected components of more than one module (Tarjan)."""
    graph: dict[str, set[str]] = collections.defaultdict(set)
    for e in edges:
        graph[e.importer].add(e.imported)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[tuple[str, ...]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(tuple(sorted(component)))

    for v in sorted(modules()):
        if v not in index:
            visit(v)
    return found


def function_level(edges: list[Import]) -> list[Import]:
    return [e for e in edges if e.in_function]


def test_every_module_is_on_a_floor():
    for name in modules():
        floor_of(name)


def test_no_import_cycle():
    found = {c: KNOWN_CYCLES.get(c) for c in cycles(imports())}
    unknown = [c for c, why in found.items() if why is None]
    assert not unknown, f"import cycles among jaxgrid modules: {unknown}"


def test_imports_go_down():
    up = [e for e in imports() if floor_of(e.imported) > floor_of(e.importer)
          and (e.importer, e.imported) not in KNOWN_UPWARD]
    assert not up, "imports that go up a floor:\n" + "\n".join(
        f"  {e} ({FLOORS[floor_of(e.importer)][0]} -> {FLOORS[floor_of(e.imported)][0]})"
        for e in up)


def test_function_level_imports():
    inside = function_level(imports())
    unlisted = [e for e in inside if (e.importer, e.imported) not in ALLOWED_FUNCTION_IMPORTS]
    assert not unlisted, ("imports of jaxgrid modules inside functions that are not in "
                          "ALLOWED_FUNCTION_IMPORTS (import them at the top):\n"
                          + "\n".join(f"  {e}" for e in unlisted))
    unused = set(ALLOWED_FUNCTION_IMPORTS) - {(e.importer, e.imported) for e in inside}
    assert not unused, f"allow-list entries no import uses any more: {sorted(unused)}"


def test_function_level_import_count():
    statements = {(e.importer, e.line) for e in function_level(imports())}
    assert len(statements) <= FUNCTION_IMPORTS_NOW


def test_known_exceptions_still_exist():
    """An exception that was removed comes off its list."""
    edges = {(e.importer, e.imported) for e in imports()}
    assert set(KNOWN_UPWARD) <= edges
    assert set(KNOWN_CYCLES) <= set(cycles(imports()))


def test_solver_backends_are_separate():
    assert {m for m in modules() if m.startswith("jaxgrid.solvers")} == set(SOLVER_MODULES)
    for module, allowed in SOLVER_MODULES.items():
        got = {e.imported for e in imports() if e.importer == module}
        assert got <= allowed, f"{module} imports {sorted(got - allowed)}"
    tree = ast.parse(modules()[SOLVER_BACKENDS[0]].read_text())
    roots = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import)
             for a in n.names}
    roots |= {(n.module or "").split(".")[0] for n in ast.walk(tree)
              if isinstance(n, ast.ImportFrom)}
    assert "jax" not in roots, "the NumPy backend of the solvers imports JAX"


def test_package_init_only_reexports():
    tree = ast.parse((PACKAGE / "__init__.py").read_text())
    defined = [n.name for n in tree.body
               if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef)]
    assert not defined, f"jaxgrid/__init__.py defines {defined}; define them on their floor"


def _package_of(module: str) -> str | None:
    """The top-level folder of ``module`` (``jaxgrid.engine`` for ``jaxgrid.engine.lanes``),
    or None for a module directly in ``jaxgrid/``."""
    parts = module.split(".")
    if len(parts) >= 2 and (PACKAGE / parts[1]).is_dir():
        return ".".join(parts[:2])
    return None


def test_floors_are_declared_by_folder():
    """Folders are floors: every entry of FLOORS is a top-level folder (package) of jaxgrid
    or a module directly in ``jaxgrid/``, never a module inside a folder, so that no
    folder is split across two floors and the folders are the picture of the layering."""
    for floor, prefixes in FLOORS:
        for prefix in prefixes:
            if prefix == "jaxgrid":
                continue
            assert prefix.count(".") == 1, (
                f"floor {floor!r} names {prefix!r}, a module inside a folder: declare "
                "floors by folder (move the module to a folder of its own floor)")
    spread: dict[str, set[int]] = collections.defaultdict(set)
    for name in modules():
        package = _package_of(name)
        if package is not None:
            spread[package].add(floor_of(name))
    split = {p: sorted(FLOORS[i][0] for i in floors) for p, floors in spread.items()
             if len(floors) > 1}
    assert not split, f"folders split across floors: {split}"


def test_no_module_imports_its_own_package():
    """A module inside a folder never imports its folder's ``__init__`` (which imports its
    modules: a cycle, even where the package loads them by name at run time)."""
    back = [e for e in imports() if _package_of(e.importer) == e.imported
            and e.importer != e.imported]
    assert not back, "modules that import their own package back:\n" + "\n".join(
        f"  {e}" for e in back)


def test_no_module_is_loaded_by_name():
    """jaxgrid's own modules are imported by plain imports, which this test sees, never
    through ``importlib.import_module`` with a jaxgrid name (an edge no test would see)."""
    loaded = []
    for name, path in modules().items():
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                    and node.func.attr == "import_module" and node.args
                    and isinstance(node.args[0], ast.Constant | ast.JoinedStr)):
                text = ast.unparse(node.args[0])
                if "jaxgrid" in text:
                    loaded.append(f"{name}:{node.lineno}: import_module({text})")
    assert not loaded, "jaxgrid modules loaded by name:\n" + "\n".join(loaded)


#: One job per module, and functions short enough to read at once: a module's lines and a
#: function's lines of code (its docstring not counted), at most.
MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 80
#: Functions allowed to be longer, each with its reason.
KNOWN_LONG: dict[str, str] = {
}


def _code_lines(node: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    first = node.body[0]
    docstring = (isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant)
                 and isinstance(first.value.value, str))
    start = first.end_lineno + 1 if docstring and len(node.body) > 1 else node.lineno
    return node.end_lineno - start + 1


def test_modules_and_functions_are_short():
    long_modules, long_functions = [], []
    for name, path in modules().items():
        text = path.read_text()
        if text.count("\n") > MAX_MODULE_LINES:
            long_modules.append(f"{name}: {text.count(chr(10))} lines")
        for node in ast.walk(ast.parse(text, str(path))):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                where = f"{name}.{node.name}"
                if _code_lines(node) > MAX_FUNCTION_LINES and where not in KNOWN_LONG:
                    long_functions.append(f"{where}: {_code_lines(node)} lines of code")
    assert not long_modules, f"modules over {MAX_MODULE_LINES} lines: {long_modules}"
    assert not long_functions, (f"functions over {MAX_FUNCTION_LINES} lines of code: "
                                f"{long_functions}")
    stale = [f for f in KNOWN_LONG if not any(
        f"{n}." in f for n in modules())]
    assert not stale, f"KNOWN_LONG names functions that no longer exist: {stale}"


if __name__ == "__main__":  # the counts: python tests/test_floors.py
    inside = function_level(imports())
    statements = {(e.importer, e.line) for e in inside}
    print(f"function-level import statements of jaxgrid modules: {len(statements)} "
          f"(before the floors: {FUNCTION_IMPORTS_BEFORE})")
    for module, n in collections.Counter(m for m, _ in statements).most_common():
        print(f"  {module}: {n}")
    for c in cycles(imports()):
        print("cycle:", " <-> ".join(c))
    for e in imports():
        if floor_of(e.imported) > floor_of(e.importer):
            print("up:", e)
