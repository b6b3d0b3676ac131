"""The package's shape: no import cycles, and nothing in the library imports the command line."""

from __future__ import annotations

import ast
from pathlib import Path

import transvisdrone

PACKAGE = Path(transvisdrone.__file__).parent


def _module(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path, every_level: bool) -> set[str]:
    """Modules of the package that `path` imports (at module level only, unless `every_level`)."""
    tree = ast.parse(path.read_text())
    package = _module(path) if path.name == "__init__.py" else _module(path).rsplit(".", 1)[0]
    nodes = ast.walk(tree) if every_level else tree.body
    found = set()
    for node in nodes:
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            if name.startswith("transvisdrone"):
                found.add(name)
                found.update(f"{name}.{alias.name}" for alias in node.names)
        elif isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names if alias.name.startswith("transvisdrone"))
    return found


def _graph(every_level: bool) -> dict[str, set[str]]:
    modules = {_module(p): p for p in PACKAGE.rglob("*.py")}
    return {name: {m for m in _imports(path, every_level) if m in modules and m != name}
            for name, path in modules.items()}


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node)):
            return found
    return None


def test_no_module_level_import_cycles():
    assert _cycle(_graph(every_level=False)) is None


def test_subpackages_do_not_import_each_other_in_a_circle():
    graph = _graph(every_level=True)
    packages: dict[str, set[str]] = {}
    for name, targets in graph.items():
        own = ".".join(name.split(".")[:2])
        packages.setdefault(own, set()).update(".".join(t.split(".")[:2]) for t in targets
                                               if ".".join(t.split(".")[:2]) != own)
    for name in list(packages):
        for target in packages[name]:
            packages.setdefault(target, set())
    assert _cycle(packages) is None


def test_the_library_never_imports_the_command_line():
    graph = _graph(every_level=True)
    offenders = sorted(name for name, targets in graph.items()
                       if not name.startswith(("transvisdrone.commands", "transvisdrone.cli", "transvisdrone.__main__"))
                       and any(t.startswith(("transvisdrone.commands", "transvisdrone.cli")) for t in targets))
    assert offenders == []
