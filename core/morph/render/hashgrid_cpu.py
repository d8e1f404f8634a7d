"""Fused CPU kernels of the hash-grid lookup (numba), used by ``HashGridEncoding`` when numba is installed.

The torch formulation materialises 128 indices, weights and gathered rows per point; at 30k
points that is ~100 MB of memory traffic per pass and 0.4–0.7 s for forward + backward on a
shared 2-core CPU. These loops compute each corner's index and weight in registers and touch
the table once per corner (level by level, so one level's slice stays in cache); the point
gradient comes from the trilinear Jacobian taken during the forward pass, so the backward only
scatters into the table. They compute what the torch path computes (same float32 arithmetic,
same hash): ``tests/render/test_field.py``.

Threads, deterministically. The levels run in parallel, each one start to finish in one thread:
a level writes only its own output columns and Jacobian slice in the forward pass, and only its
own table rows (every level owns a disjoint slice of the table) in the backward pass; the point
gradient sums over levels in level order, with the points split between threads. So every
output element is produced by the same sequence of float operations whatever the thread count
or the scheduling: results are bit-identical with 1 or N threads (``tests/render/test_field.py``).

The threads are Python threads running the ``nogil`` kernels, not numba's ``parallel=True``.
numba's parallel loops reverted once because resume after Ctrl-C stopped being bit-identical,
and the cause was not the kernel: numba's default threading layer here is OpenMP, which shares
torch's ``libgomp`` and calls ``omp_set_num_threads(numba threads)`` when it launches, silently
changing torch's own intra-op thread count (1 -> 2) from the first field evaluation on. A run's
first step then ran part of its torch ops with 1 thread and a resumed run with 2, and torch's
parallel reductions round differently (reproduced: a 128² tiny run, Ctrl-C after step 0, resumed:
loss 93351.828 vs 93351.836 with that kernel, identical with these). Python threads leave torch's
settings alone.

Speed: the hashed levels are bound by memory latency (random rows of a 4 MB slice per level), so
two threads gain only where both cores are free: on the shared 2-core machine (load ≈ 2.7) the
albedo field's forward + backward over a 4-view 256² frame (31k points, MLP included) took 89 ms
serially and 64 ms with 2 threads (best of 12; medians 95 -> 74), and under heavy load nothing,
where the threads evict each other's slices from the cache.
"""

from __future__ import annotations

import os
import sys
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import torch

try:
    import numba
except ImportError:  # optional: the torch path serves without it
    numba = None

__all__ = ["available", "fused_lookup", "get_num_threads", "set_num_threads"]

_PRIME_Y, _PRIME_Z = 2654435761, 805459861

_threads: int | None = None  # None: follow torch.get_num_threads()
_pool: ThreadPoolExecutor | None = None
_pool_size = 0
_pool_lock = threading.Lock()


def _forget_pool() -> None:
    global _pool, _pool_size
    _pool, _pool_size = None, 0  # a forked child has none of the parent's threads: start a new pool when needed


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_pool)


def available() -> bool:
    """True when numba is importable (``pip install numba``)."""
    return numba is not None


def set_num_threads(count: int | None) -> None:
    """Threads for the fused kernels; ``None`` (the default) follows ``torch.get_num_threads()``.

    Results do not depend on it (bit-identical for any count), only the speed does.
    """
    global _threads
    if count is not None and count < 1:
        from ..errors import ConfigError

        raise ConfigError(f"hash-grid threads must be >= 1, or None to follow torch's; got {count}")
    _threads = count


def get_num_threads() -> int:
    """Threads the fused kernels use now."""
    return _threads if _threads is not None else max(1, torch.get_num_threads())


def _run_parallel(task, items: list[int]) -> None:
    """``task(item)`` for every item on up to get_num_threads() threads, this one included.

    Dynamic: each thread takes the next item when it is free, so which thread runs an item varies;
    the results do not, since every item writes only its own outputs.
    """
    global _pool, _pool_size
    threads = min(get_num_threads(), len(items))
    if threads <= 1:
        for item in items:
            task(item)
        return
    with _pool_lock:
        if _pool is None or _pool_size < threads - 1:
            if _pool is not None:
                _pool.shutdown(wait=False)
            _pool, _pool_size = ThreadPoolExecutor(max_workers=threads - 1,
                                                   thread_name_prefix="morph-hashgrid"), threads - 1
        pool = _pool
    pending, lock = iter(items), threading.Lock()

    def drain() -> None:
        while True:
            with lock:
                item = next(pending, _DONE)
            if item is _DONE:
                return
            task(item)

    helpers = [pool.submit(drain) for _ in range(threads - 1)]
    try:
        drain()  # the calling thread works too rather than waiting
    finally:
        for helper in helpers:
            helper.result()  # re-raises a helper's exception here


