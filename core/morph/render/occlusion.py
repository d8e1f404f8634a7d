"""Ambient occlusion of a mesh from its own geometry: per-vertex sky visibility from many directions.

Ambient occlusion at a point with normal n is the cosine-weighted fraction of the hemisphere
above it from which the sky is seen: AO = Σ_d V(d) · max(0, n·d) / Σ_d max(0, n·d), over
directions d spread evenly over the sphere (a Fibonacci lattice, deterministic); V(d) = 1
when no part of the mesh lies between the point and infinity along d. It is "distance
unlimited", as Blender's bake with its default AO distance (10 m, far beyond a 2 m figure).

V is found shadow-map style with the project's own rasterizer (any ``Renderer`` plugin), a
batch of directions per call: for each d the mesh is drawn orthographically looking down −d
(the image plane spans the bounding sphere), the rasterizer's z-buffer keeps the surface
nearest the sky, and a vertex is lit when nothing in its pixel is nearer than the vertex
itself (clip z is set too, so a z-buffer on NDC z, OpenGL's, keeps the same surface as one on
w, the torch rasterizer's). The vertex is first pushed out along its normal by ``normal_offset`` map texels
("normal-offset shadows"): on a flat patch the own surface then lies at least that far behind
it along every direction of its hemisphere, so a surface does not shadow itself at grazing
angles, while a neighbour (a finger beside a finger, the arm beside the chest) still does.

Why by hand rather than trimesh's ray caster: ``trimesh.ray`` without Embree (not installed
here) casts 13,718 × 128 rays against 27,420 triangles in minutes; the rasterizer draws the
128 maps in seconds on the CPU and in milliseconds on a GPU, and runs on any renderer plugin.
"""

from __future__ import annotations

import math

import torch

from ..errors import InvalidMeshError
from ..protocols import Renderer

__all__ = ["vertex_occlusion", "fibonacci_directions", "vertex_normals", "DIRECTIONS", "MAP_RESOLUTION",
           "NORMAL_OFFSET_TEXELS"]

#: directions over the whole sphere (about half of them lie in a vertex's hemisphere): the
#: cosine-weighted estimate's standard error is below 0.03 for one vertex, far less than the
#: differences between open skin and creases (0.2–0.5)
DIRECTIONS = 128
#: texels per side of each direction's depth map: 1.9 mm per texel over a 1.8 m body's bounding sphere
MAP_RESOLUTION = 1024
#: how far a vertex is pushed out along its normal before the test, in map texels
NORMAL_OFFSET_TEXELS = 1.5


def fibonacci_directions(count: int) -> torch.Tensor:
    """[count, 3] float32 unit vectors spread evenly over the sphere (golden-angle spiral)."""
    k = torch.arange(count, dtype=torch.float64) + 0.5
    z = 1.0 - 2.0 * k / count
    ring = torch.sqrt((1.0 - z * z).clamp_min(0.0))
    angle = k * math.pi * (3.0 - math.sqrt(5.0))
    return torch.stack([ring * torch.cos(angle), ring * torch.sin(angle), z], dim=1).float()


def vertex_normals(verts: torch.Tensor, triangles: torch.Tensor) -> torch.Tensor:
    """[N, 3] area-weighted unit vertex normals; vertices of no (or only degenerate) triangles get zero."""
    corners = verts[triangles]
    face = torch.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0], dim=1)
    normals = torch.zeros_like(verts)
    for k in range(3):
        normals.index_add_(0, triangles[:, k], face)
    length = normals.norm(dim=1, keepdim=True)
    return torch.where(length > 1e-20, normals / length.clamp_min(1e-30), torch.zeros_like(normals))


def _view_basis(directions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Two unit vectors [D, 3] each, spanning the image plane of each direction."""
    x_axis, z_axis = torch.eye(3, dtype=directions.dtype, device=directions.device)[[0, 2]]
    helper = torch.where((directions[:, 2].abs() > 0.9)[:, None], x_axis, z_axis)
    right = torch.nn.functional.normalize(torch.cross(helper, directions, dim=1), dim=1)
    up = torch.cross(directions, right, dim=1)
    return right, up


@torch.no_grad()
def vertex_occlusion(verts_world: torch.Tensor, triangles: torch.Tensor, renderer: Renderer,
                     directions: int = DIRECTIONS, resolution: int = MAP_RESOLUTION,
                     normal_offset: float = NORMAL_OFFSET_TEXELS, batch: int = 8) -> torch.Tensor:
    """[N] float32 ambient occlusion in [0, 1] per vertex: 1 = open sky, 0 = enclosed (module docstring).

    Args:
        verts_world: [N, 3] the shape at rest, world frame (metres; any frame works, AO has none).
        triangles: [F, 3] int64 render triangles. renderer: any ``Renderer`` plugin.
        directions: how many directions over the sphere; resolution: depth-map side in texels;
        normal_offset: push along the normal in map texels; batch: directions per rasterizer call.
    Vertices on no triangle get 1. Runs on the device of ``verts_world`` (the renderer's maps too).
    """
    if verts_world.dim() != 2 or verts_world.shape[1] != 3 or not torch.isfinite(verts_world).all():
        raise InvalidMeshError(f"vertex_occlusion needs finite [N, 3] vertices; got {tuple(verts_world.shape)}")
    if directions < 1 or resolution < 2:
        raise InvalidMeshError(f"vertex_occlusion needs directions >= 1 and resolution >= 2; got "
                               f"{directions}, {resolution}")
    verts = verts_world.detach().float()
    device = verts.device
    triangles = triangles.long().to(device)
    center = (verts.min(dim=0).values + verts.max(dim=0).values) / 2
    points = verts - center
    radius = float(points.norm(dim=1).max().clamp_min(1e-6)) * 1.01  # a margin keeps the silhouette inside
    normals = vertex_normals(points, triangles)
    queries = points + normals * (normal_offset * 2 * radius / resolution)
    sky = fibonacci_directions(directions).to(device)
    right, up = _view_basis(sky)
    lit = torch.zeros(len(verts), device=device)
    total = torch.zeros(len(verts), device=device)
    for start in range(0, directions, batch):
        d, r, u = sky[start:start + batch], right[start:start + batch], up[start:start + batch]
        # clip (x·w, y·w, (w − 2)·w, w): NDC = (x, y, w − 2), w the depth from a plane beyond the sphere,
        # in [1, 3]; a rasterizer's z-buffer on w (torch) or on NDC z in [−1, 1] (OpenGL) keeps the same surface
        x, y = points @ r.T / radius, points @ u.T / radius  # [N, V]
        w = 2.0 - points @ d.T / radius
        clip = torch.stack([x * w, y * w, (w - 2.0) * w, w], dim=2).permute(1, 0, 2).contiguous()
        depth = renderer.rasterize(clip, triangles, (resolution, resolution), cull_backfaces=False).depth.to(device)
        qx, qy, qw = queries @ r.T / radius, queries @ u.T / radius, 2.0 - queries @ d.T / radius
        col = ((qx + 1) / 2 * resolution).floor().long().clamp(0, resolution - 1)
        row = ((1 - qy) / 2 * resolution).floor().long().clamp(0, resolution - 1)
        views = torch.arange(len(d), device=device)[None, :].expand_as(col)
        nearest = depth[views, row, col]  # [N, V]: the surface nearest the sky in each vertex's texel
        weight = (normals @ d.T).clamp_min(0.0)
        lit += (weight * (nearest >= qw).float()).sum(dim=1)
        total += weight.sum(dim=1)
    return torch.where(total > 0, lit / total.clamp_min(1e-12), torch.ones_like(total))
