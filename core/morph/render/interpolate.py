"""Vertex attributes interpolated at the fragments, and fragment values laid out as images."""

from __future__ import annotations

import torch

from .barycentrics import Fragments

__all__ = ["interpolate", "to_image"]


def interpolate(attributes: torch.Tensor, fragments: Fragments) -> torch.Tensor:
    """Barycentric interpolation of per-vertex attributes at every fragment.

    Args:
        attributes: [N, C] shared by all views, or [V, N, C] per view (e.g. per-view shapes).
        fragments: from :func:`~morph.render.barycentrics.barycentrics`.
    Returns:
        [P, C], differentiable w.r.t. ``attributes`` and the barycentrics.
    """
    if attributes.dim() == 3:
        num_vertices = attributes.shape[1]
        rows = fragments.view[:, None] * num_vertices + fragments.corners
        corner_values = attributes.reshape(-1, attributes.shape[-1])[rows]
    else:
        corner_values = attributes[fragments.corners]  # [P, 3, C]
    bary = fragments.bary.to(corner_values.dtype)
    return torch.einsum("pk,pkc->pc", bary, corner_values)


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