_DONE = object()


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
    def _forward_level(points, table, scales, resolutions, offsets, num_dense, table_size, out, jacobian,
                       want_jacobian, level):
        """One level: out[:, level · F : (level + 1) · F] and jacobian[level] [P, F, 3] when wanted."""
        one = np.float32(1.0)
        mask = table_size - 1
        features = table.shape[1]
        rows = np.empty(8, dtype=np.int64)
        weights = np.empty(8, dtype=np.float32)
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
    def _backward_table_level(points, scales, resolutions, offsets, num_dense, table_size, grad_out,
                              grad_table, level, zero_first):
        """Scatter grad_out's level columns into this level's own rows of grad_table.

        ``zero_first``: zero the level's rows here first (a reused buffer): in this thread, just
        before the scatter, so the zeroing runs in parallel and leaves the slice in cache.
        """
        mask = table_size - 1
        features = grad_table.shape[1]
        base = offsets[level]
        if zero_first:
            end = offsets[level + 1] if level + 1 < offsets.shape[0] else grad_table.shape[0]
            grad_table[base:end] = 0.0
        rows = np.empty(8, dtype=np.int64)
        weights = np.empty(8, dtype=np.float32)
        for i in range(points.shape[0]):
            _voxel(points, i, scales[level], base, resolutions[level], level < num_dense, mask, rows, weights)
            # rows and weights in registers: after every store into grad_table the compiler would
            # otherwise reload them from their arrays (it cannot rule out aliasing); 23 % faster
            r0, r1, r2, r3, r4, r5, r6, r7 = rows[0], rows[1], rows[2], rows[3], rows[4], rows[5], rows[6], rows[7]
            w0, w1, w2, w3 = weights[0], weights[1], weights[2], weights[3]
            w4, w5, w6, w7 = weights[4], weights[5], weights[6], weights[7]
            for f in range(features):  # per table entry the corners still add in order 0..7
                g = grad_out[i, level * features + f]
                grad_table[r0, f] += w0 * g
                grad_table[r1, f] += w1 * g
                grad_table[r2, f] += w2 * g
                grad_table[r3, f] += w3 * g
                grad_table[r4, f] += w4 * g
                grad_table[r5, f] += w5 * g
                grad_table[r6, f] += w6 * g
                grad_table[r7, f] += w7 * g

    @numba.njit(cache=True, nogil=True)
    def _backward_points(scales, grad_out, jacobian, grad_points, start, stop):
        """grad_points[start:stop] = Σ over levels (in order) of grad_out · scale · Jacobian."""
        levels, features = jacobian.shape[0], jacobian.shape[2]
        for i in range(start, stop):
            for d in range(3):
                grad_points[i, d] = 0.0
            for level in range(levels):  # d fraction / d point = the level's scale
                for f in range(features):
                    g = grad_out[i, level * features + f] * scales[level]
                    for d in range(3):
                        grad_points[i, d] += g * jacobian[level, i, f, d]


def _level_order(levels: int, num_dense: int) -> list[int]:
    """Hashed levels (large, cache-missing slices) first, so the cheap dense ones fill the gaps."""
    return list(range(num_dense, levels)) + list(range(num_dense))


def _forward(points_np, table_np, scales_np, resolutions_np, offsets_np, num_dense, table_size, want_jacobian):
    levels, features = scales_np.shape[0], table_np.shape[1]
    out = np.empty((points_np.shape[0], levels * features), dtype=np.float32)
    if want_jacobian:  # [L, P, F, 3], 12 MB at 256²: reused like the table gradient (no page faults)
        shape = (levels, points_np.shape[0], features, 3)
        jacobian = _free_buffer(("jacobian",), int(np.prod(shape)), zeroed=False)[0].reshape(shape)
    else:
        jacobian = np.empty((1, 1, 1, 3), dtype=np.float32)
    _run_parallel(lambda level: _forward_level(points_np, table_np, scales_np, resolutions_np, offsets_np,
                                               num_dense, table_size, out, jacobian, want_jacobian, level),
                  _level_order(levels, num_dense))
    return out, jacobian


_grad_buffers: dict[tuple, np.ndarray] = {}  # _free_buffer's cache: key -> flat float32 buffer


