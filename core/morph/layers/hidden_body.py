"""Export views of a dressed mesh: its hidden body polygons put back (``export.hidden_body=keep``), or taken out of
a mesh that draws them (``geometry.delete_hidden=false`` with the default ``export.hidden_body=delete``).

A :class:`~morph.layers.outfit.DressedPrior` built with ``delete_hidden`` drops the body polygons its
layers hide (MPFB2's rule) from what is drawn, optimised and, by default, exported. Its vertices,
UVs, skin, expression deltas and vertex groups are the same either way (hidden vertices stay,
unused), so the mesh with every body polygon differs only in the body's polygon rows: this module
splices the bare body's polygons back in front of the layers' and shifts the layers' polygon
indices by the number put back. No file is read and no fit evaluated again: the layers' rows are
the dressed topology's own.

Frames and shapes as :class:`~morph.types.MeshTopology`: P polygons, C corners, F render triangles;
a dressed topology's first ``kept.sum()`` polygons (and their triangles and corners) are the body's.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from ..types import MaterialRegions, MeshTopology

__all__ = ["with_body_polygons", "with_body_regions", "without_body_polygons"]


def _layer_rows(dressed: MeshTopology, kept_count: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """[C_layers] corners, [F_layers] triangles (mask) and [P_layers] sizes of the layers' part of ``dressed``."""
    sizes = dressed.polygon_sizes.cpu()
    first_layer_corner = int(sizes[:kept_count].sum())
    corners = torch.arange(int(sizes.sum())) >= first_layer_corner
    triangles = dressed.triangle_polygon.cpu() >= kept_count
    return corners, triangles, sizes[kept_count:]


def with_body_polygons(dressed: MeshTopology, body: MeshTopology, kept: np.ndarray, body_name: str) -> MeshTopology:
    """``dressed`` with every polygon of ``body`` in front of the layers' polygons.

    Args:
        dressed: the merged topology whose body polygons are ``body``'s where ``kept``, then the layers'.
        body: the bare prior's topology (its N vertices are the dressed mesh's first N, its UVs the
            dressed UVs' first rows, so its indices stand as they are).
        kept: [P_body] bool, the body polygons ``dressed`` holds.
        body_name: the part name of the body's tiles (``tile_names``), the prior's name.

    Returns the topology a ``delete_hidden=False`` dressed prior has: P_body + P_layers polygons.
    """
    kept = np.asarray(kept, dtype=bool)
    restored = int(kept.size - kept.sum())  # body polygons put back: every layer polygon index moves by this
    corners, triangles, layer_sizes = _layer_rows(dressed, int(kept.sum()))
    as_cpu = lambda tensor: tensor.cpu().long()  # noqa: E731 (the dressed topology lives on the CPU)
    tile_names = {tile: body_name for tile in body.udim_tiles}  # a body tile all hidden is back
    tile_names.update({tile: name for tile, name in dressed.tile_names.items() if tile not in tile_names})
    return dataclasses.replace(
        dressed,
        polygon_sizes=torch.cat([as_cpu(body.polygon_sizes), as_cpu(layer_sizes)]),
        polygon_vertices=torch.cat([as_cpu(body.polygon_vertices), as_cpu(dressed.polygon_vertices)[corners]]),
        polygon_uvs=torch.cat([as_cpu(body.polygon_uvs), as_cpu(dressed.polygon_uvs)[corners]]),
        triangles=torch.cat([as_cpu(body.triangles), as_cpu(dressed.triangles)[triangles]]),
        triangle_uvs=torch.cat([as_cpu(body.triangle_uvs), as_cpu(dressed.triangle_uvs)[triangles]]),
        triangle_polygon=torch.cat([as_cpu(body.triangle_polygon),
                                    as_cpu(dressed.triangle_polygon)[triangles] + restored]),
        tile_names=dict(sorted(tile_names.items())))


def with_body_regions(dressed: MaterialRegions, body: MaterialRegions, kept: np.ndarray) -> MaterialRegions:
    """``dressed``'s regions with the body's region of every body polygon (the ones ``kept`` lacks put back).

    The dressed regions list the body's region names first (same indices), then one per layer."""
    kept_count = int(np.asarray(kept, dtype=bool).sum())
    layers = dressed.polygon_region.cpu().long()[kept_count:]
    return dataclasses.replace(dressed, polygon_region=torch.cat([body.polygon_region.cpu().long(), layers]))


def without_body_polygons(dressed: MeshTopology, regions: MaterialRegions,
                          dropped: np.ndarray) -> tuple[MeshTopology, MaterialRegions]:
    """(``dressed`` less the body polygons ``dropped`` [P_body] marks, its regions likewise): the mesh a dressed prior
    that deletes what its layers hide has, from one that keeps every body polygon (its first P_body polygons are
    the body's, in the body's order). Render triangles and corners of a dropped polygon go with it; a tile
    no polygon uses any more leaves ``tile_names``."""
    dropped = np.asarray(dropped, dtype=bool)
    sizes = dressed.polygon_sizes.cpu().long()
    keep = torch.ones(sizes.numel(), dtype=torch.bool)
    keep[:dropped.size] = ~torch.as_tensor(dropped)
    corner_keep = keep.repeat_interleave(sizes)
    new_index = torch.cumsum(keep.long(), 0) - 1
    triangle_polygon = dressed.triangle_polygon.cpu().long()
    triangle_keep = keep[triangle_polygon]
    polygon_uvs = dressed.polygon_uvs.cpu().long()[corner_keep]
    used_uvs = dressed.uvs.cpu()[polygon_uvs].double()
    used = set((1001 + torch.floor(used_uvs[:, 0]) + 10 * torch.floor(used_uvs[:, 1])).long().tolist())
    topology = dataclasses.replace(
        dressed, polygon_sizes=sizes[keep], polygon_vertices=dressed.polygon_vertices.cpu().long()[corner_keep],
        polygon_uvs=polygon_uvs, triangles=dressed.triangles.cpu().long()[triangle_keep],
        triangle_uvs=dressed.triangle_uvs.cpu().long()[triangle_keep],
        triangle_polygon=new_index[triangle_polygon[triangle_keep]],
        tile_names={tile: name for tile, name in dressed.tile_names.items() if tile in used})
    return topology, dataclasses.replace(regions, polygon_region=regions.polygon_region.cpu().long()[keep])
