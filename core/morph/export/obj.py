"""Wavefront OBJ + MTL export of a prior's source polygons (quads stay quads) with UDIM UVs.

The OBJ keeps the prior's polygons in the prior's order, its UVs (with UDIM u/v offsets) and its
per-corner UV indices untouched, so the face list and ``vt`` of the file equal the prior's. One
material per UDIM tile (``udim_<tile>``) whose ``map_Kd`` is that tile's texture (and, with
``pbr_maps``, ``map_Pr``/``map_Pm``: roughness and metalness, the PBR extension statements that
Blender's OBJ importer links to its Principled BSDF — one grey image each, since Blender 3.4
reads neither ``-imfchan`` nor an occlusion map); ``usemtl`` is
switched wherever the tile changes rather than regrouping faces, which would reorder them.

Axes: OBJ has no declared up axis, and Blender, Maya, Houdini and game-engine importers read it
as y-up. The file is therefore written y-up by default — obj (x, y, z) = morph world (x, z, −y),
the same rotation as the GLB — which a y-up importer (e.g. Blender's default "Up: Y,
Forward: −Z") brings back to morph's z-up frame, front −y. ``up_axis="z"`` writes morph's world
frame as is. Units: metres.

Files are read back with morph's one OBJ reader, :func:`morph.obj.read_obj` (also
``morph.export.read_obj``): polygons and per-corner UV indices as written, materials, and
:meth:`~morph.obj.ObjMesh.world_vertices` to undo the y-up rotation.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..atomic import write_text
from ..errors import ExportError, InvalidMeshError
from ..types import MeshTopology
from .images import texture_filename
from ..arrays import as_numpy
from ..frames import MORPH_TO_Y_UP
from .udim import polygon_tiles

__all__ = ["write_obj", "material_name"]


def material_name(tile: int) -> str:
    return f"udim_{int(tile)}"


def _check_up_axis(up_axis: str) -> None:
    if up_axis not in ("y", "z"):
        raise ExportError(f"up_axis must be 'y' (OBJ convention) or 'z' (morph world), got {up_axis!r}")


def _mtl_text(tiles: list[int], material_for_tile: Mapping[int, str],
              pbr_maps: Mapping[int, Mapping[str, str]] | None) -> str:
    lines = ["# morph: one material per UDIM tile; the albedo is baked, so no lighting terms"]
    if pbr_maps:
        lines.append("# map_Pr / map_Pm: roughness and metalness (PBR extension; Blender's OBJ importer reads them); "
                     "the occlusion has no MTL statement, it is the R channel of the GLB's and USD's ORM texture")
    for tile in tiles:
        lines += ["", f"newmtl {material_name(tile)}", "Ka 0 0 0", "Kd 1 1 1", "Ks 0 0 0", "Ns 10",
                  "d 1", "illum 1", f"map_Kd {material_for_tile[tile]}"]
        lines += [f"{statement} {path}" for statement, path in (pbr_maps or {}).get(tile, {}).items()]
    return "\n".join(lines) + "\n"


def write_obj(path: str | Path, verts_world: Any, topology: MeshTopology,
              material_for_tile: Mapping[int, str] | None = None, up_axis: str = "y",
              pbr_maps: Mapping[int, Mapping[str, str]] | None = None) -> tuple[Path, Path]:
    """Write ``path`` (OBJ) and its MTL beside it (same stem, ``.mtl``), each atomically.

    Args:
        verts_world: [N, 3] float, world frame (z-up, metres, front −y), one shape of the prior.
        topology: the prior's topology (polygons, UVs, per-corner UV indices).
        material_for_tile: tile -> texture path relative to the OBJ's folder; default
            ``textures/albedo.<tile>.png`` for every tile the polygons use.
        up_axis: "y" (default, see the module docstring) or "z".
        pbr_maps: tile -> {MTL statement: texture path}, e.g. ``{"map_Pr": "textures/roughness.1001.png",
            "map_Pm": "textures/metalness.1001.png"}`` (single-channel, linear), added to the tile's material.

    Returns: (obj path, mtl path).
    """
    _check_up_axis(up_axis)
    verts = as_numpy(verts_world, np.float64)
    if verts.shape != (topology.num_vertices, 3):
        raise InvalidMeshError(f"verts_world has shape {tuple(verts.shape)}; the topology needs "
                               f"[{topology.num_vertices}, 3]")
    if not np.isfinite(verts).all():
        raise InvalidMeshError("verts_world has non-finite values (NaN or inf); nothing was written")
    tiles_per_polygon = polygon_tiles(topology)
    tiles = sorted(set(int(t) for t in tiles_per_polygon))
    if material_for_tile is None:
        material_for_tile = {tile: f"textures/{texture_filename(tile)}" for tile in tiles}
    missing = [tile for tile in tiles if tile not in material_for_tile]
    if missing:
        raise ExportError(f"material_for_tile has no texture for UDIM tiles {missing}; "
                         f"give one path per tile in {tiles}")
    if up_axis == "y":
        verts = verts @ MORPH_TO_Y_UP.T
    path = Path(path)
    mtl_path = path.with_suffix(".mtl")
    sizes = as_numpy(topology.polygon_sizes, np.int64)
    corner_v = as_numpy(topology.polygon_vertices, np.int64) + 1
    corner_uv = as_numpy(topology.polygon_uvs, np.int64) + 1
    uvs = as_numpy(topology.uvs, np.float64)
    lines = [f"# morph mesh: {len(verts)} vertices, {len(sizes)} polygons "
             f"({int((sizes == 4).sum())} quads), UDIM tiles {', '.join(map(str, tiles))}",
             f"# units: metres; up axis: {up_axis}"
             + (" (obj x, y, z = morph world x, z, -y; front faces +z)" if up_axis == "y" else " (morph world)"),
             f"mtllib {mtl_path.name}", "o morph"]
    # %.9g round-trips float32 exactly, so vt (and float32 vertices) read back bit-identical.
    lines += [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in verts]
    lines += [f"vt {u:.9g} {v:.9g}" for u, v in uvs]
    lines.append("s 1")
    offsets = np.concatenate([[0], np.cumsum(sizes)])
    current = None
    for index, tile in enumerate(tiles_per_polygon):
        if tile != current:
            lines.append(f"usemtl {material_name(tile)}")
            current = tile
        start, end = offsets[index], offsets[index + 1]
        lines.append("f " + " ".join(f"{v}/{t}" for v, t in zip(corner_v[start:end], corner_uv[start:end])))
    write_text(mtl_path, _mtl_text(tiles, material_for_tile, pbr_maps))
    write_text(path, "\n".join(lines) + "\n")
    return path, mtl_path
