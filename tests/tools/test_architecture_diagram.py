"""tools/architecture_diagram.py: the checked-in diagram and edge list are those of today's source.

The reader is checked on a small package of its own (each kind of import, relative ones, lazy
re-exports), then the real source is regenerated into a temporary folder and compared with
``docs/``: a change of the import graph without a regenerated picture fails here.
"""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[2]
_spec = importlib.util.spec_from_file_location("architecture_diagram", ROOT / "tools" / "architecture_diagram.py")
diagram = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = diagram  # dataclasses look their module up there
_spec.loader.exec_module(diagram)


def _write(root: Path, files: dict[str, str]) -> None:
    for relative, text in files.items():
        path = root / diagram.PACKAGES["morph"] / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")


def test_the_reader_tells_module_deferred_type_and_lazy_imports_apart(tmp_path):
    _write(tmp_path, {
        "__init__.py": "from .lazy import attach\n_EXPORTS = {'MorphError': 'morph.errors'}\n"
                       "__getattr__, __dir__, __all__ = attach(__name__, _EXPORTS)\n",
        "lazy.py": "import importlib\n",
        "errors.py": "",
        "types.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .render.views import X\n",
        "render/__init__.py": "",
        "render/views.py": "from ..errors import MorphError\nfrom . import shading\n"
                           "def later():\n    from morph.run import engine\n    from .. import __version__\n",
        "render/shading.py": "import importlib\nimportlib.import_module('morph.types')\n",
        "run/__init__.py": "",
        "run/engine.py": "from ..render import views\n",
        "house_rules.py": "from .errors import MorphError\n",  # named by no layer
    })
    nodes, edges = diagram.import_graph(tmp_path)
    assert nodes == ["morph", "morph.errors", "morph.house_rules", "morph.lazy", "morph.render", "morph.run",
                     "morph.types"]
    assert edges == {
        ("morph", "morph.errors"): "deferred",          # the lazy table
        ("morph", "morph.lazy"): "module",
        ("morph.house_rules", "morph.errors"): "module",
        ("morph.render", "morph.errors"): "module",
        ("morph.render", "morph.run"): "deferred",      # inside a function; `from .. import` the package: no edge
        ("morph.render", "morph.types"): "module",      # import_module with a literal
        ("morph.run", "morph.render"): "module",
        ("morph.types", "morph.render"): "type",
    }
    # a node no layer names goes one layer above the highest it imports
    rows = diagram.layers(nodes, edges)
    at = {node: index for index, row in enumerate(rows) for node in row}
    assert at["morph.house_rules"] == at["morph.errors"] - 1
    assert at["morph.run"] < at["morph.render"] < at["morph.errors"]


@pytest.fixture(scope="module")
def generated() -> dict[str, str]:
    return diagram.render()


def test_the_same_source_gives_the_same_bytes(generated):
    first = generated
    assert diagram.render() == first
    svg = first[diagram.SVG_NAME]
    assert svg.startswith("<svg ") and svg.rstrip().endswith("</svg>")
    for node in ("morph_cli", "morph_body", "run/", "kernels/", "errors", "plugin_api"):
        assert f">{node}</text>" in svg, node


def test_the_checked_in_diagram_is_up_to_date(tmp_path, capsys, generated):
    """Fails after an import between subpackages changed: run `python tools/architecture_diagram.py` to update."""
    assert diagram.main(["--out", str(tmp_path)]) == 0
    for name in (diagram.SVG_NAME, diagram.GRAPH_NAME):
        fresh = (tmp_path / name).read_text(encoding="utf-8")
        assert fresh == generated[name]
        checked_in = (ROOT / "docs" / name).read_text(encoding="utf-8")
        assert checked_in == fresh, f"docs/{name} is out of date: run `python tools/architecture_diagram.py` to update"
    (tmp_path / diagram.GRAPH_NAME).write_text("stale\n", encoding="utf-8")
    capsys.readouterr()
    assert diagram.main(["--out", str(tmp_path), "--check"]) == 1
    assert capsys.readouterr().err == (f"out of date: {tmp_path / diagram.GRAPH_NAME}; "
                                       f"run `python tools/architecture_diagram.py` to update\n")


@pytest.mark.parametrize("edge", ["morph_cli -> morph.run", "morph.run -> morph.render", "morph.render -> morph.kernels"])
def test_the_edge_list_holds_the_houses_main_roads(edge, generated):
    assert any(line.startswith(edge + " [") for line in generated[diagram.GRAPH_NAME].splitlines())


def test_every_line_of_the_edge_list_is_a_comment_a_layer_or_an_edge(generated):
    lines = generated[diagram.GRAPH_NAME].splitlines()
    pattern = re.compile(r"(#.*|layer [A-Za-z ,]+: [a-z_. ]+|[a-z_.]+ -> [a-z_.]+ \[(module|deferred|type)\]|)")
    assert [line for line in lines if not pattern.fullmatch(line)] == []
    assert sum(line.startswith("layer ") for line in lines) == len(diagram.LAYERS)


def test_no_arrow_climbs_but_the_named_ones():
    """A module importing from a higher layer fails here, naming the edge; a needed one is named in UPWARD and the docs."""
    nodes, edges = diagram.import_graph()
    climbing = {(a, b): kind for a, b, kind in diagram.upward(nodes, edges)}
    assert len(diagram.UPWARD) <= 2, "at most two arrows may climb (issue #34)"
    assert sorted(climbing) == sorted(diagram.UPWARD), (
        "these imports climb to a higher layer of tools/architecture_diagram.py's LAYERS: move the imported code "
        "down, or the importer up (or name the arrow, with its reason, in UPWARD and docs/architecture.md): "
        + ", ".join(f"{a} -> {b} [{kind}]" for (a, b), kind in sorted(climbing.items()) if (a, b) not in diagram.UPWARD))
    prose = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    for a, b in diagram.UPWARD:
        assert f"{a} → {b}" in prose or f"{a} -> {b}" in prose, f"docs/architecture.md does not name {a} -> {b}"


def test_an_import_from_a_higher_layer_is_found(tmp_path):
    _write(tmp_path, {
        "__init__.py": "",
        "errors.py": "",
        "config/__init__.py": "from ..errors import X\ndef later():\n    from ..run.engine import run\n",  # climbs
        "render/__init__.py": "from ..config import setting\n",   # down one layer
        "sds/__init__.py": "from ..render import views\n",        # within a layer
        "run/__init__.py": "",
        "run/engine.py": "from ..render import views\nfrom ..config import setting\n",
    })
    nodes, edges = diagram.import_graph(tmp_path)
    assert diagram.upward(nodes, edges) == [("morph.config", "morph.run", "deferred")]
