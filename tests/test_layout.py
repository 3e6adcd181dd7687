"""The layout's rules, checked on the source: no import cycles, numerics know no problem.

Module-level imports only (imports inside functions are deliberate late bindings, e.g. the
registry importing its problems, a writer importing h5py); relative imports are resolved.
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


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    tree = ast.parse(path.read_text())
    is_pkg = path.name == "__init__.py"
    base = name.split(".") if is_pkg else name.split(".")[:-1]
    found = set()
    for node in tree.body:  # module level only
        if isinstance(node, ast.If):  # `if TYPE_CHECKING:` blocks import nothing at run time
            continue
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
        if m.startswith("wenosph"):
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
