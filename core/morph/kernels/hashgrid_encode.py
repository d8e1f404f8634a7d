"""Fused CPU kernels of the hash-grid lookup (numba), used by ``HashGridEncoding`` when numba is installed.

The torch formulation materialises 128 indices, weights and gathered rows per point; at 30k
points that is ~100 MB of memory traffic per pass and 0.4–0.7 s for forward + backward on a
shared 2-core CPU. These loops compute each corner's index and weight in registers and touch
the table once per corner (level by level, so one level's slice stays in cache); the point
gradient comes from the trilinear Jacobian taken during the forward pass, so the backward only
scatters into the table. They compute what the torch path computes (same float32 arithmetic,
same hash): ``tests/render/test_field.py``.

Threads, deterministically. The forward pass splits the points between threads (every point's
outputs and Jacobian rows are its own, each computed level by level in the same order); the
backward pass runs the levels in parallel, each one start to finish in one thread, writing only
its own table rows (every level owns a disjoint slice of the table); the point gradient sums
over levels in level order, with the points split between threads. So every output element is
produced by the same sequence of float operations whatever the thread count or the scheduling:
results are bit-identical with 1 or N threads (``tests/render/test_field.py``).

The threads are Python threads running the ``nogil`` kernels, not numba's ``parallel=True``.
numba's parallel loops reverted once because resume after Ctrl-C stopped being bit-identical,
and the cause was not the kernel: numba's default threading layer here is OpenMP, which shares
torch's ``libgomp`` and calls ``omp_set_num_threads(numba threads)`` when it launches, silently
changing torch's own intra-op thread count (1 -> 2) from the first field evaluation on. A run's
first step then ran part of its torch ops with 1 thread and a resumed run with 2, and torch's
parallel reductions round differently (reproduced: a 128² tiny run, Ctrl-C after step 0, resumed:
loss 93351.828 vs 93351.836 with that kernel, identical with these). Python threads leave torch's
settings alone.

Memory: each level's slice of the table is first swept in address order (the hardware
prefetcher streams it into cache), and the rows of the corners ``PREFETCH_AHEAD`` points ahead are
requested with LLVM's prefetch hint while the current point is computed.

Speed: the hashed levels are bound by memory latency (random rows of a 4 MB slice per level).
The albedo field's forward + backward over a 4-view 256² frame (31k points, MLP included;
``morph bench render``) takes 28–44 ms with 2 threads on a shared 2-core VM, depending on what
else the host runs, against about 300 ms for the torch formulation.
"""

from __future__ import annotations

import sys
import threading
import weakref

import numpy as np
import torch

from ..threads import run_parallel

try:
    import numba
except ImportError:  # optional: the torch path serves without it
    numba = None

#: points ahead whose corner rows a kernel asks the cache for while it computes the current one
PREFETCH_AHEAD = 8

__all__ = ["fused_lookup", "TableGradientReport", "get_num_threads", "set_num_threads"]

# numpy scalars, so the kernels' hash arithmetic stays unsigned (a Python int would mix in int64)
_PRIME_Y, _PRIME_Z = np.uint32(2654435761), np.uint32(805459861)

_threads: int | None = None  # None: follow torch.get_num_threads()
_buffer_lock = threading.Lock()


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
    run_parallel(task, items, get_num_threads())


