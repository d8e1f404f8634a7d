"""Barycentrics and attribute interpolation of the fragments as compiled CPU loops (numba), with their gradients.

Why by hand: in torch each of the two is a chain of gathers and elementwise passes over [P, 3]
and [P, 3, C] temporaries, and their backward a matching chain of zero-filled selects and
``index_add``s (about 12 ms forward + backward for 40k fragments of the body at 4 × 256² on two
cores). Here one loop over the fragments does each direction, and the scatters into the vertex
gradients run in fragment order on one thread, so they are deterministic. The formulas are those
of :func:`morph.render.barycentrics.barycentrics` and :func:`morph.render.interpolate.interpolate`, which stay the
reference (CUDA runs them): ``tests/render/test_barycentrics.py`` compares values and gradients
and runs ``gradcheck`` on these kernels in float64 (numba compiles one version per dtype).
"""

from __future__ import annotations

import numpy as np
import torch

from .registry import as_numpy

try:
    import numba
except ImportError:  # optional: the torch formulation serves without it
    numba = None

__all__ = ["covered_pixels", "barycentrics_cpu", "interpolate_cpu"]



if numba is not None:
    @numba.njit(cache=True, nogil=True)
    def _compact(triangle_id, triangles, num_vertices, height, width, dtype_probe):
        """The covered pixels of a raster, as :func:`morph.render.barycentrics.barycentrics` lists them (pixel order).

        Returns pixel, view, triangle [P] and corners, rows [P, 3] (int64), and x_ndc, y_ndc [P]
        (the pixel centres, in the dtype of ``dtype_probe``, as ``pixel_centers_ndc`` computes them).
        """
        count = 0
        for q in range(triangle_id.shape[0]):
            if triangle_id[q] >= 0:
                count += 1
        pixel = np.empty(count, dtype=np.int64)
        view = np.empty(count, dtype=np.int64)
        triangle = np.empty(count, dtype=np.int64)
        corners = np.empty((count, 3), dtype=np.int64)
        rows = np.empty((count, 3), dtype=np.int64)
        x_ndc = np.empty(count, dtype=dtype_probe.dtype)
        y_ndc = np.empty(count, dtype=dtype_probe.dtype)
        one = dtype_probe.dtype.type(1)
        per_view = height * width
        p = 0
        for q in range(triangle_id.shape[0]):
            face = triangle_id[q]
            if face < 0:
                continue
            within = q % per_view
            row, col = within // width, within % width
            pixel[p], view[p], triangle[p] = q, q // per_view, face
            for k in range(3):
                corners[p, k] = triangles[face, k]
                rows[p, k] = view[p] * num_vertices + triangles[face, k]
            x_ndc[p] = dtype_probe.dtype.type(2 * col + 1) / dtype_probe.dtype.type(width) - one
            y_ndc[p] = one - dtype_probe.dtype.type(2 * row + 1) / dtype_probe.dtype.type(height)
            p += 1
        return pixel, view, triangle, corners, rows, x_ndc, y_ndc

    @numba.njit(cache=True, nogil=True)
    def _bary_forward(clip, rows, x_ndc, y_ndc, bary):
        """bary[p] = cross(u, v) / Σ cross for the corners ``rows[p]`` of ``clip`` [V·N, 4]."""
        for p in range(rows.shape[0]):
            xp, yp = x_ndc[p], y_ndc[p]
            r0, r1, r2 = rows[p, 0], rows[p, 1], rows[p, 2]
            u0, u1, u2 = clip[r0, 0] - xp * clip[r0, 3], clip[r1, 0] - xp * clip[r1, 3], clip[r2, 0] - xp * clip[r2, 3]
            v0, v1, v2 = clip[r0, 1] - yp * clip[r0, 3], clip[r1, 1] - yp * clip[r1, 3], clip[r2, 1] - yp * clip[r2, 3]
            c0, c1, c2 = u1 * v2 - u2 * v1, u2 * v0 - u0 * v2, u0 * v1 - u1 * v0
            total = c0 + c1 + c2
            bary[p, 0], bary[p, 1], bary[p, 2] = c0 / total, c1 / total, c2 / total

    @numba.njit(cache=True, nogil=True)
    def _bary_backward(clip, rows, x_ndc, y_ndc, bary, grad_bary, grad_clip):
        """grad_clip [V·N, 4] += d(Σ grad_bary · bary) / d clip, in fragment order (x, y, w; z has none)."""
        for p in range(rows.shape[0]):
            xp, yp = x_ndc[p], y_ndc[p]
            r0, r1, r2 = rows[p, 0], rows[p, 1], rows[p, 2]
            u0, u1, u2 = clip[r0, 0] - xp * clip[r0, 3], clip[r1, 0] - xp * clip[r1, 3], clip[r2, 0] - xp * clip[r2, 3]
            v0, v1, v2 = clip[r0, 1] - yp * clip[r0, 3], clip[r1, 1] - yp * clip[r1, 3], clip[r2, 1] - yp * clip[r2, 3]
            total = (u1 * v2 - u2 * v1) + (u2 * v0 - u0 * v2) + (u0 * v1 - u1 * v0)
            g0, g1, g2 = grad_bary[p, 0], grad_bary[p, 1], grad_bary[p, 2]
            mean = g0 * bary[p, 0] + g1 * bary[p, 1] + g2 * bary[p, 2]
            # bary_k = cross_k / total: d/d cross_j = (g_j − Σ_k g_k bary_k) / total
            e0, e1, e2 = (g0 - mean) / total, (g1 - mean) / total, (g2 - mean) / total
            du0, du1, du2 = e2 * v1 - e1 * v2, e0 * v2 - e2 * v0, e1 * v0 - e0 * v1
            dv0, dv1, dv2 = e1 * u2 - e2 * u1, e2 * u0 - e0 * u2, e0 * u1 - e1 * u0
            grad_clip[r0, 0] += du0
            grad_clip[r0, 1] += dv0
            grad_clip[r0, 3] -= xp * du0 + yp * dv0
            grad_clip[r1, 0] += du1
            grad_clip[r1, 1] += dv1
            grad_clip[r1, 3] -= xp * du1 + yp * dv1
            grad_clip[r2, 0] += du2
            grad_clip[r2, 1] += dv2
            grad_clip[r2, 3] -= xp * du2 + yp * dv2

    @numba.njit(cache=True, nogil=True)
    def _interpolate_forward(attributes, rows, bary, out):
        """out[p] = Σ_k bary[p, k] · attributes[rows[p, k]]."""
        for p in range(rows.shape[0]):
            r0, r1, r2 = rows[p, 0], rows[p, 1], rows[p, 2]
            b0, b1, b2 = bary[p, 0], bary[p, 1], bary[p, 2]
            for c in range(attributes.shape[1]):
                out[p, c] = b0 * attributes[r0, c] + b1 * attributes[r1, c] + b2 * attributes[r2, c]

    @numba.njit(cache=True, nogil=True)
    def _interpolate_backward(attributes, rows, bary, grad_out, grad_attributes, grad_bary, want_attributes,
                              want_bary):
        """grad_attributes [rows, C] += bary · grad_out (fragment order); grad_bary [P, 3] = corner values · grad_out."""
        for p in range(rows.shape[0]):
            r0, r1, r2 = rows[p, 0], rows[p, 1], rows[p, 2]
            b0, b1, b2 = bary[p, 0], bary[p, 1], bary[p, 2]
            g = grad_out[p, 0]
            s0, s1, s2 = g * attributes[r0, 0], g * attributes[r1, 0], g * attributes[r2, 0]
            for c in range(attributes.shape[1]):
                g = grad_out[p, c]
                if want_attributes:
                    grad_attributes[r0, c] += b0 * g
                    grad_attributes[r1, c] += b1 * g
                    grad_attributes[r2, c] += b2 * g
                if c > 0:
                    s0 += g * attributes[r0, c]
                    s1 += g * attributes[r1, c]
                    s2 += g * attributes[r2, c]
            if want_bary:
                grad_bary[p, 0], grad_bary[p, 1], grad_bary[p, 2] = s0, s1, s2


