"""Per-corner colours (vertex or face colours) baked into a texture atlas, one cell per triangle.

Scoring renders every mesh through the same UV-texture albedo as a morph run, so a mesh file that
carries colours per vertex (typical of meshes extracted from neural fields) is read
(:func:`morph.io.mesh_file.load_mesh_file`) with its colours as a texture:
triangle f owns a square cell of ``cell`` × ``cell`` pixels, its corners sit on the centres of
three corner pixels of the cell, and each pixel holds the barycentric blend of the three corner
colours — linearly extrapolated (then clipped to [0, 1]) for the pixels beyond the long edge.
Bilinear sampling inside the triangle therefore reproduces linear colour interpolation (exactly,
unless extrapolation clipped) and never reads a neighbouring cell.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["bake_corner_colors"]


def _cell_weights(cell: int) -> np.ndarray:
    """[cell, cell, 3] barycentric weights of each pixel of a cell (row 0 = top) for corners
    A = bottom-left, B = bottom-right, C = top-left pixel centres."""
    centre = np.arange(cell) + 0.5
    x = (centre[None, :] - 0.5) / (cell - 1)        # 0 at A/C column, 1 at B column
    y = (cell - 0.5 - centre[:, None]) / (cell - 1)  # 0 at the bottom row (A, B), 1 at the top row (C)
    x, y = np.broadcast_arrays(x, y)
    return np.stack([1.0 - x - y, x, y], axis=-1)


def bake_corner_colors(corner_colors: np.ndarray, cell: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Per-corner colours -> (atlas, corner UVs).

    Args:
        corner_colors: [F, 3, 3] float in [0, 1], RGB of each triangle corner.
        cell: pixels per side of each triangle's cell (>= 2).

    Returns:
        atlas: [H, W, 3] uint8 texture, row 0 = top.
        corner_uvs: [F, 3, 2] float32 UVs in [0, 1] (v up) of each triangle's corners.
    """
    count = len(corner_colors)
    per_row = max(1, math.ceil(math.sqrt(count)))
    rows = max(1, math.ceil(count / per_row))
    cells = np.einsum("ijk,fkc->fijc", _cell_weights(cell), np.asarray(corner_colors, np.float64))
    atlas = np.zeros((rows * cell, per_row * cell, 3), dtype=np.float64)
    index = np.arange(count)
    row, column = index // per_row, index % per_row
    for i in range(cell):
        for j in range(cell):
            atlas[row * cell + i, column * cell + j] = cells[:, i, j]
    height, width = atlas.shape[:2]
    # corner pixel centres in pixel coordinates (x right, y down), then UV (v up)
    left, right = column * cell + 0.5, column * cell + cell - 0.5
    top, bottom = row * cell + 0.5, row * cell + cell - 0.5
    corners_x = np.stack([left, right, left], axis=1)
    corners_y = np.stack([bottom, bottom, top], axis=1)
    corner_uvs = np.stack([corners_x / width, 1.0 - corners_y / height], axis=-1).astype(np.float32)
    return np.rint(np.clip(atlas, 0, 1) * 255).astype(np.uint8), corner_uvs
