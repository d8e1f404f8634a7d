"""Vertex attributes interpolated at the fragments, and fragment values laid out as images."""

from __future__ import annotations

import torch

from .. import kernels
from ..kernels import raster_fragments
from .barycentrics import Fragments

__all__ = ["interpolate", "interpolate_corners", "to_image"]


def interpolate_corners(corner_values: torch.Tensor, bary: torch.Tensor) -> torch.Tensor:
    """Σ_k bary[:, k] · corner_values[:, k]: [P, 3, C] per-corner values (e.g. UVs) -> [P, C]."""
    b0, b1, b2 = bary.to(corner_values.dtype)[:, :, None].unbind(1)
    c0, c1, c2 = corner_values.unbind(1)
    # written out: einsum would run P batched 1×3 @ 3×C matrix products, 5× slower on CPU; unbind,
    # not indexing: its backward stacks the three gradients once, where three selects would each
    # fill a zero [P, 3, C] tensor and add it up
    return b0 * c0 + b1 * c1 + b2 * c2


def interpolate(attributes: torch.Tensor, fragments: Fragments) -> torch.Tensor:
    """Barycentric interpolation of per-vertex attributes at every fragment.

    Args:
        attributes: [N, C] shared by all views, or [V, N, C] per view (e.g. per-view shapes).
        fragments: from :func:`~morph.render.barycentrics.barycentrics`.
    Returns:
        [P, C], differentiable w.r.t. ``attributes`` and the barycentrics.
    """
    channels = attributes.shape[-1]
    rows = fragments.view[:, None] * attributes.shape[1] + fragments.corners if attributes.dim() == 3 \
        else fragments.corners
    # on the CPU compiled loops with their gradient (:mod:`morph.kernels.raster_fragments`)
    return kernels.dispatch("interpolate", attributes.reshape(-1, channels), rows, fragments.bary)


def _interpolate_reference(flat: torch.Tensor, rows: torch.Tensor, bary: torch.Tensor) -> torch.Tensor:
    """[N, C] attributes at [P, 3] corner rows with [P, 3] barycentrics -> [P, C]."""
    corner_values = flat.index_select(0, rows.reshape(-1))
    return interpolate_corners(corner_values.reshape(-1, 3, flat.shape[-1]), bary)


def _interpolate_case() -> kernels.KernelCase:
    """Six random attributes per vertex over the probe scene's fragments."""
    from .barycentrics import _barycentrics_reference
    from .probe_scene import probe_scene, seeded

    clip, triangles, raster, _ = probe_scene()
    fragments = _barycentrics_reference(clip.detach(), triangles, raster)
    attributes = torch.randn(clip.shape[1], 6, generator=seeded(4)).requires_grad_(True)
    bary = fragments.bary.detach().requires_grad_(True)
    return kernels.KernelCase(args=(attributes, fragments.corners, bary), grad=(0, 2), rtol=1e-4, atol=1e-5)


kernels.register(kernels.Kernel(
    "interpolate", reference=_interpolate_reference, cpu=raster_fragments.interpolate_cpu,
    serves=lambda flat, rows, bary: kernels.same_float(flat, bary), case=_interpolate_case,
    modules=("morph.kernels.raster_fragments",)))


def to_image(values: torch.Tensor, fragments: Fragments, background: torch.Tensor | float = 0.0) -> torch.Tensor:
    """Scatter fragment values into images.

    Args:
        values: [P, C] one row per fragment.
        background: a scalar, [C], or [V·H·W, C] already laid out (kept where nothing is seen).
    Returns:
        [V, C, H, W], differentiable w.r.t. ``values`` and a tensor ``background``.
    """
    channels = values.shape[-1]
    if isinstance(background, torch.Tensor) and background.dim() == 2:
        canvas = background.to(values.dtype)
    else:
        fill = torch.as_tensor(background, dtype=values.dtype, device=values.device)
        canvas = fill.expand(fragments.num_pixels, channels)
    flat = canvas.index_put((fragments.pixel,), values)
    return flat.reshape(fragments.num_views, fragments.height, fragments.width, channels).permute(0, 3, 1, 2)
