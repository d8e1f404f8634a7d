"""The modules of each package (``morph``, the CLI, the plugins) import each other without cycles.

A cycle among top-level imports works or breaks depending on which module a user imports first
(a name half-defined while the other module runs); function-level imports hide a cycle rather than
open it. This test reads (``ast``) every module's top-level imports (``import x``, ``from x import y``,
relative or absolute; ``if TYPE_CHECKING:`` blocks left out, nothing is imported), builds the graph
module -> imported module (importing ``a.b.c`` also runs the packages ``a.b`` and ``a`` that the
importer is not already inside) and fails naming the modules of a cycle, in order. A second
test reads the imports inside functions too: no cycle at any depth.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from tests.source_tree import CORE, PACKAGES


def module_names(root: Path, package: str) -> dict[str, Path]:
    """Dotted module name -> file for every ``.py`` under ``root`` (the folder of ``package``)."""
    names = {}
    for path in sorted(root.rglob("*.py")):
        parts = [package, *path.relative_to(root).with_suffix("").parts]
        if parts[-1] == "__init__":
            parts.pop()
        names[".".join(parts)] = path
    return names


def _top_level(body: list[ast.stmt]):
    """The import statements a module runs when it is imported (not in functions or classes)."""
    for node in body:
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        elif isinstance(node, ast.If):
            test = node.test
            if not (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING"
                    or isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"):
                yield from _top_level(node.body)
            yield from _top_level(node.orelse)
        elif isinstance(node, ast.Try):
            for block in (node.body, node.orelse, node.finalbody, *(h.body for h in node.handlers)):
                yield from _top_level(block)
        elif isinstance(node, ast.With):
            yield from _top_level(node.body)


def import_graph(root: Path, package: str, everywhere: bool = False) -> dict[str, set[str]]:
    """module -> the modules of ``package`` its top-level imports run (``everywhere``: its
    function-level imports too)."""
    modules = module_names(root, package)
    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, path in modules.items():
        is_package = path.name == "__init__.py"
        inside = {".".join(name.split(".")[:n]) for n in range(1, name.count(".") + 2)}  # name and its parents
        targets: list[str] = []
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        imports = ([n for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom))] if everywhere
                   else _top_level(tree.body))
        for node in imports:
            if isinstance(node, ast.Import):
                targets += [alias.name for alias in node.names]
                continue
            if node.level:
                base = name.split(".")
                base = base[:len(base) - node.level + (1 if is_package else 0)]
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module or ""
            for alias in node.names:
                submodule = f"{source}.{alias.name}"
                targets.append(submodule if submodule in modules else source)
        for target in targets:
            parts = target.split(".")
            for n in range(1, len(parts) + 1):  # importing a.b.c runs a, a.b and a.b.c
                run = ".".join(parts[:n])
                if run in modules and run not in inside:
                    graph[name].add(run)
    return graph


def find_cycle(graph: dict[str, set[str]], within: str = "") -> list[str] | None:
    """The modules of one import cycle among the modules named ``within`` or ``within.*``
    (``[a, b, a]``), or None."""
    nodes = {n for n in graph if not within or n == within or n.startswith(within + ".")}
    state: dict[str, int] = {}  # 1 on the current path, 2 done

    def visit(node: str, path: list[str]) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph[node] & nodes):
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt, path)
                if found:
                    return found
        path.pop()
        state[node] = 2
        return None

    for node in sorted(nodes):
        if node not in state:
            found = visit(node, [])
            if found:
                return found
    return None


def _described(cycle: list[str] | None) -> str:
    return "import cycle: " + " -> ".join(cycle or [])




@pytest.mark.parametrize("package", sorted(PACKAGES))
def test_no_package_has_a_cycle_among_top_level_imports(package):
    assert (PACKAGES[package] / "__init__.py").is_file(), f"{package} moved? update PACKAGES"
    cycle = find_cycle(import_graph(PACKAGES[package], package))
    assert cycle is None, _described(cycle)


@pytest.mark.parametrize("package", sorted(PACKAGES))
def test_no_package_has_a_cycle_even_through_function_level_imports(package):
    """A function-level import hides a cycle rather than open it: ``prior.build`` once imported
    ``.sources`` inside ``build_prior`` while ``.sources`` imported ``ShapeSet`` from ``.build``, and
    the kernels' test cases built their inputs with the render modules that registered them. Every
    import counts here, wherever it stands."""
    cycle = find_cycle(import_graph(PACKAGES[package], package, everywhere=True))
    assert cycle is None, _described(cycle)


def _package(root: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text)
    return root


def test_a_top_level_cycle_is_found_and_named_in_order(tmp_path):
    root = _package(tmp_path / "pkg", {
        "__init__.py": "",
        "a.py": "from .sub.b import thing\n",
        "sub/__init__.py": "",
        "sub/b.py": "from .. import c\n",
        "c.py": "import os\nfrom pkg.a import other\n"})
    graph = import_graph(root, "pkg")
    assert graph["pkg.a"] == {"pkg.sub", "pkg.sub.b"} and graph["pkg.sub.b"] == {"pkg.c"}
    assert find_cycle(graph) == ["pkg.a", "pkg.sub.b", "pkg.c", "pkg.a"]
    assert find_cycle(graph, "pkg.sub") is None  # one module of the cycle alone has none


def test_function_level_and_type_checking_imports_count_only_when_asked(tmp_path):
    root = _package(tmp_path / "pkg", {
        "__init__.py": "",
        "build.py": "def build():\n    from .sources import load\n",
        "sources.py": "from typing import TYPE_CHECKING\nfrom .build import build\n"
                      "if TYPE_CHECKING:\n    from .hints import Hint\n",
        "hints.py": "from .sources import load\n"})
    assert find_cycle(import_graph(root, "pkg")) is None
    assert find_cycle(import_graph(root, "pkg", everywhere=True)) == ["pkg.build", "pkg.sources", "pkg.build"]
