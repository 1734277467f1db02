"""No import circles in the project: every import, at module level or inside a function, counts."""

from __future__ import annotations

import ast
import pathlib

REPO = pathlib.Path(__file__).resolve().parent.parent
PACKAGES = ("common", "lcm_types", "robot_sim", "adapter", "tools")


def module_names(root: pathlib.Path, packages=PACKAGES) -> dict[str, pathlib.Path]:
    """Every module of the packages under ``root``, by dotted name (a package by its ``__init__``)."""
    names = {}
    for package in packages:
        for path in (root / package).rglob("*.py"):
            parts = path.relative_to(root).with_suffix("").parts
            names[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return names


def import_graph(root: pathlib.Path, packages=PACKAGES) -> dict[str, set[str]]:
    """Module -> the project modules it imports (``from a.b import c`` counts a.b.c when c is a module)."""
    modules = module_names(root, packages)
    graph = {name: set() for name in modules}
    for name, path in modules.items():
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                targets = [f"{node.module}.{alias.name}" if f"{node.module}.{alias.name}" in modules else node.module
                           for alias in node.names]
            else:
                continue
            graph[name].update(target for target in targets if target in modules and target != name)
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for target in graph[node]:
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in on_stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def test_the_project_has_no_import_circle():
    graph = import_graph(REPO)
    assert len(graph) > 100  # the walk found the project
    assert circles(graph) == []


def test_a_circle_through_a_function_level_import_is_found(tmp_path):
    (tmp_path / "tools").mkdir()
    (tmp_path / "tools" / "__init__.py").write_text("")
    (tmp_path / "tools" / "runs.py").write_text("from tools.figure import PLOT\n")
    (tmp_path / "tools" / "figure.py").write_text("PLOT = 1\n\ndef run():\n    from tools import runs\n")
    (tmp_path / "tools" / "alone.py").write_text("from tools.figure import PLOT\n")
    assert circles(import_graph(tmp_path, ("tools",))) == [["tools.figure", "tools.runs"]]


def test_tools_has_at_most_ten_top_level_modules():
    top = [path.name for path in (REPO / "tools").iterdir()
           if path.suffix == ".py" or (path / "__init__.py").exists()]
    assert len(top) <= 10, sorted(top)
