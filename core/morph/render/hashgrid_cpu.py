"""Fused CPU kernels of the hash-grid lookup (numba), used by ``HashGridEncoding`` when numba is installed.

The torch formulation materialises 128 indices, weights and gathered rows per point; at 30k
points that is ~100 MB of memory traffic per pass and 0.4–0.7 s for forward + backward on a
shared 2-core CPU. These loops compute each corner's index and weight in registers and touch
the table once per corner (level by level, so one level's slice stays in cache); the point
gradient comes from the trilinear Jacobian taken during the forward pass, so the backward only
scatters into the table. They run serially, so gradients are deterministic, and compute what
the torch path computes (same float32 arithmetic, same hash): ``tests/render/test_field.py``.
"""

from __future__ import annotations

import numpy as np
import torch

try:
    import numba
except ImportError:  # optional: the torch path serves without it
    numba = None

__all__ = ["available", "fused_lookup"]

_PRIME_Y, _PRIME_Z = 2654435761, 805459861


def available() -> bool:
    """True when numba is importable (``pip install numba``)."""
    return numba is not None


if numba is not None:
    @numba.njit(cache=True, nogil=True, inline="always")
    def _voxel(points, i, scale, base, resolution, dense, mask, rows, weights):
        """The 8 table rows and trilinear weights of point i on one level; returns the fractions."""
        half, one = np.float32(0.5), np.float32(1.0)
        px, py, pz = points[i, 0] * scale + half, points[i, 1] * scale + half, points[i, 2] * scale + half
        fx, fy, fz = np.floor(px), np.floor(py), np.floor(pz)
        gx, gy, gz = np.int64(fx), np.int64(fy), np.int64(fz)
        fx, fy, fz = px - fx, py - fy, pz - fz
        if dense:
            y0, y1 = gy * resolution, (gy + 1) * resolution
            z0, z1 = gz * resolution * resolution, (gz + 1) * resolution * resolution
        else:
            y0, y1 = (gy * _PRIME_Y) & mask, ((gy + 1) * _PRIME_Y) & mask
            z0, z1 = (gz * _PRIME_Z) & mask, ((gz + 1) * _PRIME_Z) & mask
        for corner in range(8):
            x = gx + (corner & 1)
            y = y1 if (corner >> 1) & 1 else y0
            z = z1 if (corner >> 2) & 1 else z0
            rows[corner] = base + (x + y + z if dense else (x ^ y ^ z) & mask)
            wx = fx if corner & 1 else one - fx
            wy = fy if (corner >> 1) & 1 else one - fy
            wz = fz if (corner >> 2) & 1 else one - fz
            weights[corner] = wz * wy * wx
        return fx, fy, fz

    @numba.njit(cache=True, nogil=True)
    def _forward(points, table, scales, resolutions, offsets, num_dense, table_size, out, jacobian,
                 want_jacobian):
        """out [P, L · F] features; jacobian [L, P, F, 3] d feature / d fraction when wanted."""
        one = np.float32(1.0)
        mask = table_size - 1
        features = table.shape[1]
        rows = np.empty(8, dtype=np.int64)
        weights = np.empty(8, dtype=np.float32)
        for level in range(scales.shape[0]):  # level-major: one level's table slice stays in cache
            for i in range(points.shape[0]):
                fx, fy, fz = _voxel(points, i, scales[level], offsets[level], resolutions[level],
                                    level < num_dense, mask, rows, weights)
                gx, gy, gz = one - fx, one - fy, one - fz
                for f in range(features):
                    v0, v1 = table[rows[0], f], table[rows[1], f]
                    v2, v3 = table[rows[2], f], table[rows[3], f]
                    v4, v5 = table[rows[4], f], table[rows[5], f]
                    v6, v7 = table[rows[6], f], table[rows[7], f]
                    out[i, level * features + f] = (weights[0] * v0 + weights[1] * v1 + weights[2] * v2
                                                    + weights[3] * v3 + weights[4] * v4 + weights[5] * v5
                                                    + weights[6] * v6 + weights[7] * v7)
                    if want_jacobian:  # trilinear derivative: corner differences along each axis
                        jacobian[level, i, f, 0] = gz * (gy * (v1 - v0) + fy * (v3 - v2)) \
                            + fz * (gy * (v5 - v4) + fy * (v7 - v6))
                        jacobian[level, i, f, 1] = gz * (gx * (v2 - v0) + fx * (v3 - v1)) \
                            + fz * (gx * (v6 - v4) + fx * (v7 - v5))
                        jacobian[level, i, f, 2] = gy * (gx * (v4 - v0) + fx * (v5 - v1)) \
                            + fy * (gx * (v6 - v2) + fx * (v7 - v3))

    @numba.njit(cache=True, nogil=True)
    def _backward(points, scales, resolutions, offsets, num_dense, table_size, grad_out, grad_table,
                  want_table, jacobian, grad_points, want_points):
        """Scatter grad_out [P, L · F] into grad_table; grad_points from the forward's Jacobian."""
        mask = table_size - 1
        features = grad_table.shape[1]
        rows = np.empty(8, dtype=np.int64)
        weights = np.empty(8, dtype=np.float32)
        for level in range(scales.shape[0]):
            scale = scales[level]
            for i in range(points.shape[0]):
                if want_table:
                    _voxel(points, i, scale, offsets[level], resolutions[level], level < num_dense, mask,
                           rows, weights)
                    for corner in range(8):
                        for f in range(features):
                            grad_table[rows[corner], f] += weights[corner] * grad_out[i, level * features + f]
                if want_points:  # d fraction / d point = the level's scale
                    for f in range(features):
                        g = grad_out[i, level * features + f] * scale
                        for d in range(3):
                            grad_points[i, d] += g * jacobian[level, i, f, d]


