"""Lambertian shading as compiled CPU loops (numba), with its gradient.

Why by hand: in torch the shading is half a dozen passes over [P, 3] (two normalisations, a
flip, a clamp), each with its backward (with the normals, :mod:`.vertex_normals`, about 11 ms
forward + backward for the body at 4 × 256² on two cores, against about 2 ms as loops). The
formulas are those of :func:`morph.render.shading.lambertian`, which stays the reference and
the CUDA path (``tests/render/test_shading.py`` compares values and gradients and runs
``gradcheck`` in float64). One thread, each point on its own: deterministic.
"""

from __future__ import annotations

import numpy as np
import torch

from .registry import as_numpy

try:
    import numba
except ImportError:  # optional: the torch formulation serves without it
    numba = None

__all__ = ["lambertian_cpu"]

#: torch.nn.functional.normalize's eps in :mod:`morph.render.shading`
EPS = 1e-20


if numba is not None:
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


def lambertian_cpu(normals: torch.Tensor, points: torch.Tensor, light: torch.Tensor, eye: torch.Tensor,
                   ambient: float, diffuse: float, view: torch.Tensor | None = None) -> torch.Tensor:
    """[P, 1] shading (see :func:`morph.render.shading.lambertian`); differentiable w.r.t. ``normals`` and ``points``.

    ``view``: [P] row of ``light`` and ``eye`` ([V, 3]) for each point, read inside the loop; None:
    they are [P, 3], one row per point.
    """
    row = torch.arange(normals.shape[0]) if view is None else view.to(torch.int64)
    return _Lambertian.apply(normals, points, light, eye, row, float(ambient), float(diffuse))
