"""Vertex normals and Lambertian shading as compiled CPU loops (numba), with their gradients.

Why by hand: in torch, the area-weighted normals are a gather of [F, 3, 3] corners, a cross
product, an ``index_add`` and a normalisation, and the shading half a dozen passes over
[P, 3] (two normalisations, a flip, a clamp), each with its backward: about 11 ms forward +
backward for the body at 4 × 256² on two cores, against about 2 ms as loops. The formulas are
those of :func:`.shading.vertex_normals` and :func:`.shading.lambertian`, which stay the
reference and the CUDA path (``tests/render/test_shading.py`` compares values and gradients and
runs ``gradcheck`` in float64). Scatters into vertices run in face order on one thread:
deterministic.
"""

from __future__ import annotations

import numpy as np
import torch

from .kernels import as_numpy
from .kernels import numba_serves as fits  # the callers look it up here (tests monkeypatch it to force torch)

try:
    import numba
except ImportError:  # optional: the torch formulation serves without it
    numba = None

__all__ = ["vertex_normals_cpu", "lambertian_cpu"]

#: torch.nn.functional.normalize's eps in :mod:`.shading`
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

    @numba.njit(cache=True, nogil=True, inline="always")
    def _unit(x, y, z, eps):
        length = max(np.sqrt(x * x + y * y + z * z), eps)
        return x / length, y / length, z / length, length

    @numba.njit(cache=True, nogil=True)
    def _lambertian_forward(normals, points, light, eye, row, ambient, diffuse, eps, out):
        """out [P, 1]; point p is lit by light[row[p]] and seen from eye[row[p]]."""
        for p in range(normals.shape[0]):
            r = row[p]
            nx, ny, nz, _ = _unit(normals[p, 0], normals[p, 1], normals[p, 2], eps)
            facing = ((eye[r, 0] - points[p, 0]) * nx + (eye[r, 1] - points[p, 1]) * ny
                      + (eye[r, 2] - points[p, 2]) * nz)
            if facing < 0:  # two-sided: the normal turned toward the eye
                nx, ny, nz = -nx, -ny, -nz
            lx, ly, lz, _ = _unit(light[r, 0] - points[p, 0], light[r, 1] - points[p, 1], light[r, 2] - points[p, 2], eps)
            out[p, 0] = ambient + diffuse * max(nx * lx + ny * ly + nz * lz, 0)

    @numba.njit(cache=True, nogil=True)
    def _lambertian_backward(normals, points, light, eye, row, diffuse, eps, grad_out, grad_normals, grad_points):
        """Gradients w.r.t. the (unnormalised) normals and the points; light and eye are constants."""
        for p in range(normals.shape[0]):
            r = row[p]
            ux, uy, uz = normals[p, 0], normals[p, 1], normals[p, 2]
            nx, ny, nz, n_length = _unit(ux, uy, uz, eps)
            facing = ((eye[r, 0] - points[p, 0]) * nx + (eye[r, 1] - points[p, 1]) * ny
                      + (eye[r, 2] - points[p, 2]) * nz)
            sign = -1.0 if facing < 0 else 1.0
            vx, vy, vz = light[r, 0] - points[p, 0], light[r, 1] - points[p, 1], light[r, 2] - points[p, 2]
            lx, ly, lz, l_length = _unit(vx, vy, vz, eps)
            dot = sign * (nx * lx + ny * ly + nz * lz)
            if dot < 0:  # clamped: no gradient (torch's clamp(min=0) still passes it at exactly 0)
                grad_normals[p, 0] = grad_normals[p, 1] = grad_normals[p, 2] = 0
                grad_points[p, 0] = grad_points[p, 1] = grad_points[p, 2] = 0
                continue
            g = grad_out[p, 0] * diffuse
            # d dot / d n̂ = sign · l̂, d dot / d l̂ = sign · n̂; through each normalisation
            gnx, gny, gnz = g * sign * lx, g * sign * ly, g * sign * lz
            glx, gly, glz = g * sign * nx, g * sign * ny, g * sign * nz
            if n_length > eps:
                along = nx * gnx + ny * gny + nz * gnz
                gnx, gny, gnz = (gnx - nx * along) / n_length, (gny - ny * along) / n_length, (gnz - nz * along) / n_length
            else:
                gnx, gny, gnz = gnx / eps, gny / eps, gnz / eps
            if l_length > eps:
                along = lx * glx + ly * gly + lz * glz
                glx, gly, glz = (glx - lx * along) / l_length, (gly - ly * along) / l_length, (glz - lz * along) / l_length
            else:
                glx, gly, glz = glx / eps, gly / eps, glz / eps
            grad_normals[p, 0], grad_normals[p, 1], grad_normals[p, 2] = gnx, gny, gnz
            grad_points[p, 0], grad_points[p, 1], grad_points[p, 2] = -glx, -gly, -glz  # l = light − x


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


class _Lambertian(torch.autograd.Function):
    @staticmethod
    def forward(ctx, normals, points, light, eye, row, ambient, diffuse):
        out = np.empty((normals.shape[0], 1), dtype=as_numpy(normals).dtype)
        dtype = out.dtype.type
        _lambertian_forward(as_numpy(normals), as_numpy(points), as_numpy(light), as_numpy(eye), as_numpy(row),
                            dtype(ambient), dtype(diffuse), dtype(EPS), out)
        ctx.save_for_backward(normals, points, light, eye, row)
        ctx.diffuse = diffuse
        return torch.from_numpy(out)

    @staticmethod
    def backward(ctx, grad_out):
        normals, points, light, eye, row = ctx.saved_tensors
        values = as_numpy(normals)
        dtype = values.dtype.type
        grad_normals, grad_points = np.empty_like(values), np.empty_like(values)
        _lambertian_backward(values, as_numpy(points), as_numpy(light), as_numpy(eye), as_numpy(row),
                             dtype(ctx.diffuse), dtype(EPS), as_numpy(grad_out.to(normals.dtype)), grad_normals,
                             grad_points)
        return torch.from_numpy(grad_normals), torch.from_numpy(grad_points), None, None, None, None, None


def vertex_normals_cpu(verts: torch.Tensor, triangles: torch.Tensor) -> torch.Tensor:
    """[V, N, 3] unit area-weighted normals of [V, N, 3] vertices (differentiable)."""
    return _VertexNormals.apply(verts, triangles.to(torch.int64))


def lambertian_cpu(normals: torch.Tensor, points: torch.Tensor, light: torch.Tensor, eye: torch.Tensor,
                   ambient: float, diffuse: float, view: torch.Tensor | None = None) -> torch.Tensor:
    """[P, 1] shading (see :func:`.shading.lambertian`); differentiable w.r.t. ``normals`` and ``points``.

    ``view``: [P] row of ``light`` and ``eye`` ([V, 3]) for each point, read inside the loop; None:
    they are [P, 3], one row per point.
    """
    row = torch.arange(normals.shape[0]) if view is None else view.to(torch.int64)
    return _Lambertian.apply(normals, points, light, eye, row, float(ambient), float(diffuse))
