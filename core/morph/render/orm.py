"""The ORM texture of one shape: occlusion, roughness, metalness packed as glTF reads them.

One uint8 RGB image per UDIM tile, the albedo's size (``run.texture_resolution``), in *linear*
values (glTF 2.0 §3.9.3–3.9.4: the metallic-roughness and occlusion textures are not sRGB):

* **R = ambient occlusion**, baked from the shape's own geometry at rest
  (:func:`~morph.render.occlusion.vertex_occlusion`, per vertex, blended over each triangle);
* **G = roughness**, **B = metalness**: constant per region of the prior's polygons
  (:func:`~morph.protocols.material_regions_of`: the prior's ``material_regions()``, else
  morph's default, MPFB2's skin roughness 0.45 and metalness 0).

glTF's ``occlusionTexture`` reads R and ``pbrMetallicRoughness.metallicRoughnessTexture`` reads
G and B, so both point at this one image; USD's UsdPreviewSurface reads the three channels
through one ``UsdUVTexture`` (``sourceColorSpace = raw``). The gutter and background are the
albedo bake's (:mod:`.bake`), so mip levels down to 4 read no background at the seams.
"""

from __future__ import annotations

import numpy as np
import torch

from ..protocols import Renderer, material_regions_of
from .bake import GUTTER_TEXELS, bake_corner_values
from .occlusion import DIRECTIONS, MAP_RESOLUTION, vertex_occlusion

__all__ = ["bake_orm"]


@torch.no_grad()
def bake_orm(prior, verts_world: torch.Tensor, resolution: int, renderer: Renderer, padding: int = GUTTER_TEXELS,
             directions: int = DIRECTIONS, map_resolution: int = MAP_RESOLUTION) -> dict[int, np.ndarray]:
    """tile -> uint8 [R, R, 3] ORM image (R = occlusion, G = roughness, B = metalness; row 0 = tile top).

    Args:
        prior: the geometric prior (its topology and, where it has them, its material regions).
        verts_world: [N, 3] this shape, world frame. resolution: texels per tile side.
        renderer: any ``Renderer`` plugin (occlusion maps and the UV bake).
        padding: gutter texels (as the albedo's). directions, map_resolution: the occlusion's
            (:func:`~morph.render.occlusion.vertex_occlusion`).
    """
    topology = prior.topology
    verts = verts_world.detach().float()
    triangles = topology.triangles.long().to(verts.device)
    occlusion = vertex_occlusion(verts, triangles, renderer, directions=directions, resolution=map_resolution)
    roughness, metalness = (values.to(verts.device) for values in material_regions_of(prior).per_polygon())
    polygon = topology.triangle_polygon.long().to(verts.device)
    constant = torch.stack([roughness[polygon], metalness[polygon]], dim=1)[:, None, :].expand(-1, 3, -1)
    corners = torch.cat([occlusion[triangles][..., None], constant], dim=2)  # [F, 3, 3]
    return bake_corner_values(topology, corners, resolution, renderer, padding)
