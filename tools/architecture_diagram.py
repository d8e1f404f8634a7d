"""Draw morph's import graph by subpackage: ``docs/architecture.svg`` and ``docs/architecture-graph.txt``.

    python tools/architecture_diagram.py            # rewrite both files from the source
    python tools/architecture_diagram.py --check    # exit 1 (naming the files) when they are stale

Nodes are ``morph``'s subpackages and top-level modules (``morph`` itself is the package's
``__init__``, the user's lazy public API), the CLI package ``morph_cli`` and each plugin package.
An edge A → B says that some module of A imports some module of B, read from the source with
``ast`` (nothing is imported): ``import x``, ``from x import y`` (relative ones resolved),
``importlib.import_module("x")`` with a literal, and the module names of a ``morph.lazy.attach``
table. Each edge has the strongest kind among its imports:

* ``module``: at a module's top level (inside ``try``/``if`` too): runs when the importer is imported;
* ``deferred``: only inside a function, or a lazy re-export (``attach``): runs on first use;
* ``type``: only under ``if TYPE_CHECKING:``: never runs.

The picture is pure Python SVG, laid out in fixed layers (:data:`LAYERS`, entry points on top,
the foundation at the bottom; a node no layer names goes one layer above the highest one it
imports), ordered within a layer by the barycentre of its neighbours, so the same source always
gives the same bytes. An edge that climbs to a higher layer is drawn red: a layering to look at.
No graph-drawing package is installed here (Graphviz, pydot, networkx's drawing needs
matplotlib's layouts), and the layered drawing is a few dozen lines, hence by hand.
"""

from __future__ import annotations

import argparse
import ast
import sys
from dataclasses import dataclass
from html import escape
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SVG_NAME, GRAPH_NAME = "architecture.svg", "architecture-graph.txt"
COMMAND = "python tools/architecture_diagram.py"

#: package import name -> its source folder (the core first; the plugins as tests/test_import_boundaries.py has them)
PACKAGES = {
    "morph": "core/morph",
    "morph_cli": "cli/morph_cli",
    "morph_body": "plugins/morph-body/morph_body",
    "morph_ictface": "plugins/morph-ictface/morph_ictface",
    "morph_renderers": "plugins/morph-renderers/morph_renderers",
    "morph_diffusion": "plugins/morph-diffusion/morph_diffusion",
    "morph_metrics": "plugins/morph-metrics/morph_metrics",
    "morph_example_prior": "examples/morph-example-prior/morph_example_prior",
}

#: (title, nodes) from the top of the picture down; a node is a package or ``morph.<name>``
LAYERS = (
    ("entry point", ("morph_cli",)),
    ("plugins", ("morph_body", "morph_ictface", "morph_renderers", "morph_diffusion", "morph_metrics",
                 "morph_example_prior")),
    ("public API,\ntools", ("morph", "morph.view", "morph.bench", "morph.doctor", "morph.testing")),
    ("workflows", ("morph.run", "morph.batch", "morph.scoring", "morph.animation")),
    ("building blocks", ("morph.render", "morph.prior", "morph.sds", "morph.export")),
    ("kernels, config,\nplugin contract", ("morph.kernels", "morph.config", "morph.registry",
                                   "morph.hooks", "morph.protocols", "morph.plugin_api")),
    ("file formats", ("morph.io",)),
    ("foundation", ("morph.errors", "morph.types", "morph.frames", "morph.arrays", "morph.atomic",
                    "morph.owned_folder", "morph.paths", "morph.threads", "morph.devices", "morph.digest",
                    "morph.lazy", "morph.allocator", "morph.prompt_table", "morph.rigs")),
)

#: the arrows allowed to climb to a higher layer (importer, imported) -> why it stays; docs/architecture.md
#: names each, and tests/tools/test_architecture_diagram.py fails on any other (at most two; none today)
UPWARD: dict[tuple[str, str], str] = {}

KINDS = ("module", "deferred", "type")  # strongest first


# ---------------------------------------------------------------- reading the source


@dataclass(frozen=True)
class Source:
    """One ``.py`` file: its dotted module name, whether it is a package ``__init__``, its path."""

    module: str
    is_package: bool
    path: Path


