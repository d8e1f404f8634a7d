"""Fused CPU kernels of the hash-grid lookup (numba), used by ``HashGridEncoding`` when numba is installed.

The torch formulation materialises 128 indices, weights and gathered rows per point; at 30k
points that is ~100 MB of traffic per pass and ~0.4–0.7 s for forward + backward on this
machine's cores, against a 60 ms budget. These loops compute each corner's index and weight
in registers and touch the table once per corner, forward and backward. They run serially,
so gradients are deterministic, and compute exactly what the torch path computes (same
float32 arithmetic, same hash), which ``tests/render/test_field.py`` checks.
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
    @numba.njit(cache=True, nogil=True)
    def _corner_index(gx, gy, gz, corner, level, resolution, dense, mask, table_size):
        cx, cy, cz = gx + (corner & 1), gy + ((corner >> 1) & 1), gz + ((corner >> 2) & 1)
        if dense:
            index = cx + resolution * (cy + resolution * cz)
        else:
            index = (cx ^ ((cy * _PRIME_Y) & mask) ^ ((cz * _PRIME_Z) & mask)) & mask
        return index + level * table_size

    @numba.njit(cache=True, nogil=True)
    def _forward(points, table, scales, resolutions, num_dense, table_size, out):
        half = np.float32(0.5)
        one = np.float32(1.0)
        mask = table_size - 1
        features = table.shape[1]
        for level in range(scales.shape[0]):  # level-major: one level's table slice stays in cache
            scale = scales[level]
            for i in range(points.shape[0]):
                px, py, pz = points[i, 0] * scale + half, points[i, 1] * scale + half, points[i, 2] * scale + half
                fx, fy, fz = np.floor(px), np.floor(py), np.floor(pz)
                gx, gy, gz = np.int64(fx), np.int64(fy), np.int64(fz)
                fx, fy, fz = px - fx, py - fy, pz - fz
                for corner in range(8):
                    wx = fx if corner & 1 else one - fx
                    wy = fy if (corner >> 1) & 1 else one - fy
                    wz = fz if (corner >> 2) & 1 else one - fz
                    weight = wz * wy * wx
                    row = _corner_index(gx, gy, gz, corner, level, resolutions[level], level < num_dense,
                                        mask, table_size)
                    for f in range(features):
                        out[i, level * features + f] += weight * table[row, f]

    @numba.njit(cache=True, nogil=True)
    def _backward(points, table, scales, resolutions, num_dense, table_size, grad_out, grad_table,
                  grad_points, want_points):
        half = np.float32(0.5)
        one = np.float32(1.0)
        mask = table_size - 1
        features = table.shape[1]
        for level in range(scales.shape[0]):
            scale = scales[level]
            for i in range(points.shape[0]):
                px, py, pz = points[i, 0] * scale + half, points[i, 1] * scale + half, points[i, 2] * scale + half
                fx, fy, fz = np.floor(px), np.floor(py), np.floor(pz)
                gx, gy, gz = np.int64(fx), np.int64(fy), np.int64(fz)
                fx, fy, fz = px - fx, py - fy, pz - fz
                dx = dy = dz = np.float32(0.0)
                for corner in range(8):
                    bx, by, bz = corner & 1, (corner >> 1) & 1, (corner >> 2) & 1
                    wx = fx if bx else one - fx
                    wy = fy if by else one - fy
                    wz = fz if bz else one - fz
                    weight = wz * wy * wx
                    row = _corner_index(gx, gy, gz, corner, level, resolutions[level], level < num_dense,
                                        mask, table_size)
                    dot = np.float32(0.0)
                    for f in range(features):
                        g = grad_out[i, level * features + f]
                        grad_table[row, f] += weight * g
                        dot += table[row, f] * g
                    if want_points:
                        dx += (one if bx else -one) * wy * wz * dot
                        dy += (one if by else -one) * wx * wz * dot
                        dz += (one if bz else -one) * wx * wy * dot
                if want_points:
                    grad_points[i, 0] += dx * scale
                    grad_points[i, 1] += dy * scale
                    grad_points[i, 2] += dz * scale


class _FusedLookup(torch.autograd.Function):
    @staticmethod
    def forward(ctx, points, table, scales, resolutions, num_dense, table_size):
        points_np = points.detach().contiguous().numpy()
        table_np = table.detach().numpy()
        out = np.zeros((points_np.shape[0], scales.shape[0] * table_np.shape[1]), dtype=np.float32)
        _forward(points_np, table_np, scales.numpy(), resolutions.numpy(), num_dense, table_size, out)
        ctx.save_for_backward(points, table, scales, resolutions)
        ctx.num_dense, ctx.table_size = num_dense, table_size
        return torch.from_numpy(out)

    @staticmethod
    def backward(ctx, grad_out):
        points, table, scales, resolutions = ctx.saved_tensors
        want_points = ctx.needs_input_grad[0]
        grad_table = np.zeros(tuple(table.shape), dtype=np.float32)
        grad_points = np.zeros(tuple(points.shape), dtype=np.float32)
        _backward(points.detach().contiguous().numpy(), table.detach().numpy(), scales.numpy(),
                  resolutions.numpy(), ctx.num_dense, ctx.table_size,
                  grad_out.detach().to(torch.float32).contiguous().numpy(), grad_table, grad_points, want_points)
        return (torch.from_numpy(grad_points) if want_points else None,
                torch.from_numpy(grad_table) if ctx.needs_input_grad[1] else None, None, None, None, None)


def fused_lookup(points: torch.Tensor, table: torch.Tensor, scales: torch.Tensor, resolutions: torch.Tensor,
                 num_dense: int, table_size: int) -> torch.Tensor:
    """[P, 3] float32 CPU points in [0, 1]³ -> [P, L · F] features (differentiable w.r.t. both)."""
    return _FusedLookup.apply(points, table, scales, resolutions, num_dense, table_size)
