"""Perspective-correct barycentrics recomputed in torch: the one gradient path for interior pixels.

A rasterizer reports only which triangle is seen at each pixel centre. Here the barycentrics
of that pixel centre are recomputed from the clip-space corners of that triangle, so every
renderer (torch, OpenGL, a third party's) shares one differentiable path to the vertices.

For a pixel centre (x_p, y_p) in NDC the point Σ b_i c_i of the clip-space triangle projects
onto it when Σ b_i (x_i − x_p w_i) = 0 and Σ b_i (y_i − y_p w_i) = 0, so b is the normalised
cross product of u = x − x_p w and v = y − y_p w over the three corners: perspective-correct
without dividing by w, and exact for any w > 0.

The covered pixels are compacted with one ``nonzero`` (a host sync on an accelerator;
``morph.bench.syncs.RENDER_LAYER_SYNCS``) on purpose: everything downstream (interpolation, the
albedo field, shading) runs per fragment, and the body covers about 13 % of a 256² frame (a
sampled view), so a dense, masked pass would do ~8× the field's work, the largest stage of a step.

On the CPU the formula below runs as compiled loops with a hand-written backward
(:mod:`morph.kernels.raster_fragments`, the op ``barycentrics``); this torch formulation is the
reference and the CUDA path.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from .. import kernels
from ..kernels import raster_fragments
from ..types import RasterOutput

__all__ = ["Fragments", "pixel_centers_ndc", "barycentrics"]


@dataclass(frozen=True, eq=False)
class Fragments:
    """The covered pixels of a raster, one row per (view, pixel) with a visible triangle.

    Attributes:
        pixel: [P] int64, flat index into V·H·W (row-major, row 0 = top).
        view: [P] int64, view of each fragment.
        triangle: [P] int64, visible triangle.
        corners: [P, 3] int64, vertex indices of that triangle.
        bary: [P, 3], perspective-correct barycentrics, differentiable w.r.t. ``verts_clip``.
        num_views, height, width: the raster's shape.
    """

    pixel: torch.Tensor
    view: torch.Tensor
    triangle: torch.Tensor
    corners: torch.Tensor
    bary: torch.Tensor
    num_views: int
    height: int
    width: int

    @property
    def num_pixels(self) -> int:
        """V·H·W, the length of a flattened image."""
        return self.num_views * self.height * self.width


def pixel_centers_ndc(pixel: torch.Tensor, height: int, width: int,
                      dtype: torch.dtype = torch.float32) -> tuple[torch.Tensor, torch.Tensor]:
    """NDC (x right, y up) of pixel centres given as flat indices into V·H·W (row 0 = top)."""
    within = pixel % (height * width)
    row, col = within // width, within % width
    x = (2 * col + 1).to(dtype) / width - 1
    y = 1 - (2 * row + 1).to(dtype) / height
    return x, y


def barycentrics(verts_clip: torch.Tensor, triangles: torch.Tensor, raster: RasterOutput) -> Fragments:
    """Fragments of ``raster`` with barycentrics recomputed from ``verts_clip``.

    Args:
        verts_clip: [V, N, 4] clip coordinates (float32 or float64, may require grad).
        triangles: [F, 3] int64 vertex indices.
        raster: the renderer's output for these vertices.
    """
    return kernels.dispatch("barycentrics", verts_clip, triangles, raster)


def _barycentrics_cpu(verts_clip: torch.Tensor, triangles: torch.Tensor, raster: RasterOutput) -> Fragments:
    """:func:`barycentrics` as compiled loops: the compaction and the formula with its gradient."""
    num_views, height, width = raster.triangle_id.shape
    pixel, view, triangle, corners, rows, x_ndc, y_ndc = raster_fragments.covered_pixels(
        raster.triangle_id, triangles, verts_clip.shape[1], verts_clip.dtype)
    bary = raster_fragments.barycentrics_cpu(verts_clip.reshape(-1, 4), rows, x_ndc, y_ndc)
    return Fragments(pixel=pixel, view=view, triangle=triangle, corners=corners, bary=bary,
                     num_views=num_views, height=height, width=width)


def _barycentrics_reference(verts_clip: torch.Tensor, triangles: torch.Tensor, raster: RasterOutput) -> Fragments:
    num_views, height, width = raster.triangle_id.shape
    num_vertices = verts_clip.shape[1]
    triangle_id = raster.triangle_id.reshape(-1).to(verts_clip.device)
    pixel = torch.nonzero(triangle_id >= 0).squeeze(1)
    triangle = triangle_id[pixel]
    view = pixel // (height * width)
    corners = triangles.to(verts_clip.device).index_select(0, triangle)
    rows = (view[:, None] * num_vertices + corners).reshape(-1)
    x_ndc, y_ndc = pixel_centers_ndc(pixel, height, width, verts_clip.dtype)
    clip = verts_clip.reshape(-1, 4).index_select(0, rows).reshape(-1, 3, 4)
    w = clip[..., 3]
    u = clip[..., 0] - x_ndc[:, None] * w
    v = clip[..., 1] - y_ndc[:, None] * w
    cross = torch.stack([u[:, 1] * v[:, 2] - u[:, 2] * v[:, 1],
                         u[:, 2] * v[:, 0] - u[:, 0] * v[:, 2],
                         u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]], dim=1)
    bary = cross / cross.sum(dim=1, keepdim=True)
    return Fragments(pixel=pixel, view=view, triangle=triangle, corners=corners, bary=bary,
                     num_views=num_views, height=height, width=width)


def _barycentrics_case() -> kernels.KernelCase:
    """The fragments of the probe scene (two views, back faces culled)."""
    from .probe_scene import probe_scene

    clip, triangles, raster, _ = probe_scene()
    return kernels.KernelCase(args=(clip, triangles, raster), grad=(0,), rtol=1e-4, atol=1e-5,
                              outputs=lambda f: (f.pixel, f.view, f.triangle, f.corners, f.bary))


kernels.register(kernels.Kernel(
    "barycentrics", reference=_barycentrics_reference, cpu=_barycentrics_cpu,
    serves=lambda verts_clip, triangles, raster: raster.triangle_id.device.type == verts_clip.device.type,
    case=_barycentrics_case, modules=("morph.kernels.raster_fragments",)))