def sources(root: Path = ROOT) -> list[Source]:
    """Every module of every package in :data:`PACKAGES` that exists under ``root``, sorted."""
    found = []
    for package, folder in PACKAGES.items():
        base = root / folder
        for path in sorted(base.rglob("*.py")):
            parts = list(path.relative_to(base).with_suffix("").parts)
            is_package = parts[-1] == "__init__"
            if is_package:
                parts.pop()
            found.append(Source(".".join([package, *parts]), is_package, path))
    return found


def node_of(module: str, known: set[str]) -> str | None:
    """The node a dotted module belongs to: ``morph.render.views`` -> ``morph.render``; None outside morph."""
    parts = module.split(".")
    if parts[0] not in PACKAGES:
        return None
    if parts[0] != "morph" or len(parts) == 1:
        return parts[0]
    node = f"morph.{parts[1]}"
    return node if node in known else "morph"


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or \
        (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _resolve(source: Source, level: int, module: str | None) -> str:
    """The absolute name of a relative import ``from <level dots><module> import ...``."""
    package = source.module.split(".") if source.is_package else source.module.split(".")[:-1]
    base = package[:len(package) - level + 1]
    return ".".join(base + ([module] if module else []))


def imports(source: Source, modules: set[str]) -> list[tuple[str, str]]:
    """(absolute module name, kind) for every import in one file (``modules``: every module there is)."""
    tree = ast.parse(source.path.read_text(encoding="utf-8"), filename=str(source.path))
    found: list[tuple[str, str]] = []

    def imported(node: ast.ImportFrom) -> list[str]:
        target = _resolve(source, node.level, node.module) if node.level else (node.module or "")
        # ``from pkg import sub`` imports the submodule ``pkg.sub`` where there is one
        return [f"{target}.{alias.name}" if f"{target}.{alias.name}" in modules else target for alias in node.names]

    def visit(node: ast.AST, kind: str) -> None:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)) and kind == "module":
            kind = "deferred"
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for child in node.body:
                visit(child, "type")
            for child in node.orelse:
                visit(child, kind)
            return
        if isinstance(node, ast.Import):
            found.extend((alias.name, kind) for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            found.extend((name, kind) for name in imported(node))
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant) \
                and isinstance(node.args[0].value, str):
            name = node.func.attr if isinstance(node.func, ast.Attribute) else getattr(node.func, "id", "")
            if name in ("import_module", "__import__"):
                found.append((node.args[0].value, kind))
        for child in ast.iter_child_nodes(node):
            visit(child, kind)

    visit(tree, "module")
    if any(isinstance(node, ast.Call) and getattr(node.func, "id", "") == "attach" for node in ast.walk(tree)):
        # a lazy re-export table names the modules it imports on first use
        found.extend((node.value, "deferred") for node in ast.walk(tree)
                     if isinstance(node, ast.Constant) and node.value in modules)
    return found


def import_graph(root: Path = ROOT) -> tuple[list[str], dict[tuple[str, str], str]]:
    """(nodes, {(importer, imported): kind}) of the packages under ``root``; self-edges dropped."""
    files = sources(root)
    modules = {source.module for source in files}
    nodes = set(PACKAGES) & {source.module.split(".")[0] for source in files}
    nodes |= {f"morph.{source.module.split('.')[1]}" for source in files
              if source.module.startswith("morph.") and (source.is_package or source.module.count(".") == 1)}
    edges: dict[tuple[str, str], str] = {}
    for source in files:
        importer = node_of(source.module, nodes)
        for module, kind in imports(source, modules):
            imported = node_of(module, nodes)
            # Python imports ``morph`` before any of its modules, so ``from .. import __version__`` adds nothing
            if imported is None or imported == importer or (imported == "morph" and importer.startswith("morph.")):
                continue
            key = (importer, imported)
            if key not in edges or KINDS.index(kind) < KINDS.index(edges[key]):
                edges[key] = kind
    return sorted(nodes), dict(sorted(edges.items()))


# ---------------------------------------------------------------- layout


