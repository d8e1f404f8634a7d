"""Bilinear upsampling of a channels-last grid as compiled CPU loops (numba), with its adjoint.

Why by hand: the background field is evaluated on a 64² grid per view and upsampled to the
render's size (:func:`morph.render.pipeline._background_image`). torch's ``upsample_bilinear2d`` wants
channels-first images, so the upsampled [V, H, W, 3] colours took two permuted copies, and its
CPU backward is a slow scatter (about 12 ms forward + backward at 4 × 256² on two cores,
against about 1 ms here). The sampling is torch's ``align_corners=False`` rule: source
coordinate ``(dst + ½) · in / out − ½``, clamped at 0, the upper neighbour clamped to the edge
(``tests/render/test_pipeline.py`` compares with ``torch.nn.functional.interpolate``).

Both passes are separable: along x on the coarse rows, then along y (the adjoint in the reverse
order), each view on its own thread, every sum in a fixed order: deterministic on any thread count.
"""

from __future__ import annotations

import numpy as np
import torch

from ..threads import run_parallel

try:
    import numba
except ImportError:  # optional: torch's interpolate serves without it
    numba = None

__all__ = ["upsample_bilinear"]



def _taps(size_in: int, size_out: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per output index: lower source index, upper source index, weight of the upper one (float64 rule,
    float32 weights as torch's CPU kernel computes them)."""
    scale = np.float32(size_in / size_out)
    source = np.maximum(np.float32(0.0), scale * (np.arange(size_out, dtype=np.float32) + np.float32(0.5))
                        - np.float32(0.5)).astype(np.float32)
    low = np.minimum(np.floor(source).astype(np.int64), size_in - 1)
    high = np.minimum(low + 1, size_in - 1)
    return low, high, (source - low.astype(np.float32)).astype(np.float32)


if numba is not None:
    @numba.njit(cache=True, nogil=True)
    def _forward_view(grid, y_low, y_high, y_weight, x_low, x_high, x_weight, out):
        """out [H, W, C] from grid [h, w, C] of one view, separably: each coarse row along x once
        ([h, W·C]), then every output row as a blend of two of those (contiguous, vectorised).

        The floats are the ones of the direct formula ``(1 − wy) · top + wy · bottom`` with
        ``top``/``bottom`` blended along x: 1/4 of its multiplications at 64² → 256².
        """
        one = np.float32(1.0)
        channels = out.shape[2]
        rows = np.empty((grid.shape[0], out.shape[1] * channels), dtype=out.dtype)
        for j in range(grid.shape[0]):
            for x in range(out.shape[1]):
                x0, x1, wx = x_low[x], x_high[x], x_weight[x]
                for c in range(channels):
                    rows[j, x * channels + c] = (one - wx) * grid[j, x0, c] + wx * grid[j, x1, c]
        flat = out.reshape(out.shape[0], out.shape[1] * channels)
        for y in range(out.shape[0]):
            top, bottom, wy = rows[y_low[y]], rows[y_high[y]], y_weight[y]
            line = flat[y]
            for k in range(line.shape[0]):
                line[k] = (one - wy) * top[k] + wy * bottom[k]

    @numba.njit(cache=True, nogil=True)
    def _backward_view(grad_out, y_low, y_high, y_weight, x_low, x_high, x_weight, grad_grid):
        """grad_grid [h, w, C] += the adjoint of _forward_view: the vertical blend's (output rows in
        order), then the horizontal one's (coarse rows, then columns, in order)."""
        one = np.float32(1.0)
        channels = grad_out.shape[2]
        width = grad_out.shape[1] * channels
        rows = np.zeros((grad_grid.shape[0], width), dtype=grad_grid.dtype)
        flat = grad_out.reshape(grad_out.shape[0], width)
        for y in range(grad_out.shape[0]):
            top, bottom, wy = rows[y_low[y]], rows[y_high[y]], y_weight[y]
            line = flat[y]
            for k in range(width):
                top[k] += (one - wy) * line[k]
            for k in range(width):
                bottom[k] += wy * line[k]
        for j in range(grad_grid.shape[0]):
            for x in range(grad_out.shape[1]):
                x0, x1, wx = x_low[x], x_high[x], x_weight[x]
                for c in range(channels):
                    g = rows[j, x * channels + c]
                    grad_grid[j, x0, c] += (one - wx) * g
                    grad_grid[j, x1, c] += wx * g


class _Upsample(torch.autograd.Function):
    @staticmethod
    def forward(ctx, grid, height, width, threads):
        coarse = grid.detach().contiguous().numpy()
        taps = _taps(coarse.shape[1], height) + _taps(coarse.shape[2], width)
        out = np.empty((coarse.shape[0], height, width, coarse.shape[3]), dtype=np.float32)
        run_parallel(lambda view: _forward_view(coarse[view], *taps, out[view]), list(range(coarse.shape[0])), threads)
        ctx.taps, ctx.shape, ctx.threads = taps, coarse.shape, threads
        return torch.from_numpy(out)

    @staticmethod
    def backward(ctx, grad_out):
        gradient = grad_out.detach().to(torch.float32).contiguous().numpy()
        grad_grid = np.zeros(ctx.shape, dtype=np.float32)
        # each view scatters into its own coarse grid only: deterministic on any number of threads
        run_parallel(lambda view: _backward_view(gradient[view], *ctx.taps, grad_grid[view]),
                     list(range(ctx.shape[0])), ctx.threads)
        return torch.from_numpy(grad_grid), None, None, None


def upsample_bilinear(grid: torch.Tensor, height: int, width: int, threads: int) -> torch.Tensor:
    """[V, h, w, C] float32 CPU -> [V, height, width, C], as ``interpolate(..., "bilinear", align_corners=False)``."""
    return _Upsample.apply(grid, height, width, threads)
