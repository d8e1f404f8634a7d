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

ROOT = Path(__file__).resolve().parents[1]

#: plugin import name -> its source folder
PLUGINS = {
    "morph_body": ROOT / "plugins/priors_body/morph_body",
    "morph_ictface": ROOT / "plugins/priors_ictface/morph_ictface",
    "morph_renderers": ROOT / "plugins/renderers/morph_renderers",
    "morph_diffusion": ROOT / "plugins/diffusion/morph_diffusion",
    "morph_metrics": ROOT / "plugins/metrics/morph_metrics",
    "morph_example_prior": ROOT / "examples/example_prior/morph_example_prior",
}
CORE, CLI = ROOT / "core/morph", ROOT / "cli/morph_cli"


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
