"""Bake an albedo field into UDIM textures by rasterizing the mesh in UV space.

Per UDIM tile the triangles are drawn with their UVs as clip coordinates (u, v in the tile ↦
x, y in [−1, 1], w = 1, so barycentrics are plain linear ones), the 3D positions of the shape
are interpolated at every texel centre, the field is queried there, and islands are dilated by
``padding`` texels (each new texel the mean of its filled neighbours) so that bilinear filtering
and mipmaps do not bleed the empty background into seams. Texels farther from every island get
the tile's mean colour. Any ``Renderer`` plugin does the rasterizing.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch

from ..errors import InvalidMeshError
from ..protocols import Renderer
from ..types import MeshTopology
from .barycentrics import barycentrics
from .cameras import normalization, normalize_vertices
from .interpolate import interpolate_corners

__all__ = ["bake_textures", "dilate"]


def dilate(image: torch.Tensor, filled: torch.Tensor, padding: int) -> torch.Tensor:
    """Grow filled regions of [H, W, C] ``image`` (``filled`` [H, W] bool) by ``padding`` texels."""
    values = (image * filled[..., None]).permute(2, 0, 1)[None]
    weight = filled[None, None].to(image.dtype)
    for _ in range(padding):
        total = torch.nn.functional.avg_pool2d(values, 3, stride=1, padding=1, divisor_override=1)
        count = torch.nn.functional.avg_pool2d(weight, 3, stride=1, padding=1, divisor_override=1)
        grow = (weight == 0) & (count > 0)
        values = torch.where(grow, total / count.clamp(min=1), values)
        weight = torch.where(grow, torch.ones_like(weight), weight)
    return values[0].permute(1, 2, 0), weight[0, 0] > 0


def _tile_of(uv: torch.Tensor) -> torch.Tensor:
    return 1001 + torch.floor(uv[..., 0]).long() + 10 * torch.floor(uv[..., 1]).long()


@torch.no_grad()
def bake_textures(topology: MeshTopology, verts_world: torch.Tensor,
                  albedo_fn: Callable[[torch.Tensor], torch.Tensor], resolution: int, renderer: Renderer,
                  padding: int = 4, chunk: int = 1 << 18) -> dict[int, np.ndarray]:
    """One [R, R, 3] uint8 image per UDIM tile of the topology's UVs.

    Args:
        topology: triangles and per-corner UVs (``triangle_uvs`` into ``uvs``).
        verts_world: [N, 3] the shape to bake on, world frame; the field is queried at its
            normalised object coordinates, as :func:`~morph.render.pipeline.render_views` does.
        albedo_fn: [P, 3] normalised positions -> [P, 3] rgb in [0, 1] (e.g. an ``AlbedoField``).
        resolution: texels per tile side. renderer: any ``Renderer`` plugin.
        padding: texels of island dilation. chunk: points per field query.
    """
    if verts_world.dim() != 2 or verts_world.shape != (topology.num_vertices, 3):
        raise InvalidMeshError(f"bake_textures needs [N, 3] vertices with N = {topology.num_vertices}; "
                               f"got {tuple(verts_world.shape)}")
    device = verts_world.device
    center, scale = normalization(verts_world)
    verts_norm = normalize_vertices(verts_world.detach().float(), center.float(), scale.float())
    uvs = topology.uvs.to(device=device, dtype=torch.float32)
    triangle_uvs = topology.triangle_uvs.to(device)
    triangles = topology.triangles.to(device)
    triangle_tile = _tile_of(uvs[triangle_uvs].mean(dim=1))
    textures = {}
    for tile in topology.udim_tiles:
        offset = torch.tensor([(tile - 1001) % 10, (tile - 1001) // 10], dtype=torch.float32, device=device)
        local = uvs - offset
        clip = torch.cat([2 * local - 1, torch.zeros_like(local[:, :1]), torch.ones_like(local[:, :1])], dim=1)[None]
        selected = torch.nonzero(triangle_tile == tile).squeeze(1)
        raster = renderer.rasterize(clip, triangle_uvs[selected], (resolution, resolution), cull_backfaces=False)
        raster = type(raster)(triangle_id=raster.triangle_id.to(device), depth=raster.depth.to(device))
        fragments = barycentrics(clip, triangle_uvs[selected], raster)
        corners = triangles[selected[fragments.triangle]]  # the 3D corners of each texel's triangle
        points = interpolate_corners(verts_norm[corners], fragments.bary)
        colors = torch.cat([albedo_fn(part).float() for part in points.split(chunk)]) if points.numel() else \
            torch.zeros(0, 3, device=device)
        image = torch.zeros(resolution * resolution, 3, device=device)
        image[fragments.pixel] = colors.clamp(0, 1)
        filled = torch.zeros(resolution * resolution, dtype=torch.bool, device=device)
        filled[fragments.pixel] = True
        image, filled = dilate(image.reshape(resolution, resolution, 3), filled.reshape(resolution, resolution),
                               padding)
        if filled.any():
            image = torch.where(filled[..., None], image, image[filled].mean(dim=0))
        textures[tile] = (image * 255).round().clamp(0, 255).to(torch.uint8).cpu().numpy()
    return textures