def layers(nodes: list[str], edges: dict[tuple[str, str], str]) -> list[list[str]]:
    """The nodes per layer (top first): :data:`LAYERS`' placement, then the others above what they import."""
    placed = {node: index for index, (_, members) in enumerate(LAYERS) for node in members if node in nodes}
    rest = [node for node in nodes if node not in placed]
    for _ in range(len(rest) + 1):  # unplaced nodes may import each other: settle in a few rounds
        for node in rest:
            below = [placed[b] for (a, b) in edges if a == node and b in placed]
            placed[node] = max(1, min(below, default=len(LAYERS)) - 1)
    rows: list[list[str]] = [[] for _ in LAYERS]
    for _, members in LAYERS:
        for node in members:
            if node in nodes:
                rows[placed[node]].append(node)
    for node in rest:
        rows[placed[node]].append(node)
    return rows


def upward(nodes: list[str], edges: dict[tuple[str, str], str]) -> list[tuple[str, str, str]]:
    """(importer, imported, kind) of every edge that climbs to a higher layer: the picture's red arrows."""
    at = {node: index for index, row in enumerate(layers(nodes, edges)) for node in row}
    return [(a, b, kind) for (a, b), kind in edges.items() if at[b] < at[a]]


def ordered(rows: list[list[str]], edges: dict[tuple[str, str], str], sweeps: int = 8) -> list[list[str]]:
    """Each layer reordered by the mean position of its neighbours (barycentre sweeps, down then up)."""
    rows = [list(row) for row in rows]
    neighbours: dict[str, list[str]] = {}
    for a, b in edges:
        neighbours.setdefault(a, []).append(b)
        neighbours.setdefault(b, []).append(a)

    def position() -> dict[str, float]:
        return {node: (i + 0.5) / len(row) for row in rows for i, node in enumerate(row)}

    for sweep in range(sweeps):
        sequence = range(1, len(rows)) if sweep % 2 == 0 else range(len(rows) - 2, -1, -1)
        for index in sequence:
            at = position()
            def key(node: str) -> tuple[float, str]:
                near = [at[n] for n in neighbours.get(node, []) if n not in rows[index]]
                return (sum(near) / len(near) if near else at[node], node)
            rows[index].sort(key=key)
    return rows


# ---------------------------------------------------------------- drawing

FONT, CHAR_WIDTH, NODE_HEIGHT, ROW_GAP = 14, 8.45, 28, 92   # monospace 14 px: 0.6 em per character
LEFT, TOP, RIGHT, WIDTH = 170, 124, 20, 1600
LEGEND = ("an arrow A → B: a module of A imports a module of B (hover a line for its name)",
          "solid: at import time · dashed: deferred (inside a function, or a lazy re-export) · dotted: type checking only",
          "red: an import that climbs to a higher layer · grey: into the foundation row, which every layer uses")
PALETTE = ("#1b6ca8", "#2a9d8f", "#8e44ad", "#d35400", "#16a085", "#7f8c8d", "#34495e")
FILLS = ("#dbe9f6", "#d7f0ec", "#eadcf2", "#fbe3d1", "#d5f2eb", "#e9ecec", "#dfe4ea")
DASH = {"module": "", "deferred": ' stroke-dasharray="6 4"', "type": ' stroke-dasharray="1.5 3"'}


def label(node: str, subpackages: set[str]) -> str:
    """What a box shows: ``render/`` for a subpackage, ``errors`` for a module, the package name otherwise."""
    return node.removeprefix("morph.") + ("/" if node in subpackages else "")


def subpackages(nodes: list[str], root: Path = ROOT) -> set[str]:
    """The nodes that are subpackages of ``morph`` (folders), not modules."""
    return {node for node in nodes if node.startswith("morph.")
            and (root / PACKAGES["morph"] / node.removeprefix("morph.")).is_dir()}


Box = tuple[float, float, float, int]  # x, y (top left), width, layer


def _boxes(rows: list[list[str]], folders: set[str]) -> dict[str, Box]:
    """Each node's box: the boxes of a row spread evenly over the width right of the layer titles."""
    boxes: dict[str, Box] = {}
    usable = WIDTH - LEFT - RIGHT
    for index, row in enumerate(rows):
        widths = [len(label(node, folders)) * CHAR_WIDTH + 22 for node in row]
        gap = (usable - sum(widths)) / (len(row) + 1) if row else 0
        x, y = LEFT + gap, TOP + index * (NODE_HEIGHT + ROW_GAP)
        for node, width in zip(row, widths):
            boxes[node] = (x, y, width, index)
            x += width + gap
    return boxes


