"""The import graph among biped5's modules has no cycle (STYLE: layout shows the architecture).

Every ``import`` and ``from ... import`` of every module of biped5 (the studies included) is
read with ``ast``: module-level, function-level and ``TYPE_CHECKING`` imports alike, since a
lazy import is still a dependency. Relative imports are resolved against the importing
module's package. ``from P import x`` is an edge to the submodule ``P.x`` when there is one
(a ``.py`` file, a subpackage or a compiled extension), otherwise to ``P`` itself (the name is
defined there); so ``from . import numerics`` is biped5.numerics, ``from . import __version__``
is the package ``biped5``. Importing ``P.x`` runs ``P/__init__.py`` too, but that implicit
edge to the parent package is not counted: it would put the package in every cycle.
"""

from __future__ import annotations

import ast
import importlib.machinery
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "biped5"


def module_names(package: Path) -> dict[str, Path | None]:
    """Dotted name -> source file of every module of the package rooted at ``package``
    (``biped5`` is its ``__init__.py``); compiled extensions have no source (None)."""
    root = package.parent
    modules: dict[str, Path | None] = {}
    for path in sorted(package.rglob("*.py")):
        parts = path.relative_to(root).with_suffix("").parts
        modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        for path in package.rglob(f"*{suffix}"):
            parts = path.relative_to(root).parts
            modules.setdefault(".".join((*parts[:-1], path.name[:-len(suffix)])), None)
    return modules


def _base(node: ast.ImportFrom, importer: str, is_package: bool) -> str:
    """The absolute module a ``from ... import`` reads from."""
    if not node.level:
        return node.module or ""
    package = importer.split(".") if is_package else importer.split(".")[:-1]
    package = package[:len(package) - (node.level - 1)]
    return ".".join([*package, node.module] if node.module else package)


def imported_modules(importer: str, path: Path, modules: dict[str, Path | None]) -> set[str]:
    """The modules of ``modules`` that the source file ``path`` of module ``importer`` imports."""
    targets = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:  # `import a.b.c`: the longest prefix that is a module
                parts = alias.name.split(".")
                known = [".".join(parts[:n]) for n in range(len(parts), 0, -1) if ".".join(parts[:n]) in modules]
                targets.update(known[:1])
        elif isinstance(node, ast.ImportFrom):
            base = _base(node, importer, path.name == "__init__.py")
            for alias in node.names:
                submodule = f"{base}.{alias.name}"
                targets.add(submodule if submodule in modules else base)
    return {target for target in targets if target in modules and target != importer}


def import_graph(package: Path = PACKAGE) -> dict[str, set[str]]:
    """Module -> the package's modules it imports, for every module of ``package``."""
    modules = module_names(package)
    return {name: imported_modules(name, path, modules) if path is not None else set()
            for name, path in modules.items()}


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle ``[a, b, ..., a]`` through each strongly connected component of ``graph``
    that has more than one module (Tarjan's algorithm, then a path back to its root)."""
    index: dict[str, int] = {}
    lowlink: dict[str, int] = {}
    stack: list[str] = []
    components: list[list[str]] = []

    def connect(node: str) -> None:
        index[node] = lowlink[node] = len(index)
        stack.append(node)
        for target in sorted(graph[node]):
            if target not in index:
                connect(target)
                lowlink[node] = min(lowlink[node], lowlink[target])
            elif target in stack:
                lowlink[node] = min(lowlink[node], index[target])
        if lowlink[node] == index[node]:
            component = []
            while not component or component[-1] != node:
                component.append(stack.pop())
            if len(component) > 1:
                components.append(component)

    for node in sorted(graph):
        if node not in index:
            connect(node)
    return [_cycle_through(min(component), set(component), graph) for component in components]


def _cycle_through(start: str, component: set[str], graph: dict[str, set[str]]) -> list[str]:
    """A shortest cycle from ``start`` back to it inside ``component`` (breadth first)."""
    came_from = {start: None}
    frontier = [start]
    while frontier:
        following = []
        for node in frontier:
            for target in sorted(graph[node] & component):
                if target == start:
                    path = [node]
                    while came_from[path[-1]] is not None:
                        path.append(came_from[path[-1]])
                    return [*reversed(path), start]
                if target not in came_from:
                    came_from[target] = node
                    following.append(target)
        frontier = following
    raise AssertionError(f"{start} is on no cycle of its component")  # Tarjan guarantees one


def test_the_parser_sees_the_imports_it_must():
    graph = import_graph()
    assert {"biped5", "biped5.controller", "biped5.nmpc", "biped5.studies.cli"} <= set(graph)
    assert "biped5.nmpc" in graph["biped5.controller"]  # from .nmpc import ...
    assert "biped5.dynamics" in graph["biped5.plant"]  # from . import contact, dynamics
    assert "biped5.scenario" in graph["biped5.cli"]  # only ever imported inside functions
    assert "biped5.scenario" in graph["biped5.studies.push_sweep"]  # from ..scenario, inside functions
    assert "biped5" in graph["biped5.cli"]  # from . import __version__: the package itself
    assert "biped5.numerics" in graph["biped5"] and "biped5" not in graph["biped5.plant"]


def test_a_cycle_is_found_and_shown():
    graph = {"a": {"b"}, "b": {"c", "d"}, "c": {"a"}, "d": set(), "e": {"d"}}
    assert import_cycles(graph) == [["a", "b", "c", "a"]]
    assert import_cycles({"a": {"b"}, "b": set()}) == []


def test_the_import_graph_has_no_cycle():
    cycles = import_cycles(import_graph())
    assert not cycles, "import cycles among biped5's modules:\n" + "\n".join(" -> ".join(c) for c in cycles)
