"""The layout's rules, checked on the source: no import cycles, numerics know no problem, no
engine function takes more than 12 parameters.

Every import counts, the ones inside functions too (a late import still makes a cycle: the two
modules then cannot be understood, tested or changed apart), except those under ``if
TYPE_CHECKING:``, which do not run. Relative imports are resolved. The problem registry finds
its problems by name at run time (``importlib``), which no import statement records: the
registry sits above the problems, and nothing below them imports it.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("engine", "wenosph", "service")


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for p in (ROOT / pkg).rglob("*.py"):
            parts = list(p.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = p
    return out


def _statements(tree: ast.AST):
    """Every statement of the module, in functions too, except ``if TYPE_CHECKING:`` blocks."""
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            continue
        yield node
        yield from _statements(node)


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    tree = ast.parse(path.read_text())
    is_pkg = path.name == "__init__.py"
    base = name.split(".") if is_pkg else name.split(".")[:-1]
    found = set()
    for node in _statements(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                stem = base[: len(base) - node.level + 1]
                mod = ".".join(stem + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            targets = [mod] + [f"{mod}.{a.name}" for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in known:
                t = t.rpartition(".")[0]
            if t and t != name:
                found.add(t)
    return found


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    known = set(mods)
    return {m: _imports(m, p, known) for m, p in mods.items()}


def test_no_import_cycles():
    graph = _graph()
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for n in sorted(graph[m]):
            # a package's own __init__ importing its submodules is not a cycle of theirs
            if m.startswith(n + ".") or n.startswith(m + "."):
                continue
            if state.get(n) == 1:
                raise AssertionError("import cycle: " + " -> ".join(stack[stack.index(n) :] + [n]))
            if n not in state:
                visit(n)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)


def test_numerics_import_only_numerics_and_engine_imports_no_tool():
    graph = _graph()
    for m, deps in graph.items():
        if m.startswith("engine.numerics"):
            bad = [d for d in deps if not d.startswith("engine.numerics")]
            assert not bad, (m, bad)
        if m.startswith("engine"):
            assert not [d for d in deps if d.split(".")[0] in ("wenosph", "service")], m
        if m.startswith("wenosph") and m != "wenosph.cli":
            # the command line starts the service (``wenosph serve``, ``wenosph worker``); the
            # rest of the package (writers, plots, the reproduction) never needs it
            assert not [d for d in deps if d.startswith("service")], m


def test_no_problem_is_imported_outside_its_package():
    # the paper's reproduction is the one place that may know the paper's problems by name
    graph = _graph()
    for m, deps in graph.items():
        if m.startswith("engine.problems") or m == "wenosph.reproduce":
            continue
        named = [
            d for d in deps if d.startswith("engine.problems.") and d != "engine.problems.base"
        ]
        assert not named, (m, named)
    # and no module of the engine outside engine/problems, of the service or of the writers
    # names a built-in problem in its code (docstrings may mention them)
    names = ("vortex", "acoustic_pulse", '"reconstruction"')
    folders = [ROOT / "engine", ROOT / "service", ROOT / "wenosph" / "output"]
    for p in (q for f in folders for q in f.rglob("*.py")):
        if "problems" in p.parts:
            continue
        code = _code(p)
        assert not [n for n in names if n in code], p


def _code(p: Path) -> str:
    """The source without docstrings and comments."""
    tree = ast.parse(p.read_text())
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.Expr):
            if isinstance(body[0].value, ast.Constant) and isinstance(body[0].value.value, str):
                body[0].value.value = ""
    return ast.unparse(tree)


#: the most parameters an engine function takes (compiled helpers included): a longer list of
#: arrays becomes a container (engine.numerics.containers), so that adding a field (a state
#: variable, a dimension) changes data, not every signature
MAX_PARAMETERS = 12


def test_no_engine_function_takes_more_than_twelve_parameters():
    over = []
    for p in sorted((ROOT / "engine").rglob("*.py")):
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
                a = node.args
                count = len(a.posonlyargs) + len(a.args) + len(a.kwonlyargs)
                count += (a.vararg is not None) + (a.kwarg is not None)
                if count > MAX_PARAMETERS:
                    name = getattr(node, "name", "<lambda>")
                    over.append(f"{p.relative_to(ROOT)}:{node.lineno} {name} ({count})")
    assert not over, "functions over 12 parameters: " + "; ".join(over)


def test_numerics_and_schemes_name_no_problem():
    # the pair layer and the schemes are written for any flow: no built-in problem's name in
    # their code, no import of a problem module, of the registry or of the case union
    names = ("vortex", "acoustic_pulse", "blast_wave", '"reconstruction"', "taylor_green")
    graph = _graph()
    folders = [ROOT / "engine" / "numerics", ROOT / "engine" / "schemes"]
    for p in (q for f in folders for q in f.rglob("*.py")):
        code = _code(p).lower()
        assert not [n for n in names if n in code], p
        mod = ".".join(p.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
        bad = [d for d in graph[mod] if d.startswith(("engine.problems", "engine.case"))]
        assert not bad, (mod, bad)
