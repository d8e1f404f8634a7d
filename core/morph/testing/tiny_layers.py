"""Two hand-written layers for the tiny house prior (:mod:`morph.testing.tiny_prior`), in MakeHuman's formats.

``write_tiny_layers(folder)`` writes, per layer, a ``.mhclo`` binding (``basemesh tiny``, the real
format: scales, ``verts 0`` lines of ``i j k wi wj wk dx dy dz`` and single indices,
``delete_verts`` ranges), its ``.obj`` (quads and triangles, UVs) and a ``.mhmat``:

* ``cap`` (a hat, tag ``Hats``): a pyramid of 5 vertices over the roof (its ring 2 cm above the eaves), 4 triangles
  and a quad brim; it hides the roof (``delete_verts 4 - 8``: by MPFB2's rule the apex's polygons are all
  hidden, so the 4 roof triangles go, and the walls, which also use 4–7, stay);
* ``apron`` (a suit, tag ``Casual``): one quad 1 cm in front of the front wall, one vertex
  bound to a wall top, the apex and a floor corner at once (its weights blend ten joints, more
  than the rig's nine slots).

and one proxy mesh (kind ``proxymeshes``, a level of detail, :mod:`morph.layers.lod`), offered when asked for
(``tiny_catalogue(folder, proxies=True)``):

* ``house5`` (a ``.proxy``): a coarser house, a pyramid of 5 vertices — the floor's corners bound to
  the floor's (single indices) and an apex bound to the roof between two eaves and the apex
  (``4 6 8 0.25 0.25 0.5``: 5 cm below the house's apex) — with a quad floor and 4 triangles, each its own UV island in [0, 1].

On the tiny prior's mean shape each fitted layer is its ``.obj`` (the scales are 1 there).

Both are in morph's world frame (:data:`morph.layers.WORLD_FRAME`): z-up metres. ``tiny_catalogue``
offers them as the asset catalogue of prior ``tiny``; ``registered_tiny_layers`` registers it
through the ``morph_asset_catalogues`` hook inside a block.
"""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Iterator

from ..hooks import get_plugin_manager, hookimpl

__all__ = ["write_tiny_layers", "write_tiny_proxies", "tiny_catalogue", "registered_tiny_layers", "TINY_LAYERS",
           "TINY_PROXIES"]

TINY_LAYERS = ("apron", "cap")

_HEADER = "# author morph tests\n# license CC0\nbasemesh tiny\n"

_CAP = {
    "mhclo": _HEADER + """name cap
uuid 00000000-0000-0000-0000-00000000ca90
tag Hats
obj_file cap.obj
material cap.mhmat
z_depth 60
x_scale 0 1 0.2
y_scale 0 3 0.2
z_scale 0 4 0.2
verts 0
4 5 8 0.8 0.1 0.1 -0.01 -0.01 0.01
5 6 8 0.8 0.1 0.1 0.01 -0.01 0.01
6 7 8 0.8 0.1 0.1 0.01 0.01 0.01
7 4 8 0.8 0.1 0.1 -0.01 0.01 0.01
8
delete_verts
4 - 8
""",
    "obj": """# cap
v -0.08 -0.1 0.22
v 0.1 -0.08 0.22
v 0.08 0.1 0.22
v -0.1 0.08 0.22
v 0 0 0.3
vt 0.1 0.1
vt 0.9 0.1
vt 0.9 0.9
vt 0.1 0.9
vt 0.5 0.5
f 1/1 2/2 5/5
f 2/2 3/3 5/5
f 3/3 4/4 5/5
f 4/4 1/1 5/5
f 1/1 4/4 3/3 2/2
""",
    "mhmat": "name cap\nshininess 0.2\n",
}

_APRON = {
    "mhclo": _HEADER + """name apron
tag Casual
obj_file apron.obj
material apron.mhmat
x_scale 0 1 0.2
y_scale 0 3 0.2
z_scale 0 4 0.2
verts 0
0 1 4 1 0 0 0 -0.01 0
1 0 5 1 0 0 0 -0.01 0
5 1 6 1 0 0 0 -0.01 0
4 8 0 0.8 0.1 0.1 -0.01 -0.02 0.01
""",
    "obj": """# apron
v -0.1 -0.11 0
v 0.1 -0.11 0
v 0.1 -0.11 0.2
v -0.1 -0.11 0.2
vt 0.0 0.0
vt 1.0 0.0
vt 1.0 1.0
vt 0.0 1.0
f 1/1 2/2 3/3 4/4
""",
    "mhmat": "name apron\nshininess 0.5\n",
}


TINY_PROXIES = ("house5",)

