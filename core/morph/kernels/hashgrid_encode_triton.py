"""Fused CUDA kernels of the hash-grid lookup (Triton), used by ``HashGridEncoding`` on CUDA tensors.

On the GPU the torch formulation is bound by memory traffic as on the CPU: it materialises the
128 corner indices, weights and gathered rows of every point ([P, L, 8] int64 + float + [P, L,
8, F] float, ~1.3 kB per point, written and read again by the backward). These kernels compute
each corner's row and weight in registers and touch the table once per corner:

* forward: one program per block of points, looping over the levels; per level the trilinear
  sum of the 8 hashed (or, on coarse levels, dense) corners -> ``out [P, L · F]``.
* backward: the same walk; the table gradient by atomic adds (so on CUDA it is *not* bitwise
  deterministic: float additions land in any order), and the point gradient from the trilinear
  derivative, summed over levels in registers (no atomics, no stored Jacobian).

Same float32 arithmetic and hash as :mod:`morph.render.hashgrid` (``tests/render/test_field_triton.py`` runs
the kernels in Triton's interpreter, ``TRITON_INTERPRET=1``, on CPU tensors against the torch
formulation). ``triton`` is optional: it ships with PyTorch's CUDA wheels; without it (or on the
CPU, or when torch's deterministic algorithms are requested) the encoding keeps its other paths.
"""

from __future__ import annotations

import os

import torch

try:
    import triton
    import triton.language as tl
except ImportError:  # optional: CUDA wheels of torch ship it; CPU machines need not have it
    triton = None

__all__ = ["interpreted", "fused_lookup"]

_PRIME_Y, _PRIME_Z = 2654435761, 805459861
_BLOCK = 128


def interpreted() -> bool:
    """True when Triton runs kernels in its interpreter (``TRITON_INTERPRET=1``): CPU tensors work."""
    return os.environ.get("TRITON_INTERPRET", "0") not in ("", "0")


