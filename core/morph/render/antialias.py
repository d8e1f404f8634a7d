"""Silhouette-edge antialiasing: gives coverage a gradient w.r.t. vertex positions.

nvdiffrast's antialias blends a pixel pair only where the triangle owning the silhouette edge is
the one seen at a pixel centre. With 14k–50k-vertex bodies at 64²–256² the triangles are far
smaller than a pixel and silhouette triangles are seen edge-on, so that almost never happens
(0–4 % of boundary pairs; a whole-mesh shift got 0.00–0.04× its exact gradient).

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

Three data-dependent sizes (each a host sync on an accelerator; ``morph.bench.syncs.RENDER_LAYER_SYNCS``)
keep the work proportional to the silhouette: the silhouette half-edges (``nonzero``, ~3 % of the
V·F·3 half-edges), their pixel-centre crossings (``repeat_interleave``) and the pairs that pass the
depth test (``nonzero``). They are kept on purpose: counting the crossings of every half-edge
densely, so that one ``repeat_interleave`` both selects and enumerates, gave identical pairs but
took this pass from 8 to 15 ms for the body at 256² on the CPU (one sync saved, worth far less on
a GPU); and the blend (``render.pipeline``) reads the fragment of each pair's inside pixel, which
only a kept pair is sure to have, so the last compaction cannot become a mask either.

On the CPU (float32 vertices, numba installed) the search runs as compiled loops
(:mod:`morph.kernels.silhouette_pairs`: the same pairs and the same ``amount``), and only the kept pairs'
sub-pixel positions are computed in torch, for their gradient.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from ..types import RasterOutput
from .. import kernels
from ..kernels import silhouette_pairs as silhouette_kernels

__all__ = ["HalfEdges", "SilhouettePairs", "half_edges", "silhouette_pairs", "silhouette_antialias",
           "screen_coordinates"]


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
    """[..., 2] pixel coordinates (x right, y down; pixel (row i, col j) centre at (j, i))."""
    inv_w = 1.0 / verts_clip[..., 3]
    x = (verts_clip[..., 0] * inv_w + 1) * (width / 2) - 0.5
    y = (1 - verts_clip[..., 1] * inv_w) * (height / 2) - 0.5
    return torch.stack([x, y], dim=-1)


@dataclass(frozen=True, eq=False)
class SilhouettePairs:
    """Pixel pairs across silhouette edges, as flat indices into V·H·W.

    Attributes:
        inside, outside: [K] int64 pixels on the visible and the far side of the edge.
        amount: [K] s − ½ (s: the edge's distance from the inside centre, in pixels),
            differentiable w.r.t. ``verts_clip``; the blend is applied to ``outside`` when
            positive and to ``inside`` otherwise: colour += amount · (c_inside − c_outside).
    """

    inside: torch.Tensor
    outside: torch.Tensor
    amount: torch.Tensor

    @property
    def target(self) -> torch.Tensor:
        return torch.where(self.amount > 0, self.outside, self.inside)


def _silhouette_half_edges(screen: torch.Tensor, in_front: torch.Tensor, triangles: torch.Tensor,
                           edges: HalfEdges, cull_backfaces: bool) -> torch.Tensor:
    """[S] flat (view · F + face) · 3 + k of the silhouette half-edges, from detached positions."""
    num_views, num_faces = screen.shape[0], triangles.shape[0]
    per_vertex = torch.cat([screen, in_front[..., None].to(screen.dtype)], dim=-1)
    corners = per_vertex.index_select(1, triangles.reshape(-1)).reshape(num_views, num_faces, 3, 3)
    valid = corners[..., 2].amin(-1) > 0
    e1, e2 = corners[:, :, 1, :2] - corners[:, :, 0, :2], corners[:, :, 2, :2] - corners[:, :, 0, :2]
    area = e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0]  # < 0: counter-clockwise in NDC
    front = valid & (area < 0)
    twin = edges.twin_face.reshape(-1)
    has_twin = twin >= 0
    twin_front = front.index_select(1, twin.clamp(min=0)).reshape(num_views, num_faces, 3)
    twin_front &= has_twin.reshape(num_faces, 3)
    silhouette = front[:, :, None] & ~twin_front
    if not cull_backfaces:
        back = valid & (area > 0)
        silhouette |= back[:, :, None] & ~has_twin.reshape(num_faces, 3)
    return torch.nonzero(silhouette.reshape(-1)).squeeze(1)


def _crossings(a: torch.Tensor, b: torch.Tensor, opposite: torch.Tensor, height: int, width: int):
    """Pixel-centre lines crossed by edges a→b (pixel coordinates, [S, 2]).

    Returns per crossing: edge index, line coordinate (row or column), the crossing's coordinate
    along the other axis (differentiable), parameter t along the edge, whether the edge is steep,
    and whether the interior (the opposite corner's side) lies toward +minor.
    """
    direction = b - a
    d = direction.detach()
    steep = d[:, 1].abs() >= d[:, 0].abs()
    major = steep.long()  # y (1) for steep edges, x (0) for flat ones
    minor = 1 - major
    a_major, b_major = a.gather(1, major[:, None])[:, 0], b.gather(1, major[:, None])[:, 0]
    a_minor, b_minor = a.gather(1, minor[:, None])[:, 0], b.gather(1, minor[:, None])[:, 0]
    limit = torch.where(steep, height - 1, width - 1)
    low = torch.ceil(torch.minimum(a_major, b_major).detach()).long().clamp(min=0)
    high = torch.minimum(torch.floor(torch.maximum(a_major, b_major).detach()).long(), limit)
    count = torch.where(a_major.detach() != b_major.detach(), (high - low + 1).clamp(min=0), 0)
    rows = torch.arange(a.shape[0], device=a.device)
    edge = torch.repeat_interleave(rows, count)
    first = torch.cumsum(count, 0) - count
    line = low[edge] + torch.arange(edge.numel(), device=a.device) - first[edge]
    t = (line.to(a.dtype) - a_major[edge]) / (b_major[edge] - a_major[edge])
    crossing = a_minor[edge] + t * (b_minor[edge] - a_minor[edge])
    to_opposite = (opposite - a).detach()
    along = (to_opposite * d).sum(-1) / (d * d).sum(-1)
    normal = to_opposite - along[:, None] * d
    interior_positive = normal.gather(1, minor[:, None])[:, 0] > 0
    return edge, line, crossing, t, steep[edge], interior_positive[edge]


def silhouette_pairs(verts_clip: torch.Tensor, triangles: torch.Tensor, edges: HalfEdges, raster: RasterOutput,
                     cull_backfaces: bool = False, depth_tolerance: float = 0.06) -> SilhouettePairs:
    """The pixel pairs to blend across the silhouette edges of every view (see the module notes).

    Args:
        verts_clip: [V, N, 4] clip coordinates; ``amount`` is differentiable w.r.t. them.
        triangles: [F, 3] int64; edges: ``half_edges(triangles, N)``.
        raster: the raster of these vertices (visibility and depth).
        cull_backfaces: as passed to the rasterizer (back faces without a twin then show).
        depth_tolerance: occlusion tolerance as a fraction of the edge's view depth.
    """
    triangles = triangles.to(verts_clip.device)
    return kernels.dispatch("silhouette_pairs", verts_clip, triangles, edges, raster, cull_backfaces, depth_tolerance)


def _silhouette_pairs_reference(verts_clip: torch.Tensor, triangles: torch.Tensor, edges: HalfEdges,
                                raster: RasterOutput, cull_backfaces: bool, depth_tolerance: float) -> SilhouettePairs:
    num_views, height, width = raster.triangle_id.shape
    num_vertices, num_faces = verts_clip.shape[1], triangles.shape[0]
    detached = verts_clip.detach()
    screen = screen_coordinates(detached, height, width)
    found = _silhouette_half_edges(screen, detached[..., 3] > 0, triangles, edges, cull_backfaces)
    k, view_face = found % 3, found // 3
    view, face = view_face // num_faces, view_face % num_faces
    corner = triangles.reshape(-1)
    start = corner.index_select(0, face * 3 + k)
    end = corner.index_select(0, face * 3 + (k + 1) % 3)
    opposite = corner.index_select(0, face * 3 + (k + 2) % 3)
    rows = torch.stack([start, end], dim=1) + view[:, None] * num_vertices
    endpoints_clip = verts_clip.reshape(-1, 4).index_select(0, rows.reshape(-1)).reshape(-1, 2, 4)
    endpoints = screen_coordinates(endpoints_clip, height, width)
    opposite_screen = screen.reshape(-1, 2).index_select(0, view * num_vertices + opposite)
    edge, line, crossing, t, steep, interior_positive = _crossings(
        endpoints[:, 0], endpoints[:, 1], opposite_screen, height, width)

    minor_size = torch.where(steep, width, height)
    low = torch.floor(crossing.detach()).long()
    in_image = (low >= 0) & (low + 1 <= minor_size - 1)
    inside_minor = torch.where(interior_positive, low + 1, low)
    outside_minor = torch.where(interior_positive, low, low + 1)
    low_float = low.to(crossing.dtype)
    s = torch.where(interior_positive, low_float + 1 - crossing, crossing - low_float)
    base = view[edge] * (height * width)
    inside = base + torch.where(steep, line * width + inside_minor, inside_minor * width + line)
    outside = base + torch.where(steep, line * width + outside_minor, outside_minor * width + line)

    depth = raster.depth.reshape(-1).to(verts_clip.device)
    last = depth.numel() - 1
    w_pair = endpoints_clip[:, :, 3].detach()[edge]
    t_detached = t.detach()
    edge_depth = 1.0 / ((1 - t_detached) / w_pair[:, 0] + t_detached / w_pair[:, 1])
    depth_inside = depth.index_select(0, inside.clamp(0, last))
    depth_outside = depth.index_select(0, outside.clamp(0, last))  # +inf on background
    keep = in_image & torch.isfinite(depth_inside) & (depth_inside >= edge_depth * (1 - depth_tolerance)) \
        & (depth_outside > edge_depth)
    keep = torch.nonzero(keep).squeeze(1)
    return SilhouettePairs(inside=inside[keep], outside=outside[keep], amount=s[keep] - 0.5)


def _silhouette_pairs_cpu(verts_clip: torch.Tensor, triangles: torch.Tensor, edges: HalfEdges, raster: RasterOutput,
                          cull_backfaces: bool, depth_tolerance: float) -> SilhouettePairs:
    """``silhouette_pairs`` with the search in compiled loops (:mod:`morph.kernels.silhouette_pairs`) and only the
    kept pairs' sub-pixel positions, the differentiable part, in torch (the formulas above)."""
    height, width = raster.triangle_id.shape[1:]
    found = silhouette_kernels.silhouette_pair_indices(verts_clip, triangles, edges.twin_face, raster.depth,
                                                  cull_backfaces, depth_tolerance, torch.get_num_threads())
    rows = torch.stack([found.start, found.end], dim=1).reshape(-1)
    endpoints = screen_coordinates(verts_clip.reshape(-1, 4).index_select(0, rows).reshape(-1, 2, 4), height, width)
    major = found.steep.long()[:, None]
    a, b = endpoints[:, 0], endpoints[:, 1]
    a_major, b_major = a.gather(1, major)[:, 0], b.gather(1, major)[:, 0]
    a_minor, b_minor = a.gather(1, 1 - major)[:, 0], b.gather(1, 1 - major)[:, 0]
    t = (found.line.to(verts_clip.dtype) - a_major) / (b_major - a_major)
    crossing = a_minor + t * (b_minor - a_minor)
    low_float = found.low.to(verts_clip.dtype)
    s = torch.where(found.interior_positive, low_float + 1 - crossing, crossing - low_float)
    return SilhouettePairs(inside=found.inside, outside=found.outside, amount=s - 0.5)


def _silhouette_pairs_case() -> kernels.KernelCase:
    """The silhouette pairs of the probe scene."""
    from .probe_scene import probe_scene

    clip, triangles, raster, _ = probe_scene()
    return kernels.KernelCase(args=(clip, triangles, half_edges(triangles, clip.shape[1]), raster, True, 0.06),
                              grad=(0,), rtol=1e-5, atol=1e-6, thread_identical=True,
                              outputs=lambda p: (p.inside, p.outside, p.amount))


kernels.register(kernels.Kernel(
    "silhouette_pairs", reference=_silhouette_pairs_reference, cpu=_silhouette_pairs_cpu, dtypes=(torch.float32,),
    case=_silhouette_pairs_case, modules=("morph.kernels.silhouette_pairs",)))


def silhouette_antialias(image: torch.Tensor, verts_clip: torch.Tensor, triangles: torch.Tensor,
                         edges: HalfEdges, raster: RasterOutput, cull_backfaces: bool = False,
                         depth_tolerance: float = 0.06) -> torch.Tensor:
    """Blend pixel pairs across the mesh's silhouette edges of a dense image.

    Args:
        image: [V, H, W, C] colours (e.g. rgb composited over the background, plus coverage).
        verts_clip, triangles, edges, raster, cull_backfaces, depth_tolerance: as for
            :func:`silhouette_pairs`.
    Returns:
        [V, H, W, C] antialiased image, differentiable w.r.t. ``image`` and ``verts_clip``.
    """
    pairs = silhouette_pairs(verts_clip, triangles, edges, raster, cull_backfaces, depth_tolerance)
    flat = image.reshape(-1, image.shape[-1])
    delta = pairs.amount[:, None].to(flat.dtype) * (flat[pairs.inside] - flat[pairs.outside])
    return flat.index_add(0, pairs.target, delta).reshape(image.shape)
