"""Bake an albedo field into UDIM textures by rasterizing the mesh in UV space.

Per UDIM tile the triangles are drawn with their UVs as clip coordinates (u, v in the tile ↦
x, y in [−1, 1], w = 1, so barycentrics are plain linear ones), the 3D positions of the shape
are interpolated at every texel centre, and the field is queried there. Any ``Renderer`` plugin
does the rasterizing.

**The gutter.** Around every UV island the texture gets a gutter of ``padding`` texels
(``run.texture_padding``, default :data:`GUTTER_TEXELS` = 32): each texel within that Chebyshev
distance of an island takes the colour of its nearest island texel (Blender's "Extend" bake
margin, Unreal's ``GutterSize``); texels farther away get the tile's mean colour, the
*background*. The width is what a renderer sampling mip level 4 needs for no background to
reach a seam:

* a level-L texel is the box average of a 2^L × 2^L block of base texels (``glGenerateMipmap``,
  Blender and the engines build mips by 2 × 2 box filtering), the blocks aligned on multiples of
  2^L — so where the island edge falls inside a block does not matter, the whole block counts;
* a bilinear sample at level L blends the 2 × 2 level-L texels whose centres surround it, so
  from a sample point on an island's edge the farther texel's far side lies up to 1.5 level-L
  texels = 1.5 · 2^L base texels away (24 for L = 4), plus up to one base texel between the
  sample point and the nearest texel whose centre the island covers: 25;
* the bound we use, 2^(L+1) = 32 texels for L = 4, is two whole level-L texels: it holds for
  any position of the edge, any resolution, and with room for mip filters slightly wider than a
  box. It is in texels, not UV units, so it is the same at 256 and at 8192 texels per tile.

A gutter, not a fill of every empty texel (Substance's "infinite dilation"): the farther levels
(5 and up, where a 1024 tile is 32 texels or fewer across and the whole figure a few dozen
pixels on screen) are the only ones that would differ, and the flat background keeps the PNGs
small. :mod:`morph.export.seams` counts the samples that still read background.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch

from ..errors import ConfigError, InvalidMeshError
from ..protocols import Renderer
from ..types import MeshTopology
from .barycentrics import barycentrics
from .cameras import normalization, normalize_vertices
from .interpolate import interpolate_corners
from .part_field import PartAlbedoField

__all__ = ["bake_textures", "bake_textures_with_masks", "bake_corner_values", "dilate", "nearest_filled", "GUTTER_TEXELS"]


#: texels of gutter around every UV island: enough for mip level 4 (2^(4+1), see the module docstring)
GUTTER_TEXELS = 32


def nearest_filled(filled: torch.Tensor, reach: int) -> tuple[torch.Tensor, torch.Tensor]:
    """For [H, W] bool ``filled``: ([H, W] flat index of the nearest filled texel, [H, W] bool within ``reach``).

    Nearest in Chebyshev distance (max of the row and column offsets), the distance a bilinear
    footprint spreads in; found by jump flooding (steps 2^k ≤ reach down to 1, then 1 again), so
    the cost is O(H · W · log reach) rather than the O(H · W · reach) of growing one ring at a time.
    Texels with nothing within ``reach`` get index 0 and False. The ``within`` mask is exact (it
    is the max-filter of ``filled`` by 2 · reach + 1); jump flooding's index is the nearest for all
    but a few texels, which get one a few texels farther (8 of 153,600 in a random test, ≤ 3 farther).
    """
    height, width = filled.shape
    device = filled.device
    # int16 halves the memory traffic of every pass: coordinates < 8192 and −far stay within ±32767
    dtype = torch.int16 if max(height, width) <= 8192 else torch.int32
    far = (1 << 14) if dtype == torch.int16 else (1 << 30)  # the coordinate of "no island texel yet"
    rows = torch.arange(height, device=device, dtype=dtype)[:, None].expand(height, width)
    cols = torch.arange(width, device=device, dtype=dtype)[None, :].expand(height, width)
    seed_row = torch.where(filled, rows, torch.full_like(rows, -far))
    seed_col = torch.where(filled, cols, torch.full_like(cols, -far))
    steps = [1 << k for k in range(max(reach, 1).bit_length() - 1, -1, -1)] + [1] if reach > 0 else []
    for step in steps:
        padded_row = torch.nn.functional.pad(seed_row[None], (step, step, step, step), value=-far)[0]
        padded_col = torch.nn.functional.pad(seed_col[None], (step, step, step, step), value=-far)[0]
        best_row, best_col = seed_row, seed_col
        best = torch.maximum((rows - best_row).abs(), (cols - best_col).abs())
        for dy in (-step, 0, step):
            for dx in (-step, 0, step):
                if dy == dx == 0:
                    continue
                cand_row = padded_row[step + dy:step + dy + height, step + dx:step + dx + width]
                cand_col = padded_col[step + dy:step + dy + height, step + dx:step + dx + width]
                distance = torch.maximum((rows - cand_row).abs(), (cols - cand_col).abs())
                better = distance < best  # strict: ties keep the earlier candidate, so the result is deterministic
                best = torch.where(better, distance, best)
                best_row = torch.where(better, cand_row, best_row)
                best_col = torch.where(better, cand_col, best_col)
        seed_row, seed_col = best_row, best_col
    distance = torch.maximum((rows - seed_row).abs(), (cols - seed_col).abs())
    within = filled | (distance <= reach)
    index = torch.where(within, seed_row.long() * width + seed_col.long(), torch.zeros_like(seed_row, dtype=torch.long))
    return index, within


def dilate(image: torch.Tensor, filled: torch.Tensor, padding: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Grow filled regions of [H, W, C] ``image`` (``filled`` [H, W] bool) by ``padding`` texels.

    Every texel within Chebyshev distance ``padding`` of a filled one takes its nearest filled
    texel's colour. Returns (image [H, W, C], filled [H, W] bool: island or gutter).
    """
    if padding < 0:
        raise ConfigError(f"texture padding must be 0 or more texels; got {padding}. Use "
                          f"run.texture_padding={GUTTER_TEXELS} (what mip level 4 needs) or 0 for none")
    index, within = nearest_filled(filled, padding)
    height, width, channels = image.shape
    grown = image.reshape(-1, channels)[index.reshape(-1)].reshape(height, width, channels)
    return torch.where(within[..., None], grown, image * filled[..., None]), within