if triton is not None:
    @triton.jit
    def _corner(ix, iy, iz, resolution, base, dense, mask, prime_y, prime_z, fx, fy, fz,
                CORNER: tl.constexpr):
        """Table row [BLOCK] int64 and trilinear weight [BLOCK] of one corner (bits x, y, z of CORNER)."""
        bx: tl.constexpr = CORNER & 1
        by: tl.constexpr = (CORNER >> 1) & 1
        bz: tl.constexpr = (CORNER >> 2) & 1
        x = ix + bx
        y = iy + by
        z = iz + bz
        dense_row = x + y * resolution + z * resolution * resolution
        hashed_row = (x ^ ((y * prime_y) & mask) ^ ((z * prime_z) & mask)) & mask
        row = base + tl.where(dense, dense_row, hashed_row)
        wx = fx if bx else 1.0 - fx
        wy = fy if by else 1.0 - fy
        wz = fz if bz else 1.0 - fz
        return row, wz * wy * wx, wx, wy, wz

    @triton.jit
    def _position(px, py, pz, scale):
        """Integer voxel corner and fractions of the points on one level (grid offset by ½)."""
        qx = px * scale + 0.5
        qy = py * scale + 0.5
        qz = pz * scale + 0.5
        gx = tl.floor(qx)
        gy = tl.floor(qy)
        gz = tl.floor(qz)
        return gx.to(tl.int64), gy.to(tl.int64), gz.to(tl.int64), qx - gx, qy - gy, qz - gz

    @triton.jit
    def _load_points(points, constants, index64, valid):
        """Coordinates [BLOCK] of the block's points, and the hash mask and primes."""
        px = tl.load(points + index64 * 3, mask=valid, other=0.0)
        py = tl.load(points + index64 * 3 + 1, mask=valid, other=0.0)
        pz = tl.load(points + index64 * 3 + 2, mask=valid, other=0.0)
        return px, py, pz, tl.load(constants), tl.load(constants + 1), tl.load(constants + 2)

    @triton.jit
    def _level(scales, resolutions, offsets, level, px, py, pz):
        """One level's scale, resolution and table offset, and the points' voxel corners and fractions."""
        scale = tl.load(scales + level)
        ix, iy, iz, fx, fy, fz = _position(px, py, pz, scale)
        return scale, tl.load(resolutions + level), tl.load(offsets + level), ix, iy, iz, fx, fy, fz

    @triton.jit
    def _forward_kernel(points, table, scales, resolutions, offsets, constants, out, count, num_dense,
                        LEVELS: tl.constexpr, FEATURES: tl.constexpr, FEATURES_POW2: tl.constexpr,
                        BLOCK: tl.constexpr):
        index = tl.program_id(0) * BLOCK + tl.arange(0, BLOCK)
        valid = index < count
        index64 = index.to(tl.int64)
        feature = tl.arange(0, FEATURES_POW2)
        valid2 = valid[:, None] & (feature < FEATURES)[None, :]  # [BLOCK, F]: a point's F features at once
        px, py, pz, mask, prime_y, prime_z = _load_points(points, constants, index64, valid)
        for level in range(LEVELS):
            scale, resolution, base, ix, iy, iz, fx, fy, fz = _level(scales, resolutions, offsets, level,
                                                                     px, py, pz)
            dense = level < num_dense
            total = tl.zeros([BLOCK, FEATURES_POW2], dtype=tl.float32)
            for corner in tl.static_range(8):
                row, weight, wx, wy, wz = _corner(ix, iy, iz, resolution, base, dense, mask, prime_y, prime_z,
                                                  fx, fy, fz, corner)
                values = tl.load(table + row[:, None] * FEATURES + feature[None, :], mask=valid2, other=0.0)
                total += weight[:, None] * values
            tl.store(out + index64[:, None] * (LEVELS * FEATURES) + level * FEATURES + feature[None, :], total,
                     mask=valid2)

    @triton.jit
    def _backward_kernel(points, table, scales, resolutions, offsets, constants, grad_out, grad_table,
                         grad_points, count, num_dense, LEVELS: tl.constexpr, FEATURES: tl.constexpr,
                         FEATURES_POW2: tl.constexpr, BLOCK: tl.constexpr, WANT_TABLE: tl.constexpr,
                         WANT_POINTS: tl.constexpr):
        index = tl.program_id(0) * BLOCK + tl.arange(0, BLOCK)
        valid = index < count
        index64 = index.to(tl.int64)
        feature = tl.arange(0, FEATURES_POW2)
        valid2 = valid[:, None] & (feature < FEATURES)[None, :]
        px, py, pz, mask, prime_y, prime_z = _load_points(points, constants, index64, valid)
        gpx = tl.zeros([BLOCK], dtype=tl.float32)
        gpy = tl.zeros([BLOCK], dtype=tl.float32)
        gpz = tl.zeros([BLOCK], dtype=tl.float32)
        for level in range(LEVELS):
            scale, resolution, base, ix, iy, iz, fx, fy, fz = _level(scales, resolutions, offsets, level,
                                                                     px, py, pz)
            dense = level < num_dense
            grad = tl.load(grad_out + index64[:, None] * (LEVELS * FEATURES) + level * FEATURES + feature[None, :],
                           mask=valid2, other=0.0)
            for corner in tl.static_range(8):
                row, weight, wx, wy, wz = _corner(ix, iy, iz, resolution, base, dense, mask, prime_y, prime_z,
                                                  fx, fy, fz, corner)
                at = table + row[:, None] * FEATURES + feature[None, :]
                if WANT_TABLE:
                    tl.atomic_add(grad_table + row[:, None] * FEATURES + feature[None, :], weight[:, None] * grad,
                                  mask=valid2)
                if WANT_POINTS:  # d weight / d fraction: ± the product of the other two axes' weights
                    gv = tl.sum(grad * tl.load(at, mask=valid2, other=0.0), axis=1) * scale
                    gpx += gv * (wz * wy if corner & 1 else -(wz * wy))
                    gpy += gv * (wz * wx if (corner >> 1) & 1 else -(wz * wx))
                    gpz += gv * (wy * wx if (corner >> 2) & 1 else -(wy * wx))
        if WANT_POINTS:
            tl.store(grad_points + index64 * 3, gpx, mask=valid)
            tl.store(grad_points + index64 * 3 + 1, gpy, mask=valid)
            tl.store(grad_points + index64 * 3 + 2, gpz, mask=valid)


