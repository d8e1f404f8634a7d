"""The silhouette search of :mod:`morph.render.antialias` as compiled CPU loops (numba), for CPU float32 vertices.

Why by hand: the torch formulation classifies all V·F·3 half-edges with dense temporaries and
then enumerates the pixel-centre crossings of the ~3 % that are silhouettes with a dozen more
tensor passes (about 10 ms for the body at 4 × 256² on two cores); these loops do the same
decisions in one pass per view and keep only the pairs that pass the depth test. What needs a
gradient — each kept pair's sub-pixel position, a function of its edge's two clip-space
endpoints — is then computed in torch from those endpoints (:func:`morph.render.antialias.silhouette_pairs`),
with the formulas of the torch path, so the two paths give the same pairs and the same
``amount`` (``tests/render/test_antialias.py`` compares them).

The decisions use the same float32 operations in the same order as the torch path (numba
compiles without ``fastmath``). Views run on ``morph.threads.run_parallel`` threads and are
concatenated in view order, so the result does not depend on the thread count.
"""

from __future__ import annotations

import numpy as np
import torch

from ..threads import run_parallel

try:
    import numba
except ImportError:  # optional: the torch formulation serves without it
    numba = None

__all__ = ["PairIndices", "silhouette_pair_indices"]



if numba is not None:
    @numba.njit(cache=True, nogil=True, inline="always")
    def _screen_xy(clip, row, height, width):
        """Pixel coordinates of one clip-space vertex, as :func:`morph.render.antialias.screen_coordinates`."""
        one, half = np.float32(1.0), np.float32(0.5)
        inv_w = one / clip[row, 3]
        return ((clip[row, 0] * inv_w + one) * np.float32(width / 2) - half,
                (one - clip[row, 1] * inv_w) * np.float32(height / 2) - half)

    @numba.njit(cache=True, nogil=True)
    def _view_pairs(clip, triangles, twin, depth, height, width, cull_backfaces, keep_factor):
        """The kept pairs of one view: [K, 8] int64 rows (see ``PairIndices``) and [K] float32 s (detached)."""
        num_vertices, num_faces = clip.shape[0], triangles.shape[0]
        zero, one = np.float32(0.0), np.float32(1.0)
        screen = np.empty((num_vertices, 2), dtype=np.float32)
        for v in range(num_vertices):
            screen[v, 0], screen[v, 1] = _screen_xy(clip, v, height, width)
        # 1: front (1), back (2) or neither (0) per face, as _silhouette_half_edges' ``valid & area``
        facing = np.zeros(num_faces, dtype=np.uint8)
        for face in range(num_faces):
            i0, i1, i2 = triangles[face, 0], triangles[face, 1], triangles[face, 2]
            if not (clip[i0, 3] > zero and clip[i1, 3] > zero and clip[i2, 3] > zero):
                continue
            e1x, e1y = screen[i1, 0] - screen[i0, 0], screen[i1, 1] - screen[i0, 1]
            e2x, e2y = screen[i2, 0] - screen[i0, 0], screen[i2, 1] - screen[i0, 1]
            area = e1x * e2y - e1y * e2x  # < 0: counter-clockwise in NDC
            if area < zero:
                facing[face] = 1
            elif area > zero:
                facing[face] = 2
        rows = np.empty((64, 8), dtype=np.int64)
        amounts = np.empty(64, dtype=np.float32)
        kept = 0
        last = depth.shape[0] - 1
        for face in range(num_faces):
            for k in range(3):
                other = twin[face, k]
                if facing[face] == 1:
                    silhouette = other < 0 or facing[other] != 1
                else:
                    silhouette = (not cull_backfaces) and facing[face] == 2 and other < 0
                if not silhouette:
                    continue
                start, end = triangles[face, k], triangles[face, (k + 1) % 3]
                opposite = triangles[face, (k + 2) % 3]
                ax, ay = _screen_xy(clip, start, height, width)
                bx, by = _screen_xy(clip, end, height, width)
                dx, dy = bx - ax, by - ay
                steep = abs(dy) >= abs(dx)
                a_major, b_major = (ay, by) if steep else (ax, bx)
                a_minor, b_minor = (ax, bx) if steep else (ay, by)
                if a_major == b_major:
                    continue
                limit = height - 1 if steep else width - 1
                low = max(np.int64(np.ceil(min(a_major, b_major))), 0)
                high = min(np.int64(np.floor(max(a_major, b_major))), limit)
                ox, oy = screen[opposite, 0] - ax, screen[opposite, 1] - ay
                along = (ox * dx + oy * dy) / (dx * dx + dy * dy)
                interior_positive = (ox - along * dx if steep else oy - along * dy) > zero
                minor_size = width if steep else height
                w0, w1 = clip[start, 3], clip[end, 3]
                for line in range(low, high + 1):
                    t = (np.float32(line) - a_major) / (b_major - a_major)
                    crossing = a_minor + t * (b_minor - a_minor)
                    floor = np.floor(crossing)
                    lower = np.int64(floor)
                    if not (lower >= 0 and lower + 1 <= minor_size - 1):
                        continue
                    inside_minor = lower + 1 if interior_positive else lower
                    outside_minor = lower if interior_positive else lower + 1
                    if steep:
                        inside, outside = line * width + inside_minor, line * width + outside_minor
                    else:
                        inside, outside = inside_minor * width + line, outside_minor * width + line
                    edge_depth = one / ((one - t) / w0 + t / w1)
                    depth_inside = depth[min(max(inside, 0), last)]
                    depth_outside = depth[min(max(outside, 0), last)]
                    if not (np.isfinite(depth_inside) and depth_inside >= edge_depth * keep_factor
                            and depth_outside > edge_depth):
                        continue
                    if kept == rows.shape[0]:  # grow by doubling
                        grown = np.empty((2 * kept, 8), dtype=np.int64)
                        grown[:kept] = rows
                        rows = grown
                        grown_amounts = np.empty(2 * kept, dtype=np.float32)
                        grown_amounts[:kept] = amounts
                        amounts = grown_amounts
                    rows[kept, 0], rows[kept, 1] = inside, outside
                    rows[kept, 2], rows[kept, 3] = start, end
                    rows[kept, 4], rows[kept, 5] = line, lower
                    rows[kept, 6], rows[kept, 7] = np.int64(steep), np.int64(interior_positive)
                    amounts[kept] = (floor + one - crossing if interior_positive else crossing - floor) - np.float32(0.5)
                    kept += 1
        return rows[:kept], amounts[:kept]


