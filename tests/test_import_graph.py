"""The package's modules import each other without a cycle (module-level imports: an import
inside a function runs when it is called, after every module has loaded), and the demo
modules and ``stagegym.errors`` are layered even counting the imports inside functions."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("stagegym", "demo3_agent")


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _module_level_imports(tree: ast.Module) -> list[ast.Import | ast.ImportFrom]:
    """The imports a module runs when it is imported: its body's, and those under its
    top-level ``if``/``try``/``with`` blocks, except ``if TYPE_CHECKING:``."""
    found: list[ast.Import | ast.ImportFrom] = []
    todo: list[ast.stmt] = list(tree.body)
    while todo:
        node = todo.pop()
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            found.append(node)
        elif isinstance(node, ast.If):
            test = node.test
            if not (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING"):
                todo.extend(node.body)
            todo.extend(node.orelse)
        elif isinstance(node, (ast.Try, ast.With)):
            todo.extend(node.body)
            for handler in getattr(node, "handlers", []):
                todo.extend(handler.body)
            todo.extend(getattr(node, "orelse", []) + getattr(node, "finalbody", []))
    return found


def import_graph(*, lazy: bool = False) -> dict[str, set[str]]:
    """``{module: the package modules it imports at module level}`` (with ``lazy``, anywhere,
    inside functions and ``if TYPE_CHECKING:`` included). ``from a import b``
    depends on the module ``a.b`` where there is one, else on ``a`` (a name ``a`` defines);
    importing ``a.b`` also runs ``a``, except where ``a`` is a package holding the importer,
    which Python has started to run before the importer."""
    paths = [p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")]
    modules = {_module_name(p): p for p in paths}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        ancestors = {".".join(name.split(".")[:i]) for i in range(1, name.count(".") + 1)}
        targets: set[str] = set()
        tree = ast.parse(path.read_text())
        if lazy:
            imports = [n for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom))]
        else:
            imports = _module_level_imports(tree)
        for node in imports:
            if isinstance(node, ast.Import):
                targets.update(alias.name for alias in node.names)
                continue
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                anchor = parts[: len(parts) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                targets.add(sub if sub in modules else base)
        edges: set[str] = set()
        for target in targets:
            parts = target.split(".")
            prefixes = {".".join(parts[:i]) for i in range(1, len(parts))} - ancestors
            edges.update(m for m in {target, *prefixes} if m in modules and m != name)
        graph[name] = edges
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str]:
    """One cycle of ``graph`` as ``[a, b, ..., a]``, or ``[]`` when it has none."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str]:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return [*path[path.index(nxt) :], nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        state[node] = 2
        path.pop()
        return []

    for node in sorted(graph):
        if node not in state and (cycle := visit(node)):
            return cycle
    return []


def test_find_cycle_finds_one() -> None:
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) == []


def test_the_package_import_graph_has_no_cycle() -> None:
    graph = import_graph()
    assert "stagegym.demos.dataset" in graph and "demo3_agent.agent" in graph
    assert find_cycle(graph) == []


#: the demo modules from the bottom up: each imports only the ones before it
DEMO_LAYERS = ("format", "episode", "torch_dataset", "dataset", "writer", "replay", "loading")


def test_the_demo_modules_are_layered() -> None:
    graph = import_graph(lazy=True)
    layers = [f"stagegym.demos.{name}" for name in DEMO_LAYERS]
    for i, module in enumerate(layers):
        above = graph[module] & set(layers[i:])
        assert not above, f"{module} imports {sorted(above)}, a layer at or above it"


def test_errors_imports_nothing_of_the_package() -> None:
    assert import_graph(lazy=True)["stagegym.errors"] == set()