def _tile_of(uv: torch.Tensor) -> torch.Tensor:
    return 1001 + torch.floor(uv[..., 0]).long() + 10 * torch.floor(uv[..., 1]).long()


@torch.no_grad()
def bake_textures(topology: MeshTopology, verts_world: torch.Tensor,
                  albedo_fn: Callable[[torch.Tensor], torch.Tensor], resolution: int, renderer: Renderer,
                  padding: int = GUTTER_TEXELS, chunk: int = 1 << 18,
                  frame: tuple[torch.Tensor, torch.Tensor] | None = None) -> dict[int, np.ndarray]:
    """One [R, R, 3] uint8 image per UDIM tile of the topology's UVs (row 0 is v = 1).

    Arguments as :func:`bake_textures_with_masks`, which also returns where the islands and gutters are.
    """
    return bake_textures_with_masks(topology, verts_world, albedo_fn, resolution, renderer, padding, chunk,
                                    frame=frame)[0]


def _check_padding(padding) -> None:
    if isinstance(padding, bool) or not isinstance(padding, int) or padding < 0:
        raise ConfigError(f"texture padding must be a whole number of texels, 0 or more; got {padding!r}. "
                          f"Use run.texture_padding={GUTTER_TEXELS} (what mip level 4 needs) or 0 for none")