class PairIndices:
    """The kept silhouette pairs of all views, in view order; every field a [K] int64 tensor but ``amount``.

    Attributes:
        inside, outside: flat pixel indices into V·H·W.
        start, end: rows of the edge's endpoints in ``verts_clip.reshape(-1, 4)`` (view · N + vertex).
        line: the pixel-centre row (steep edges) or column crossed; low: floor of the crossing
            along the other axis; steep, interior_positive: bool.
        amount: [K] float32, s − ½ from the detached positions (the torch path recomputes it
            with its gradient).
    """

    def __init__(self, rows: np.ndarray, amounts: np.ndarray):
        table = torch.from_numpy(rows)
        self.inside, self.outside, self.start, self.end, self.line, self.low = table[:, :6].T
        self.steep, self.interior_positive = table[:, 6].bool(), table[:, 7].bool()
        self.amount = torch.from_numpy(amounts)


def silhouette_pair_indices(verts_clip: torch.Tensor, triangles: torch.Tensor, twin_face: torch.Tensor,
                            depth: torch.Tensor, cull_backfaces: bool, depth_tolerance: float,
                            threads: int) -> PairIndices:
    """The pairs :func:`morph.render.antialias.silhouette_pairs` keeps, from float32 CPU ``verts_clip`` [V, N, 4].

    ``triangles`` [F, 3], ``twin_face`` [F, 3] (``HalfEdges``), ``depth`` [V, H, W] (the raster's).
    """
    num_views, num_vertices = verts_clip.shape[:2]
    height, width = depth.shape[1:]
    clip = verts_clip.detach().contiguous().numpy()
    faces = triangles.to(torch.int64).contiguous().numpy()
    twins = twin_face.to(torch.int64).contiguous().numpy()
    depths = depth.detach().to(torch.float32).contiguous().numpy().reshape(num_views, -1)
    results: list = [None] * num_views

    def one_view(view: int) -> None:
        # 1 − tolerance rounded once to float32, as torch rounds a Python scalar
        rows, amounts = _view_pairs(clip[view], faces, twins, depths[view], height, width, cull_backfaces,
                                    np.float32(1.0 - depth_tolerance))
        rows[:, 0:2] += view * height * width  # flat indices into V·H·W
        rows[:, 2:4] += view * num_vertices
        results[view] = (rows, amounts)

    run_parallel(one_view, list(range(num_views)), threads)
    return PairIndices(np.concatenate([r for r, _ in results]), np.concatenate([a for _, a in results]))
