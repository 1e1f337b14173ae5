"""The package's import graph: no cycle, counting imports inside functions (not those under
``if TYPE_CHECKING:``), and the product never imports ``collidability.reference``."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "collidability"


def _module(path: Path) -> str:
    parts = ["collidability", *path.relative_to(PACKAGE).with_suffix("").parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    return {id(sub) for node in ast.walk(tree) if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)
            for sub in ast.walk(node)}


def import_graph() -> dict[str, set[str]]:
    """Module -> the package's modules it imports (``from . import x`` counts as the submodule)."""
    files = {_module(p): p for p in PACKAGE.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in files.items():
        tree = ast.parse(path.read_text())
        skip = _type_checking_nodes(tree)
        package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        targets: set[str] = set()
        for node in ast.walk(tree):
            if id(node) in skip:
                continue
            if isinstance(node, ast.Import):
                candidates = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(parts + ([node.module] if node.module else []))
                candidates = [f"{base}.{a.name}" if f"{base}.{a.name}" in files else base for a in node.names]
            else:
                continue
            for target in candidates:
                while target and target not in files:
                    target = target.rpartition(".")[0]
                if target and target != name:
                    targets.add(target)
        graph[name] = targets
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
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
                found.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    return found


def test_the_checker_finds_a_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_the_graph_sees_function_level_imports():
    graph = import_graph()
    # reactive imports the compiled step inside a function: the edge must be there
    assert "collidability.compiled_loop" in graph["collidability.control.reactive"]


def test_no_import_cycle():
    assert cycles(import_graph()) == []


def test_the_product_never_imports_the_references():
    graph = import_graph()
    product = [m for m in graph if not m.startswith("collidability.reference")]
    offenders = {m: sorted(t for t in graph[m] if t.startswith("collidability.reference")) for m in product}
    assert {m: t for m, t in offenders.items() if t} == {}


#: reads of another object's private attribute that are allowed: the same class's (a copy being
#: built), and the standard library's process pool, whose workers an interrupted sweep must stop
ALLOWED_PRIVATE_READS = {("robot.py", "other._collect_links"), ("experiment/sweep.py", "pool._processes")}


def test_no_private_attribute_is_read_across_classes():
    """Owners hand what others need through public names (``RobotState.kernel_buffers``,
    ``SafetyFilter.constants``, ...), not their underscored attributes."""
    found = set()
    modules = {p.stem for p in PACKAGE.rglob("*.py")}
    for path in PACKAGE.rglob("*.py"):
        if "reference" in path.parts:
            continue
        tree = ast.parse(path.read_text())
        imported = {a.asname or a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom))
                    for a in n.names}
        for node in ast.walk(tree):
            name = None
            if isinstance(node, ast.Attribute):
                base, name = ast.unparse(node.value), node.attr
            elif isinstance(node, ast.Call) and ast.unparse(node.func) == "getattr" and len(node.args) >= 2 \
                    and isinstance(node.args[1], ast.Constant) and isinstance(node.args[1].value, str):
                base, name = ast.unparse(node.args[0]), node.args[1].value
            if not name or not name.startswith("_") or name.startswith("__"):
                continue
            if base in ("self", "cls") or base in imported or name in modules:
                continue
            found.add((str(path.relative_to(PACKAGE)), f"{base}.{name}"))
    assert found - ALLOWED_PRIVATE_READS == set()