def _tile_fragments(topology: MeshTopology, resolution: int, renderer: Renderer, device: torch.device):
    """Per UDIM tile: (tile, fragments of the UV-space raster, [P] render-triangle index of each texel)."""
    uvs = topology.uvs.to(device=device, dtype=torch.float32)
    triangle_uvs = topology.triangle_uvs.to(device)
    triangle_tile = _tile_of(uvs[triangle_uvs].mean(dim=1))
    for tile in topology.udim_tiles:
        offset = torch.tensor([(tile - 1001) % 10, (tile - 1001) // 10], dtype=torch.float32, device=device)
        local = uvs - offset
        clip = torch.cat([2 * local - 1, torch.zeros_like(local[:, :1]), torch.ones_like(local[:, :1])], dim=1)[None]
        selected = torch.nonzero(triangle_tile == tile).squeeze(1)
        raster = renderer.rasterize(clip, triangle_uvs[selected], (resolution, resolution), cull_backfaces=False)
        raster = type(raster)(triangle_id=raster.triangle_id.to(device), depth=raster.depth.to(device))
        fragments = barycentrics(clip, triangle_uvs[selected], raster)
        yield tile, fragments, selected[fragments.triangle]


def _finish_tile(values: torch.Tensor, pixels: torch.Tensor, resolution: int,
                 padding: int) -> tuple[np.ndarray, np.ndarray]:
    """[P, C] texel values in [0, 1] at flat ``pixels`` -> (uint8 [R, R, C] with gutter and background, [R, R] mask)."""
    channels, device = values.shape[1], values.device
    image = torch.zeros(resolution * resolution, channels, device=device)
    image[pixels] = values.float().clamp(0, 1)
    filled = torch.zeros(resolution * resolution, dtype=torch.bool, device=device)
    filled[pixels] = True
    image, filled = dilate(image.reshape(resolution, resolution, channels), filled.reshape(resolution, resolution),
                           padding)
    if filled.any():
        image = torch.where(filled[..., None], image, image[filled].mean(dim=0))
    return (image * 255).round().clamp(0, 255).to(torch.uint8).cpu().numpy(), filled.cpu().numpy()


@torch.no_grad()
def bake_textures_with_masks(topology: MeshTopology, verts_world: torch.Tensor,
                             albedo_fn: Callable[[torch.Tensor], torch.Tensor], resolution: int,
                             renderer: Renderer, padding: int = GUTTER_TEXELS, chunk: int = 1 << 18,
                             frame: tuple[torch.Tensor, torch.Tensor] | None = None,
                             ) -> tuple[dict[int, np.ndarray], dict[int, np.ndarray]]:
    """(tile -> [R, R, 3] uint8 image, tile -> [R, R] bool: island or gutter texel, False: background).

    Args:
        topology: triangles and per-corner UVs (``triangle_uvs`` into ``uvs``).
        verts_world: [N, 3] the shape to bake on, world frame; the field is queried at its
            normalised object coordinates, as :func:`~morph.render.pipeline.render_views` does.
        albedo_fn: [P, 3] normalised positions -> [P, 3] rgb in [0, 1] (e.g. an ``AlbedoField``); a
            ``PartAlbedoField`` bakes each tile from the field of the part ``tile_names`` names it after.
        resolution: texels per tile side. renderer: any ``Renderer`` plugin.
        padding: gutter width in texels (default 32: mip level 4 reads no background; see the
            module docstring). chunk: points per field query.
        frame: (center [3], scale []) of the normalisation to query the field in; default the one of
            ``verts_world`` itself. A mesh that stands in for another (a level of detail of a body)
            passes the full mesh's, so each surface point reads the colour the field gives it there.
    """
    _check_padding(padding)
    if verts_world.dim() != 2 or verts_world.shape != (topology.num_vertices, 3):
        raise InvalidMeshError(f"bake_textures needs [N, 3] vertices with N = {topology.num_vertices}; "
                               f"got {tuple(verts_world.shape)}")
    device = verts_world.device
    center, scale = normalization(verts_world) if frame is None else (torch.as_tensor(frame[0], device=device),
                                                                        torch.as_tensor(frame[1], device=device))
    verts_norm = normalize_vertices(verts_world.detach().float(), center.float(), scale.float())
    triangles = topology.triangles.to(device)
    textures, masks = {}, {}
    for tile, fragments, texel_triangle in _tile_fragments(topology, resolution, renderer, device):
        corners = triangles[texel_triangle]  # the 3D corners of each texel's triangle
        points = interpolate_corners(verts_norm[corners], fragments.bary)
        tile_albedo = albedo_fn.tile_field(topology, tile) if isinstance(albedo_fn, PartAlbedoField) else albedo_fn
        colors = torch.cat([tile_albedo(part).float() for part in points.split(chunk)]) if points.numel() else \
            torch.zeros(0, 3, device=device)
        textures[tile], masks[tile] = _finish_tile(colors, fragments.pixel, resolution, padding)
    return textures, masks


@torch.no_grad()
def bake_corner_values(topology: MeshTopology, corner_values: torch.Tensor, resolution: int, renderer: Renderer,
                       padding: int = GUTTER_TEXELS) -> dict[int, np.ndarray]:
    """Per-corner values of the render triangles baked into one uint8 [R, R, C] image per UDIM tile.

    The same UV-space raster, gutter and background as :func:`bake_textures_with_masks`; each
    texel gets the barycentric blend of its triangle's three corner values (a per-vertex
    attribute is ``values[topology.triangles]``, a per-triangle constant the same value three times).

    Args:
        corner_values: [F, 3, C] float in [0, 1], F = ``topology.num_triangles``.
    """
    _check_padding(padding)
    if corner_values.dim() != 3 or corner_values.shape[:2] != (topology.num_triangles, 3):
        raise InvalidMeshError(f"bake_corner_values needs [F, 3, C] values with F = {topology.num_triangles}; "
                               f"got {tuple(corner_values.shape)}")
    device = corner_values.device
    images = {}
    for tile, fragments, texel_triangle in _tile_fragments(topology, resolution, renderer, device):
        values = interpolate_corners(corner_values[texel_triangle].float(), fragments.bary)
        images[tile] = _finish_tile(values, fragments.pixel, resolution, padding)[0]
    return images
