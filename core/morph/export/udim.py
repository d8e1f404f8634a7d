"""UDIM tiles of polygons and the array conversions shared by the exporters.

A polygon belongs to the tile containing the centroid of its corner UVs (tile
1001 + ⌊u⌋ + 10·⌊v⌋), so a corner lying exactly on a tile edge (u = 1.0) stays with its polygon
instead of spilling into the next tile.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..types import MeshTopology

__all__ = ["as_numpy", "polygon_tiles", "used_tiles", "tile_origin", "morph_to_gltf", "gltf_to_morph", "MORPH_TO_Y_UP"]

#: rotation taking morph world (z-up, front −y) to a y-up frame whose front faces +z
#: (glTF's convention, and what OBJ importers assume): (x, y, z) -> (x, z, −y).
MORPH_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def as_numpy(array: Any, dtype=None) -> np.ndarray:
    """torch tensor (any device, with or without grad) or array-like -> numpy array."""
    if hasattr(array, "detach"):
        array = array.detach().cpu().numpy()
    return np.asarray(array, dtype=dtype)


def morph_to_gltf(points: Any) -> np.ndarray:
    """[..., 3] morph world (z-up) -> y-up (glTF +y = morph +z, glTF +z = morph −y)."""
    return as_numpy(points, np.float64) @ MORPH_TO_Y_UP.T


def gltf_to_morph(points: Any) -> np.ndarray:
    """Inverse of :func:`morph_to_gltf`."""
    return as_numpy(points, np.float64) @ MORPH_TO_Y_UP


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
