"""Silhouette-edge antialiasing: gives coverage a gradient w.r.t. vertex positions.

nvdiffrast's antialias blends a pixel pair only where the triangle owning the silhouette edge is
the one seen at a pixel centre. With 14k–50k-vertex bodies at 64²–256² the triangles are far
smaller than a pixel and silhouette triangles are seen edge-on, so that almost never happens
(0–4 % of boundary pairs; a whole-mesh shift got 0.00–0.04× its exact gradient, RENDERING.md).

Here antialiasing is driven by the mesh's own silhouette edges per view instead: half-edges of a
visible face whose twin faces away from the camera (or is missing: open boundaries). Each edge is
intersected with the pixel-centre rows it spans (steep edges) or columns (flat edges); every
crossing lies between an inside and an outside pixel centre. A pair is kept when the inside pixel
is covered and not occluded (its depth is at most ``depth_tolerance`` · view depth in front of the
edge) and the outside pixel is background or farther than the edge. The pair is blended by the
edge's sub-pixel position s (distance from the inside centre, in pixels):
``colour[target] += (s − ½) · (colour_inside − colour_outside)``, the target being the outside
pixel when s > ½ (the edge reaches into it) and the inside pixel otherwise. Summed over a
silhouette, d coverage / d shift is then the silhouette length: the exact area derivative.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from ..types import RasterOutput

__all__ = ["HalfEdges", "half_edges", "silhouette_antialias", "screen_coordinates"]


@dataclass(frozen=True, eq=False)
class HalfEdges:
    """Twins of the half-edges of a triangle mesh.

    Half-edge k of face f runs from ``triangles[f, k]`` to ``triangles[f, (k + 1) % 3]``; its
    opposite corner is ``triangles[f, (k + 2) % 3]``.

    Attributes:
        twin_face: [F, 3] int64, the face holding the reversed half-edge, −1 on open boundaries
            (and where orientation is inconsistent, which then counts as a boundary).
    """

    twin_face: torch.Tensor


def half_edges(triangles: torch.Tensor, num_vertices: int) -> HalfEdges:
    """Match every half-edge a→b with a half-edge b→a (any one, for non-manifold edges)."""
    start = triangles.reshape(-1)
    end = triangles[:, [1, 2, 0]].reshape(-1)
    key = start * num_vertices + end
    twin_key = end * num_vertices + start
    order = torch.argsort(key)
    sorted_key = key[order]
    position = torch.searchsorted(sorted_key, twin_key).clamp(max=key.numel() - 1)
    found = sorted_key[position] == twin_key
    twin_face = torch.where(found, order[position] // 3, torch.full_like(key, -1))
    return HalfEdges(twin_face=twin_face.reshape(-1, 3))


def screen_coordinates(verts_clip: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """[V, N, 2] pixel coordinates (x right, y down; pixel (row i, col j) centre at (j, i))."""
    inv_w = 1.0 / verts_clip[..., 3]
    x = (verts_clip[..., 0] * inv_w + 1) * (width / 2) - 0.5
    y = (1 - verts_clip[..., 1] * inv_w) * (height / 2) - 0.5
    return torch.stack([x, y], dim=-1)


def _silhouette_half_edges(screen: torch.Tensor, w: torch.Tensor, triangles: torch.Tensor,
                           edges: HalfEdges, cull_backfaces: bool) -> torch.Tensor:
    """[S, 3] (view, face, k) of the silhouette half-edges, from detached screen positions."""
    corners = screen[:, triangles]  # [V, F, 3, 2]
    valid = (w[:, triangles] > 0).all(dim=-1)
    e1, e2 = corners[:, :, 1] - corners[:, :, 0], corners[:, :, 2] - corners[:, :, 0]
    area = e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0]  # < 0: counter-clockwise in NDC
    front = valid & (area < 0)
    twin = edges.twin_face
    has_twin = twin >= 0
    twin_front = front[:, twin.clamp(min=0)] & has_twin  # [V, F, 3]
    silhouette = front[:, :, None] & ~twin_front
    if not cull_backfaces:
        back = valid & (area > 0)
        silhouette |= back[:, :, None] & ~has_twin
    return torch.nonzero(silhouette)


def _crossings(a: torch.Tensor, b: torch.Tensor, opposite: torch.Tensor, height: int, width: int):
    """Pixel-centre lines crossed by edges a→b (pixel coordinates, [S, 2]).

    Returns per crossing: edge index, line coordinate (row or column), the crossing's coordinate
    along the other axis (differentiable), parameter t along the edge, whether the edge is steep,
    and whether the interior (the opposite corner's side) lies toward +minor.
    """
    direction = b - a
    steep = direction[:, 1].abs() >= direction[:, 0].abs()
    major = torch.where(steep, 1, 0)
    minor = 1 - major
    rows = torch.arange(a.shape[0], device=a.device)
    a_major, b_major = a[rows, major], b[rows, major]
    limit = torch.where(steep, height - 1, width - 1)
    low = torch.ceil(torch.minimum(a_major, b_major).detach()).long().clamp(min=0)
    high = torch.minimum(torch.floor(torch.maximum(a_major, b_major).detach()).long(), limit)
    count = torch.where(a_major != b_major, (high - low + 1).clamp(min=0), 0)
    edge = torch.repeat_interleave(rows, count)
    first = torch.cumsum(count, 0) - count
    line = low[edge] + torch.arange(edge.numel(), device=a.device) - first[edge]
    t = (line.to(a.dtype) - a_major[edge]) / (b_major[edge] - a_major[edge])
    a_minor, b_minor = a[edge, minor[edge]], b[edge, minor[edge]]
    crossing = a_minor + t * (b_minor - a_minor)
    to_opposite = (opposite - a).detach()
    d = direction.detach()
    along = (to_opposite * d).sum(-1) / (d * d).sum(-1)
    normal = to_opposite - along[:, None] * d
    interior_positive = normal[rows, minor] > 0
    return edge, line, crossing, t, steep[edge], interior_positive[edge]


def silhouette_antialias(image: torch.Tensor, verts_clip: torch.Tensor, triangles: torch.Tensor,
                         edges: HalfEdges, raster: RasterOutput, cull_backfaces: bool = False,
                         depth_tolerance: float = 0.06) -> torch.Tensor:
    """Blend pixel pairs across the mesh's silhouette edges.

    Args:
        image: [V, H, W, C] colours (e.g. rgb composited over the background, plus coverage).
        verts_clip: [V, N, 4] clip coordinates; gradients reach them through edge positions.
        triangles: [F, 3] int64; edges: ``half_edges(triangles, N)``.
        raster: the raster of these vertices (visibility and depth).
        cull_backfaces: as passed to the rasterizer (back faces without a twin then show).
        depth_tolerance: occlusion tolerance as a fraction of the edge's view depth.
    Returns:
        [V, H, W, C] antialiased image, differentiable w.r.t. ``image`` and ``verts_clip``.
    """
    num_views, height, width, channels = image.shape
    num_vertices = verts_clip.shape[1]
    triangles = triangles.to(verts_clip.device)
    screen = screen_coordinates(verts_clip.detach(), height, width)
    found = _silhouette_half_edges(screen, verts_clip[..., 3].detach(), triangles, edges, cull_backfaces)
    view, face, k = found.unbind(1)
    start, end, opposite = triangles[face, k], triangles[face, (k + 1) % 3], triangles[face, (k + 2) % 3]
    rows = torch.stack([start, end], dim=1) + view[:, None] * num_vertices
    endpoints_clip = verts_clip.reshape(-1, 4)[rows]  # [S, 2, 4], differentiable
    endpoints = screen_coordinates(endpoints_clip, height, width)
    edge, line, crossing, t, steep, interior_positive = _crossings(
        endpoints[:, 0], endpoints[:, 1], screen[view, opposite], height, width)
    minor_size = torch.where(steep, width, height)
    low = torch.floor(crossing.detach()).long()
    inside_ok = (low >= 0) & (low + 1 <= minor_size - 1)
    inside_minor = torch.where(interior_positive, low + 1, low)
    outside_minor = torch.where(interior_positive, low, low + 1)
    s = torch.where(interior_positive, (low + 1).to(crossing.dtype) - crossing, crossing - low.to(crossing.dtype))

    base = view[edge] * (height * width)
    def flat(minor_index):
        return base + torch.where(steep, line * width + minor_index, minor_index * width + line)
    inside, outside = flat(inside_minor), flat(outside_minor)

    depth = raster.depth.reshape(-1).to(verts_clip.device)
    covered = raster.triangle_id.reshape(-1).to(verts_clip.device) >= 0
    w_pair = endpoints_clip[edge, :, 3].detach()
    t_detached = t.detach()
    edge_depth = 1.0 / ((1 - t_detached) / w_pair[:, 0] + t_detached / w_pair[:, 1])
    inside_c, outside_c = inside.clamp(0, depth.numel() - 1), outside.clamp(0, depth.numel() - 1)
    keep = (inside_ok & covered[inside_c] & (depth[inside_c] >= edge_depth * (1 - depth_tolerance))
            & (~covered[outside_c] | (depth[outside_c] > edge_depth)))
    keep_index = torch.nonzero(keep).squeeze(1)
    inside, outside, amount = inside[keep_index], outside[keep_index], (s[keep_index] - 0.5)

    flat_image = image.reshape(-1, channels)
    target = torch.where(amount > 0, outside, inside)
    delta = amount[:, None].to(flat_image.dtype) * (flat_image[inside] - flat_image[outside])
    return flat_image.index_add(0, target, delta).reshape(num_views, height, width, channels)
