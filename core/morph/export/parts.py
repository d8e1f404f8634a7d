"""Meshes made of parts: which polygons, vertices and UVs form each named part of a topology.

A topology whose ``tile_names`` is not empty (a dressed body: tile 1001 ``"body"``, 1002
``"male_casualsuit01"``, …) is exported as one mesh per part (:func:`mesh_parts`), each named
after its part. A part is every polygon whose UDIM tile (:func:`~.udim.polygon_tiles`) maps to
the part's name — several tiles may share one name, then the part has one material per tile —
and its vertices are only those its polygons use. Every tile the polygons use must be named, and
no vertex may be used by two parts (a body vertex is never a garment's): a vertex shared across
meshes would come apart under skinning in one exporter and not in another, so it is refused.
Parts are ordered by their lowest tile (the body, 1001, first); a name whose tiles hold no
polygon is no part.

:func:`part_topology` cuts one part out as a :class:`~morph.types.MeshTopology` of its own
(vertices, UVs, polygons and triangles renumbered, skin, expressions and vertex groups sliced,
the skeleton unchanged), for exporters that write one mesh per part (USD) and for the viewer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ..arrays import as_numpy
from ..errors import InvalidMeshError
from ..types import MeshTopology
from .udim import polygon_tiles

__all__ = ["MeshPart", "mesh_parts", "part_topology", "part_material_names", "has_parts"]


@dataclass(frozen=True, eq=False)
class MeshPart:
    """One named part of a topology.

    Attributes:
        name: the part's name (``topology.tile_names`` value).
        tiles: its UDIM tiles, sorted.
        polygons: [p] int64 source-polygon indices, ascending (the topology's order).
        triangles: [f] int64 render-triangle indices, ascending.
        vertices: [n] int64 vertex indices its polygons use, ascending (the part's vertex k is
            the topology's vertex ``vertices[k]``).
    """

    name: str
    tiles: tuple[int, ...]
    polygons: np.ndarray
    triangles: np.ndarray
    vertices: np.ndarray


def has_parts(topology: MeshTopology) -> bool:
    """Whether ``topology`` names mesh parts (``tile_names`` not empty)."""
    return bool(topology.tile_names)


def part_material_names(part: MeshPart) -> dict[int, str]:
    """tile -> material name: the part's name, or ``<part>_<tile>`` when the part spans several tiles."""
    if len(part.tiles) == 1:
        return {part.tiles[0]: part.name}
    return {tile: f"{part.name}_{tile}" for tile in part.tiles}


def mesh_parts(topology: MeshTopology) -> list[MeshPart]:
    """The parts of ``topology`` (module docstring); ``[]`` when ``tile_names`` is empty."""
    if not topology.tile_names:
        return []
    names = {int(tile): str(name) for tile, name in topology.tile_names.items()}
    bad = [name for name in names.values() if not name.strip()]
    if bad:
        raise InvalidMeshError(f"tile_names {dict(topology.tile_names)} has an empty part name; name every part")
    tile_of_polygon = polygon_tiles(topology)
    unnamed = sorted(set(int(t) for t in tile_of_polygon) - set(names))
    if unnamed:
        raise InvalidMeshError(f"UDIM tiles {unnamed} hold polygons but tile_names ({names}) names no part for "
                               f"them; add them to tile_names (e.g. to the body's part)")
    sizes = as_numpy(topology.polygon_sizes, np.int64)
    corner_vertices = as_numpy(topology.polygon_vertices, np.int64)
    corner_polygon = np.repeat(np.arange(len(sizes)), sizes)
    triangle_polygon = as_numpy(topology.triangle_polygon, np.int64)
    order: dict[str, list[int]] = {}
    for tile in sorted(names):
        order.setdefault(names[tile], []).append(tile)
    parts, owner = [], np.full(topology.num_vertices, -1, dtype=np.int64)
    for name, tiles in sorted(order.items(), key=lambda item: item[1][0]):
        in_part = np.isin(tile_of_polygon, tiles)
        if not in_part.any():
            continue
        vertices = np.unique(corner_vertices[in_part[corner_polygon]])
        shared = vertices[owner[vertices] >= 0]
        if len(shared):
            other = parts[int(owner[shared[0]])].name
            raise InvalidMeshError(f"{len(shared)} vertices (first: {int(shared[0])}) are used by both part {other!r} "
                                   f"and part {name!r}; each part needs vertices of its own (duplicate them)")
        owner[vertices] = len(parts)
        used = tuple(int(t) for t in tiles if (tile_of_polygon == t).any())
        parts.append(MeshPart(name=name, tiles=used, polygons=np.nonzero(in_part)[0],
                              triangles=np.nonzero(in_part[triangle_polygon])[0], vertices=vertices))
    return parts


def _renumber(used: np.ndarray, size: int) -> np.ndarray:
    """[size] old index -> new index (−1 where unused) for the ascending ``used`` indices."""
    table = np.full(size, -1, dtype=np.int64)
    table[used] = np.arange(len(used))
    return table


def part_topology(topology: MeshTopology, part: MeshPart) -> MeshTopology:
    """``part`` of ``topology`` as a topology of its own (module docstring); its ``tile_names`` is empty."""
    sizes = as_numpy(topology.polygon_sizes, np.int64)
    corner_polygon = np.repeat(np.arange(len(sizes)), sizes)
    corners = np.isin(corner_polygon, part.polygons)
    corner_vertices = as_numpy(topology.polygon_vertices, np.int64)[corners]
    corner_uvs = as_numpy(topology.polygon_uvs, np.int64)[corners]
    triangles = as_numpy(topology.triangles, np.int64)[part.triangles]
    triangle_uvs = as_numpy(topology.triangle_uvs, np.int64)[part.triangles]
    uv_used = np.unique(np.concatenate([corner_uvs, triangle_uvs.reshape(-1)]))
    vertex_map = _renumber(part.vertices, topology.num_vertices)
    uv_map = _renumber(uv_used, len(topology.uvs))
    polygon_map = _renumber(part.polygons, len(sizes))
    vertex_index = torch.from_numpy(part.vertices)

    def rows(tensor):
        return None if tensor is None else tensor[vertex_index.to(tensor.device)]

    groups = {}
    for name, indices in topology.vertex_groups.items():
        kept = vertex_map[as_numpy(indices, np.int64)]
        kept = kept[kept >= 0]
        if len(kept):
            groups[name] = torch.from_numpy(np.sort(kept))
    deltas = topology.expression_deltas
    return MeshTopology(
        triangles=torch.from_numpy(vertex_map[triangles]),
        polygon_sizes=torch.from_numpy(sizes[part.polygons]),
        polygon_vertices=torch.from_numpy(vertex_map[corner_vertices]),
        uvs=topology.uvs[torch.from_numpy(uv_used).to(topology.uvs.device)],
        polygon_uvs=torch.from_numpy(uv_map[corner_uvs]),
        triangle_uvs=torch.from_numpy(uv_map[triangle_uvs]),
        triangle_polygon=torch.from_numpy(polygon_map[as_numpy(topology.triangle_polygon, np.int64)[part.triangles]]),
        num_vertices=len(part.vertices),
        skin_joints=rows(topology.skin_joints), skin_weights=rows(topology.skin_weights),
        joint_names=topology.joint_names, joint_parents=topology.joint_parents,
        expression_names=topology.expression_names,
        expression_deltas=None if deltas is None else deltas[:, vertex_index.to(deltas.device)],
        vertex_groups=groups)