if numba is not None:
    @numba.njit(cache=True, nogil=True, inline="always")
    def _corners(x, y, z, scale, base, resolution, dense, mask):
        """The 8 table rows (corner bits z, y, x) of a point's voxel on one level, and its fractions.

        Returned as scalars, not written to an array: stores into arrays that may alias the
        table made the compiler reload them after every table access (about 2x slower).
        """
        half = np.float32(0.5)
        px, py, pz = x * scale + half, y * scale + half, z * scale + half
        # points are clamped to [0, 1], so p >= ½ but for NaN (a collapsed shape): read a valid
        # row instead of an arbitrary address (the step is skipped as non-finite anyway)
        if not px >= half:
            px = half
        if not py >= half:
            py = half
        if not pz >= half:
            pz = half
        fx, fy, fz = np.floor(px), np.floor(py), np.floor(pz)
        gx, gy, gz = np.uint32(np.int32(fx)), np.uint32(np.int32(fy)), np.uint32(np.int32(fz))
        fx, fy, fz = px - fx, py - fy, pz - fz
        gx1 = gx + np.uint32(1)
        if dense:
            y0 = gy * resolution
            y1 = y0 + resolution
            z0 = gz * resolution * resolution
            z1 = z0 + resolution * resolution
            r0, r1, r2, r3 = gx + y0 + z0, gx1 + y0 + z0, gx + y1 + z0, gx1 + y1 + z0
            r4, r5, r6, r7 = gx + y0 + z1, gx1 + y0 + z1, gx + y1 + z1, gx1 + y1 + z1
        else:  # the spatial hash; only the low bits survive the mask, so uint32 products suffice
            y0 = gy * _PRIME_Y
            y1 = y0 + _PRIME_Y
            z0 = gz * _PRIME_Z
            z1 = z0 + _PRIME_Z
            r0, r1 = (gx ^ y0 ^ z0) & mask, (gx1 ^ y0 ^ z0) & mask
            r2, r3 = (gx ^ y1 ^ z0) & mask, (gx1 ^ y1 ^ z0) & mask
            r4, r5 = (gx ^ y0 ^ z1) & mask, (gx1 ^ y0 ^ z1) & mask
            r6, r7 = (gx ^ y1 ^ z1) & mask, (gx1 ^ y1 ^ z1) & mask
        return (base + r0, base + r1, base + r2, base + r3, base + r4, base + r5, base + r6, base + r7,
                fx, fy, fz)

    @numba.njit(cache=True, nogil=True, inline="always")
    def _prefetch_rows(flat, start, stop):
        """Read one value per 64-byte line of flat[start:stop] in address order; returns their sum.

        The accesses of a hashed level are random over its whole slice (4 MB at the defaults),
        which on a cold cache costs one memory latency per line; a sequential sweep first lets
        the hardware prefetcher stream the slice into cache at full bandwidth.
        """
        total = np.float32(0.0)
        for at in range(start, stop, 16):
            total += flat[at]
        return total

    @numba.njit(cache=True, nogil=True, inline="always")
    def _sweep_share(flat, start, stop, share, shares):
        """``_prefetch_rows`` over part ``share`` of ``shares`` of flat[start:stop]: the threads that
        split a level's points sweep its slice once between them, not once each."""
        length = stop - start
        return _prefetch_rows(flat, start + length * share // shares, start + length * (share + 1) // shares)

    @numba.njit(cache=True, nogil=True, inline="always")
    def _level_constants(scales, resolutions, offsets, num_dense, table_size, level):
        """(hash mask, scale, first row, resolution, dense?) of one level, typed for ``_corners``."""
        return (np.uint32(table_size - 1), scales[level], np.uint32(offsets[level]), np.uint32(resolutions[level]),
                level < num_dense)

    @numba.njit(cache=True, nogil=True, inline="always")
    def _level_end(offsets, rows, level):
        return offsets[level + 1] if level + 1 < offsets.shape[0] else rows

    def _prefetch_intrinsic(write: bool):
        """An intrinsic ``(array, index) -> None``: LLVM's ``prefetch`` of array[index]'s cache line.

        numba has no prefetch of its own. The hashed levels' rows are random reads (and, in the
        backward pass, random read-modify-writes) over a slice that mostly misses the caches:
        out-of-order execution overlaps only the misses of the next point or two; asking for the
        corners ``PREFETCH_AHEAD`` points ahead lets more of them overlap (on the 37k points of a
        256² step, the forward pass 4 % faster with two threads and 12–15 % with one, on a cold
        cache). A hint only: results are unchanged.
        """
        from llvmlite import binding, ir
        from numba.core import types
        from numba.extending import intrinsic

        # LLVM 15 made pointers opaque and renamed the intrinsic's overload
        name = "llvm.prefetch.p0" if binding.llvm_version_info[0] >= 15 else "llvm.prefetch.p0i8"

        @intrinsic
        def prefetch(typingctx, array, index):
            def codegen(context, builder, signature, args):
                data = context.make_array(signature.args[0])(context, builder, args[0]).data
                byte_pointer = ir.IntType(8).as_pointer()
                i32 = ir.IntType(32)
                function_type = ir.FunctionType(ir.VoidType(), [byte_pointer, i32, i32, i32])
                function = builder.module.globals.get(name) or ir.Function(builder.module, function_type, name=name)
                address = builder.bitcast(builder.gep(data, [args[1]]), byte_pointer)
                # (address, read 0 / write 1, locality 3 = keep in all levels, data cache 1)
                builder.call(function, [address, ir.Constant(i32, int(write)), ir.Constant(i32, 3), ir.Constant(i32, 1)])
                return context.get_dummy_value()

            return types.void(array, types.intp), codegen

        return prefetch

    _prefetch_read, _prefetch_write = _prefetch_intrinsic(False), _prefetch_intrinsic(True)

    @numba.njit(cache=True, nogil=True, inline="always")
    def _prefetch_point(points, j, flat, features, scale, base, resolution, dense, mask, write):
        """Ask the cache for point j's 8 corner rows of a hashed level (a dense one is small: cached)."""
        if not dense and j < points.shape[0]:
            r0, r1, r2, r3, r4, r5, r6, r7, _, _, _ = _corners(points[j, 0], points[j, 1], points[j, 2],
                                                               scale, base, resolution, dense, mask)
            if write:
                for r in (r0, r1, r2, r3, r4, r5, r6, r7):
                    _prefetch_write(flat, np.intp(r) * features)
            else:
                for r in (r0, r1, r2, r3, r4, r5, r6, r7):
                    _prefetch_read(flat, np.intp(r) * features)


def _make_level_kernels(features: int):
    """The per-level kernels for ``features`` values per table row, a compile-time constant.

    The table is passed flat ([rows · F]): with F known to the compiler the feature loop unrolls
    and a corner's F values load together; a run-time F (``table[row, f]`` with the row length
    read from the array) cost 10–35 % more per level here. numba caches each F's machine code
    separately (its cache key includes a closure's constants).
    """
    F = features

    @numba.njit(cache=True, nogil=True)
    def forward_level(points, flat, scales, resolutions, offsets, num_dense, table_size, out, level, share, shares):
        """One level: out[:, level · F : (level + 1) · F], trilinear along x, then y, then z.

        Returns the prefetch sweep's sum (returned so that the sweep is not optimised away).
        """
        rows = flat.shape[0] // F
        warm = _sweep_share(flat, offsets[level] * F, _level_end(offsets, rows, level) * F, share, shares)
        one = np.float32(1.0)
        mask, scale, base, resolution, dense = _level_constants(scales, resolutions, offsets, num_dense, table_size,
                                                                level)
        column = level * F
        for i in range(points.shape[0]):
            _prefetch_point(points, i + PREFETCH_AHEAD, flat, F, scale, base, resolution, dense, mask, False)
            r0, r1, r2, r3, r4, r5, r6, r7, fx, fy, fz = _corners(points[i, 0], points[i, 1], points[i, 2],
                                                                  scale, base, resolution, dense, mask)
            a0, a1, a2, a3 = np.intp(r0) * F, np.intp(r1) * F, np.intp(r2) * F, np.intp(r3) * F
            a4, a5, a6, a7 = np.intp(r4) * F, np.intp(r5) * F, np.intp(r6) * F, np.intp(r7) * F
            ex, ey, ez = one - fx, one - fy, one - fz
            for f in range(F):
                x0 = flat[a0 + f] * ex + flat[a1 + f] * fx
                x1 = flat[a2 + f] * ex + flat[a3 + f] * fx
                x2 = flat[a4 + f] * ex + flat[a5 + f] * fx
                x3 = flat[a6 + f] * ex + flat[a7 + f] * fx
                out[i, column + f] = (x0 * ey + x1 * fy) * ez + (x2 * ey + x3 * fy) * fz
        return warm

    @numba.njit(cache=True, nogil=True)
    def backward_table_level(points, scales, resolutions, offsets, num_dense, table_size, grad_out, grad_flat,
                             zero_first, level):
        """Scatter grad_out's level columns into this level's own rows of the flat table gradient.

        ``zero_first``: zero the level's rows here first (a reused buffer): in this thread, just
        before the scatter, so the zeroing runs in parallel and leaves the slice in cache.

        Returns whether the level's rows are all finite, exactly and without reading them again:
        a non-finite g makes every one of its 8 contributions non-finite (the weights lie in
        [0, 1], and inf · 0 is NaN), and finite ones of at most ``largest`` in magnitude cannot
        overflow a row's sum of at most 8 · P terms while 16 · P · largest stays below float32's
        range; past that bound (never in practice) the rows are checked one by one.
        """
        one = np.float32(1.0)
        mask, scale, base, resolution, dense = _level_constants(scales, resolutions, offsets, num_dense, table_size,
                                                                level)
        rows = grad_flat.shape[0] // F
        start, end = offsets[level] * F, _level_end(offsets, rows, level) * F
        if zero_first:  # also brings the slice into cache
            grad_flat[start:end] = 0.0
        else:
            _prefetch_rows(grad_flat, start, end)
        column = level * F
        poison = np.float32(0.0)  # g − g is 0 for a finite g and NaN otherwise, and NaN stays NaN
        largest = np.float32(0.0)
        for i in range(points.shape[0]):
            _prefetch_point(points, i + PREFETCH_AHEAD, grad_flat, F, scale, base, resolution, dense, mask, True)
            r0, r1, r2, r3, r4, r5, r6, r7, fx, fy, fz = _corners(points[i, 0], points[i, 1], points[i, 2],
                                                                  scale, base, resolution, dense, mask)
            a0, a1, a2, a3 = np.intp(r0) * F, np.intp(r1) * F, np.intp(r2) * F, np.intp(r3) * F
            a4, a5, a6, a7 = np.intp(r4) * F, np.intp(r5) * F, np.intp(r6) * F, np.intp(r7) * F
            ex, ey, ez = one - fx, one - fy, one - fz
            for f in range(F):  # per table entry the corners still add in order 0..7
                g = grad_out[i, column + f]
                poison += g - g
                largest = max(largest, abs(g))
                gz0, gz1 = g * ez, g * fz
                g00, g01, g10, g11 = gz0 * ey, gz0 * fy, gz1 * ey, gz1 * fy
                grad_flat[a0 + f] += g00 * ex
                grad_flat[a1 + f] += g00 * fx
                grad_flat[a2 + f] += g01 * ex
                grad_flat[a3 + f] += g01 * fx
                grad_flat[a4 + f] += g10 * ex
                grad_flat[a5 + f] += g10 * fx
                grad_flat[a6 + f] += g11 * ex
                grad_flat[a7 + f] += g11 * fx
        if poison != 0.0:  # NaN: some g was not finite
            return False
        if np.float64(largest) * 16.0 * points.shape[0] < 3.0e38:
            return True
        for at in range(start, end):
            if not np.isfinite(grad_flat[at]):
                return False
        return True

    @numba.njit(cache=True, nogil=True)
    def forward_jacobian_level(points, flat, scales, resolutions, offsets, num_dense, table_size, out, jacobian,
                               level, share, shares):
        """``forward_level`` that also writes jacobian[level] [P, F, 3], d feature / d fraction.

        Taken here, while the level's rows are in cache: computed in the backward pass instead,
        the rows had to come from memory a third time, which cost more than this Jacobian does.
        A kernel of its own rather than a flag: flags inside the loop made numba's code 2x slower.
        """
        rows = flat.shape[0] // F
        warm = _sweep_share(flat, offsets[level] * F, _level_end(offsets, rows, level) * F, share, shares)
        one = np.float32(1.0)
        mask, scale, base, resolution, dense = _level_constants(scales, resolutions, offsets, num_dense, table_size,
                                                                level)
        column = level * F
        for i in range(points.shape[0]):
            _prefetch_point(points, i + PREFETCH_AHEAD, flat, F, scale, base, resolution, dense, mask, False)
            r0, r1, r2, r3, r4, r5, r6, r7, fx, fy, fz = _corners(points[i, 0], points[i, 1], points[i, 2],
                                                                  scale, base, resolution, dense, mask)
            a0, a1, a2, a3 = np.intp(r0) * F, np.intp(r1) * F, np.intp(r2) * F, np.intp(r3) * F
            a4, a5, a6, a7 = np.intp(r4) * F, np.intp(r5) * F, np.intp(r6) * F, np.intp(r7) * F
            ex, ey, ez = one - fx, one - fy, one - fz
            for f in range(F):
                v0, v1, v2, v3 = flat[a0 + f], flat[a1 + f], flat[a2 + f], flat[a3 + f]
                v4, v5, v6, v7 = flat[a4 + f], flat[a5 + f], flat[a6 + f], flat[a7 + f]
                x0, x1, x2, x3 = v0 * ex + v1 * fx, v2 * ex + v3 * fx, v4 * ex + v5 * fx, v6 * ex + v7 * fx
                y0, y1 = x0 * ey + x1 * fy, x2 * ey + x3 * fy
                out[i, column + f] = y0 * ez + y1 * fz
                jacobian[level, i, f, 0] = ((v1 - v0) * ey + (v3 - v2) * fy) * ez + ((v5 - v4) * ey + (v7 - v6) * fy) * fz
                jacobian[level, i, f, 1] = (x1 - x0) * ez + (x3 - x2) * fz
                jacobian[level, i, f, 2] = y1 - y0
        return warm

    return forward_level, forward_jacobian_level, backward_table_level


if numba is not None:
    @numba.njit(cache=True, nogil=True)
    def _backward_points(scales, grad_out, jacobian, grad_points, start, stop):
        """grad_points[start:stop] = Σ over levels (in order) of grad_out · scale · Jacobian."""
        levels, features = jacobian.shape[0], jacobian.shape[2]
        for i in range(start, stop):
            x = y = z = np.float32(0.0)
            for level in range(levels):  # d fraction / d point = the level's scale
                for f in range(features):
                    g = grad_out[i, level * features + f] * scales[level]
                    x += g * jacobian[level, i, f, 0]
                    y += g * jacobian[level, i, f, 1]
                    z += g * jacobian[level, i, f, 2]
            grad_points[i, 0], grad_points[i, 1], grad_points[i, 2] = x, y, z


_level_kernels: dict[int, tuple] = {}


def level_kernels(features: int) -> tuple:
    """(forward_level, forward_jacobian_level, backward_table_level) for ``features`` per row."""
    kernels = _level_kernels.get(features)
    if kernels is None:
        kernels = _level_kernels[features] = _make_level_kernels(features)
    return kernels


if numba is not None:  # the default (the thesis' 2 features per level), module attributes for uncached_kernels()
    _forward_level, _forward_jacobian_level, _backward_table_level = level_kernels(2)


def _level_order(levels: int, num_dense: int) -> list[int]:
    """Hashed levels (large, cache-missing slices) first, so the cheap dense ones fill the gaps."""
    return list(range(num_dense, levels)) + list(range(num_dense))


def _forward(points_np, table_np, scales_np, resolutions_np, offsets_np, num_dense, table_size, want_jacobian):
    """Features [P, L · F] and, when wanted, the Jacobian [L, P, F, 3] (else None).

    Split by points, not by levels: every thread walks the levels in the same order over its
    own points, so the threads read the same level's slice of the table at about the same
    time and share it in cache (level-parallel, two threads needed two slices at once). Each
    point's outputs are its own, so the split changes no value.
    """
    levels, features = scales_np.shape[0], table_np.shape[1]
    count = points_np.shape[0]
    out = np.empty((count, levels * features), dtype=np.float32)
    jacobian = None
    if want_jacobian:  # [L, P, F, 3], 12 MB at 256²: reused like the table gradient (no page faults)
        shape = (levels, count, features, 3)
        jacobian = _free_buffer(("jacobian",), int(np.prod(shape)), zeroed=False)[0].reshape(shape)
    chunks = max(1, min(get_num_threads(), count // 1024))
    bounds = [count * k // chunks for k in range(chunks + 1)]
    forward_level, forward_jacobian_level, _ = level_kernels(features)
    flat = table_np.reshape(-1)

    def chunk_forward(k: int) -> None:
        part = slice(bounds[k], bounds[k + 1])
        for level in range(levels):
            if want_jacobian:
                forward_jacobian_level(points_np[part], flat, scales_np, resolutions_np, offsets_np, num_dense,
                                       table_size, out[part], jacobian[:, part], level, k, chunks)
            else:
                forward_level(points_np[part], flat, scales_np, resolutions_np, offsets_np, num_dense,
                              table_size, out[part], level, k, chunks)

    _run_parallel(chunk_forward, list(range(chunks)))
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
    with _buffer_lock:
        buffer = _grad_buffers.get(key)
        # references: the dict, ``buffer`` here and getrefcount's argument; a view (a returned
        # tensor, a saved Jacobian) holds one more, so a buffer in use is never handed out twice
        if buffer is not None and buffer.shape[0] >= size and sys.getrefcount(buffer) <= 3:
            return buffer[:size], True
        capacity = size if zeroed else size + size // 4  # point counts vary from step to step
        buffer = np.zeros(capacity, dtype=np.float32) if zeroed else np.empty(capacity, dtype=np.float32)
        _grad_buffers[key] = buffer
        return buffer[:size], False


class TableGradientReport:
    """What the backward found about the table gradient it wrote: whether every entry is finite.

    The encoding owns one and passes it to :func:`fused_lookup`; the backward records into it, and
    the step's finiteness check (``RunState.finite``, through ``HashGridEncoding.gradient_finiteness``)
    reads it instead of summing the table gradient again (48 MiB at the defaults: 2.6–3 ms on one
    thread, 8 ms on two, against the ~93 ms that ``morph bench`` measured for a 256² step without the
    diffusion model).

    The record holds the gradient's address, shape and version counter, so an in-place change
    afterwards (an accumulation into ``.grad``, a clip) voids it, and a weak reference to the
    array that owns the memory, so it dies with the memory (a later tensor at that address is not
    covered). A copy of the encoding (``deepcopy``, pickling) starts with no record.
    """

    def __init__(self) -> None:
        self._record: tuple | None = None

    def record(self, gradient: torch.Tensor, owner: np.ndarray, finite: bool) -> None:
        base = owner if owner.base is None else owner.base
        self._record = (gradient.data_ptr(), tuple(gradient.shape), gradient._version, weakref.ref(base), bool(finite))

    def finite(self, gradient: torch.Tensor) -> bool | None:
        """Whether every entry of ``gradient`` is finite, if it is the one recorded, unchanged; else None."""
        record = self._record
        if record is None or gradient.device.type != "cpu" or gradient.is_sparse:
            return None
        address, shape, version, owner, finite = record
        if gradient.data_ptr() != address or tuple(gradient.shape) != shape or gradient._version != version \
                or owner() is None:
            return None
        return finite

    def __getstate__(self) -> dict:
        return {"_record": None}


class _FusedLookup(torch.autograd.Function):
    """Features [P, L · F]; the point gradient comes from a Jacobian taken during the forward."""

    @staticmethod
    def forward(ctx, points, table, scales, resolutions, offsets, num_dense, table_size, report):
        out, jacobian = _forward(points.detach().contiguous().numpy(), table.detach().numpy(), scales.numpy(),
                                 resolutions.numpy(), offsets.numpy(), num_dense, table_size, ctx.needs_input_grad[0])
        ctx.save_for_backward(points, scales, resolutions, offsets)
        ctx.jacobian = jacobian
        ctx.num_dense, ctx.table_size, ctx.table_shape = num_dense, table_size, tuple(table.shape)
        ctx.report = report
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
            backward_table_level, flat = level_kernels(ctx.table_shape[1])[2], table_np.reshape(-1)
            finite = {}

            def scatter(level: int) -> None:
                finite[level] = backward_table_level(points_np, scales_np, resolutions_np, offsets_np, ctx.num_dense,
                                                     ctx.table_size, grad_np, flat, reused, level)

            _run_parallel(scatter, _level_order(scales_np.shape[0], ctx.num_dense))
            grad_table = torch.from_numpy(table_np)
            if ctx.report is not None:  # the step's finiteness check need not read these 50 MB again
                ctx.report.record(grad_table, table_np, all(finite.values()))
        if want_points:
            points_grad_np = np.empty(tuple(points.shape), dtype=np.float32)
            count = points_np.shape[0]
            chunks = max(1, min(get_num_threads(), count // 4096))
            bounds = [count * k // chunks for k in range(chunks + 1)]
            _run_parallel(lambda k: _backward_points(scales_np, grad_np, ctx.jacobian, points_grad_np,
                                                     bounds[k], bounds[k + 1]), list(range(chunks)))
            grad_points = torch.from_numpy(points_grad_np)
        ctx.jacobian = None  # its buffer is free for the next step's forward pass
        return grad_points, grad_table, None, None, None, None, None, None


def fused_lookup(points: torch.Tensor, table: torch.Tensor, scales: torch.Tensor, resolutions: torch.Tensor,
                 offsets: torch.Tensor, num_dense: int, table_size: int,
                 report: TableGradientReport | None = None) -> torch.Tensor:
    """[P, 3] float32 CPU points in [0, 1]³ -> [P, L · F] features (differentiable w.r.t. both);
    the backward records the table gradient's finiteness into ``report``."""
    if torch.is_grad_enabled() and (points.requires_grad or table.requires_grad):
        return _FusedLookup.apply(points, table, scales, resolutions, offsets, num_dense, table_size, report)
    out, _ = _forward(points.detach().contiguous().numpy(), table.detach().numpy(), scales.numpy(),
                      resolutions.numpy(), offsets.numpy(), num_dense, table_size, False)
    return torch.from_numpy(out)