class _FusedLookup(torch.autograd.Function):
    """Features [P, L · F]; the point gradient comes from a Jacobian taken during the forward."""

    @staticmethod
    def forward(ctx, points, table, scales, resolutions, offsets, num_dense, table_size):
        want_jacobian = ctx.needs_input_grad[0]
        points_np = points.detach().contiguous().numpy()
        levels, features = scales.shape[0], table.shape[1]
        out = np.empty((points_np.shape[0], levels * features), dtype=np.float32)
        jacobian = np.empty((levels, points_np.shape[0], features, 3) if want_jacobian else (1, 1, 1, 3),
                            dtype=np.float32)
        _forward(points_np, table.detach().numpy(), scales.numpy(), resolutions.numpy(), offsets.numpy(),
                 num_dense, table_size, out, jacobian, want_jacobian)
        ctx.save_for_backward(points, scales, resolutions, offsets)
        ctx.jacobian = jacobian if want_jacobian else None
        ctx.num_dense, ctx.table_size, ctx.table_shape = num_dense, table_size, tuple(table.shape)
        return torch.from_numpy(out)

    @staticmethod
    def backward(ctx, grad_out):
        points, scales, resolutions, offsets = ctx.saved_tensors
        want_table, want_points = ctx.needs_input_grad[1], ctx.jacobian is not None
        grad_table = np.zeros(ctx.table_shape if want_table else (1, ctx.table_shape[1]), dtype=np.float32)
        grad_points = np.zeros(tuple(points.shape), dtype=np.float32)
        grad_np = grad_out.detach().to(torch.float32).contiguous().numpy()
        jacobian = ctx.jacobian if want_points else np.empty((1, 1, 1, 3), dtype=np.float32)
        _backward(points.detach().contiguous().numpy(), scales.numpy(), resolutions.numpy(), offsets.numpy(),
                  ctx.num_dense, ctx.table_size, grad_np, grad_table, want_table, jacobian, grad_points, want_points)
        return (torch.from_numpy(grad_points) if want_points else None,
                torch.from_numpy(grad_table) if want_table else None, None, None, None, None, None)


def fused_lookup(points: torch.Tensor, table: torch.Tensor, scales: torch.Tensor, resolutions: torch.Tensor,
                 offsets: torch.Tensor, num_dense: int, table_size: int) -> torch.Tensor:
    """[P, 3] float32 CPU points in [0, 1]³ -> [P, L · F] features (differentiable w.r.t. both)."""
    if torch.is_grad_enabled() and (points.requires_grad or table.requires_grad):
        return _FusedLookup.apply(points, table, scales, resolutions, offsets, num_dense, table_size)
    out = np.empty((points.shape[0], scales.shape[0] * table.shape[1]), dtype=np.float32)
    _forward(points.detach().contiguous().numpy(), table.detach().numpy(), scales.numpy(), resolutions.numpy(),
             offsets.numpy(), num_dense, table_size, out, np.empty((1, 1, 1, 3), dtype=np.float32), False)
    return torch.from_numpy(out)