def _table_gradient_buffer(shape: tuple) -> tuple[np.ndarray, bool]:
    """A [rows, F] float32 buffer for the table gradient and whether it is a reused one (not zeroed).

    A fresh ``np.zeros`` of the table (50 MB at the defaults) is a new mmap every step, whose
    ~12k pages the scatter then faults in (and the kernel zeroes) one by one; the gradient is
    dropped after every step (``zero_grad(set_to_none=True)``), so the previous step's buffer is
    free again and is reused, zeroed level by level inside the parallel kernel. Reused only when
    nothing else holds it: the tensor handed to autograd keeps a reference to its array, so while
    any ``.grad`` (or anything else) still views the old gradient, a fresh buffer is taken.
    """
    buffer, reused = _free_buffer(("table_gradient", shape), int(np.prod(shape)), zeroed=True)
    return buffer.reshape(shape), reused


def _free_buffer(key: tuple, size: int, zeroed: bool) -> tuple[np.ndarray, bool]:
    """[size] float32: the buffer cached under ``key`` when nothing else references it and it is
    large enough (then True: its contents are stale), else a new one (zero-filled when ``zeroed``)."""
    with _pool_lock:
        buffer = _grad_buffers.get(key)
        # references: the dict, ``buffer`` here and getrefcount's argument; a view (a returned
        # tensor, a saved Jacobian) holds one more, so a buffer in use is never handed out twice
        if buffer is not None and buffer.shape[0] >= size and sys.getrefcount(buffer) <= 3:
            return buffer[:size], True
        capacity = size if zeroed else size + size // 4  # point counts vary from step to step
        buffer = np.zeros(capacity, dtype=np.float32) if zeroed else np.empty(capacity, dtype=np.float32)
        _grad_buffers[key] = buffer
        return buffer[:size], False


class _FusedLookup(torch.autograd.Function):
    """Features [P, L · F]; the point gradient comes from a Jacobian taken during the forward."""

    @staticmethod
    def forward(ctx, points, table, scales, resolutions, offsets, num_dense, table_size):
        want_jacobian = ctx.needs_input_grad[0]
        out, jacobian = _forward(points.detach().contiguous().numpy(), table.detach().numpy(), scales.numpy(),
                                 resolutions.numpy(), offsets.numpy(), num_dense, table_size, want_jacobian)
        ctx.save_for_backward(points, scales, resolutions, offsets)
        ctx.jacobian = jacobian if want_jacobian else None
        ctx.num_dense, ctx.table_size, ctx.table_shape = num_dense, table_size, tuple(table.shape)
        return torch.from_numpy(out)

    @staticmethod
    def backward(ctx, grad_out):
        points, scales, resolutions, offsets = ctx.saved_tensors
        want_table, want_points = ctx.needs_input_grad[1], ctx.jacobian is not None
        points_np, scales_np = points.detach().contiguous().numpy(), scales.numpy()
        grad_np = grad_out.detach().to(torch.float32).contiguous().numpy()
        grad_table = grad_points = None
        if want_table:
            offsets_np, resolutions_np = offsets.numpy(), resolutions.numpy()
            table_np, reused = _table_gradient_buffer(ctx.table_shape)
            _run_parallel(lambda level: _backward_table_level(points_np, scales_np, resolutions_np, offsets_np,
                                                              ctx.num_dense, ctx.table_size, grad_np, table_np,
                                                              level, reused),
                          _level_order(scales_np.shape[0], ctx.num_dense))
            grad_table = torch.from_numpy(table_np)
        if want_points:
            points_grad_np = np.empty(tuple(points.shape), dtype=np.float32)
            count = points_np.shape[0]
            chunks = max(1, min(get_num_threads(), count // 4096))
            bounds = [count * k // chunks for k in range(chunks + 1)]
            _run_parallel(lambda k: _backward_points(scales_np, grad_np, ctx.jacobian, points_grad_np,
                                                     bounds[k], bounds[k + 1]), list(range(chunks)))
            grad_points = torch.from_numpy(points_grad_np)
        return grad_points, grad_table, None, None, None, None, None


def fused_lookup(points: torch.Tensor, table: torch.Tensor, scales: torch.Tensor, resolutions: torch.Tensor,
                 offsets: torch.Tensor, num_dense: int, table_size: int) -> torch.Tensor:
    """[P, 3] float32 CPU points in [0, 1]³ -> [P, L · F] features (differentiable w.r.t. both)."""
    if torch.is_grad_enabled() and (points.requires_grad or table.requires_grad):
        return _FusedLookup.apply(points, table, scales, resolutions, offsets, num_dense, table_size)
    out, _ = _forward(points.detach().contiguous().numpy(), table.detach().numpy(), scales.numpy(),
                      resolutions.numpy(), offsets.numpy(), num_dense, table_size, False)
    return torch.from_numpy(out)
