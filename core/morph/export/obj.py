"""Wavefront OBJ + MTL export of a prior's source polygons (quads stay quads) with UDIM UVs.

The OBJ keeps the prior's polygons in the prior's order, its UVs (with UDIM u/v offsets) and its
per-corner UV indices untouched, so the face list and ``vt`` of the file equal the prior's. One
material per UDIM tile (``udim_<tile>``) whose ``map_Kd`` is that tile's texture (and, with
``pbr_maps``, ``map_Pr``/``map_Pm``: roughness and metalness, the PBR extension statements that
Blender's OBJ importer links to its Principled BSDF — one grey image each, since Blender 3.4
reads neither ``-imfchan`` nor an occlusion map); ``usemtl`` is
switched wherever the tile changes rather than regrouping faces, which would reorder them.

Parts: a topology whose ``tile_names`` names parts (:mod:`.parts`: a dressed body) is written as
one ``o <part>`` / ``g <part>`` per part with ``usemtl <part>`` (``<part>_<tile>`` for a part
spanning several tiles) and one MTL entry per material; its polygons are then grouped part by
part (each part's in the prior's order; parts by their lowest tile), the ``v`` and ``vt`` lists
stay the prior's, so the vertex indices are the topology's. Whitespace in a part's name becomes
``_`` (OBJ and MTL names end at the first space). Without ``tile_names`` the file is
one object ``morph``, as before.

Axes: OBJ has no declared up axis, and Blender, Maya, Houdini and game-engine importers read it
as y-up. The file is therefore written y-up by default — obj (x, y, z) = morph world (x, z, −y),
the same rotation as the GLB — which a y-up importer (e.g. Blender's default "Up: Y,
Forward: −Z") brings back to morph's z-up frame, front −y. ``up_axis="z"`` writes morph's world
frame as is. Units: metres.

The OBJ and MTL syntax, reading and writing, is :mod:`morph.io.obj`'s: this module decides what a
run's ``mesh.obj`` holds (which polygons, axes, one material per tile and its maps) and hands it to
:func:`~morph.io.obj.write_obj_mesh` and :func:`~morph.io.obj.write_mtl`. Files are read back with
:func:`morph.io.obj.read_obj` (also ``morph.read_obj``): polygons and per-corner UV indices as
written, materials, and :meth:`~morph.io.obj.ObjMesh.world_vertices` to undo the y-up rotation.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..arrays import as_numpy
from ..errors import ExportError, InvalidMeshError
from ..frames import MORPH_TO_Y_UP
from ..io.obj import ObjMesh, write_mtl, write_obj_mesh
from ..types import MeshTopology
from .images import texture_filename
from .parts import mesh_parts, part_material_names
from .udim import polygon_tiles

__all__ = ["write_obj", "material_name"]


def material_name(tile: int) -> str:
    return f"udim_{int(tile)}"


def _check_up_axis(up_axis: str) -> None:
    if up_axis not in ("y", "z"):
        raise ExportError(f"up_axis must be 'y' (OBJ convention) or 'z' (morph world), got {up_axis!r}")


def _mtl_comments(pbr_maps: Mapping[int, Mapping[str, str]] | None, parts: bool = False) -> list[str]:
    comments = [("morph: one material per mesh part (per UDIM tile of a part that spans several)" if parts else
                 "morph: one material per UDIM tile") + "; the albedo is baked, so no lighting terms"]
    if pbr_maps:
        comments.append("map_Pr / map_Pm: roughness and metalness (PBR extension; Blender's OBJ importer reads them); "
                        "the occlusion has no MTL statement, it is the R channel of the GLB's and USD's ORM texture")
    return comments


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
    parts = mesh_parts(topology)
    mesh = ObjMesh(vertices=verts, polygon_sizes=sizes, polygon_vertices=as_numpy(topology.polygon_vertices, np.int64),
                   uvs=as_numpy(topology.uvs, np.float64), polygon_uvs=as_numpy(topology.polygon_uvs, np.int64),
                   polygon_materials=[material_name(tile) for tile in tiles_per_polygon])
    names = {tile: material_name(tile) for tile in tiles}
    if parts:
        mesh, names = _by_part(mesh, parts, tiles_per_polygon)
    comments = [f"morph mesh: {len(verts)} vertices, {len(sizes)} polygons "
                f"({int((sizes == 4).sum())} quads), UDIM tiles {', '.join(map(str, tiles))}",
                f"units: metres; up axis: {up_axis}"
                + (" (obj x, y, z = morph world x, z, -y; front faces +z)" if up_axis == "y" else " (morph world)")]
    if parts:
        comments.append(f"parts: {', '.join(part.name for part in parts)} (one object, group and material each)")
    materials = {names[tile]: {"map_Kd": material_for_tile[tile], **(pbr_maps or {}).get(tile, {})}
                 for tile in tiles}
    write_mtl(mtl_path, materials, _mtl_comments(pbr_maps, bool(parts)))
    write_obj_mesh(path, mesh, comments, mtllib=mtl_path.name, object_name=None if parts else "morph")
    return path, mtl_path


def _obj_name(name: str) -> str:
    """``name`` without whitespace: ``o``, ``g``, ``usemtl`` and ``newmtl`` end their name at the first space."""
    return re.sub(r"\s+", "_", name.strip())


def _by_part(mesh: ObjMesh, parts: list, tiles_per_polygon: np.ndarray) -> tuple[ObjMesh, dict[int, str]]:
    """``mesh`` with its polygons grouped part by part (each part's in the prior's order), every
    polygon's object and material its part's; returns it and tile -> material name."""
    order = np.concatenate([part.polygons for part in parts])
    sizes = mesh.polygon_sizes
    starts = np.concatenate([[0], np.cumsum(sizes)])
    corners = np.concatenate([np.arange(starts[p], starts[p + 1]) for p in order])
    names = {tile: _obj_name(name) for part in parts for tile, name in part_material_names(part).items()}
    part_of = {int(p): _obj_name(part.name) for part in parts for p in part.polygons}
    regrouped = ObjMesh(vertices=mesh.vertices, polygon_sizes=sizes[order],
                        polygon_vertices=mesh.polygon_vertices[corners], uvs=mesh.uvs, polygon_uvs=mesh.polygon_uvs[corners],
                        polygon_materials=[names[int(tiles_per_polygon[p])] for p in order],
                        polygon_objects=[part_of[int(p)] for p in order])
    return regrouped, names
