"""Area-weighted vertex normals as compiled CPU loops (numba), with their gradient.

Why by hand: in torch, the area-weighted normals are a gather of [F, 3, 3] corners, a cross
product, an ``index_add`` and a normalisation, each with its backward; with the shading below
(:mod:`.lambertian_shading`) about 11 ms forward + backward for the body at 4 × 256² on two
cores, against about 2 ms as loops. The formulas are those of
:func:`morph.render.shading.vertex_normals`, which stays the reference and the CUDA path
(``tests/render/test_shading.py`` compares values and gradients and runs ``gradcheck`` in
float64). Scatters into vertices run in face order on one thread: deterministic.
"""

from __future__ import annotations

import numpy as np
import torch

from .registry import as_numpy

try:
    import numba
except ImportError:  # optional: the torch formulation serves without it
    numba = None

__all__ = ["vertex_normals_cpu"]

#: torch.nn.functional.normalize's eps in :mod:`morph.render.shading`
EPS = 1e-20


if numba is not None:
    @numba.njit(cache=True, nogil=True)
    def _face_sums(verts, triangles, sums):
        """sums [N, 3] = Σ over the faces at each vertex of cross(c1 − c0, c2 − c0) (face order)."""
        sums[:] = 0
        for face in range(triangles.shape[0]):
            i0, i1, i2 = triangles[face, 0], triangles[face, 1], triangles[face, 2]
            ax, ay, az = verts[i1, 0] - verts[i0, 0], verts[i1, 1] - verts[i0, 1], verts[i1, 2] - verts[i0, 2]
            bx, by, bz = verts[i2, 0] - verts[i0, 0], verts[i2, 1] - verts[i0, 1], verts[i2, 2] - verts[i0, 2]
            nx, ny, nz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
            for i in (i0, i1, i2):
                sums[i, 0] += nx
                sums[i, 1] += ny
                sums[i, 2] += nz

    @numba.njit(cache=True, nogil=True)
    def _normalize_rows(sums, out, eps):
        for i in range(sums.shape[0]):
            length = max(np.sqrt(sums[i, 0] ** 2 + sums[i, 1] ** 2 + sums[i, 2] ** 2), eps)
            out[i, 0], out[i, 1], out[i, 2] = sums[i, 0] / length, sums[i, 1] / length, sums[i, 2] / length

    @numba.njit(cache=True, nogil=True)
    def _normals_backward(verts, triangles, sums, grad_normals, eps, grad_verts):
        """grad_verts [N, 3] += d(Σ grad_normals · normalize(sums)) / d verts."""
        count = sums.shape[0]
        grad_sums = np.empty((count, 3), dtype=sums.dtype)
        for i in range(count):
            length = np.sqrt(sums[i, 0] ** 2 + sums[i, 1] ** 2 + sums[i, 2] ** 2)
            gx, gy, gz = grad_normals[i, 0], grad_normals[i, 1], grad_normals[i, 2]
            if length > eps:  # d (s / |s|) = (g − n (n · g)) / |s|
                nx, ny, nz = sums[i, 0] / length, sums[i, 1] / length, sums[i, 2] / length
                along = nx * gx + ny * gy + nz * gz
                grad_sums[i, 0], grad_sums[i, 1], grad_sums[i, 2] = ((gx - nx * along) / length,
                                                                     (gy - ny * along) / length,
                                                                     (gz - nz * along) / length)
            else:  # s / eps: linear
                grad_sums[i, 0], grad_sums[i, 1], grad_sums[i, 2] = gx / eps, gy / eps, gz / eps
        for face in range(triangles.shape[0]):
            i0, i1, i2 = triangles[face, 0], triangles[face, 1], triangles[face, 2]
            fx = grad_sums[i0, 0] + grad_sums[i1, 0] + grad_sums[i2, 0]
            fy = grad_sums[i0, 1] + grad_sums[i1, 1] + grad_sums[i2, 1]
            fz = grad_sums[i0, 2] + grad_sums[i1, 2] + grad_sums[i2, 2]
            ax, ay, az = verts[i1, 0] - verts[i0, 0], verts[i1, 1] - verts[i0, 1], verts[i1, 2] - verts[i0, 2]
            bx, by, bz = verts[i2, 0] - verts[i0, 0], verts[i2, 1] - verts[i0, 1], verts[i2, 2] - verts[i0, 2]
            # d (a × b) · f: d a = b × f, d b = f × a
            dax, day, daz = by * fz - bz * fy, bz * fx - bx * fz, bx * fy - by * fx
            dbx, dby, dbz = fy * az - fz * ay, fz * ax - fx * az, fx * ay - fy * ax
            grad_verts[i1, 0] += dax
            grad_verts[i1, 1] += day
            grad_verts[i1, 2] += daz
            grad_verts[i2, 0] += dbx
            grad_verts[i2, 1] += dby
            grad_verts[i2, 2] += dbz
            grad_verts[i0, 0] -= dax + dbx
            grad_verts[i0, 1] -= day + dby
            grad_verts[i0, 2] -= daz + dbz


class _VertexNormals(torch.autograd.Function):
    @staticmethod
    def forward(ctx, verts, triangles):
        points, faces = as_numpy(verts), as_numpy(triangles)
        sums = np.empty_like(points)
        normals = np.empty_like(points)
        for view in range(points.shape[0]):
            _face_sums(points[view], faces, sums[view])
            _normalize_rows(sums[view], normals[view], points.dtype.type(EPS))
        ctx.save_for_backward(verts, triangles)
        ctx.sums = sums
        return torch.from_numpy(normals)

    @staticmethod
    def backward(ctx, grad_normals):
        verts, triangles = ctx.saved_tensors
        points, faces, gradient = as_numpy(verts), as_numpy(triangles), as_numpy(grad_normals.to(verts.dtype))
        grad_verts = np.zeros_like(points)
        for view in range(points.shape[0]):
            _normals_backward(points[view], faces, ctx.sums[view], gradient[view], points.dtype.type(EPS),
                              grad_verts[view])
        return torch.from_numpy(grad_verts), None


def vertex_normals_cpu(verts: torch.Tensor, triangles: torch.Tensor) -> torch.Tensor:
    """[V, N, 3] unit area-weighted normals of [V, N, 3] vertices (differentiable)."""
    return _VertexNormals.apply(verts, triangles.to(torch.int64))
