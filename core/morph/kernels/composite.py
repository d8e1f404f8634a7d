"""Compositing over the background with the silhouette blend, as compiled CPU loops (numba).

What :func:`morph.render.pipeline._compose` does with torch — fragment colours over the background, then each
silhouette pair's ``amount · (colour_inside − colour_outside)`` added to its target pixel — and
the channels-first ``rgb`` [V, 3, H, W] and ``alpha`` [V, 1, H, W] the renderer returns, in one
pass each way. Why by hand: in torch that is a pixel → fragment lookup table, four gathers, two
concatenations, an ``index_put_``, an ``index_add_`` and two strided copies to channels-first,
plus the backward of each (about 7 ms at 4 × 256² on two cores). The torch path stays the
reference and the CUDA path (``tests/render/test_pipeline.py`` compares images and gradients).

Deterministic: every loop runs on one thread in a fixed order (pairs in their order, as
``index_add_`` adds them on the CPU).
"""

from __future__ import annotations

import numpy as np
import torch

from .registry import as_numpy

try:
    import numba
except ImportError:  # optional: the torch formulation serves without it
    numba = None

__all__ = ["compose"]


if numba is not None:
    @numba.njit(cache=True, nogil=True)
    def _lookup(pixel, size):
        """[V·H·W] fragment index of each pixel, −1 where none."""
        table = np.full(size, -1, dtype=np.int64)
        for p in range(pixel.shape[0]):
            table[pixel[p]] = p
        return table

    @numba.njit(cache=True, nogil=True, inline="always")
    def _pair_colours(color, background, dense, lookup, inside, outside, k):
        """(inside rgb, outside rgb, outside alpha, outside fragment or −1) of pair k."""
        a = lookup[inside[k]]
        b = lookup[outside[k]]
        if b >= 0:
            return (color[a, 0], color[a, 1], color[a, 2], color[b, 0], color[b, 1], color[b, 2], 1.0, b)
        q = outside[k] if dense else 0
        return (color[a, 0], color[a, 1], color[a, 2], background[q, 0], background[q, 1], background[q, 2], 0.0, b)

    @numba.njit(cache=True, nogil=True)
    def _forward(color, background, dense, pixel, inside, outside, target, amount, rgb, alpha, lookup):
        """rgb [V, 3, H·W], alpha [V, H·W] (flat pixel = view · H·W + row · W + column)."""
        per_view = rgb.shape[2]
        for v in range(rgb.shape[0]):  # nested, not q // per_view: an integer division per pixel costs more
            for i in range(per_view):
                source = v * per_view + i if dense else 0
                rgb[v, 0, i], rgb[v, 1, i], rgb[v, 2, i] = background[source, 0], background[source, 1], background[source, 2]
                alpha[v, i] = 0
        for p in range(pixel.shape[0]):
            v, i = pixel[p] // per_view, pixel[p] % per_view
            rgb[v, 0, i], rgb[v, 1, i], rgb[v, 2, i] = color[p, 0], color[p, 1], color[p, 2]
            alpha[v, i] = 1
        for k in range(inside.shape[0]):
            r0, g0, b0, r1, g1, b1, a1, _ = _pair_colours(color, background, dense, lookup, inside, outside, k)
            s = amount[k]
            v, i = target[k] // per_view, target[k] % per_view
            rgb[v, 0, i] += s * (r0 - r1)
            rgb[v, 1, i] += s * (g0 - g1)
            rgb[v, 2, i] += s * (b0 - b1)
            alpha[v, i] += s * (1 - a1)

    @numba.njit(cache=True, nogil=True)
    def _backward(color, background, dense, pixel, inside, outside, target, amount, lookup, grad_rgb, grad_alpha,
                  grad_color, grad_background, grad_amount):
        per_view = grad_rgb.shape[2]
        # the background shows where no fragment was written
        for v in range(grad_rgb.shape[0]):
            for i in range(per_view):
                q = v * per_view + i
                if lookup[q] < 0:
                    source = q if dense else 0
                    for c in range(3):
                        grad_background[source, c] += grad_rgb[v, c, i]
        for p in range(pixel.shape[0]):
            v, i = pixel[p] // per_view, pixel[p] % per_view
            for c in range(3):
                grad_color[p, c] = grad_rgb[v, c, i]
        for k in range(inside.shape[0]):
            r0, g0, b0, r1, g1, b1, a1, b = _pair_colours(color, background, dense, lookup, inside, outside, k)
            s = amount[k]
            v, i = target[k] // per_view, target[k] % per_view
            gr, gg, gb, ga = grad_rgb[v, 0, i], grad_rgb[v, 1, i], grad_rgb[v, 2, i], grad_alpha[v, i]
            grad_amount[k] = gr * (r0 - r1) + gg * (g0 - g1) + gb * (b0 - b1) + ga * (1 - a1)
            a = lookup[inside[k]]
            grad_color[a, 0] += s * gr
            grad_color[a, 1] += s * gg
            grad_color[a, 2] += s * gb
            if b >= 0:
                grad_color[b, 0] -= s * gr
                grad_color[b, 1] -= s * gg
                grad_color[b, 2] -= s * gb
            else:
                q = outside[k] if dense else 0
                grad_background[q, 0] -= s * gr
                grad_background[q, 1] -= s * gg
                grad_background[q, 2] -= s * gb


