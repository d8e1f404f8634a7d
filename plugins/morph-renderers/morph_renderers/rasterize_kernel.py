"""The torch renderer's CPU kernel: the same bounding-box rasterizer as compiled loops (numba).

Why by hand: the vectorised torch formulation (:mod:`.torch_raster`) materialises every
(triangle, box pixel) candidate — for a 14k-vertex body at 4 × 256² that is ~1M candidates with
a dozen temporaries each, ~20 ms on two cores — where a loop over each triangle's box keeps
everything in registers. No installable library rasterizes into a z-buffer on the CPU with this
tie-breaking and no OpenGL context (nvdiffrast is CUDA/OpenGL only).

Bit-identical to the torch path by construction: the same float32 operations in the same order
(per-vertex screen coordinates, the edge-function table, ``b0 = a0·dx + c0·dy``, the 1/w
plane), and the same z-buffer key ``(float bits of w) << 32 | triangle id`` reduced with ``min``,
which does not depend on the order the triangles are drawn in
(``plugins/morph-renderers/tests/test_torch_raster.py`` compares the two on the body and on edge
cases). numba compiles without ``fastmath``, so no multiply-add is contracted.

Threads: one view per task (``morph.threads.run_parallel``); each view writes only its own
z-buffer, so the raster does not depend on the thread count.
"""

from __future__ import annotations

import numpy as np
import torch

from morph.threads import run_parallel

try:
    import numba
except ImportError:  # optional: the torch formulation serves without it
    numba = None

__all__ = ["rasterize_views"]

_EMPTY = np.iinfo(np.int64).max


if numba is not None:
    @numba.njit(cache=True, nogil=True)
    def _screen(clip, height, width):
        """[N, 4] pixel x, pixel y (y down), 1/w and w > 0 of one view's clip-space vertices."""
        out = np.empty((clip.shape[0], 4), dtype=np.float32)
        half_w, half_h = np.float32(width / 2), np.float32(height / 2)
        one, half = np.float32(1.0), np.float32(0.5)
        for v in range(clip.shape[0]):
            w = clip[v, 3]
            front = w > 0
            inv_w = one / w if front else one
            out[v, 0] = (clip[v, 0] * inv_w + one) * half_w - half
            out[v, 1] = (one - clip[v, 1] * inv_w) * half_h - half
            out[v, 2] = inv_w
            out[v, 3] = one if front else np.float32(0.0)
        return out

    @numba.njit(cache=True, nogil=True)
    def _rasterize_view(clip, triangles, height, width, cull_backfaces, zbuffer):
        """Draw every triangle of one view into ``zbuffer`` [H·W] int64 (min of the keys)."""
        screen = _screen(clip, height, width)
        zero, one = np.float32(0.0), np.float32(1.0)
        depth = np.empty(1, dtype=np.float32)
        depth_bits = depth.view(np.int32)  # the float's bits, as torch's ``.view(torch.int32)``
        for face in range(triangles.shape[0]):
            i0, i1, i2 = triangles[face, 0], triangles[face, 1], triangles[face, 2]
            if screen[i0, 3] <= zero or screen[i1, 3] <= zero or screen[i2, 3] <= zero:
                continue  # a corner at w <= 0: dropped, as the Renderer protocol says
            x0, y0, iw0 = screen[i0, 0], screen[i0, 1], screen[i0, 2]
            x1, y1, iw1 = screen[i1, 0], screen[i1, 1], screen[i1, 2]
            x2, y2, iw2 = screen[i2, 0], screen[i2, 1], screen[i2, 2]
            area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)  # < 0: counter-clockwise in NDC
            if not np.isfinite(area) or area == zero or (cull_backfaces and not area < zero):
                continue
            x_low = max(np.ceil(min(x0, x1, x2)), zero)
            x_high = min(np.floor(max(x0, x1, x2)), np.float32(width - 1))
            y_low = max(np.ceil(min(y0, y1, y2)), zero)
            y_high = min(np.floor(max(y0, y1, y2)), np.float32(height - 1))
            if not (x_low <= x_high and y_low <= y_high):
                continue
            a0, c0 = (y1 - y2) / area, (x2 - x1) / area
            a1, c1 = (y2 - y0) / area, (x0 - x2) / area
            d0, d1 = iw0 - iw2, iw1 - iw2
            for py in range(np.int64(y_low), np.int64(y_high) + 1):
                dy = np.float32(py) - y2
                for px in range(np.int64(x_low), np.int64(x_high) + 1):
                    dx = np.float32(px) - x2
                    b0 = a0 * dx + c0 * dy
                    b1 = a1 * dx + c1 * dy
                    if b0 >= zero and b1 >= zero and b0 + b1 <= one:
                        inv_w = iw2 + b0 * d0 + b1 * d1
                        depth[0] = one / inv_w
                        key = (np.int64(depth_bits[0]) << 32) | face
                        pixel = py * width + px
                        if key < zbuffer[pixel]:
                            zbuffer[pixel] = key


    @numba.njit(cache=True, nogil=True)
    def _unpack(zbuffer, triangle_id, depth):
        """Triangle id (−1 where empty) and depth (+inf where empty) from the z-buffer keys."""
        bits = np.empty(1, dtype=np.int32)
        value = bits.view(np.float32)
        for pixel in range(zbuffer.shape[0]):
            key = zbuffer[pixel]
            if key == _EMPTY:
                triangle_id[pixel] = -1
                depth[pixel] = np.inf
            else:
                triangle_id[pixel] = key & 0xFFFFFFFF
                bits[0] = np.int32(key >> 32)
                depth[pixel] = value[0]


def rasterize_views(verts_clip: torch.Tensor, triangles: torch.Tensor, height: int, width: int,
                    cull_backfaces: bool, threads: int) -> tuple[torch.Tensor, torch.Tensor]:
    """(triangle id [V, H, W] int64, −1 where empty; view depth [V, H, W] float32, +inf where empty)
    of float32 CPU ``verts_clip`` [V, N, 4]: the z-buffer of :mod:`.torch_raster`, unpacked."""
    clip = verts_clip.detach().contiguous().numpy()
    faces = triangles.detach().to(torch.int64).contiguous().numpy()
    num_views = clip.shape[0]
    zbuffer = np.empty((num_views, height * width), dtype=np.int64)
    triangle_id = np.empty((num_views, height * width), dtype=np.int64)
    depth = np.empty((num_views, height * width), dtype=np.float32)

    def one_view(view: int) -> None:
        zbuffer[view] = _EMPTY
        _rasterize_view(clip[view], faces, height, width, cull_backfaces, zbuffer[view])
        _unpack(zbuffer[view], triangle_id[view], depth[view])

    run_parallel(one_view, list(range(num_views)), threads)
    shape = (num_views, height, width)
    return torch.from_numpy(triangle_id).reshape(shape), torch.from_numpy(depth).reshape(shape)