class _Barycentrics(torch.autograd.Function):
    @staticmethod
    def forward(ctx, clip, rows, x_ndc, y_ndc):
        bary = np.empty((rows.shape[0], 3), dtype=as_numpy(clip).dtype)
        _bary_forward(as_numpy(clip), as_numpy(rows), as_numpy(x_ndc), as_numpy(y_ndc), bary)
        out = torch.from_numpy(bary)
        ctx.save_for_backward(clip, rows, x_ndc, y_ndc, out)
        return out

    @staticmethod
    def backward(ctx, grad_bary):
        clip, rows, x_ndc, y_ndc, bary = ctx.saved_tensors
        grad_clip = np.zeros(tuple(clip.shape), dtype=as_numpy(clip).dtype)
        _bary_backward(as_numpy(clip), as_numpy(rows), as_numpy(x_ndc), as_numpy(y_ndc), as_numpy(bary),
                       as_numpy(grad_bary.to(clip.dtype)), grad_clip)
        return torch.from_numpy(grad_clip), None, None, None


class _Interpolate(torch.autograd.Function):
    @staticmethod
    def forward(ctx, attributes, rows, bary):
        values = as_numpy(attributes)
        out = np.empty((rows.shape[0], values.shape[1]), dtype=values.dtype)
        _interpolate_forward(values, as_numpy(rows), as_numpy(bary), out)
        ctx.save_for_backward(attributes, rows, bary)
        return torch.from_numpy(out)

    @staticmethod
    def backward(ctx, grad_out):
        attributes, rows, bary = ctx.saved_tensors
        want_attributes, want_bary = ctx.needs_input_grad[0], ctx.needs_input_grad[2]
        values = as_numpy(attributes)
        grad_attributes = np.zeros(values.shape if want_attributes else (1, 1), dtype=values.dtype)
        grad_bary = np.empty((rows.shape[0] if want_bary else 1, 3), dtype=values.dtype)
        _interpolate_backward(values, as_numpy(rows), as_numpy(bary), as_numpy(grad_out.to(attributes.dtype)),
                              grad_attributes, grad_bary, want_attributes, want_bary)
        return (torch.from_numpy(grad_attributes) if want_attributes else None, None,
                torch.from_numpy(grad_bary).to(bary.dtype) if want_bary else None)


