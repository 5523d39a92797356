"""No import cycle among gdbench's modules, lazy ones (imports inside functions) included.

Every module of the package is parsed with :mod:`ast` (nothing is imported); each ``import`` and
``from ... import`` anywhere in it, except inside an ``if TYPE_CHECKING:`` block (annotations only,
never run), is an edge to the gdbench module it names: ``import a.b`` and ``from a.b import x`` to
``a.b``; ``from a import b`` where ``a.b`` is a module to ``a.b`` and to ``a`` too (its namespace is
read, so its ``__init__`` runs first). A cycle fails the test, named module by module.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import gdbench

ROOT = Path(gdbench.__file__).resolve().parent


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT.parent).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def all_modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(ROOT.rglob("*.py"))}


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST) -> list[ast.Import | ast.ImportFrom]:
    """Every import statement in ``tree`` outside ``if TYPE_CHECKING:`` bodies (their ``else`` counts)."""
    out: list[ast.Import | ast.ImportFrom] = []

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            out.append(node)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return out


def _absolute(node: ast.ImportFrom, module: str, is_package: bool) -> str:
    if not node.level:
        return node.module or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def import_graph(modules: dict[str, Path]) -> dict[str, set[str]]:
    """Module -> the gdbench modules it imports (see the module docstring)."""
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        edges: set[str] = set()
        for node in _imports(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                edges.update(a.name for a in node.names if a.name in modules)
                continue
            source = _absolute(node, name, path.name == "__init__.py")
            if source not in modules:
                continue
            edges.add(source)  # its namespace is read (a package's __init__ runs first)
            edges.update({f"{source}.{a.name}" for a in node.names} & modules.keys())  # and its submodules named
        edges.discard(name)
        graph[name] = edges
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` (its modules in import order, the first repeated at the end), or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        path.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def test_gdbench_has_no_import_cycle() -> None:
    modules = all_modules()
    assert len(modules) > 50 and "gdbench.families.registry" in modules  # the walk found the package
    cycle = find_cycle(import_graph(modules))
    assert cycle is None, "import cycle: " + " -> ".join(cycle or ())


@pytest.mark.parametrize(("source", "edges", "cycle"), [
    ("import gdbench.b\n", {"gdbench.a": set(), "gdbench.b": {"gdbench.a"}}, True),
    ("def f():\n    from gdbench import b\n", {"gdbench.a": set(), "gdbench.b": {"gdbench.a"}}, True),
    ("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import gdbench.b\n",
     {"gdbench.a": set(), "gdbench.b": {"gdbench.a"}}, False),
    ("from gdbench.b import x\n", {"gdbench.a": set(), "gdbench.b": set()}, False),
])
def test_the_check_finds_lazy_cycles_and_skips_annotations(tmp_path: Path, source: str, edges: dict[str, set[str]],
                                                           cycle: bool) -> None:
    """The check itself: a cycle through an import inside a function is found, one through an
    ``if TYPE_CHECKING:`` import is not."""
    pkg = tmp_path / "gdbench"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text(source)
    (pkg / "b.py").write_text("")
    modules = {"gdbench": pkg / "__init__.py", "gdbench.a": pkg / "a.py", "gdbench.b": pkg / "b.py"}
    graph = import_graph(modules)
    for name, extra in edges.items():
        graph[name] |= extra
    found = find_cycle(graph)
    assert (found is not None) == cycle, found
    if cycle:
        assert found[0] == found[-1] and {"gdbench.a", "gdbench.b"} <= set(found)