class _Compose(torch.autograd.Function):
    @staticmethod
    def forward(ctx, color, background, pixel, inside, outside, target, amount, num_views, height, width):
        colours, dense = as_numpy(color), background.dim() == 2
        backdrop = as_numpy(background if dense else background.reshape(1, 3))
        indices = [as_numpy(t) for t in (pixel, inside, outside, target)]
        size = num_views * height * width
        lookup = _lookup(indices[0], size)
        rgb = np.empty((num_views, 3, height * width), dtype=colours.dtype)
        alpha = np.empty((num_views, height * width), dtype=colours.dtype)
        _forward(colours, backdrop, dense, *indices, as_numpy(amount), rgb, alpha, lookup)
        ctx.save_for_backward(color, background, pixel, inside, outside, target, amount)
        ctx.lookup, ctx.dense, ctx.views = lookup, dense, num_views
        shape = (num_views, 1, height, width)
        return torch.from_numpy(rgb).reshape(num_views, 3, height, width), torch.from_numpy(alpha).reshape(shape)

    @staticmethod
    def backward(ctx, grad_rgb, grad_alpha):
        color, background, pixel, inside, outside, target, amount = ctx.saved_tensors
        colours = as_numpy(color)
        backdrop = as_numpy(background if ctx.dense else background.reshape(1, 3))
        views, per_view = ctx.views, ctx.lookup.shape[0] // ctx.views
        # an output that reached no loss has no gradient (None): zeros
        g_rgb = as_numpy(grad_rgb.to(color.dtype)).reshape(views, 3, per_view) if grad_rgb is not None \
            else np.zeros((views, 3, per_view), dtype=colours.dtype)
        g_alpha = as_numpy(grad_alpha.to(color.dtype)).reshape(views, per_view) if grad_alpha is not None \
            else np.zeros((views, per_view), dtype=colours.dtype)
        grad_color = np.empty_like(colours)
        grad_background = np.zeros_like(backdrop)
        grad_amount = np.empty(amount.shape[0], dtype=colours.dtype)
        _backward(colours, backdrop, ctx.dense, *(as_numpy(t) for t in (pixel, inside, outside, target)),
                  as_numpy(amount), ctx.lookup, g_rgb, g_alpha, grad_color, grad_background, grad_amount)
        grad_bg = torch.from_numpy(grad_background).reshape(background.shape) if ctx.needs_input_grad[1] else None
        return (torch.from_numpy(grad_color), grad_bg, None, None, None, None,
                torch.from_numpy(grad_amount) if ctx.needs_input_grad[6] else None, None, None, None)


def compose(color: torch.Tensor, background: torch.Tensor, pixel: torch.Tensor, inside: torch.Tensor,
            outside: torch.Tensor, target: torch.Tensor, amount: torch.Tensor, num_views: int, height: int,
            width: int) -> tuple[torch.Tensor, torch.Tensor]:
    """(rgb [V, 3, H, W], alpha [V, 1, H, W]) of fragment colours ``color`` [P, 3] at flat ``pixel`` [P]
    over ``background`` ([V·H·W, 3] per pixel, or one [3] colour), with the silhouette pairs blended.

    Differentiable w.r.t. ``color``, ``background`` and the pairs' ``amount`` [K].
    """
    return _Compose.apply(color, background, pixel, inside, outside, target, amount, num_views, height, width)