def covered_pixels(triangle_id: torch.Tensor, triangles: torch.Tensor, num_vertices: int, dtype: torch.dtype):
    """(pixel, view, triangle, corners, rows, x_ndc, y_ndc) of the covered pixels of a [V, H, W] CPU raster.

    ``rows`` [P, 3] index ``verts_clip.reshape(-1, 4)``; the centres are in ``dtype``.
    """
    height, width = triangle_id.shape[1:]
    probe = np.empty(0, dtype=np.float32 if dtype == torch.float32 else np.float64)
    arrays = _compact(as_numpy(triangle_id.reshape(-1)), as_numpy(triangles.to(torch.int64)), num_vertices, height,
                      width, probe)
    return tuple(torch.from_numpy(a) for a in arrays)


def barycentrics_cpu(clip: torch.Tensor, rows: torch.Tensor, x_ndc: torch.Tensor, y_ndc: torch.Tensor) -> torch.Tensor:
    """[P, 3] perspective-correct barycentrics; ``clip`` [V·N, 4] (differentiable), ``rows`` [P, 3] int64 into it,
    ``x_ndc``, ``y_ndc`` [P] pixel centres (same dtype as ``clip``)."""
    return _Barycentrics.apply(clip, rows, x_ndc, y_ndc)


def interpolate_cpu(attributes: torch.Tensor, rows: torch.Tensor, bary: torch.Tensor) -> torch.Tensor:
    """[P, C] = Σ_k bary[:, k] · attributes[rows[:, k]]; ``attributes`` [R, C], ``rows`` [P, 3] int64 (both differentiable)."""
    return _Interpolate.apply(attributes, rows, bary)