_HOUSE5 = {
    "proxy": _HEADER + """name house5
uuid 00000000-0000-0000-0000-0000000005e5
tag Proxy
obj_file house5.obj
x_scale 0 1 0.2
y_scale 0 3 0.2
z_scale 0 4 0.2
verts 0
0
1
2
3
4 6 8 0.25 0.25 0.5 0 0 0
""",
    "obj": """# house5: the tiny house as a pyramid
v -0.1 -0.1 0
v 0.1 -0.1 0
v 0.1 0.1 0
v -0.1 0.1 0
v 0 0 0.25
vt 0.03 0.05
vt 0.30 0.05
vt 0.30 0.45
vt 0.03 0.45
vt 0.36 0.05
vt 0.63 0.05
vt 0.495 0.45
vt 0.69 0.05
vt 0.96 0.05
vt 0.825 0.45
vt 0.03 0.55
vt 0.30 0.55
vt 0.165 0.95
vt 0.36 0.55
vt 0.63 0.55
vt 0.495 0.95
f 1/1 4/4 3/3 2/2
f 1/5 2/6 5/7
f 2/8 3/9 5/10
f 3/11 4/12 5/13
f 4/14 1/15 5/16
""",
}


def write_tiny_proxies(folder: str | Path) -> dict[str, Path]:
    """Write the proxy (module doc) into ``folder``/NAME/; returns name -> its ``.proxy``."""
    folder = Path(folder)
    (folder / "house5").mkdir(parents=True, exist_ok=True)
    for suffix, text in _HOUSE5.items():
        (folder / "house5" / f"house5.{suffix}").write_text(text, encoding="utf-8")
    return {"house5": folder / "house5" / "house5.proxy"}


def write_tiny_layers(folder: str | Path) -> dict[str, Path]:
    """Write both layers (module doc) into ``folder``/NAME/; returns name -> its ``.mhclo``."""
    folder = Path(folder)
    written = {}
    for name, files in (("apron", _APRON), ("cap", _CAP)):
        (folder / name).mkdir(parents=True, exist_ok=True)
        for suffix, text in files.items():
            (folder / name / f"{name}.{suffix}").write_text(text, encoding="utf-8")
        written[name] = folder / name / f"{name}.mhclo"
    return written


def tiny_catalogue(folder: str | Path, proxies: bool = False):
    """The catalogue ``tinylayers`` for prior ``tiny``: both layers (and with ``proxies`` the proxy mesh
    ``house5``), written into ``folder`` if absent."""
    from ..layers import WORLD_FRAME, Asset, AssetCatalogue, read_binding

    folder = Path(folder)
    paths = write_tiny_layers(folder) if not (folder / "cap" / "cap.mhclo").is_file() else {
        name: folder / name / f"{name}.mhclo" for name in TINY_LAYERS}
    proxy_paths = write_tiny_proxies(folder) if proxies else {}

    def assets() -> list:
        found = []
        for name in TINY_LAYERS:
            binding = read_binding(paths[name])
            found.append(Asset(kind="clothes", name=name, licence="CC0-1.0", vertices=binding.num_vertices,
                               tags=binding.tags, hidden_vertices=int(binding.delete_vertices.size),
                               helper_vertices=0, binding=paths[name]))
        for name, path in proxy_paths.items():
            binding = read_binding(path)
            found.append(Asset(kind="proxymeshes", name=name, licence="CC0-1.0", vertices=binding.num_vertices,
                               tags=binding.tags, hidden_vertices=0, helper_vertices=0, binding=path))
        return found

    return AssetCatalogue(name="tinylayers", plugin="tiny", description="two layers for the tiny test prior",
                          source="morph.testing.tiny_layers", licence="CC0-1.0", env_var="",
                          locate=lambda: folder, status=lambda: f"present in {folder}", assets=assets,
                          fetch=lambda dest, url: folder, frame=WORLD_FRAME)


class _CatalogueHook:
    def __init__(self, catalogue) -> None:
        self.catalogue = catalogue

    @hookimpl
    def morph_asset_catalogues(self) -> list:
        return [self.catalogue]


@contextlib.contextmanager
def registered_tiny_layers(folder: str | Path, proxies: bool = False) -> Iterator[object]:
    """Register :func:`tiny_catalogue` (hook ``morph_asset_catalogues``) inside the block; yields the catalogue."""
    catalogue = tiny_catalogue(folder, proxies)
    hook = _CatalogueHook(catalogue)
    manager = get_plugin_manager()
    manager.register(hook)
    try:
        yield catalogue
    finally:
        manager.unregister(hook)
