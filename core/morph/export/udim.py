"""UDIM tiles of polygons: which tile each polygon belongs to, and where a tile lies in UV space.

A polygon belongs to the tile containing the centroid of its corner UVs (tile
1001 + ⌊u⌋ + 10·⌊v⌋), so a corner lying exactly on a tile edge (u = 1.0) stays with its polygon
instead of spilling into the next tile.
"""

from __future__ import annotations

import numpy as np

from ..arrays import as_numpy
from ..types import MeshTopology

__all__ = ["polygon_tiles", "used_tiles", "tile_origin"]


def tile_origin(tile: int) -> tuple[int, int]:
    """UDIM tile number -> (u0, v0), the lower-left corner of the tile in UV space."""
    index = int(tile) - 1001
    return index % 10, index // 10


def polygon_tiles(topology: MeshTopology) -> np.ndarray:
    """[P] int64 UDIM tile of each source polygon (tile of its corner-UV centroid)."""
    sizes = as_numpy(topology.polygon_sizes, np.int64)
    corner_uv = as_numpy(topology.uvs, np.float64)[as_numpy(topology.polygon_uvs, np.int64)]
    polygon_of_corner = np.repeat(np.arange(len(sizes)), sizes)
    centroid = np.zeros((len(sizes), 2))
    np.add.at(centroid, polygon_of_corner, corner_uv)
    centroid /= sizes[:, None]
    floor = np.floor(centroid).astype(np.int64)
    return 1001 + floor[:, 0] + 10 * floor[:, 1]


def used_tiles(topology: MeshTopology) -> list[int]:
    """Sorted UDIM tiles the polygons use (by centroid, as the exporters assign them)."""
    return sorted(set(int(tile) for tile in polygon_tiles(topology)))