def _constants(table_size: int, device) -> torch.Tensor:
    # int64 on the device: Triton would type the 32-bit primes as uint32 if passed as Python ints
    return torch.tensor([table_size - 1, _PRIME_Y, _PRIME_Z], dtype=torch.int64, device=device)


def _block(count: int) -> int:
    # the interpreter pays per program and per op, not per lane: few wide programs there
    return min(4096, triton.next_power_of_2(max(count, 16))) if interpreted() else _BLOCK


class _TritonLookup(torch.autograd.Function):
    """Features [P, L · F]; the backward recomputes the corners (nothing per point is stored)."""

    @staticmethod
    def forward(ctx, points, table, scales, resolutions, offsets, num_dense, table_size):
        points, table = points.detach().contiguous(), table.detach().contiguous()
        levels, features = scales.shape[0], table.shape[1]
        out = torch.empty(points.shape[0], levels * features, dtype=torch.float32, device=points.device)
        constants = _constants(table_size, points.device)
        block = _block(points.shape[0])
        if points.shape[0]:  # an empty grid is not a valid launch
            _forward_kernel[(triton.cdiv(points.shape[0], block),)](
                points, table, scales, resolutions, offsets, constants, out, points.shape[0], num_dense,
                LEVELS=levels, FEATURES=features, FEATURES_POW2=triton.next_power_of_2(features), BLOCK=block)
        ctx.save_for_backward(points, table, scales, resolutions, offsets, constants)
        ctx.num_dense = num_dense
        return out

    @staticmethod
    def backward(ctx, grad_out):
        points, table, scales, resolutions, offsets, constants = ctx.saved_tensors
        want_points, want_table = ctx.needs_input_grad[0], ctx.needs_input_grad[1]
        if not (want_points or want_table):
            return None, None, None, None, None, None, None
        grad_out = grad_out.to(torch.float32).contiguous()
        grad_table = torch.zeros_like(table) if want_table else torch.empty(1, device=table.device)
        grad_points = torch.empty_like(points) if want_points else torch.empty(1, device=points.device)
        block = _block(points.shape[0])
        if points.shape[0]:
            _backward_kernel[(triton.cdiv(points.shape[0], block),)](
                points, table, scales, resolutions, offsets, constants, grad_out, grad_table, grad_points,
                points.shape[0], ctx.num_dense, LEVELS=scales.shape[0], FEATURES=table.shape[1],
                FEATURES_POW2=triton.next_power_of_2(table.shape[1]), BLOCK=block,
                WANT_TABLE=want_table, WANT_POINTS=want_points)
        return (grad_points if want_points else None, grad_table if want_table else None,
                None, None, None, None, None)


def fused_lookup(points: torch.Tensor, table: torch.Tensor, scales: torch.Tensor, resolutions: torch.Tensor,
                 offsets: torch.Tensor, num_dense: int, table_size: int) -> torch.Tensor:
    """[P, 3] float32 points in [0, 1]³ -> [P, L · F] features (differentiable w.r.t. both).

    Points, table and the level tensors on one device: CUDA, or the CPU under ``TRITON_INTERPRET=1``.
    """
    return _TritonLookup.apply(points, table, scales, resolutions, offsets, num_dense, table_size)
