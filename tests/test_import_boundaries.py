"""The core and the CLI import no plugin; a plugin imports no other plugin (nor the CLI).

The in-tree plugins must be built exactly as a third party's would be: they reach the rest of
morph only through ``morph``'s public API, and the core reaches them only through the registry
(entry points) and the hooks. This test reads every module's imports (``ast``, nothing is
imported) — ``import x``, ``from x import y`` and ``importlib.import_module("x")`` with a literal —
so a new import across a boundary fails here, naming the file and line.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from tests.source_tree import CLI, CORE, PLUGINS, ROOT



def imported_names(path: Path) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import in one file; relative imports stay inside it."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append((node.lineno, node.module))
        elif (isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant)
              and isinstance(node.args[0].value, str)
              and ((isinstance(node.func, ast.Attribute) and node.func.attr == "import_module")
                   or (isinstance(node.func, ast.Name) and node.func.id in ("import_module", "__import__")))):
            found.append((node.lineno, node.args[0].value))
    return found


def violations(folder: Path, forbidden: set[str]) -> list[str]:
    """``file:line imports module`` for every import of a ``forbidden`` top-level package under ``folder``."""
    out = []
    for path in sorted(folder.rglob("*.py")):
        for line, module in imported_names(path):
            if module.split(".")[0] in forbidden:
                out.append(f"{path.relative_to(folder)}:{line} imports {module}")
    return out


def test_the_reader_sees_every_kind_of_import(tmp_path):
    (tmp_path / "m.py").write_text(
        "import os, morph_body.prior\nfrom morph_metrics import mvclip\nfrom . import morph_ictface\n"
        "import importlib\nimportlib.import_module('morph_diffusion.tiny')\n"
        "def later():\n    from morph_renderers.torch_raster import TorchRenderer\n")
    assert violations(tmp_path, set(PLUGINS)) == [
        "m.py:1 imports morph_body.prior", "m.py:2 imports morph_metrics",
        "m.py:5 imports morph_diffusion.tiny", "m.py:7 imports morph_renderers.torch_raster"]


def test_every_plugin_folder_exists():
    for package, folder in PLUGINS.items():
        assert (folder / "__init__.py").is_file(), f"{package}: {folder} moved? update PLUGINS"


def test_core_imports_no_plugin():
    """Benchmarks included: they create plugins by name, and plugins add suites (morph_bench_suites)."""
    assert violations(CORE, set(PLUGINS)) == []


def test_cli_imports_no_plugin():
    assert violations(CLI, set(PLUGINS)) == []


def test_examples_import_no_plugin():
    assert violations(ROOT / "examples", set(PLUGINS) - {"morph_example_prior"}) == []


@pytest.mark.parametrize("package", sorted(PLUGINS))
def test_a_plugin_imports_no_other_plugin_nor_the_cli(package):
    assert violations(PLUGINS[package], (set(PLUGINS) - {package}) | {"morph_cli"}) == []


# --- the declared plugin API (morph.plugin_api) ---------------------------------------------------

def undeclared_uses(path: Path, shown: Path | None = None) -> list[str]:
    """``file:line `import` uses X, which ... does not declare`` for every morph module or name one
    file imports (or reads off an imported morph module, ``kernels.NAME``) outside the declaration."""
    from morph.plugin_api import DECLARATION, PLUGIN_API, declared

    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    where = shown or path
    out: list[str] = []
    modules: dict[str, str] = {}  # local name bound to a declared morph module -> that module

    def refuse(line: int, statement: str, what: str) -> None:
        out.append(f"{where}:{line}: `{statement}` uses {what}, which {DECLARATION} does not declare: "
                   "import a declared name, or declare it there and in docs/plugins.md (How a plugin plugs in)")

    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module and node.module.split(".")[0] == "morph":
            statement = f"from {node.module} import {', '.join(a.name for a in node.names)}"
            if node.module not in PLUGIN_API:
                refuse(node.lineno, statement, f"the module {node.module}")
                continue
            for alias in node.names:
                if not declared(node.module, alias.name):
                    refuse(node.lineno, statement, f"{node.module}.{alias.name}")
                elif node.module == "morph" and f"morph.{alias.name}" in PLUGIN_API:
                    modules[alias.asname or alias.name] = f"morph.{alias.name}"
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] != "morph":
                    continue
                if not declared(alias.name):
                    refuse(node.lineno, f"import {alias.name}", f"the module {alias.name}")
                elif alias.asname:
                    modules[alias.asname] = alias.name
        elif (isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant)
              and isinstance(node.args[0].value, str) and node.args[0].value.split(".")[0] == "morph"
              and ((isinstance(node.func, ast.Attribute) and node.func.attr == "import_module")
                   or (isinstance(node.func, ast.Name) and node.func.id in ("import_module", "__import__")))
              and not declared(node.args[0].value)):
            refuse(node.lineno, f"import_module({node.args[0].value!r})", f"the module {node.args[0].value}")
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in modules
                and not declared(modules[node.value.id], node.attr)):
            refuse(node.lineno, f"{node.value.id}.{node.attr}", f"{modules[node.value.id]}.{node.attr}")
    return out


@pytest.mark.parametrize("package", sorted(PLUGINS))
def test_a_plugin_imports_only_the_declared_plugin_api(package):
    folder = PLUGINS[package]
    found = [v for path in sorted(folder.rglob("*.py")) for v in undeclared_uses(path, path.relative_to(ROOT))]
    assert found == [], "\n".join(found)


def test_an_undeclared_import_fails_naming_file_line_and_declaration(tmp_path):
    source = tmp_path / "plugin.py"
    source.write_text(
        "from morph.errors import ConfigError\n"          # declared
        "from morph import kernels, ConfigError\n"        # declared submodule and export
        "from morph.run.engine import run_loop\n"         # undeclared module
        "from morph.owned_folder import _marker\n"        # undeclared name of a declared module
        "import morph.config.sections\n"                  # undeclared module
        "def f():\n"
        "    kernels.dispatch('rasterize')\n"             # declared
        "    kernels.torch_formulations()\n"              # undeclared attribute of a declared module
        "import importlib\nimportlib.import_module('morph.bake.texture')\n")
    found = undeclared_uses(source, Path("plugin.py"))
    tail = ("which morph.plugin_api.PLUGIN_API (core/morph/plugin_api.py) does not declare: import a declared "
            "name, or declare it there and in docs/plugins.md (How a plugin plugs in)")
    assert found == [
        f"plugin.py:3: `from morph.run.engine import run_loop` uses the module morph.run.engine, {tail}",
        f"plugin.py:4: `from morph.owned_folder import _marker` uses morph.owned_folder._marker, {tail}",
        f"plugin.py:5: `import morph.config.sections` uses the module morph.config.sections, {tail}",
        f"plugin.py:10: `import_module('morph.bake.texture')` uses the module morph.bake.texture, {tail}",
        f"plugin.py:8: `kernels.torch_formulations` uses morph.kernels.torch_formulations, {tail}",
    ]


def test_every_declared_name_exists():
    import importlib

    from morph.plugin_api import PLUGIN_API

    missing = [f"{module}.{name}" for module, names in PLUGIN_API.items() for name in names
               if not hasattr(importlib.import_module(module), name)]
    assert missing == []
    assert {"register", "Kernel", "KernelCase", "dispatch"} <= set(PLUGIN_API["morph.kernels"])