def _ports(boxes: dict[str, Box], edges: dict[tuple[str, str], str]) -> dict[tuple[str, str, str], float]:
    """x of each edge's ends: a box's outgoing edges leave its bottom (incoming enter its top)
    side by side, ordered by the far end's x, so that lines fan out instead of meeting in a point."""
    ports: dict[tuple[str, str, str], float] = {}
    for node, (x, _, width, _) in boxes.items():
        for side, ends in (("out", [b for (a, b) in edges if a == node]), ("in", [a for (a, b) in edges if b == node])):
            ends.sort(key=lambda other: (boxes[other][0] + boxes[other][2] / 2, other))
            for i, other in enumerate(ends):
                ports[(side, node, other)] = x + width * (i + 1) / (len(ends) + 1)
    return ports


def _frame(height: float) -> list[str]:
    """The SVG's opening, the title, the legend and one band per layer with its name."""
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{WIDTH}" height="{height:.0f}" '
           f'viewBox="0 0 {WIDTH} {height:.0f}" font-family="DejaVu Sans Mono, Menlo, Consolas, monospace" '
           f'font-size="{FONT}">',
           "<title>morph: imports between subpackages (generated by tools/architecture_diagram.py)</title>",
           f'<rect width="{WIDTH}" height="{height:.0f}" fill="#ffffff"/>',
           '<text x="20" y="30" font-size="18" font-weight="bold" fill="#222">morph: who imports whom '
           '(subpackages/, top-level modules, the CLI, the plugins)</text>']
    for line, text in enumerate(LEGEND):
        out.append(f'<text x="20" y="{54 + 18 * line}" font-size="13" fill="#444">{escape(text)}</text>')
    for index, (title, _) in enumerate(LAYERS):
        y = TOP + index * (NODE_HEIGHT + ROW_GAP)
        out.append(f'<rect x="8" y="{y - 14:.0f}" width="{WIDTH - 16}" height="{NODE_HEIGHT + 28}" rx="8" '
                   f'fill="{FILLS[index % len(FILLS)]}" fill-opacity="0.35"/>')
        lines = title.split("\n")
        for line, text in enumerate(lines):
            baseline = y + NODE_HEIGHT / 2 + 5 + 16 * (line - (len(lines) - 1) / 2)
            out.append(f'<text x="20" y="{baseline:.0f}" font-size="13" font-weight="bold" '
                       f'fill="{PALETTE[index % len(PALETTE)]}">{escape(text)}</text>')
    return out


def _edge(a: str, b: str, kind: str, boxes: dict[str, Box], ports: dict[tuple[str, str, str], float]) -> list[str]:
    """One edge: a curve from A's box to B's (down, along the row, or up in red) and its arrow head."""
    _, ay, _, al = boxes[a]
    _, by, _, bl = boxes[b]
    x1, x2 = ports[("out", a, b)], ports[("in", b, a)]
    color, faint = PALETTE[al % len(PALETTE)], bl == len(LAYERS) - 1
    if faint:  # everything imports the foundation: its edges stay in the background
        color = "#9aa3ab"
    if bl > al:  # downwards: bottom of a to top of b
        y1, y2 = ay + NODE_HEIGHT, by
        bend = (y2 - y1) * 0.5
        path = f"M{x1:.1f},{y1:.1f} C{x1:.1f},{y1 + bend:.1f} {x2:.1f},{y2 - bend:.1f} {x2:.1f},{y2 - 4:.1f}"
    elif bl == al:  # within a layer: an arc under the row
        y1 = y2 = ay + NODE_HEIGHT
        path = f"M{x1:.1f},{y1:.1f} C{x1:.1f},{y1 + 40:.1f} {x2:.1f},{y2 + 40:.1f} {x2:.1f},{y2 + 4:.1f}"
    else:  # upwards, against the layering
        color, y1, y2 = "#d62728", ay, by + NODE_HEIGHT
        bend = (y1 - y2) * 0.5
        path = f"M{x1:.1f},{y1:.1f} C{x1:.1f},{y1 - bend:.1f} {x2:.1f},{y2 + bend:.1f} {x2:.1f},{y2 + 4:.1f}"
    opacity = ' stroke-opacity="0.3"' if faint else ""
    tip = y2 - 4 if bl > al else y2 + 4
    direction = 1 if bl > al else -1
    return [f'<path d="{path}" stroke="{color}"{opacity}{DASH[kind]}><title>{escape(a)} → {escape(b)} '
            f'({kind})</title></path>',
            f'<path d="M{x2 - 3.5:.1f},{tip - 5 * direction:.1f} L{x2:.1f},{tip + 3 * direction:.1f} '
            f'L{x2 + 3.5:.1f},{tip - 5 * direction:.1f}" stroke="{color}"{opacity} stroke-width="1.6"/>']


