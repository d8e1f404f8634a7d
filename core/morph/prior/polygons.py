"""From source polygons (triangles and quads, per-corner UVs) to a :class:`MeshTopology`.

Render triangles are a fan split of each polygon — quad (0, 1, 2, 3) -> (0, 1, 2), (0, 2, 3) —
so they index the same vertices and UVs as the export polygons, keep the polygon's winding
(counter-clockwise seen from outside) and remember their source polygon.
"""

from __future__ import annotations

from typing import Mapping

import torch

from ..errors import InvalidMeshError
from ..types import MeshTopology

__all__ = ["triangulate_polygons", "topology_from_polygons"]


def triangulate_polygons(polygon_sizes: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Fan-split polygons of 3 or 4 corners.

    Args:
        polygon_sizes: [P] int64, 3 or 4.
    Returns:
        triangle_corners: [F, 3] int64, corner indices (into ``polygon_vertices``/``polygon_uvs``).
        triangle_polygon: [F] int64, source polygon of each triangle.
    """
    sizes = polygon_sizes.long()
    bad = ~((sizes == 3) | (sizes == 4))
    if bad.any():
        index = int(torch.nonzero(bad)[0])
        raise InvalidMeshError(f"polygon {index} has {int(sizes[index])} corners; priors keep "
                               f"triangles and quads only (split larger polygons first)")
    first = torch.cumsum(sizes, 0) - sizes  # [P] corner index of each polygon's first corner
    polygons = torch.arange(len(sizes))
    tri_first = torch.stack([first, first + 1, first + 2], dim=1)  # every polygon: (0, 1, 2)
    quads = polygons[sizes == 4]
    tri_second = torch.stack([first[quads], first[quads] + 2, first[quads] + 3], dim=1)  # (0, 2, 3)
    corners = torch.cat([tri_first, tri_second])
    owner = torch.cat([polygons, quads])
    second = torch.cat([torch.zeros(len(polygons), dtype=torch.int64), torch.ones(len(quads), dtype=torch.int64)])
    order = torch.argsort(owner * 2 + second)  # a polygon's triangles stay together, in polygon order
    return corners[order], owner[order]


def topology_from_polygons(polygon_sizes: torch.Tensor, polygon_vertices: torch.Tensor,
                           uvs: torch.Tensor, polygon_uvs: torch.Tensor, num_vertices: int,
                           vertex_groups: Mapping[str, torch.Tensor] | None = None,
                           **attributes) -> MeshTopology:
    """Build a MeshTopology; ``attributes`` are the optional MeshTopology fields (skin, joints…).

    Args:
        polygon_sizes: [P] int64 (3 or 4); polygon_vertices, polygon_uvs: [C] int64.
        uvs: [T, 2] float, UDIM-offset UVs.
    """
    polygon_sizes = polygon_sizes.long()
    polygon_vertices = polygon_vertices.long()
    polygon_uvs = polygon_uvs.long()
    corners = int(polygon_sizes.sum())
    if polygon_vertices.numel() != corners or polygon_uvs.numel() != corners:
        raise InvalidMeshError(f"polygon corners disagree: sizes sum to {corners}, "
                               f"{polygon_vertices.numel()} vertex and {polygon_uvs.numel()} UV indices")
    if corners and (int(polygon_vertices.min()) < 0 or int(polygon_vertices.max()) >= num_vertices):
        raise InvalidMeshError(f"polygon vertex indices must lie in [0, {num_vertices})")
    if corners and (int(polygon_uvs.min()) < 0 or int(polygon_uvs.max()) >= len(uvs)):
        raise InvalidMeshError(f"polygon UV indices must lie in [0, {len(uvs)})")
    triangle_corners, triangle_polygon = triangulate_polygons(polygon_sizes)
    groups = {name: torch.as_tensor(indices).long() for name, indices in (vertex_groups or {}).items()}
    return MeshTopology(
        triangles=polygon_vertices[triangle_corners], polygon_sizes=polygon_sizes,
        polygon_vertices=polygon_vertices, uvs=uvs.float(), polygon_uvs=polygon_uvs,
        triangle_uvs=polygon_uvs[triangle_corners], triangle_polygon=triangle_polygon,
        num_vertices=int(num_vertices), vertex_groups=groups, **attributes)