def svg(nodes: list[str], edges: dict[tuple[str, str], str], root: Path = ROOT) -> str:
    """The diagram as SVG text (deterministic: same graph, same bytes): bands, edges, then boxes on top."""
    folders = subpackages(nodes, root)
    rows = ordered(layers(nodes, edges), edges)
    boxes = _boxes(rows, folders)
    ports = _ports(boxes, edges)
    out = _frame(TOP + len(rows) * (NODE_HEIGHT + ROW_GAP) - ROW_GAP + 40)
    out.append('<g fill="none" stroke-width="1.3" stroke-opacity="0.55">')
    for (a, b), kind in edges.items():
        out += _edge(a, b, kind, boxes, ports)
    out.append("</g>")
    for node, (x, y, width, layer) in boxes.items():
        color = PALETTE[layer % len(PALETTE)]
        out.append(f'<g><title>{escape(node)}</title><rect x="{x:.1f}" y="{y:.1f}" width="{width:.1f}" '
                   f'height="{NODE_HEIGHT}" rx="5" fill="{FILLS[layer % len(FILLS)]}" stroke="{color}" '
                   f'stroke-width="1.5"/><text x="{x + width / 2:.1f}" y="{y + NODE_HEIGHT / 2 + 5:.1f}" '
                   f'text-anchor="middle" fill="#111">{escape(label(node, folders))}</text></g>')
    out.append("</svg>")
    return "\n".join(out) + "\n"


def edge_list(nodes: list[str], edges: dict[tuple[str, str], str]) -> str:
    """The graph as text, one edge a line, so that a diff of ``docs/`` shows what changed."""
    rows = layers(nodes, edges)
    lines = [f"# morph's import graph by subpackage; generated from the source by `{COMMAND}`: do not edit.",
             "# A -> B: a module of A imports one of B. module: at import time; deferred: inside a function or a",
             "# lazy re-export (morph.lazy.attach); type: only under `if TYPE_CHECKING:`.", ""]
    for (title, _), row in zip(LAYERS, rows):
        lines.append(f"layer {title.replace(chr(10), ' ')}: {' '.join(row)}")
    lines.append("")
    lines += [f"{a} -> {b} [{kind}]" for (a, b), kind in edges.items()]
    return "\n".join(lines) + "\n"


def render(root: Path = ROOT) -> dict[str, str]:
    """{file name: text} of both generated files."""
    nodes, edges = import_graph(root)
    return {SVG_NAME: svg(nodes, edges, root), GRAPH_NAME: edge_list(nodes, edges)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs", help="folder to write into (default: docs/)")
    parser.add_argument("--check", action="store_true", help="only compare; exit 1 when a file differs")
    args = parser.parse_args(argv)
    stale = []
    for name, text in render().items():
        path = args.out / name
        if args.check:
            if not path.is_file() or path.read_text(encoding="utf-8") != text:
                stale.append(str(path))
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(f".{name}.tmp")
            tmp.write_text(text, encoding="utf-8")
            tmp.replace(path)  # atomic: a reader never sees half a diagram
            print(f"wrote {path}")
    if stale:
        print(f"out of date: {', '.join(stale)}; run `{COMMAND}` to update", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
